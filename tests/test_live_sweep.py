"""Live mode over real Zenoh: the controller sweeps, coverage stats arrive, a result lands."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from pathlib import Path

import msgpack
import pytest
import zenoh

from tests.conftest import ROOT, client_config, live_results

pytestmark = pytest.mark.integration


def test_up_with_sweep_moves_the_robot_and_reports_coverage(tmp_path: Path, router: str,
                                                            zencomp_up) -> None:
    got: dict[str, list[dict]] = {"pose": [], "stats": [], "state": []}

    def on_sample(sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        data = msgpack.unpackb(sample.payload.to_bytes())
        if key.endswith("sim/pose"):
            got["pose"].append(data)
        elif key.endswith("coverage/stats"):
            got["stats"].append(data)
        elif key.endswith("controller/state"):
            got["state"].append(data)

    # the router is the test's, so the subscriber is there before the first service starts
    # and hears the whole trial however slowly the stack comes up
    with zenoh.open(client_config(router)) as session:
        subs = [session.declare_subscriber(f"robot/r0/{leaf}", on_sample)
                for leaf in ("sim/pose", "coverage/stats", "controller/state")]
        up = zencomp_up("--world", "box1", "--behaviour", "sweep", "--preset", "final",
                        "--duration", "12", "--speed", "2", "--results", str(tmp_path),
                        "--no-router", "--zenoh-listen", router, listen=False)
        code = up.wait(180)
        for sub in subs:
            sub.undeclare()
    out = up.output()
    assert code == 0, out
    poses = got["pose"]
    travelled = sum(math.hypot(b["x"] - a["x"], b["y"] - a["y"])
                    for a, b in zip(poses, poses[1:], strict=False))
    assert travelled > 3.0, out
    assert {"SPIRAL"} <= {s["state"] for s in got["state"]}
    stats = got["stats"]
    assert stats, out
    seqs = [s["seq"] for s in stats]
    assert seqs == sorted(set(seqs)), seqs  # each one newer than the one before
    assert all(b["tiles_pct"] >= a["tiles_pct"] for a, b in zip(stats, stats[1:], strict=False))
    # heard from the trial's start to its end, and the coverage rose in between
    assert stats[0]["t"] <= 2.0 and stats[-1]["t"] == pytest.approx(12.0, abs=0.5), stats
    assert stats[-1]["tiles_pct"] > stats[0]["tiles_pct"], stats
    assert stats[-1]["tiles_pct"] > 2.0 and stats[-1]["remaining"] == pytest.approx(0.0)
    assert len(live_results(tmp_path)) == 1  # one trial, in a folder of its own
    result = json.loads((tmp_path / "latest" / "coverage.json").read_text())
    assert result["complete"] is True
    assert result["tiles_pct"] == pytest.approx(stats[-1]["tiles_pct"])
    assert (tmp_path / "latest" / "coverage.png").stat().st_size > 1000


def test_trial_publish_mirrors_a_fast_trial_onto_zenoh(router: str) -> None:
    keys: dict[str, int] = {}

    def on_sample(sample: zenoh.Sample) -> None:
        msgpack.unpackb(sample.payload.to_bytes())
        key = str(sample.key_expr)
        keys[key] = keys.get(key, 0) + 1

    with zenoh.open(client_config(router)) as session:
        sub = session.declare_subscriber("trials/**", on_sample)
        time.sleep(0.5)
        proc = subprocess.run([sys.executable, "-m", "services", "trial", "--world", "box1",
                               "--seed", "3", "--duration", "5", "--publish", "--campaign",
                               "t1", "--connect", router], cwd=ROOT, text=True,
                              capture_output=True, timeout=60)
        time.sleep(0.5)
        sub.undeclare()
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    prefix = f"trials/t1/{result['trial_id']}/robot/r0/"
    assert keys.get(prefix + "sim/pose", 0) >= 290  # 5 s at 60 Hz
    assert keys.get(prefix + "lidar/scan", 0) >= 49
    assert keys.get(prefix + "controller/state", 0) >= 49
    assert keys.get(prefix + "coverage/stats", 0) >= 5
