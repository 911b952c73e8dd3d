"""The native vector environments: each room is the single kinematic environment of its
seed (through Gymnasium's own SyncVectorEnv and autoreset), ended rooms reset on the next
step, bad actions are refused before any room moves, and the options it lacks are refused."""

from __future__ import annotations

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import services.gym  # noqa: E402,F401  (registers the environments)

TOLERANCE = 1e-9


def native(env_id: str, n: int, **kwargs):
    return gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)


def worst_gap(a: dict, b: dict) -> float:
    assert a.keys() == b.keys()
    return max(float(np.abs(a[k].astype(float) - b[k].astype(float)).max()) for k in a)


@pytest.mark.parametrize("env_id, world", [("zencomp/Coverage-v0", "gen"),
                                           ("zencomp/Doors-v0", "gen-doors")])
def test_each_room_plays_the_single_kinematic_environment_of_its_seed(env_id, world) -> None:
    """Against Gymnasium's SyncVectorEnv of single environments (env i: seed S + i, then
    Gymnasium's own autoreset): 2 s episodes, 45 steps, so each room resets at least
    twice; room 0 drives straight into a wall, so its doors episodes end on a contact,
    out of step with the others'."""
    n, kwargs = 3, {"world": world, "duration_s": 2.0}
    ours = native(env_id, n, **kwargs)
    theirs = gym.make_vec(env_id, num_envs=n, vectorization_mode="sync", engine="kinematic",
                          **kwargs)
    try:
        obs_a, info_a = ours.reset(seed=11)
        obs_b, info_b = theirs.reset(seed=11)
        assert list(info_a["world"]) == [f"{world}:{11 + i}" for i in range(n)]
        gaps = [worst_gap(obs_a, obs_b)]
        acts = np.random.default_rng(3).uniform(-1.4, 1.4, (45, n, 3))
        acts[:, 0] = (1.0, 0.0, 0.0)
        ends, staggered = 0, False
        for act in acts:
            obs_a, rew_a, term_a, trunc_a, info_a = ours.step(act)
            obs_b, rew_b, term_b, trunc_b, info_b = theirs.step(act)
            gaps += [worst_gap(obs_a, obs_b), float(np.abs(rew_a - rew_b).max())]
            assert (term_a == term_b).all() and (trunc_a == trunc_b).all()
            for key in ("world", "t", "contacts", "elapsed_s"):
                assert list(info_a[key]) == list(info_b[key])
            assert ours.observation_space.contains(obs_a)
            ends += int((term_a | trunc_a).sum())
            staggered |= 0 < int((term_a | trunc_a).sum()) < n
        assert ends >= 2 * n
        assert staggered or env_id.endswith("Coverage-v0")
        assert max(gaps) <= TOLERANCE
    finally:
        ours.close()
        theirs.close()


def test_env_i_is_the_single_environment_reset_with_seed_plus_i() -> None:
    n, seed, steps = 4, 40, 30
    acts = np.random.default_rng(5).uniform(-1, 1, (steps, n, 3))
    vec = native("zencomp/Coverage-v0", n, world="gen")
    single = gym.make("zencomp/Coverage-v0", world="gen", engine="kinematic")
    try:
        obs_v, _ = vec.reset(seed=seed)
        obs_s, _ = single.reset(seed=seed + n - 1)
        gaps = [worst_gap({k: v[n - 1] for k, v in obs_v.items()}, obs_s)]
        total = 0.0
        for act in acts:
            obs_v, rew_v, *_ = vec.step(act)
            obs_s, rew_s, *_ = single.step(act[n - 1])
            gaps += [worst_gap({k: v[n - 1] for k, v in obs_v.items()}, obs_s),
                     abs(rew_v[n - 1] - rew_s)]
            total += rew_s
        assert max(gaps) <= TOLERANCE
        assert total > 0.2  # the rooms really swept floor: not a comparison of zeros
    finally:
        vec.close()
        single.close()


def test_an_ended_room_resets_on_the_next_step_and_ignores_its_action() -> None:
    env = native("zencomp/Coverage-v0", 2, world="gen", duration_s=0.5)
    try:
        env.reset(seed=2)
        still = np.zeros((2, 3))
        for _ in range(20):
            _, _, term, trunc, info = env.step(still)
            if trunc.all():
                break
        assert trunc.all() and not term.any()
        ended_worlds = list(info["world"])
        nan = np.full((2, 3), np.nan)  # ignored: both rooms reset on this step
        obs, reward, term, trunc, info = env.step(nan)
        assert (reward == 0.0).all() and not term.any() and not trunc.any()
        assert all(w != e for w, e in zip(info["world"], ended_worlds, strict=True))
        assert (info["elapsed_s"] == 0.0).all()
        assert env.observation_space.contains(obs)
    finally:
        env.close()


def test_bad_actions_are_refused_before_any_room_moves_and_big_ones_are_clipped() -> None:
    env = native("zencomp/Coverage-v0", 2, world="gen")
    twin = native("zencomp/Coverage-v0", 2, world="gen")
    try:
        env.reset(seed=9)
        twin.reset(seed=9)
        with pytest.raises(ValueError, match="not finite"):
            env.step(np.array([[0.5, 0.0, 0.0], [np.nan, 0.0, 0.0]]))
        big = np.array([[5.0, -7.0, 30.0], [1.0, 0.0, -2.0]])
        a = env.step(big)
        b = twin.step(np.clip(big, -1.0, 1.0))
        assert worst_gap(a[0], b[0]) == 0.0 and (a[1] == b[1]).all()
        assert a[1][0] > 0.0
    finally:
        env.close()
        twin.close()
    single = gym.make("zencomp/Coverage-v0", world="gen", engine="kinematic")
    try:
        single.reset(seed=9)
        with pytest.raises(ValueError, match="not finite"):
            single.step(np.array([np.nan, 0.0, 0.0]))
    finally:
        single.close()


def test_spaces_seeds_and_refused_options() -> None:
    env = native("zencomp/Doors-v0", 3)
    try:
        with pytest.raises(RuntimeError, match="reset"):
            env.step(np.zeros((3, 3)))
        assert env.observation_space["ranges"].shape == (3, 90)
        assert env.single_action_space.shape == (3,)
        first, _ = env.reset(seed=4)
        again, _ = env.reset(seed=4)
        assert worst_gap(first, again) == 0.0
        other, _ = env.reset(seed=[4, 5, 6])
        assert worst_gap(first, other) == 0.0
    finally:
        env.close()
    for bad in ({"with_camera": True}, {"with_pose": True}, {"engine": "fast"},
                {"render_mode": "rgb_array"}):
        with pytest.raises(ValueError):
            native("zencomp/Coverage-v0", 2, **bad)


def test_a_fleet_moves_each_robot_as_its_own_kinematic_simulator_does() -> None:
    """Three robots in three worlds, driven hard into their walls; one placed afresh in
    another world half-way: poses, odometry and contacts equal the single simulators'
    tick for tick, bit for bit."""
    from services.sim.fleet import Fleet
    from services.sim.kinematic import KinematicSimulator
    from shared.robot import Twist
    from shared.world_loader import load_world

    def simulator(world, seed):
        w = load_world(world)
        return w, KinematicSimulator(w, seed=seed, start=w.start.pose)

    fleet, sims = Fleet(3), []
    for i, (world, seed) in enumerate([("box1", 1), ("gen:4", 2), ("simple", 3)]):
        w, sim = simulator(world, seed)
        fleet.place(i, w, seed, sim.start)
        sims.append(sim)
    rng = np.random.default_rng(0)
    for tick in range(600):
        if tick == 300:  # robot 1 starts again, elsewhere, with another odometry stream
            w, sims[1] = simulator("gen:9", 7)
            fleet.place(1, w, 7, sims[1].start)
        # robot 1 waits (is not ticked) for a while; robot 2 gets no command for 1 s, so
        # its base's watchdog brakes it
        ticking = [0, 2] if 450 <= tick < 470 else [0, 1, 2]
        if tick % 6 == 0:  # a command a control period, as the environments send them
            for i in ticking:
                if i == 2 and 360 <= tick < 420:
                    continue
                cmd = (1.5, 0.0, 0.0) if i == 0 and tick < 200 else \
                    tuple((rng.uniform(-1, 1, 3) * [1.5, 1.5, 4.0]).tolist())
                sims[i].command("auto", Twist(*cmd), sims[i].t)
                fleet.command(i, *cmd)
        fleet.tick(np.array(ticking))
        for i in ticking:
            state = sims[i].tick()
            assert fleet.t(i) == state.t
            assert fleet.pose[i].tolist() == list(state.pose.to_xyt())
            assert fleet.velocity[i].tolist() == list(state.velocity.__dict__.values())
            assert fleet.odom[i].tolist() == [state.odom_pose.x, state.odom_pose.y,
                                              state.odom_pose.yaw]
            assert fleet.odom_velocity[i].tolist() == list(state.odom_velocity.__dict__.values())
            assert int(fleet.contacts.count[i]) == state.contacts
        if tick == 419:  # braked to a standstill by the watchdog
            assert fleet.velocity[2].tolist() == [0.0, 0.0, 0.0]
    assert sims[0].contacts >= 1  # robot 0 did reach its wall


def test_two_workers_step_the_same_rooms_and_die_with_their_parent() -> None:
    """Half the rooms in a worker process: the same episodes as one process, through
    autoresets; the worker is gone once the process that made it is killed."""
    import os
    import signal
    import subprocess
    import sys
    import time

    kwargs = {"world": "gen", "duration_s": 1.0}
    acts = np.random.default_rng(8).uniform(-1.2, 1.2, (25, 5, 3))
    one, two = native("zencomp/Coverage-v0", 5, **kwargs), \
        native("zencomp/Coverage-v0", 5, workers=2, **kwargs)
    try:
        a, b = one.reset(seed=21), two.reset(seed=21)
        assert worst_gap(a[0], b[0]) == 0.0 and list(a[1]["world"]) == list(b[1]["world"])
        for act in acts:
            a, b = one.step(act), two.step(act)
            assert worst_gap(a[0], b[0]) == 0.0
            for x, y in zip(a[1:4], b[1:4], strict=True):
                assert (x == y).all()
            assert list(a[4]["world"]) == list(b[4]["world"])
    finally:
        one.close()
        two.close()
    script = ("import gymnasium as gym, os, sys, time, services.gym\n"
              "e = gym.make_vec('zencomp/Coverage-v0', 2, vectorization_mode="
              "'vector_entry_point', workers=2)\n"
              "print(*[p for p in e.unwrapped.shard._pool._processes], flush=True)\n"
              "time.sleep(60)\n")
    parent = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    worker = int(parent.stdout.readline())
    os.kill(parent.pid, signal.SIGKILL)
    parent.wait()
    for _ in range(100):  # the worker's watch notices within a second
        try:
            os.kill(worker, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        raise AssertionError(f"worker {worker} outlived its killed parent")
