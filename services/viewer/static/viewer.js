// The zencomp viewer page: one WebSocket in (frames), teleop and the stop out.
"use strict";

const $ = id => document.getElementById(id);
const TELEOP_FRESH_S = 0.5;  // the base's own teleop timeout: an older command drives nothing
const state = { world: null, grids: [], frame: null, scanXY: null, trail: [], swept: 0,
                image: null, limits: { slow: [0.3, 0.8], fast: [0.8, 2.0] }, estop: false };
const stats = { frames: 0, drawn: 0, fps: 0, messages: 0, sent: 0, drawTimes: [] };
const view = new WorldView($("world"));
const staticLayer = document.createElement("canvas"), sweptLayer = document.createElement("canvas");
const structureLayer = document.createElement("canvas");
let socket = null, dirty = false;

// ---- connection ----------------------------------------------------------------------
function connect() {
  socket = new WebSocket(`${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws`);
  socket.onopen = () => { $("link").textContent = "live"; $("link").className = "ok"; };
  socket.onclose = () => {
    $("link").textContent = "offline"; $("link").className = "bad";
    setTimeout(connect, 1000);
  };
  socket.onmessage = ev => { stats.messages++; receive(JSON.parse(ev.data)); };
}

function receive(msg) {
  if (msg.type === "hello") {
    state.world = msg.world; state.grids = msg.tiles; state.limits = msg.limits;
    state.trail = []; state.swept = 0;
    $("world-name").textContent = `world ${msg.world.name}`;
    layout();
  } else if (msg.type === "frame") {
    state.frame = msg;
    const replaying = msg.services.includes("replay");  // zencomp replay holds this token
    $("link").textContent = replaying ? "replay" : "live";
    $("link").className = replaying ? "warn" : "ok";
    state.scanXY = msg.scan ? decodeXY(msg.scan.xy) : null;
    if (msg.trail_len < state.trail.length) { state.trail = []; state.swept = 0; layout(); }
    dirty = true;
  } else if (msg.type === "extra") {
    if (msg.trail && msg.trail_from === state.trail.length) state.trail.push(...msg.trail);
    if (msg.camera) {
      const img = new Image();
      img.onload = () => { state.image = img; dirty = true; };
      img.src = `data:image/jpeg;base64,${msg.camera.jpeg}`;
    }
  }
}

// ---- drawing -------------------------------------------------------------------------
function layout() {
  if (!state.world) return;
  view.fit(state.world.bounds);
  for (const layer of [staticLayer, sweptLayer, structureLayer]) { layer.width = view.canvas.width; layer.height = view.canvas.height; }
  drawStatic(staticLayer.getContext("2d"), view, state.world);
  drawStructure(structureLayer.getContext("2d"), view, state.world);
  state.swept = 0;
  dirty = true;
}

function extendSwept() {
  const ctx = sweptLayer.getContext("2d"), t = state.trail;
  if (t.length - state.swept < 2 && state.swept > 0) return;
  ctx.strokeStyle = COLOURS.swept; ctx.lineCap = "round"; ctx.lineJoin = "round";
  ctx.lineWidth = state.world.robot.width_m * view.scale;
  ctx.beginPath();
  const from = Math.max(0, state.swept - 1);
  for (let i = from; i < t.length; i++) { const [u, v] = view.px(t[i][0], t[i][1]); i === from ? ctx.moveTo(u, v) : ctx.lineTo(u, v); }
  ctx.stroke();
  state.swept = t.length;
}

function render() {
  const f = state.frame, ctx = view.canvas.getContext("2d");
  ctx.drawImage(staticLayer, 0, 0);
  extendSwept();
  ctx.save(); clipToFloor(ctx, view, state.world);
  ctx.drawImage(sweptLayer, 0, 0);
  drawTiles(ctx, view, state.grids, f.tiles);
  ctx.restore();
  ctx.drawImage(structureLayer, 0, 0);
  if (state.trail.length > 1) {
    ctx.strokeStyle = COLOURS.trail; ctx.lineWidth = 1.5; ctx.beginPath();
    state.trail.forEach(([x, y], i) => { const [u, v] = view.px(x, y); i ? ctx.lineTo(u, v) : ctx.moveTo(u, v); });
    ctx.stroke(); ctx.lineWidth = 1;
  }
  const robot = state.world.robot;
  if (f.pose && state.scanXY) drawScanWorld(ctx, view, state.scanXY, f.scan.pose || f.pose);
  if (f.odom) drawRobot(ctx, view, robot, f.odom, COLOURS.odom, true);
  if (f.localiser) drawRobot(ctx, view, robot, f.localiser, COLOURS.estimate, true);
  if (f.pose) drawRobot(ctx, view, robot, f.pose, COLOURS.robot, false);
  const robotPanel = Boolean(f.features || f.markers || f.scan);
  $("robot-panel").hidden = !robotPanel;
  if (robotPanel) drawRobotFrame($("robot"), robot, { scanXY: state.scanXY, features: f.features, markers: f.markers });
  $("camera-panel").hidden = !state.image;
  if (state.image) drawCamera($("camera"), state.image, f.markers ? f.markers.boxes : []);
  $("error-panel").hidden = !f.localiser;
  if (f.localiser) drawErrors($("errors"), f.localiser.errors, f.t);
  hud(f);
}

const fmt = (v, d = 2) => (v === undefined || v === null ? "-" : Number(v).toFixed(d));

function hud(f) {
  const p = f.pose || {}, rows = [
    ["sim time", `${fmt(f.t, 1)} s`],
    ["x, y", `${fmt(p.x)} m, ${fmt(p.y)} m`], ["yaw", `${fmt(p.yaw)} rad`],
    ["vx, vy", `${fmt(p.vx)} m/s, ${fmt(p.vy)} m/s`], ["wz", `${fmt(p.wz)} rad/s`]];
  if (f.controller) rows.push(["controller", f.controller.state]);
  if (f.coverage) rows.push(["coverage", `${fmt(f.coverage.swept_pct, 1)} % swept, ${fmt(f.coverage.tiles_pct, 1)} % tiles`],
                            ["time left", `${fmt(f.coverage.remaining, 0)} s`]);
  if (f.localiser) rows.push(["match error", `${fmt(f.localiser.max_match_error_m * 100, 1)} cm (${f.localiser.matches} pairs)`]);
  // teleop: the newest cmd/teleop on the bus, from any client (this page, a joystick,
  // zencomp teleop, Foxglove), while fresh; this page: what this page sends
  const bus = f.teleop && f.teleop.age_s < TELEOP_FRESH_S ? describe(f.teleop) : "none";
  rows.push(["teleop", f.estop ? "EMERGENCY STOP" : bus],
            ["this page", state.estop ? "EMERGENCY STOP" : describe(current)],
            ["page fps", fmt(stats.fps, 0)]);
  $("hud").innerHTML = rows.map(([k, v]) => `<tr><td>${k}</td><td class="num">${v}</td></tr>`).join("");
  $("services").innerHTML = f.services.map(s => `<span>${s}</span>`).join("");
  const v = f.viewer || {};
  $("keys").innerHTML = "<tr><td>key</td><td class=num>Hz</td><td class=num>lost</td><td class=num>bad</td></tr>" +
    f.keys.map(k => `<tr><td>${k.key.split("/").slice(2).join("/")}</td><td class="num">${fmt(k.rate_hz, 1)}</td>` +
                    `<td class="num">${k.gaps}</td><td class="num">${k.malformed}</td></tr>`).join("") +
    `<tr><td>viewer queue drops, bad page msgs</td><td></td><td class="num">${v.dropped}</td><td class="num">${v.page_malformed}</td></tr>`;
}

function frameLoop() {
  stats.frames++;
  pollGamepad();
  if (dirty && state.world && state.frame) {
    render(); dirty = false; stats.drawn++;
    const now = performance.now(), times = stats.drawTimes;
    times.push(now); while (times.length && times[0] < now - 2000) times.shift();
    stats.fps = times.length > 1 ? 1000 * (times.length - 1) / (now - times[0]) : 0;
  }
  requestAnimationFrame(frameLoop);
}

window.addEventListener("resize", layout);

// ---- teleoperation -------------------------------------------------------------------
const KEYS = { KeyW: [1, 0, 0], KeyS: [-1, 0, 0], KeyA: [0, 1, 0], KeyD: [0, -1, 0], KeyQ: [0, 0, 1], KeyE: [0, 0, -1] };
const held = new Set();
let fast = false, pad = null, current = { vx: 0, vy: 0, wz: 0 }, repeat = null;

function describe(c) { return `${fmt(c.vx)} ${fmt(c.vy)} m/s, ${fmt(c.wz)} rad/s`; }

function send(obj) { if (socket && socket.readyState === WebSocket.OPEN) { socket.send(JSON.stringify(obj)); stats.sent++; } }

function fromKeys() {
  const [lin, ang] = fast ? state.limits.fast : state.limits.slow;
  const c = { vx: 0, vy: 0, wz: 0 };
  for (const code of held) { const [a, b, w] = KEYS[code]; c.vx += lin * a; c.vy += lin * b; c.wz += ang * w; }
  return c;
}

const isZero = c => c.vx === 0 && c.vy === 0 && c.wz === 0;

// send the command now, then every 100 ms while it is not zero; a zero is sent once
function command(c) {
  current = c;
  send({ op: "cmd", ...c });
  if (isZero(c)) { clearInterval(repeat); repeat = null; }
  else if (!repeat) repeat = setInterval(() => send({ op: "cmd", ...current }), 100);
}

function stopDriving() { held.clear(); pad = null; if (!isZero(current) || repeat) command({ vx: 0, vy: 0, wz: 0 }); }

function setEstop(on) {
  state.estop = on;
  if (on) stopDriving();
  send({ op: "estop", engaged: on });
  $("stop").classList.toggle("engaged", on); $("release").hidden = !on;
}

window.addEventListener("keydown", e => {
  if (e.code === "Escape") { setEstop(true); return; }
  fast = e.shiftKey;
  if (!(e.code in KEYS)) { if (e.key === "Shift" && held.size) command(fromKeys()); return; }
  e.preventDefault();
  if (e.repeat && held.has(e.code)) return;
  held.add(e.code); command(fromKeys());
});
window.addEventListener("keyup", e => {
  fast = e.shiftKey;
  if (e.code in KEYS) held.delete(e.code);
  else if (e.key !== "Shift") return;
  command(held.size ? fromKeys() : { vx: 0, vy: 0, wz: 0 });
});
window.addEventListener("blur", stopDriving);
document.addEventListener("visibilitychange", () => { if (document.hidden) stopDriving(); });
window.addEventListener("pagehide", stopDriving);
window.addEventListener("beforeunload", stopDriving);
$("stop").addEventListener("click", () => setEstop(true));
$("release").addEventListener("click", () => setEstop(false));

// gamepad: left stick drives (up: forward, left: left), right stick x turns; Shift-like fast
// with the right trigger; a 15 % dead zone
function pollGamepad() {
  const pads = navigator.getGamepads ? [...navigator.getGamepads()].filter(Boolean) : [];
  if (!pads.length || state.estop) return;
  const g = pads[0], dz = v => (Math.abs(v) < 0.15 ? 0 : v);
  const [lin, ang] = g.buttons[7] && g.buttons[7].pressed ? state.limits.fast : state.limits.slow;
  const c = { vx: -dz(g.axes[1] || 0) * lin, vy: -dz(g.axes[0] || 0) * lin, wz: -dz(g.axes[2] || 0) * ang };
  if (!isZero(c)) { pad = c; if (!held.size) { current = c; if (!repeat) command(c); } }
  else if (pad) { pad = null; if (!held.size) command(c); }
}

window.zencomp = { view, state, stats, toPage: (x, y) => view.toPage(x, y) };
connect();
requestAnimationFrame(frameLoop);
