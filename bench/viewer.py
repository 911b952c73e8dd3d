"""The web view's costs: sim CPU with and without it, key press to command, page frame rate.

Each part runs a real ``zencomp up`` stack (router, sim, LiDAR, ...) and a real
headless Chromium page:

* sim cost: CPU seconds the sim process spends per sim second, over the same wall
  time, with the default stack without the viewer and with the viewer and one page;
* key to command: the page gets a W key down (DevTools ``Input.dispatchKeyEvent``);
  a Zenoh subscriber on the router times the first non-zero ``cmd/teleop`` that
  follows; the sim subscribes to the same key through the same router;
* page frame rate: frames the page drew per second with the default LiDAR.
"""

from __future__ import annotations

import argparse
import contextlib
import re
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

import msgpack
import zenoh

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.latency import free_port  # noqa: E402
from bench.report import emit, percentile  # noqa: E402
from tests.browser import Chromium  # noqa: E402
from tests.conftest import client_config  # noqa: E402


def cpu_s(pid: int) -> float:
    """CPU time of every thread of a process, in ns resolution (``schedstat``'s first field)."""
    total = 0
    for task in Path(f"/proc/{pid}/task").iterdir():
        with contextlib.suppress(FileNotFoundError, ProcessLookupError):  # a thread just ended
            total += int((task / "schedstat").read_text().split()[0])
    return total / 1e9


class Up:
    """``zencomp up`` on free ports; knows its children's pids from the launcher's lines."""

    def __init__(self, *args: str) -> None:
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.port = free_port()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "services", "up", "--zenoh-listen", self.endpoint,
             "--viewer-port", str(self.port), "--results", "/tmp/zencomp-bench", *args],
            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.pids: dict[str, int] = {}
        self.lines: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()
        deadline = time.monotonic() + 30
        while "sim" not in self.pids and time.monotonic() < deadline:
            time.sleep(0.1)

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line)
            if found := re.search(r"started (\w+)\s+pid (\d+)", line):
                self.pids[found[1]] = int(found[2])

    def close(self) -> None:
        self.proc.terminate()
        self.proc.wait(timeout=20)


def open_page(browser: Chromium, up: Up):
    deadline = time.monotonic() + 30
    while True:
        try:
            page, target = browser.open(f"http://127.0.0.1:{up.port}/")
            page.wait_for("window.zencomp && zencomp.state.frame && zencomp.state.frame.scan")
            return page, target
        except (RuntimeError, TimeoutError, OSError):
            if time.monotonic() > deadline:
                raise
            time.sleep(0.5)


def sim_cost(browser: Chromium, seconds: float, rounds: int) -> dict:
    """Sim CPU per sim second (speed 1), without and with the viewer plus a page."""
    out: dict[str, list[float]] = {"without_viewer": [], "viewer_no_page": [],
                                   "with_viewer_and_page": []}
    viewer_cpu = []
    for _ in range(rounds):
        for label, args in (("without_viewer", ("--no-viewer",)), ("viewer_no_page", ()),
                            ("with_viewer_and_page", ())):
            up = Up("--world", "box1", "--duration", str(seconds + 30), *args)
            page = None
            try:
                time.sleep(3.0)
                if label == "with_viewer_and_page":
                    page, target = open_page(browser, up)
                sim0, t0 = cpu_s(up.pids["sim"]), time.monotonic()
                view0 = cpu_s(up.pids["viewer"]) if "viewer" in up.pids else 0.0
                (page.pump if page else time.sleep)(seconds)
                wall = time.monotonic() - t0
                out[label].append((cpu_s(up.pids["sim"]) - sim0) / wall)
                if label == "with_viewer_and_page":
                    viewer_cpu.append((cpu_s(up.pids["viewer"]) - view0) / wall)
            finally:
                if page is not None:
                    page.close()
                    browser.close_target(target)
                up.close()
    base = statistics.fmean(out["without_viewer"])
    change = {k: round(100 * (statistics.fmean(v) - base) / base, 2)
              for k, v in out.items() if k != "without_viewer"}
    return {"sim_cpu_s_per_sim_s": {k: [round(v, 4) for v in vs] for k, vs in out.items()},
            "sim_cost_change_pct": change,
            "viewer_process_cpu_pct_of_a_core": round(100 * statistics.fmean(viewer_cpu), 1)}


def key_latency(browser: Chromium, presses: int) -> dict:
    up = Up("--world", "box1", "--behaviour", "none")
    arrivals: list[tuple[float, float]] = []
    lock = threading.Lock()

    def on_cmd(sample: zenoh.Sample) -> None:
        cmd = msgpack.unpackb(sample.payload.to_bytes())
        with lock:
            arrivals.append((time.perf_counter(), cmd["vx"]))

    try:
        with zenoh.open(client_config(up.endpoint)) as session:
            sub = session.declare_subscriber("robot/r0/cmd/teleop", on_cmd)
            page, target = open_page(browser, up)
            ms = []
            for _ in range(presses):
                t0 = time.perf_counter()
                page.key("w", down=True)
                deadline = time.monotonic() + 2
                while time.monotonic() < deadline:
                    with lock:
                        hit = next((t for t, vx in arrivals if t >= t0 and vx > 0), None)
                    if hit is not None:
                        ms.append((hit - t0) * 1e3)
                        break
                    time.sleep(0.0005)
                page.key("w", down=False)
                page.pump(0.25)
            page.close()
            browser.close_target(target)
            sub.undeclare()
    finally:
        up.close()
    return {"presses": presses, "answered": len(ms), "p50_ms": round(percentile(ms, 50), 2),
            "p99_ms": round(percentile(ms, 99), 2), "max_ms": round(max(ms), 2)}


def frame_rate(browser: Chromium, seconds: float) -> dict:
    up = Up("--world", "box1")
    try:
        page, target = open_page(browser, up)
        page.pump(2.0)
        d0, t0 = page.evaluate("zencomp.stats.drawn"), time.monotonic()
        page.pump(seconds)
        drawn = page.evaluate("zencomp.stats.drawn") - d0
        fps = drawn / (time.monotonic() - t0)
        points = page.evaluate("zencomp.state.frame.scan.n")
        page.close()
        browser.close_target(target)
    finally:
        up.close()
    return {"page_fps": round(fps, 1), "lidar_points_per_scan": points}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=30.0)
    parser.add_argument("--rounds", type=int, default=4)
    parser.add_argument("--presses", type=int, default=100)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    browser = Chromium(width=1440, height=1000)
    try:
        results = {"sim_cost": sim_cost(browser, args.seconds, args.rounds),
                   "key_to_command": key_latency(browser, args.presses),
                   "frame_rate": frame_rate(browser, args.seconds)}
    finally:
        browser.close()
    emit("viewer", results, args.out)


if __name__ == "__main__":
    main()
