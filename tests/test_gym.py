"""The Gymnasium environments: the API checker, determinism, equality with a lock-step
trial driven by the same commands, and vector environments in spawned workers."""

from __future__ import annotations

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import services.gym  # noqa: E402,F401  (registers the environments)
from services.trials.lockstep import run_trial  # noqa: E402
from services.trials.spec import TrialSpec  # noqa: E402

STEPS = 60


def actions(n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, (n, 3)).astype(np.float32)


def rollout(env, seed: int, acts: np.ndarray) -> tuple[list, list, dict]:
    obs, info = env.reset(seed=seed)
    seen, rewards = [obs], []
    for a in acts:
        obs, reward, terminated, truncated, info = env.step(a)
        seen.append(obs)
        rewards.append(reward)
        if terminated or truncated:
            break
    return seen, rewards, info


@pytest.mark.parametrize("env_id, kwargs", [("zencomp/Coverage-v0", {"duration_s": 3.0}),
                                            ("zencomp/Doors-v0", {"duration_s": 3.0,
                                                                  "with_camera": True}),
                                            ("zencomp/Coverage-v0", {"duration_s": 3.0,
                                                                     "with_pose": True}),
                                            ("zencomp/Coverage-v0", {"duration_s": 3.0,
                                                                     "engine": "kinematic"})])
def test_each_environment_passes_gymnasiums_checker(env_id, kwargs) -> None:
    from gymnasium.utils.env_checker import check_env
    env = gym.make(env_id, **kwargs)
    try:
        check_env(env.unwrapped, skip_render_check=True)
    finally:
        env.close()


@pytest.mark.parametrize("engine", ["fast", "kinematic"])
def test_same_seed_and_actions_give_the_same_observations_bit_for_bit(engine) -> None:
    acts = actions(STEPS)
    runs = []
    for _ in range(2):
        env = gym.make("zencomp/Coverage-v0", world="box2", duration_s=10.0, engine=engine)
        runs.append(rollout(env, 7, acts))
        env.close()
    (obs_a, rew_a, _), (obs_b, rew_b, _) = runs
    assert rew_a == rew_b
    for a, b in zip(obs_a, obs_b, strict=True):
        assert all(np.array_equal(a[k], b[k]) for k in a)
    env = gym.make("zencomp/Coverage-v0", world="box2", duration_s=10.0)
    other, _, _ = rollout(env, 8, acts)
    env.close()
    assert not np.array_equal(other[0]["ranges"], obs_a[0]["ranges"])  # another start


REPLAY = """
import numpy as np


class Replay:
    needs = ("lidar", "odom")

    def __init__(self, config, rng):
        self.acts, self.k = np.load(config["file"]), 0

    def step(self, obs):
        a = self.acts[min(self.k, len(self.acts) - 1)] * np.array([1.5, 1.5, 4.0])
        self.k += 1
        return tuple(float(v) for v in a)
"""


def test_the_rewards_sum_to_the_swept_floor_of_the_same_lockstep_trial(tmp_path) -> None:
    """The environment and ``zencomp trial`` with a controller sending the same commands
    reach the same swept floor and no contact, and the rewards of that contact-free
    episode add up to the swept area the trial's result reports."""
    seed, duration_s = 3, 20.0
    # slow enough to touch nothing from seed 3's start (0.9 m/s ahead has two contacts)
    acts = np.tile(np.array([[0.3, 0.0, 0.0]] * 20 + [[0.0, 0.3, 0.4]] * 10, np.float32),
                   (8, 1))[: int(duration_s * 10)]
    env = gym.make("zencomp/Coverage-v0", world="box1", duration_s=duration_s)
    _, rewards, info = rollout(env, seed, acts)
    env.close()
    np.save(tmp_path / "acts.npy", acts)
    (tmp_path / "replay.py").write_text(REPLAY)
    (tmp_path / "replay.toml").write_text(f'file = "{tmp_path / "acts.npy"}"\n')
    result = run_trial(TrialSpec(world="box1", seed=seed, duration_s=duration_s,
                                 controller=f"{tmp_path / 'replay.py'}:Replay",
                                 controller_config=str(tmp_path / "replay.toml")))
    assert result["contacts"] == info["contacts"] == 0
    assert result["swept_pct"] == round(info["swept_pct"], 4)   # the result's rounding
    assert result["tiles_pct"] == round(info["tiles_pct"], 4)
    swept_m2 = result["swept_pct"] / 100 * result["reachable_floor_m2"]  # the trial's figures
    assert swept_m2 > 2.0
    assert sum(rewards) == pytest.approx(swept_m2, abs=1e-4)  # swept_pct has 4 decimals


def test_a_robot_that_stands_still_earns_its_footprint_once_and_nothing_after() -> None:
    env = gym.make("zencomp/Coverage-v0", world="box1", duration_s=3.0)
    _, rewards, info = rollout(env, 3, np.zeros((30, 3), np.float32))
    env.close()
    assert len(rewards) == 30 and rewards[1:] == [0.0] * 29 and info["contacts"] == 0
    assert rewards[0] == pytest.approx(0.46 * 0.44, rel=0.05)  # the body, on 5 cm cells


@pytest.mark.parametrize("engine", ["fast", "kinematic"])
def test_a_contact_costs_exactly_the_contact_penalty_once(engine) -> None:
    """Straight ahead into the wall from seed 3's start, and pressed against it: one
    contact, and a penalty of 2.5 takes 2.5 off the reward of its step and no other."""
    ahead = np.tile(np.array([[1.0, 0.0, 0.0]], np.float32), (60, 1))
    runs = {}
    for penalty in (0.0, 2.5):
        env = gym.make("zencomp/Coverage-v0", world="box1", duration_s=6.0,
                       contact_penalty=penalty, engine=engine)
        _, runs[penalty], info = rollout(env, 3, ahead)
        env.close()
        assert info["contacts"] == 1
    cost = np.array(runs[0.0]) - np.array(runs[2.5])
    assert np.count_nonzero(cost) == 1 and cost.max() == pytest.approx(2.5, abs=1e-9)


def test_a_vector_of_spawned_environments_equals_the_single_ones() -> None:
    from functools import partial
    make = partial(gym.make, "services.gym:zencomp/Coverage-v0", world="simple", duration_s=5.0)
    vec = gym.vector.AsyncVectorEnv([make, make], context="spawn")
    try:
        obs, _ = vec.reset(seed=[11, 12])
        acts = actions(20, 1)
        total = np.zeros(2)
        for a in acts:
            obs, reward, _, _, _ = vec.step(np.stack([a, -a]))
            total += reward
    finally:
        vec.close()
    for i, (seed, sign) in enumerate(((11, 1.0), (12, -1.0))):
        env = make()
        _, rewards, _ = rollout(env, seed, sign * acts)
        env.close()
        assert sum(rewards) == pytest.approx(total[i], rel=1e-9)


def test_a_generated_world_is_drawn_from_the_reset_seed_and_renders() -> None:
    env = gym.make("zencomp/Coverage-v0", world="gen", duration_s=2.0, render_mode="rgb_array")
    try:
        _, info = env.reset(seed=5)
        assert info["world"] == "gen:5"
        frame = env.render()
        assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
        _, info = env.reset(seed=6)
        assert info["world"] == "gen:6"
    finally:
        env.close()


def test_the_learning_example_runs_in_a_shortened_form() -> None:
    import importlib.util

    from tests.conftest import ROOT
    spec = importlib.util.spec_from_file_location(
        "learn_coverage", ROOT / "docs" / "examples" / "learn_coverage.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    report = module.main(["--generations", "2", "--population", "2", "--elite", "1",
                          "--train-seeds", "1", "--test-seeds", "2", "--duration", "2"])
    assert [c["generation"] for c in report["curve"]] == [0, 1]
    assert np.isfinite(report["learnt_m2"]) and report["random_m2"] > 0
    assert report["held_out_seeds"] == [5000, 5001]
