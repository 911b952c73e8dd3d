"""Recording and replay costs: a lock-step trial with and without its recording, replay
at speed 0 through a real router against the run's own message rate, and (``--live S``)
the sim's CPU under ``zencomp up`` with and without ``--record``."""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import zenoh

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.report import emit  # noqa: E402
from bench.viewer import cpu_s  # noqa: E402
from services.record.mcapfile import Recorder, TrialRecording, read_records  # noqa: E402
from services.trials.lockstep import run_trial  # noqa: E402
from services.trials.spec import TrialSpec  # noqa: E402
from tests.conftest import Up, client_config, free_port  # noqa: E402


def timed_trial(spec: TrialSpec, path: Path | None) -> float:
    t0 = time.perf_counter()
    if path is None:
        run_trial(spec)
    else:
        with Recorder(path, {"world": spec.world}) as rec:
            run_trial(spec, None, [TrialRecording(rec)])
    return time.perf_counter() - t0


def replay_rate(path: Path) -> dict:
    """Replay at speed 0 into a subscriber on a fresh router; messages per second."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = subprocess.Popen([sys.executable, "-m", "services.router", "--listen", endpoint])
    try:
        time.sleep(1.5)
        got = [0]
        lock = threading.Lock()

        def count(_sample: zenoh.Sample) -> None:
            with lock:
                got[0] += 1

        with zenoh.open(client_config(endpoint)) as session:
            sub = session.declare_subscriber("robot/**", count)
            time.sleep(0.5)
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "services", "replay", str(path), "--speed",
                            "0", "--connect", endpoint], check=True, capture_output=True)
            wall = time.perf_counter() - t0
            time.sleep(0.5)
            sub.undeclare()
        return {"wall_s": round(wall, 2), "received": got[0]}
    finally:
        router.terminate()
        router.wait()


def live_cost(seconds: float, rounds: int, tmp: Path) -> dict:
    """Sim CPU seconds per wall second of a sweeping box1 stack, with and without a recorder."""
    out: dict[str, list[float]] = {"without": [], "with": []}
    recorder_cpu = []
    for k in range(rounds):
        for label in ("without", "with"):
            extra = ("--record", str(tmp / f"live{k}.mcap")) if label == "with" else ()
            up = Up("--world", "box1", "--no-viewer", "--results", str(tmp / "res"), *extra)
            try:
                sim = up.pid("sim")
                rec = up.pid("record") if extra else None
                time.sleep(5.0)  # started and sweeping
                sim0, rec0, t0 = cpu_s(sim), cpu_s(rec) if rec else 0.0, time.monotonic()
                time.sleep(seconds)
                wall = time.monotonic() - t0
                out[label].append(round((cpu_s(sim) - sim0) / wall, 4))
                if rec:
                    recorder_cpu.append((cpu_s(rec) - rec0) / wall)
            finally:
                up.close()
    base, rec_mean = min(out["without"]), min(out["with"])
    return {"sim_cpu_per_s": out, "sim_increase_pct_of_min": round(100 * (rec_mean / base - 1), 1),
            "recorder_cpu_pct_of_a_core": round(100 * sum(recorder_cpu) / len(recorder_cpu), 1)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--world", default="box1")
    parser.add_argument("--duration", type=float, default=180.0)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--live", type=float, default=0.0,
                        help="also measure the sim's CPU for this many seconds per round")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    spec = TrialSpec(world=args.world, seed=0, duration_s=args.duration)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "trial.mcap"
        plain = [timed_trial(spec, None) for _ in range(args.rounds)]
        recorded = [timed_trial(spec, path) for _ in range(args.rounds)]
        messages = sum(1 for _ in read_records(path))
        replay = replay_rate(path)
        size = path.stat().st_size
        live = live_cost(args.live, args.rounds, Path(tmp)) if args.live else None
    live_rate = messages / args.duration
    replay_hz = replay["received"] / replay["wall_s"]
    emit("record", {"world": args.world, "sim_s": args.duration,
          "trial_wall_s": [round(x, 2) for x in plain],
          "trial_recorded_wall_s": [round(x, 2) for x in recorded],
          "recording_overhead_pct": round(100 * (min(recorded) / min(plain) - 1), 1),
          "messages": messages, "file_bytes": size,
          "live_rate_msgs_per_s": round(live_rate, 1), "replay_speed0": replay,
          "replay_msgs_per_s": round(replay_hz, 1),
          "replay_x_live_rate": round(replay_hz / live_rate, 1), "live": live}, args.out)


if __name__ == "__main__":
    main()
