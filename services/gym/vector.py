"""Native vector environments: N rooms stepped in one process, as arrays.

``gymnasium.make_vec(env_id, num_envs=N, vectorization_mode="vector_entry_point")`` for
either id of :data:`services.gym.GYM_ENVS` (Coverage-v0, Doors-v0) gives a
:class:`gymnasium.vector.VectorEnv` whose env i is the single environment of the same
arguments on the kinematic engine: reset with seed S, env i plays the episode a single
environment reset with seed S + i plays, observation for observation and reward for
reward (each room is a :class:`~services.gym.rooms.Room`, with its own world, seed and
random streams; the robots move as one fleet). Ended rooms reset on the next step
(Gymnasium's ``NEXT_STEP`` autoreset): that step ignores their action and returns their
first observation, reward 0, and a reset room draws its next seed from its own
generator, as a single environment reset without a seed does.

Options a single environment has and these do not: ``with_pose``, ``with_camera`` and
``render_mode`` (each raises a ValueError), and engines other than ``kinematic``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from services.gym.envs import SEED_HIGH, CoverageEnv, DoorsEnv, ZencompEnv, range_image
from services.gym.rooms import ENGINE, Rooms
from services.gym.shard import Shard


class ZencompVectorEnv(VectorEnv):
    """N rooms of one task (see the module doc); ``kwargs`` as the single environment's."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}
    single_env = ZencompEnv

    def __init__(self, num_envs: int = 1, workers: int = 1, **kwargs: Any) -> None:
        if not isinstance(num_envs, int | np.integer) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if workers not in (1, 2):
            raise ValueError(f"workers must be 1 or 2 (this process, and one more), not "
                             f"{workers!r}")
        num_envs = int(num_envs)
        for option in ("with_pose", "with_camera", "render_mode"):
            if kwargs.get(option):
                raise ValueError(f"{option} is not offered by the vector environment; use "
                                 "gymnasium.make_vec(..., vectorization_mode='sync')")
        if kwargs.setdefault("engine", ENGINE) != ENGINE:
            raise ValueError(f"the vector environment runs the {ENGINE} engine only")
        self.rules = self.single_env(**kwargs)  # spaces, specs, rewards: never reset
        self.num_envs = num_envs
        self.single_observation_space = self.rules.observation_space
        self.single_action_space = self.rules.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.render_mode = None
        self._ready = False  # reset() has made every room (and no reset has failed since)
        # with two workers, the last half of the rooms step in a worker process meanwhile
        remote = num_envs // 2 if workers == 2 else 0
        self._own = own = num_envs - remote
        self.shard = Shard(type(self), remote, kwargs) if remote else None
        self.rooms = Rooms(own)
        self._rngs: list[np.random.Generator | None] = [None] * own
        self._last: list[dict] = [{} for _ in range(own)]
        self._ended = np.zeros(num_envs, dtype=bool)  # every room's, the worker's too
        bins = self.rules.lidar_bins
        self._ranges = np.zeros((own, bins), np.float32)
        self._velocity = np.zeros((own, 3), np.float32)

    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict | None = None):
        """Reset every room: env i takes seed ``seed + i`` (or ``seed[i]``; None: random)."""
        if seed is None or isinstance(seed, int | np.integer):
            seeds = [None if seed is None else int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"{len(seeds)} seeds for {self.num_envs} environments")
        if seed is not None:
            self._np_random, self._np_random_seed = seeding.np_random(seeds[0])
        self._ready = False
        theirs = self.shard and self.shard.submit("reset", seed=seeds[self._own:])
        infos: dict = {}
        self._reset_rooms(list(range(self._own)), seeds[:self._own])
        for i in range(self._own):
            self._last[i] = self._progress(i)
            infos = self._add_info(infos, self._info(i), i)
        self._observe(range(self._own))
        out = self._observations(), infos
        if theirs:
            obs, their_infos = theirs.result()
            out = _joined(out[0], obs), _joined_infos(infos, their_infos, self._own)
        self._ended[:] = False
        self._ready = True
        return out

    def step(self, actions):
        """One control period of every running room; ended rooms reset instead."""
        if not self._ready:
            raise RuntimeError("call reset() before step() (and after a failed reset)")
        acts = np.asarray(actions, dtype=float)
        if acts.shape != (self.num_envs, 3):
            raise ValueError(f"actions of shape {acts.shape}, not {(self.num_envs, 3)}")
        stepping = np.flatnonzero(~self._ended)
        bad = [int(i) for i in stepping if not np.isfinite(acts[i]).all()]
        if bad:
            raise ValueError(f"actions of env {bad} are not finite: {acts[bad].tolist()}")
        self._ready = False  # until every room has stepped or been made afresh
        theirs = self.shard and self.shard.submit("step", acts[self._own:])
        out = self._step_own(acts[:self._own])
        if theirs:
            obs, rewards, terminated, truncated, infos = theirs.result()
            out = (_joined(out[0], obs), *(np.concatenate([a, b]) for a, b in
                                           zip(out[1:4], (rewards, terminated, truncated),
                                               strict=True)),
                   _joined_infos(out[4], infos, self._own))
        self._ended = out[2] | out[3]
        self._ready = True
        return out

    def _step_own(self, acts: np.ndarray):
        """:meth:`step` of this process's rooms (actions checked)."""
        n = self._own
        ended_before = self._ended[:n]
        stepping = np.flatnonzero(~ended_before)
        rewards = np.zeros(n)
        terminated = np.zeros(n, dtype=bool)
        truncated = np.zeros(n, dtype=bool)
        ended = np.flatnonzero(ended_before).tolist()
        self._reset_rooms(ended, [None] * len(ended))
        commands = np.clip(acts, -1.0, 1.0) * self.rules.scale
        for i in stepping.tolist():
            self.rooms.command(i, *commands[i].tolist())
        running = self.rooms.advance(stepping.tolist())
        infos: dict = {}
        for i in range(n):
            now = self._progress(i)
            if not ended_before[i]:
                rewards[i] = self.rules._reward(self._last[i], now)
                terminated[i] = self.rules._terminated(now)
                truncated[i] = not running[i] and not terminated[i]
            self._last[i] = now
            infos = self._add_info(infos, self._info(i), i)
        self._observe(range(n))
        return self._observations(), rewards, terminated, truncated, infos

    def _reset_rooms(self, idx: list[int], seeds: list[int | None]) -> None:
        """Rooms ``idx`` afresh: each its seed, or the next one its own generator draws."""
        specs = []
        for i, seed in zip(idx, seeds, strict=True):
            if seed is not None or self._rngs[i] is None:
                self._rngs[i], _ = seeding.np_random(seed)
            if seed is None:
                seed = int(self._rngs[i].integers(0, SEED_HIGH))
            specs.append(self.rules._spec(seed))
        if idx:
            self.rooms.reset(idx, specs)

    def _progress(self, i: int) -> dict:
        """Room i's evaluator's running figures (what rewards and infos are made of)."""
        return self.rooms.rooms[i].evaluator.progress()

    def _observe(self, idx) -> None:
        """The rooms' latest scans as range images, and their odometry's twist."""
        for i in idx:
            points = self.rooms.rooms[i].points
            self._ranges[i] = range_image(points[:, :2], self.rules.lidar_bins)
        self._velocity[:] = self.rooms.fleet.odom_velocity

    def _observations(self) -> dict:
        """Fresh arrays each step: a caller may keep or change them."""
        return {"ranges": self._ranges.copy(), "velocity": self._velocity.copy()}

    def _info(self, i: int) -> dict:
        return {**self._last[i], "t": self.rooms.fleet.t(i),
                "world": self.rooms.rooms[i].spec.world}

    def close_extras(self, **kwargs: Any) -> None:
        """Close every room and the worker (Gymnasium's ``close`` calls this once)."""
        self._ready = False
        try:
            self.rooms.close()
        finally:
            if self.shard is not None:
                self.shard.close()
                self.shard = None


def _joined(a: dict, b: dict) -> dict:
    """Two halves' observations as one batch."""
    return {key: np.concatenate([a[key], b[key]]) for key in a}


def _joined_infos(a: dict, b: dict, n_a: int) -> dict:
    """Two halves' infos (Gymnasium's arrays with ``_name`` masks) as one batch; this
    process's arrays are sized for every room (Gymnasium sizes them by ``num_envs``), the
    worker's for its own."""
    n_b = len(next(iter(b.values()))) if b else 0
    out: dict = {}
    for key in dict.fromkeys([*a, *b]):
        if key.startswith("_"):
            continue
        parts = [a[key][:n_a] if key in a else None, b.get(key)]
        like = next(p for p in parts if p is not None)
        out[key] = np.concatenate([p if p is not None else np.zeros(n, like.dtype)
                                   for p, n in zip(parts, (n_a, n_b), strict=True)])
        out["_" + key] = np.concatenate([a.get("_" + key, np.zeros(n_a, bool))[:n_a],
                                         b.get("_" + key, np.zeros(n_b, bool))])
    return out


class CoverageVectorEnv(ZencompVectorEnv):
    """``zencomp/Coverage-v0``, N rooms at once."""

    single_env = CoverageEnv


class DoorsVectorEnv(ZencompVectorEnv):
    """``zencomp/Doors-v0``, N rooms at once."""

    single_env = DoorsEnv
