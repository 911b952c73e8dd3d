"""The fuzz benchmark: every listening service of one live stack under hostile input.

Starts ``zencomp up`` (the doors task in ``two_rooms`` with the localiser, the viewer
and the recorder), the coverage and accuracy evaluators, the Foxglove bridge and the
joystick bridge on a FIFO fed random event records (on a robot id of its own, so its
random stick motions drive nothing of the stack's); then runs ``fuzz_web.py`` and
``fuzz_bus.py`` in turn, stops the stack and reads the door trials' results.
Prints one JSON report (``--out`` also writes it).

    python bench/fuzz_stack.py --per-key 100000 --web-messages 100000 --rate 2000 \
        --out docs/bench/fuzz.json
"""

import argparse
import json
import os
import platform
import random
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.report import free_port  # noqa: E402


def start(args, log):
    return subprocess.Popen([sys.executable, "-m", *args], cwd=ROOT, stdout=log,
                            stderr=subprocess.STDOUT, start_new_session=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})


def feed_fifo(path, stop):
    rng = random.Random(7)
    with open(path, "wb", buffering=0) as fifo:
        while not stop.wait(0.001):
            fifo.write(bytes(rng.getrandbits(8) for _ in range(8 * 16)))


def run_bench(script, args, into):
    done = subprocess.run([sys.executable, "-I", str(ROOT / "bench" / script), *args],
                          capture_output=True, text=True)
    into[script] = json.loads(done.stdout) if done.stdout.strip() else {"stderr": done.stderr}


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--per-key", type=int, default=100000)
    parser.add_argument("--rate", type=float, default=2000.0,
                        help="bus payloads per second (2 cores: above about 5000 the stack's "
                             "own rates fall while the flood lasts)")
    parser.add_argument("--web-messages", type=int, default=100000)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="zencomp-fuzz-"))
    endpoint, viewer, fox = (f"tcp/127.0.0.1:{free_port()}", free_port(), free_port())
    logs = {name: (tmp / f"{name}.log").open("w") for name in (
        "up", "coverage", "accuracy", "foxglove", "joystick")}
    common = ["--connect", endpoint, "--world", "two_rooms"]
    procs = {"up": start(["services", "up", "--world", "two_rooms", "--behaviour", "doors",
                          "--localiser", "--viewer-port", str(viewer), "--zenoh-listen",
                          endpoint, "--results", str(tmp / "doors"), "--record",
                          str(tmp / "fuzzed.mcap")], logs["up"])}
    time.sleep(4.0)
    procs["coverage"] = start(["services.evaluator", "--task", "coverage", *common,
                               "--out", str(tmp / "cov"),
                               "--duration", "3600"], logs["coverage"])
    procs["accuracy"] = start(["services.evaluator", "--task", "localise-static", *common,
                               "--out", str(tmp / "acc"),
                               "--duration", "3600"], logs["accuracy"])
    procs["foxglove"] = start(["services.foxglove", *common, "--port", str(fox)],
                              logs["foxglove"])
    fifo = tmp / "js0"
    os.mkfifo(fifo)
    procs["joystick"] = start(["services.joystick", "--connect", endpoint, "--device",
                               str(fifo), "--robot", "js"], logs["joystick"])  # not r0's
    stop = threading.Event()
    threading.Thread(target=feed_fifo, args=(fifo, stop), daemon=True).start()
    time.sleep(12.0)
    reports: dict = {}
    t0 = time.monotonic()  # the web first, then the bus (whose rates are measured meanwhile)
    run_bench("fuzz_web.py", ["--viewer", f"127.0.0.1:{viewer}", "--foxglove",
                              f"127.0.0.1:{fox}", "--messages", str(args.web_messages),
                              "--churn", "1000", "--http", "300"], reports)
    # every listening service hears --per-key payloads at least: in full on the keys that
    # some service listens to alone (the LiDAR and camera to poses, ...), a third on the rest
    run_bench("fuzz_bus.py", ["--connect", endpoint, "--per-key", str(args.per_key),
                              "--rate", str(args.rate), "--after-s", "10", "--heavy",
                              "sim/pose,odom,lidar/scan,sim/contact"], reports)
    wall_s = time.monotonic() - t0
    stop.set()
    alive = {name: p.poll() is None for name, p in procs.items()}
    for p in reversed(list(procs.values())):
        p.send_signal(signal.SIGTERM)
    for p in procs.values():
        p.wait(timeout=30)
    for log in logs.values():
        log.close()
    text = "".join((tmp / f"{n}.log").read_text() for n in logs)
    fields = ("complete", "valid", "invalid_before", "foreign_poses", "run_clashes",
              "sim_duration_s")

    def trials(folder: str, name: str) -> list[dict]:
        """Each live trial written under ``folder``, its validity and what it set aside."""
        return [{k: r.get(k) for k in fields} for r in (
            json.loads(p.read_text()) for p in sorted((tmp / folder).glob(f"*-*/{name}.json")))]

    report = {"machine": f"{platform.machine()}, {os.cpu_count()} cores, Python "
                         f"{platform.python_version()}", "wall_s": round(wall_s, 1),
              "processes_alive_at_the_end": alive, "tracebacks": text.count("Traceback"),
              "errors_logged": text.count("handling one message failed"),
              "trials": {"doors": trials("doors", "crossing"),
                         "coverage": trials("cov", "coverage"),
                         "accuracy": trials("acc", "accuracy")}, **reports, "logs": str(tmp)}
    out = json.dumps(report, indent=2)
    if args.out:
        args.out.write_text(out + "\n")
    print(out)


if __name__ == "__main__":
    main()
