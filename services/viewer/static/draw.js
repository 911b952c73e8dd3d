// Drawing for the zencomp viewer: world view, robot-frame panel, camera, error plot.
// World frame is REP-103 (x right, y up on screen); the robot-frame panel has x up.
"use strict";

const COLOURS = {
  room: "#f1f8e9", wall: "#455a64", box: "#8d6e63", door: "#2e7d32", tile: "rgba(255,193,7,0.28)",
  swept: "rgba(66,165,245,0.18)", trail: "#1e88e5", lidar: "rgb(229,57,53)",
  robot: "rgb(21,101,192)", odom: "#ef6c00", estimate: "#8e24aa", line: "#1e88e5",
  corner: "#d32f2f", model: "#2e7d32", target: "#ff6f00", centre: "#00acc1", doorSeg: "#d81b60",
};

function decodeXY(b64) {
  const raw = atob(b64), bytes = new Uint8Array(raw.length);
  for (let i = 0; i < raw.length; i++) bytes[i] = raw.charCodeAt(i);
  return new Float32Array(bytes.buffer);
}

// world (x, y) -> canvas pixels, fitted to the world's bounds with a margin
class WorldView {
  constructor(canvas) { this.canvas = canvas; this.scale = 1; this.ox = 0; this.oy = 0; }

  fit(bounds) {
    const dpr = window.devicePixelRatio || 1, rect = this.canvas.getBoundingClientRect();
    this.canvas.width = Math.round(rect.width * dpr);
    this.canvas.height = Math.round(rect.height * dpr);
    const [x0, y0, x1, y1] = bounds, margin = 0.5;
    this.scale = Math.min(this.canvas.width / (x1 - x0 + 2 * margin),
                          this.canvas.height / (y1 - y0 + 2 * margin));
    this.ox = this.canvas.width / 2 - this.scale * (x0 + x1) / 2;
    this.oy = this.canvas.height / 2 + this.scale * (y0 + y1) / 2;
    this.dpr = dpr;
  }

  px(x, y) { return [this.ox + this.scale * x, this.oy - this.scale * y]; }

  // page coordinates (CSS px) of a world point, for tests and tools
  toPage(x, y) {
    const rect = this.canvas.getBoundingClientRect(), [u, v] = this.px(x, y);
    return [rect.left + u / this.dpr, rect.top + v / this.dpr];
  }
}

function polygon(ctx, view, pts, fill, stroke) {
  ctx.beginPath();
  pts.forEach(([x, y], i) => { const [u, v] = view.px(x, y); i ? ctx.lineTo(u, v) : ctx.moveTo(u, v); });
  ctx.closePath();
  if (fill) { ctx.fillStyle = fill; ctx.fill(); }
  if (stroke) { ctx.strokeStyle = stroke; ctx.stroke(); }
}

// the floor, below what is drawn on it (the swept floor, the tiles)
function drawStatic(ctx, view, world) {
  ctx.fillStyle = "#fff";
  ctx.fillRect(0, 0, ctx.canvas.width, ctx.canvas.height);
  world.rooms.forEach(r => polygon(ctx, view, r.polygon, COLOURS.room, "#c5e1a5"));
}

// walls, boxes, patches and doors, over the swept floor and the tiles (inner walls cut rooms)
function drawStructure(ctx, view, world) {
  ctx.clearRect(0, 0, ctx.canvas.width, ctx.canvas.height);
  world.walls.forEach(w => polygon(ctx, view, w, COLOURS.wall));
  world.boxes.forEach(b => polygon(ctx, view, b, COLOURS.box));
  ctx.lineWidth = Math.max(3, 0.08 * view.scale);
  world.patches.forEach(p => {
    const dx = Math.cos(p.yaw) * p.width_m / 2, dy = Math.sin(p.yaw) * p.width_m / 2;
    const [r, g, b] = p.rgb.map(c => Math.round(255 * c));
    segment(ctx, view, [p.centre[0] - dx, p.centre[1] - dy], [p.centre[0] + dx, p.centre[1] + dy],
            `rgb(${r},${g},${b})`);
  });
  ctx.setLineDash([6, 4]);
  world.doors.forEach(d => {
    const dx = Math.cos(d.yaw) * d.width_m / 2, dy = Math.sin(d.yaw) * d.width_m / 2;
    segment(ctx, view, [d.centre[0] - dx, d.centre[1] - dy], [d.centre[0] + dx, d.centre[1] + dy],
            COLOURS.door);
  });
  ctx.setLineDash([]);
  ctx.lineWidth = 1;
}

// clip what follows to the floor (rooms and door openings, one counter-clockwise polygon
// each, so the nonzero rule unites them): the swept floor and the tiles stop at the walls
function clipToFloor(ctx, view, world) {
  ctx.beginPath();
  for (const pts of world.floor) {
    pts.forEach(([x, y], i) => { const [u, v] = view.px(x, y); i ? ctx.lineTo(u, v) : ctx.moveTo(u, v); });
    ctx.closePath();
  }
  ctx.clip();
}

function segment(ctx, view, a, b, colour) {
  const [u0, v0] = view.px(a[0], a[1]), [u1, v1] = view.px(b[0], b[1]);
  ctx.strokeStyle = colour;
  ctx.beginPath(); ctx.moveTo(u0, v0); ctx.lineTo(u1, v1); ctx.stroke();
}

// the robot's body rectangle at (x, y, yaw), world frame
function bodyCorners(robot, pose) {
  const c = Math.cos(pose.yaw), s = Math.sin(pose.yaw), hl = robot.length_m / 2, hw = robot.width_m / 2;
  return [[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]].map(([bx, by]) => {
    const px = bx + robot.body_offset_x_m;
    return [pose.x + c * px - s * by, pose.y + s * px + c * by];
  });
}

function drawRobot(ctx, view, robot, pose, colour, ghost) {
  const body = bodyCorners(robot, pose);
  ctx.lineWidth = 2;
  if (ghost) { ctx.setLineDash([5, 3]); polygon(ctx, view, body, null, colour); ctx.setLineDash([]); }
  else {
    polygon(ctx, view, body, colour, "#0d47a1");
    // heading: a white wedge at the front, clear of the centre
    const c = Math.cos(pose.yaw), s = Math.sin(pose.yaw), f = robot.body_offset_x_m + robot.length_m / 2;
    const tip = [pose.x + c * f, pose.y + s * f];
    const back = f - 0.12, side = 0.07;
    polygon(ctx, view, [tip, [pose.x + c * back - s * side, pose.y + s * back + c * side],
                        [pose.x + c * back + s * side, pose.y + s * back - c * side]], "#fff");
  }
  ctx.lineWidth = 1;
}

function drawScanWorld(ctx, view, xy, pose) {
  const c = Math.cos(pose.yaw), s = Math.sin(pose.yaw), r = Math.max(2, view.scale * 0.025);
  ctx.fillStyle = COLOURS.lidar;
  for (let i = 0; i < xy.length; i += 2) {
    const [u, v] = view.px(pose.x + c * xy[i] - s * xy[i + 1], pose.y + s * xy[i] + c * xy[i + 1]);
    ctx.fillRect(u - r / 2, v - r / 2, r, r);
  }
}

function drawTiles(ctx, view, grids, tiles) {
  ctx.fillStyle = COLOURS.tile;
  for (const [g, row, col] of tiles) {
    const grid = grids[g], t = grid.tile_m;
    const [u, v] = view.px(grid.origin[0] + col * t, grid.origin[1] + (row + 1) * t);
    ctx.fillRect(u, v, t * view.scale, t * view.scale);
  }
}

// robot-frame panel: x up, y left, 1 m rings
function drawRobotFrame(canvas, robot, frame) {
  const ctx = canvas.getContext("2d"), w = canvas.width, h = canvas.height;
  const range = 6.0, k = Math.min(w, h) / (2 * range);
  const px = (x, y) => [w / 2 - k * y, h / 2 - k * x];
  ctx.fillStyle = "#fff"; ctx.fillRect(0, 0, w, h);
  ctx.strokeStyle = "#eceff1";
  for (let r = 1; r <= range; r++) { ctx.beginPath(); ctx.arc(w / 2, h / 2, r * k, 0, 2 * Math.PI); ctx.stroke(); }
  const dot = (x, y, size, colour) => { const [u, v] = px(x, y); ctx.fillStyle = colour; ctx.fillRect(u - size / 2, v - size / 2, size, size); };
  const line = (a, b, colour, width) => {
    const [u0, v0] = px(a[0], a[1]), [u1, v1] = px(b[0], b[1]);
    ctx.strokeStyle = colour; ctx.lineWidth = width; ctx.beginPath(); ctx.moveTo(u0, v0); ctx.lineTo(u1, v1); ctx.stroke();
    ctx.lineWidth = 1;
  };
  if (frame.scanXY) for (let i = 0; i < frame.scanXY.length; i += 2) dot(frame.scanXY[i], frame.scanXY[i + 1], 2, "#90a4ae");
  const f = frame.features;
  if (f) {
    for (let i = 0; i + 1 < f.lines.length; i += 2) line(f.lines[i], f.lines[i + 1], COLOURS.line, 2);
    f.pairs.forEach(([a, b]) => { if (f.corners[a] && f.model[b]) line(f.corners[a], f.model[b], "#9e9e9e", 1); });
    f.model.forEach(([x, y]) => { const [u, v] = px(x, y); ctx.strokeStyle = COLOURS.model; ctx.strokeRect(u - 5, v - 5, 10, 10); });
    f.corners.forEach(([x, y]) => { const [u, v] = px(x, y); ctx.fillStyle = COLOURS.corner; ctx.beginPath(); ctx.arc(u, v, 4, 0, 2 * Math.PI); ctx.fill(); });
  }
  const mk = frame.markers;
  if (mk) {
    for (let i = 0; i + 1 < mk.segments.length; i += 2) line(mk.segments[i], mk.segments[i + 1], COLOURS.doorSeg, 4);
    for (const [name, [x, y]] of Object.entries(mk.points)) {
      const [u, v] = px(x, y), colour = name === "target" ? COLOURS.target : COLOURS.centre;
      ctx.strokeStyle = colour; ctx.lineWidth = 2;
      ctx.beginPath(); ctx.moveTo(u - 6, v - 6); ctx.lineTo(u + 6, v + 6); ctx.moveTo(u + 6, v - 6); ctx.lineTo(u - 6, v + 6); ctx.stroke();
      ctx.fillStyle = colour; ctx.fillText(name, u + 8, v - 4); ctx.lineWidth = 1;
    }
  }
  const body = bodyCorners(robot, { x: 0, y: 0, yaw: 0 });
  ctx.beginPath(); body.forEach(([x, y], i) => { const [u, v] = px(x, y); i ? ctx.lineTo(u, v) : ctx.moveTo(u, v); });
  ctx.closePath(); ctx.fillStyle = COLOURS.robot; ctx.fill();
}

function drawCamera(canvas, image, boxes) {
  const ctx = canvas.getContext("2d");
  ctx.drawImage(image, 0, 0, canvas.width, canvas.height);
  const sx = canvas.width / image.naturalWidth, sy = canvas.height / image.naturalHeight;
  ctx.strokeStyle = "#ffeb3b"; ctx.lineWidth = 2;
  for (let i = 0; i + 1 < boxes.length; i += 2) {
    const [u0, v0] = boxes[i], [u1, v1] = boxes[i + 1];
    ctx.strokeRect(u0 * sx, v0 * sy, (u1 - u0) * sx, (v1 - v0) * sy);
  }
  ctx.lineWidth = 1;
}

function drawErrors(canvas, errors, now) {
  const ctx = canvas.getContext("2d"), w = canvas.width, h = canvas.height, span = 15;
  const top = Math.max(0.2, ...errors.map(([, e]) => e || 0));
  ctx.fillStyle = "#fff"; ctx.fillRect(0, 0, w, h);
  ctx.fillStyle = "#607d8b"; ctx.fillText(`${(top * 100).toFixed(0)} cm`, 4, 11);
  ctx.strokeStyle = COLOURS.estimate; ctx.beginPath();
  let pen = false;
  for (const [t, e] of errors) {
    if (e === null) { pen = false; continue; }
    const u = w - (now - t) / span * w, v = h - 4 - e / top * (h - 16);
    pen ? ctx.lineTo(u, v) : ctx.moveTo(u, v); pen = true;
  }
  ctx.stroke();
}
