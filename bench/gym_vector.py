"""The native vector environment's speed: steps per second of N rooms in one process.

``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")`` on generated rooms
(``world="gen"``, each room its own), random actions, against one single environment on
the kinematic engine, against the same rooms split with a worker process
(``workers=2``), and against Gymnasium's ``SyncVectorEnv`` of the same N single
environments; and where the time of a vector step goes (cProfile, by function, the
share of the profiled time spent in each).

    python bench/gym_vector.py --out docs/bench/gym-vector.json   # about 2 minutes
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import services.gym  # noqa: E402,F401
from bench.report import emit  # noqa: E402

ENV_ID = "zencomp/Coverage-v0"


def make(mode: str, n: int):
    if mode == "native_workers2":
        return gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point",
                            world="gen", workers=2)
    if mode == "single":
        return gym.make(ENV_ID, world="gen", engine="kinematic")
    if mode == "sync":
        return gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="sync", world="gen",
                            engine="kinematic")
    return gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point",
                        world="gen")


def steps_per_s(mode: str, n: int, steps: int, seed: int, profile: cProfile.Profile | None
                = None) -> float:
    env = make(mode, n)
    try:
        env.reset(seed=seed)
        shape = (3,) if mode == "single" else (n, 3)
        acts = np.random.default_rng(seed).uniform(-1, 1, (steps, *shape))
        if profile is not None:
            profile.enable()
        t0 = time.perf_counter()
        for act in acts:
            env.step(act)
        took = time.perf_counter() - t0
        if profile is not None:
            profile.disable()
        return (1 if mode == "single" else n) * steps / took
    finally:
        env.close()


def where_time_goes(n: int, steps: int, top: int = 15) -> list[dict]:
    profile = cProfile.Profile()
    steps_per_s("native", n, steps, 0, profile)
    stats = pstats.Stats(profile).stats
    total = sum(v[2] for v in stats.values())
    rows = sorted(stats.items(), key=lambda kv: -kv[1][2])[:top]
    return [{"function": f"{Path(file).name}:{line}({name})", "calls": v[1],
             "own_share": round(v[2] / total, 3)} for (file, line, name), v in rows]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300, help="vector steps per run")
    parser.add_argument("--repeats", type=int, default=3, help="seeds; the best is kept")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    rows = {"single": round(max(steps_per_s("single", 1, 4 * args.steps, s, None)
                                for s in range(args.repeats)))}
    for n in (8, 64):
        for mode in ("native", "native_workers2", "sync"):
            rows[f"{mode}_{n}"] = round(max(steps_per_s(mode, n, args.steps, s, None)
                                            for s in range(args.repeats)))
    emit("gym-vector", {"env": ENV_ID, "world": "gen", "actions": "uniform random",
                        "steps_per_s": rows,
                        "native_64_over_single": round(rows["native_64"] / rows["single"], 2),
                        "native_64_over_sync_64": round(rows["native_64"] / rows["sync_64"], 2),
                        "workers2_over_native_64": round(rows["native_workers2_64"]
                                                         / rows["native_64"], 2),
                        "where_time_goes_native_64": where_time_goes(64, args.steps // 3)},
         args.out)


if __name__ == "__main__":
    main()
