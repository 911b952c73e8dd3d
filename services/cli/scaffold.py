"""``zencomp new controller NAME``: a starter controller file and a test that scores it."""

from __future__ import annotations

import argparse
from pathlib import Path

from shared.config import ConfigError

CONTROLLER = '''"""{cls}: a zencomp controller plug-in.

Score it:   zencomp trial --task coverage --world box1 --controller {name}.py:{cls}
Compare:    zencomp campaign --task coverage --worlds box1,box2 --trials 5 \\\\
                --controllers sweep:paper,{name}.py:{cls}
Run it live: zencomp up --controller {name}.py:{cls}
"""

import math

import numpy as np

from shared.roles.plugin import Command, Observation


class {cls}:
    """Drive forward; turn on the spot while something is close ahead."""

    # the sources this controller reads; the first one paces it (once per 0.1 s of sim
    # time). Choose among "lidar", "odom", "camera" and "localiser" (the last two only
    # in tasks that have them: doors, localise-*).
    needs = ("lidar", "odom")

    def __init__(self, config: dict, rng: np.random.Generator) -> None:
        # config: the TOML file given with --controller-config, as a dict (may be empty)
        # rng: a seeded generator; draw every random number from it, so that the same
        # seed gives the same trial, bit for bit
        self.speed_mps = float(config.get("speed_mps", 0.5))
        self.clear_m = float(config.get("clear_m", 0.7))
        self.rng = rng

    def step(self, obs: Observation) -> Command:
        # obs.t           sim time, s
        # obs.points      LiDAR hits, filtered: (n, 3) x y z in m, robot frame
        #                 (x forward, y left, z up from the floor)
        # obs.raw_points  the same, unfiltered
        # obs.odom        wheel odometry: .x .y .yaw .vx .vy .wz (drifts), or None
        # obs.image()     the camera panorama as BGR pixels (camera tasks), or None
        # obs.localiser   the localiser's estimate: .x .y .yaw .valid (localise tasks)
        pts = obs.points
        ahead = pts[(pts[:, 0] > 0) & (np.abs(pts[:, 1]) < 0.3)] if len(pts) else pts
        nearest = float(np.min(np.hypot(ahead[:, 0], ahead[:, 1]))) if len(ahead) else math.inf
        if nearest < self.clear_m:
            return Command(0.0, 0.0, 1.0, state="TURN")  # rad/s, counter-clockwise
        return Command(self.speed_mps, 0.0, 0.0, state="FORWARD")  # m/s forward
'''

TEST = '''"""A short lock-step trial of {cls}: it must run without failing and move the robot."""

from pathlib import Path

from services.trials.lockstep import run_trial
from services.trials.spec import TrialSpec

HERE = Path(__file__).resolve().parent


def test_{name}_drives_a_short_coverage_trial() -> None:
    spec = TrialSpec(world="box1", seed=0, duration_s=20.0, task="coverage",
                     controller=f"{{HERE / '{name}.py'}}:{cls}")
    result = run_trial(spec)
    assert not result.get("failed"), result.get("traceback")
    assert result["distance_m"] > 1.0
    assert result["swept_pct"] > 1.0
'''


def class_name(name: str) -> str:
    """``wall_bouncer`` -> ``WallBouncer``."""
    parts = [p for p in name.replace("-", "_").split("_") if p]
    cls = "".join(p[:1].upper() + p[1:] for p in parts)
    if not name.replace("-", "_").isidentifier() or not cls.isidentifier():
        raise ConfigError(f"controller name {name!r}: use letters, digits and _ "
                          "(a Python module name)")
    return cls


def new_controller(name: str, folder: Path) -> list[Path]:
    """Write ``NAME.py`` and ``test_NAME.py`` in ``folder``; refuses to overwrite."""
    cls, module = class_name(name), name.replace("-", "_")
    files = {folder / f"{module}.py": CONTROLLER.format(cls=cls, name=module),
             folder / f"test_{module}.py": TEST.format(cls=cls, name=module)}
    existing = [str(p) for p in files if p.exists()]
    if existing:
        raise ConfigError(f"{', '.join(existing)} already exist; pick another name or folder")
    folder.mkdir(parents=True, exist_ok=True)
    for path, text in files.items():
        path.write_text(text)
    return list(files)


def add_parsers(sub: argparse._SubParsersAction) -> None:
    new = sub.add_parser("new", help="write a starter: zencomp new controller NAME")
    new.add_argument("what", choices=["controller"])
    new.add_argument("name", help="module name, e.g. wall_bouncer (class WallBouncer)")
    new.add_argument("--dir", default=".", help="folder to write NAME.py and test_NAME.py in")
    new.set_defaults(run=run_command)


def run_command(args: argparse.Namespace) -> int:
    written = new_controller(args.name, Path(args.dir))
    for path in written:
        print(f"wrote {path}")
    print(f"score it: zencomp trial --controller {written[0]}:{class_name(args.name)}")
    print(f"test it:  python -m pip install pytest (once), then "
          f"python -m pytest {written[1]}")
    return 0
