"""How long ``zencomp up`` takes to its first scan, secured (the default) and ``--open``.

Each run starts ``zencomp up --behaviour none --no-viewer`` on a free port, and a plain
Zenoh client (no login) on that port waits for the first ``robot/r0/lidar/scan``; the
figure is from the launch to that scan's arrival. The two modes alternate, so both see
the same machine; the secured stack starts two routers and logs every service in.

    python bench/up_start.py --runs 5
"""

from __future__ import annotations

import argparse
import signal
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

import zenoh

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.report import client_config, emit, free_port  # noqa: E402


def first_scan_s(open_bus: bool) -> float:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    t0 = time.monotonic()
    up = subprocess.Popen([sys.executable, "-m", "services", "up", "--behaviour", "none",
                           "--no-viewer", "--zenoh-listen", endpoint,
                           *(["--open"] if open_bus else [])], cwd=ROOT,
                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    got = threading.Event()
    try:
        with zenoh.open(client_config(endpoint)) as session:  # retries until the router is up
            sub = session.declare_subscriber("robot/r0/lidar/scan", lambda _: got.set())
            if not got.wait(120):
                raise RuntimeError("no scan within 120 s")
            took = time.monotonic() - t0
            sub.undeclare()
    finally:
        up.send_signal(signal.SIGINT)
        up.wait(timeout=60)
    return took


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=5, help="runs of each mode")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    times: dict[str, list[float]] = {"secured": [], "open": []}
    for _ in range(args.runs):
        for mode in times:
            times[mode].append(round(first_scan_s(mode == "open"), 3))
    medians = {mode: statistics.median(v) for mode, v in times.items()}
    emit("up_first_scan", {"runs": times, "median_s": medians,
                           "secured_over_open": round(medians["secured"] / medians["open"], 3)},
         args.out)


if __name__ == "__main__":
    main()
