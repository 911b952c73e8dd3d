"""Controller plug-ins: the adapter's cost per call, and a sync trial's cost per period.

* plug-in call overhead: ``PluginController.step`` around a plug-in that returns a
  constant (observation, command checks, state message), per call and as a share
  of a 180 s lock-step coverage trial with the built-in sweep;
* sync trial: a real router, a trivial external controller (only zenoh + msgpack,
  answering every scan with a constant command) in its own process, and a 180 s
  coverage trial run with ``--sync``: the wait for each answer (publish the scan,
  the controller's reply, back through the router) and the trial's real-time
  factor, against the same trivial controller as an in-process plug-in.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.latency import free_port  # noqa: E402
from bench.report import emit  # noqa: E402
from services.trials.lockstep import run_trial  # noqa: E402
from services.trials.spec import TrialSpec  # noqa: E402
from services.trials.sync import run_sync_trial  # noqa: E402
from shared import keys  # noqa: E402
from shared import messages as m  # noqa: E402
from shared.bus import Bus, ZenohOptions, open_session  # noqa: E402
from shared.roles.plugin import Command, PluginController  # noqa: E402

TRIVIAL_PLUGIN = '''
class Constant:
    needs = ("lidar", "odom")

    def __init__(self, config, rng):
        pass

    def step(self, obs):
        return (0.3, 0.0, 0.5)
'''

TRIVIAL_EXTERNAL = '''
import json, queue, signal, sys
import msgpack, zenoh

def stop(*_):
    raise KeyboardInterrupt

signal.signal(signal.SIGTERM, stop)
conf = zenoh.Config()
conf.insert_json5("mode", '"client"')
conf.insert_json5("connect/endpoints", json.dumps([sys.argv[1]]))
conf.insert_json5("scouting/multicast/enabled", "false")
conf.insert_json5("connect/timeout_ms", "-1")
scans = queue.SimpleQueue()
with zenoh.open(conf) as session:
    pub = session.declare_publisher("robot/r0/cmd/auto")
    sub = session.declare_subscriber("robot/r0/lidar/scan",
                                     lambda s: scans.put(s.payload.to_bytes()))
    token = session.liveliness().declare_token("zencomp/alive/r0/controller")
    try:
        while True:
            t = msgpack.unpackb(scans.get())["t"]
            pub.put(msgpack.packb({"v": 1, "t": t, "seq": 0, "vx": 0.3, "vy": 0.0, "wz": 0.5}))
    except KeyboardInterrupt:
        pass
'''


class _Constant:
    needs = ("lidar", "odom")

    def step(self, obs):
        return Command(0.3, 0.0, 0.5)


def call_overhead(calls: int) -> dict:
    adapter = PluginController(_Constant())
    pts = np.zeros((720, 3), np.float32)
    latest = {keys.SCAN: m.LidarScan(t=1.0, n=720, points=pts, layers=3, range_max=10.0),
              keys.ODOM: m.Odometry(t=1.0, x=0.0, y=0.0, yaw=0.0, vx=0.0, vy=0.0, wz=0.0)}
    for _ in range(200):
        adapter.step(1.0, latest)
    t0 = time.perf_counter()
    for _ in range(calls):
        adapter.step(1.0, latest)
    per_call_us = (time.perf_counter() - t0) / calls * 1e6
    trial = run_trial(TrialSpec(world="box1", seed=0, preset="final"))
    steps = trial["controller_timing"]["steps"]
    return {"per_call_us": round(per_call_us, 2), "trial_wall_s": trial["wall_s"],
            "trial_steps": steps,
            "share_of_trial_pct": round(100 * per_call_us * 1e-6 * steps / trial["wall_s"], 3)}


def sync_overhead(duration_s: float) -> dict:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with tempfile.TemporaryDirectory() as tmp:
        plugin = Path(tmp) / "constant.py"
        plugin.write_text(TRIVIAL_PLUGIN)
        local = run_trial(TrialSpec(world="box1", seed=0, duration_s=duration_s,
                                    controller=f"{plugin}:Constant"))
        router = subprocess.Popen([sys.executable, "-m", "services.router", "--listen",
                                   endpoint], cwd=ROOT, stdout=subprocess.DEVNULL,
                                  stderr=subprocess.DEVNULL)
        external = subprocess.Popen([sys.executable, "-I", "-c", TRIVIAL_EXTERNAL, endpoint],
                                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            options = ZenohOptions(mode="client", connect=(endpoint,))
            with open_session(options) as session:
                spec = TrialSpec(world="box1", seed=0, duration_s=duration_s,
                                 controller="bus")
                result = run_sync_trial(spec, Bus(session, "r0"), 5.0, 30.0)
        finally:
            for proc in (external, router):
                proc.terminate()
                proc.wait(timeout=10)
    periods = result["sync"]["answers"]
    return {"duration_s": duration_s, "periods": periods,
            "wait_ms_p50": result["sync"]["wait_ms_p50"],
            "wait_ms_p99": result["sync"]["wait_ms_p99"],
            "sync_real_time_factor": result["real_time_factor"],
            "local_real_time_factor": local["real_time_factor"],
            "extra_ms_per_period": round(1e3 * (result["wall_s"] - local["wall_s"]) / periods,
                                         3),
            "same_result_as_local": result["distance_m"] == local["distance_m"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--calls", type=int, default=20000)
    parser.add_argument("--duration", type=float, default=180.0)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    emit("plugins", {"plugin_call": call_overhead(args.calls),
                     "sync_trial": sync_overhead(args.duration)}, args.out)


if __name__ == "__main__":
    main()
