"""Learn a coverage controller with the cross-entropy method, numpy only.

The policy is linear: the command (forward, sideways, turn) is ``tanh(W x)`` for
``x`` the LiDAR's range image pooled into 10 sectors (as 1 / range), the odometry's
velocities and a constant. Each generation draws a population of ``W`` around a mean,
scores each on the training seeds (the reward: floor swept in m², less one per
contact), and moves the mean and spread to the best few. The whole population runs at
once, one room each, in the native vector environment (``--vector native``: one process,
the kinematic engine), or two at a time in spawned workers (``--vector async``:
``gymnasium.vector.AsyncVectorEnv``, any ``--engine``). At the end the learnt mean and a
random policy (uniform actions) are scored on held-out seeds.

    python docs/examples/learn_coverage.py                      # a few minutes on 2 cores
    python docs/examples/learn_coverage.py --generations 1 --population 2 --duration 2
    python docs/examples/learn_coverage.py --vector async --engine fast
"""

from __future__ import annotations

import argparse
import json
from functools import partial

import gymnasium as gym
import numpy as np

SECTORS = 10  # of the 90 range sectors, 9 each
FEATURES = SECTORS + 3 + 1


def features(obs: dict) -> np.ndarray:
    """(envs, FEATURES): pooled inverse ranges, velocities, a constant."""
    ranges = np.asarray(obs["ranges"])
    pooled = ranges.reshape(len(ranges), SECTORS, -1).min(axis=2)
    return np.hstack([1.0 / np.maximum(pooled, 0.1), obs["velocity"], np.ones((len(ranges), 1))])


def score(envs, weights: list[np.ndarray | None], seeds: list[int], steps: int,
          rng: np.random.Generator) -> np.ndarray:
    """Total reward of each policy (None: uniform random actions), one per environment."""
    obs, _ = envs.reset(seed=seeds)
    total = np.zeros(len(weights))
    for _ in range(steps):
        x = features(obs)
        acts = np.stack([np.tanh(w @ xi) if w is not None else rng.uniform(-1, 1, 3)
                         for w, xi in zip(weights, x, strict=True)]).astype(np.float32)
        obs, reward, _, _, _ = envs.step(acts)
        total += reward
    return total


def evaluate(envs, weights: np.ndarray | None, seeds: list[int], steps: int,
             rng: np.random.Generator) -> float:
    """Mean reward of one policy over ``seeds`` (as many at a time as there are rooms)."""
    n = envs.num_envs
    totals = []
    for i in range(0, len(seeds), n):
        chunk = seeds[i:i + n]
        got = score(envs, [weights] * n, chunk + [chunk[-1]] * (n - len(chunk)), steps, rng)
        totals.append(got[:len(chunk)])
    return float(np.mean(np.concatenate(totals)))


def environments(vector: str, n: int, **kwargs):
    """``n`` rooms in one process (``native``), or two spawned workers (``async``)."""
    if vector == "native":
        return gym.make_vec("zencomp/Coverage-v0", num_envs=n,
                            vectorization_mode="vector_entry_point", **kwargs)
    make = partial(gym.make, "services.gym:zencomp/Coverage-v0", **kwargs)
    return gym.vector.AsyncVectorEnv([make, make], context="spawn")


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--world", default="box1")
    parser.add_argument("--duration", type=float, default=30.0, help="sim seconds per episode")
    parser.add_argument("--generations", type=int, default=8)
    parser.add_argument("--population", type=int, default=16)
    parser.add_argument("--elite", type=int, default=4)
    parser.add_argument("--train-seeds", type=int, default=2)
    parser.add_argument("--test-seeds", type=int, default=6)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--vector", choices=("native", "async"), default="native")
    parser.add_argument("--engine", default=None, help="with --vector async (default fast)")
    args = parser.parse_args(argv)
    if args.engine and args.vector == "native":
        parser.error("--engine goes with --vector async: the native environment is kinematic")
    engine = {"engine": args.engine or "fast"} if args.vector == "async" else {}
    rng = np.random.default_rng(args.seed)
    import services.gym  # noqa: F401  (registers the environments)
    envs = environments(args.vector, args.population, world=args.world,
                        duration_s=args.duration, **engine)
    steps = int(round(args.duration * 10))
    mean, std = np.zeros((3, FEATURES)), np.full((3, FEATURES), 0.5)
    curve = []
    try:
        for generation in range(args.generations):
            pop = mean + std * rng.standard_normal((args.population, 3, FEATURES))
            scores = np.zeros(args.population)
            for seed in range(args.train_seeds):
                for i in range(0, args.population, envs.num_envs):
                    chunk = list(pop[i:i + envs.num_envs])
                    chunk += [chunk[-1]] * (envs.num_envs - len(chunk))
                    got = score(envs, chunk, [1000 + seed] * envs.num_envs, steps, rng)
                    scores[i:i + envs.num_envs] += got[: len(pop[i:i + envs.num_envs])]
            elite = pop[np.argsort(scores)[-args.elite:]]
            mean, std = elite.mean(axis=0), elite.std(axis=0) + 0.05
            curve.append({"generation": generation, "best_m2": round(scores.max()
                                                                      / args.train_seeds, 2),
                          "mean_m2": round(scores.mean() / args.train_seeds, 2)})
            print(json.dumps(curve[-1]), flush=True)
        held_out = list(range(5000, 5000 + args.test_seeds))
        learnt = evaluate(envs, mean, held_out, steps, rng)
        random = evaluate(envs, None, held_out, steps, rng)
    finally:
        envs.close()
    report = {"world": args.world, "duration_s": args.duration, "vector": args.vector,
              "curve": curve,
              "held_out_seeds": held_out, "learnt_m2": round(learnt, 2),
              "random_m2": round(random, 2)}
    print(json.dumps({k: report[k] for k in ("learnt_m2", "random_m2", "held_out_seeds")}))
    return report


if __name__ == "__main__":
    main()
