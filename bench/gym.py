"""The Gymnasium environment's cost: a step against a control period of a lock-step trial,
and the steps per second of an ``AsyncVectorEnv`` of 2 against 1 environment.

A step is timed with the same work a lock-step trial does in one period (12 physics
ticks, the LiDAR, the evaluator), driven by random actions; the trial's period is the
wall time of ``zencomp trial`` with a controller sending the same kind of commands
(and reading the filtered scan, as any controller of the task does), over its number
of periods; the task's own controller (``sweep:final``) is timed too.

    python bench/gym.py --out docs/bench/gym.json       # about a minute on 2 cores
    python bench/gym.py --engine kinematic              # the same, without a physics solver
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from functools import partial
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import services.gym  # noqa: E402,F401
from bench.report import emit  # noqa: E402
from services.trials.lockstep import run_trial  # noqa: E402
from services.trials.spec import TrialSpec  # noqa: E402

RANDOM = """
import numpy as np


class Random:
    needs = ("lidar", "odom")

    def __init__(self, config, rng):
        self.rng = rng

    def step(self, obs):
        obs.points  # the filtered scan, as every controller of the task reads it
        a = self.rng.uniform(-1, 1, 3) * np.array([1.5, 1.5, 4.0])
        return tuple(float(v) for v in a)
"""


def env_step_ms(world: str, duration_s: float, seed: int, engine: str) -> float:
    env = gym.make("zencomp/Coverage-v0", world=world, duration_s=duration_s, engine=engine)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    steps, t0 = 0, time.perf_counter()
    while True:
        _, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 3).astype(np.float32))
        steps += 1
        if terminated or truncated:
            break
    took = time.perf_counter() - t0
    env.close()
    return took / steps * 1e3


def trial_period_ms(world: str, duration_s: float, seed: int, engine: str) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        plugin = Path(tmp) / "random_driver.py"
        plugin.write_text(RANDOM)
        result = run_trial(TrialSpec(world=world, seed=seed, duration_s=duration_s,
                                     controller=f"{plugin}:Random", engine=engine))
    return result["wall_s"] / (duration_s / 0.1) * 1e3


def own_controller_period_ms(world: str, duration_s: float, seed: int, engine: str) -> float:
    result = run_trial(TrialSpec(world=world, seed=seed, duration_s=duration_s, preset="final",
                                 engine=engine))
    return result["wall_s"] / (duration_s / 0.1) * 1e3


def vector_steps_per_s(envs: int, steps: int, engine: str) -> float:
    make = partial(gym.make, "services.gym:zencomp/Coverage-v0", world="box1", duration_s=1e4,
                   engine=engine)
    vec = gym.vector.AsyncVectorEnv([make] * envs, context="spawn")
    try:
        vec.reset(seed=list(range(envs)))
        rng = np.random.default_rng(0)
        for _ in range(20):  # warm up
            vec.step(rng.uniform(-1, 1, (envs, 3)).astype(np.float32))
        t0 = time.perf_counter()
        for _ in range(steps):
            vec.step(rng.uniform(-1, 1, (envs, 3)).astype(np.float32))
        return envs * steps / (time.perf_counter() - t0)
    finally:
        vec.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0, help="sim seconds per run")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--engine", default="fast")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    rows, engine = {}, args.engine
    for world in ("simple", "box1", "box2"):
        env_ms = min(env_step_ms(world, args.duration, s, engine) for s in range(args.repeats))
        trial_ms = min(trial_period_ms(world, args.duration, s, engine)
                       for s in range(args.repeats))
        own_ms = min(own_controller_period_ms(world, args.duration, s, engine)
                     for s in range(args.repeats))
        rows[world] = {"env_step_ms": round(env_ms, 3), "trial_period_ms": round(trial_ms, 3),
                       "step_over_period": round(env_ms / trial_ms, 3),
                       "sweep_final_period_ms": round(own_ms, 3)}
    one, two = vector_steps_per_s(1, 1500, engine), vector_steps_per_s(2, 1500, engine)
    emit("gym", {"engine": engine, "per_world": rows, "vector_1_steps_per_s": round(one),
                 "vector_2_steps_per_s": round(two), "vector_speedup": round(two / one, 2)},
         args.out)


if __name__ == "__main__":
    main()
