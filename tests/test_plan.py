"""The ``plan`` controller: a localised sweep along lanes, in real lock-step trials."""

from __future__ import annotations

import math

import pytest

from services.core.registry import CONTROLLERS
from services.trials.lockstep import deterministic_part, run_trial
from services.trials.spec import TrialSpec
from services.up.launcher import UpConfig


def test_the_same_seed_gives_the_same_planned_trial() -> None:
    spec = TrialSpec(world="box1", seed=5, duration_s=20.0, controller="plan")
    assert deterministic_part(run_trial(spec)) == deterministic_part(run_trial(spec))


def test_odometry_alone_is_a_preset_and_the_localiser_runs_for_the_planner() -> None:
    """After its first fix the ``odometry`` preset never looks at the localiser again:
    with every later fix hidden, the trial is the same one, never LOST."""
    kind = CONTROLLERS.get("plan")
    assert kind.preset("odometry").use_localiser is False
    names = [s.name for s in UpConfig(behaviour="plan").services()]
    assert "localiser" in names and names.index("localiser") < names.index("controller")
    seen, _ = _planned_trial("simple", 3, 10.0, preset="odometry")
    blind, _ = _planned_trial("simple", 3, 10.0, preset="odometry",
                              wrap=lambda p: _Blackout(p, 1.0, math.inf))
    assert blind["lost_s"] == 0.0 and blind["contacts"] == 0
    outcome = ("swept_pct", "tiles_pct", "distance_m", "contacts", "controller_states_s")
    assert {k: blind[k] for k in outcome} == {k: seen[k] for k in outcome}
    assert blind["swept_pct"] == pytest.approx(8.23, abs=0.5)  # measured; localised: 7.6


def test_a_path_laid_from_outside_the_free_space_starts_at_its_nearest_point() -> None:
    """``lay`` from a start the body cannot be at (the notch of an L): the path begins
    on the nearest edge, every hop stays in the free space, a lane no route reaches is
    reported as given up, and a start inside is kept as it is."""
    from shapely.geometry import LineString, box

    from services.controller.sweep_path import lay
    free = box(0, 0, 4, 1).union(box(0, 0, 1, 3))   # an L: the notch is x > 1, y > 1
    todo = [LineString([(0.5, 2.5), (0.5, 0.5)]), LineString([(1.5, 0.5), (3.5, 0.5)]),
            LineString([(6.0, 2.0), (8.0, 2.0)])]   # the last lies outside the L
    path, lost = lay(free, todo, (3.0, 1.5), 0.0)
    assert path[0] == ((3.0, 1.0), False)            # 0.5 m below the start, on the edge
    assert lost == pytest.approx(2.0)                # the lane outside, and only it
    inside = free.buffer(1e-6)
    assert all(inside.covers(LineString([path[i - 1][0], path[i][0]]))
               for i in range(1, len(path)))
    lanes_driven = {frozenset((path[i - 1][0], path[i][0])) for i in range(1, len(path))
                    if path[i][1]}
    assert lanes_driven == {frozenset({(0.5, 2.5), (0.5, 0.5)}),
                            frozenset({(1.5, 0.5), (3.5, 0.5)})}
    assert lay(free, todo[:1], (0.5, 1.5), 0.0)[0][0] == ((0.5, 1.5), False)


def _planned_trial(world: str, seed: int, duration_s: float, mapped: str | None = None,
                   wrap=None, sinks=(), preset: str = "default"):
    """A lock-step trial of ``plan`` (its ``preset``) driving on the map of ``mapped``
    (else the world's own) in ``world``; the result and the planner."""
    from services.core.registry import TASKS
    from services.trials.lockstep import run_task
    from shared.roles.plugin import PluginController
    from shared.seeding import stream
    from shared.world_loader import load_world
    planner = CONTROLLERS.get("plan").make(preset, stream(seed, "controller"),
                                           load_world(mapped or world))
    controller = PluginController(wrap(planner.plugin)) if wrap else planner
    name = "plan" if preset == "default" else f"plan:{preset}"
    spec = TrialSpec(world=world, seed=seed, duration_s=duration_s, controller=name)
    return (run_task(TASKS.get("coverage"), spec, controller=controller, sinks=sinks),
            planner.plugin)


@pytest.mark.parametrize("world", ["simple", "box1", "box2"])
def test_a_short_trial_sweeps_the_lanes_the_plan_has_driven_by_then(world) -> None:
    """The floor under the lanes behind the planner (by exact geometry) is swept floor."""
    from shapely.geometry import LineString

    from services.controller.lanes import swept
    result, plan = _planned_trial(world, 3, 45.0)
    assert result["contacts"] == 0
    done = [LineString([plan.path[i - 1][0], plan.path[i][0]])
            for i in range(1, plan.waypoint) if plan.path[i][1]]
    assert len(done) >= 3
    planned_m2 = swept(done, plan.robot, plan.heading).area
    swept_m2 = result["swept_pct"] / 100.0 * result["reachable_floor_m2"]
    assert swept_m2 >= 0.98 * planned_m2


def test_a_box_moved_from_its_mapped_place_is_driven_round_without_contact(tmp_path) -> None:
    """box2 with one box 0.5 m from where the planner's map has it: the scan stops the
    robot, the path is laid again round the box, and the floor left unswept is reported."""
    from tests.conftest import ROOT
    text = (ROOT / "worlds" / "box2.toml").read_text()
    assert "center = [-1.0, 0.9]" in text
    moved = tmp_path / "box2_moved.toml"
    moved.write_text(text.replace("center = [-1.0, 0.9]", "center = [-0.5, 0.9]"))
    result, plan = _planned_trial(str(moved), 3, 180.0, mapped="box2")
    assert result["contacts"] == 0
    assert plan.lost_lane_m > 0.5          # lanes through the box were given up
    assert result["swept_pct"] >= 90.0
    assert result["unswept_m2"] == pytest.approx(
        result["reachable_floor_m2"] * (1 - result["swept_pct"] / 100), abs=1e-3)


class _Blackout:
    """Hides the localiser's fixes from a planner between two sim times (a localiser
    that has lost track): the estimate arrives, but marked invalid."""

    def __init__(self, planner, start_s: float, end_s: float) -> None:
        self.planner, self.start_s, self.end_s = planner, start_s, end_s
        self.needs = planner.needs

    def step(self, obs):
        from dataclasses import replace
        if self.start_s <= obs.t < self.end_s and obs.localiser is not None:
            obs.localiser = replace(obs.localiser, valid=0)
        return self.planner.step(obs)


def test_a_localiser_fault_mid_trial_stops_the_planner_until_the_fix_returns() -> None:
    """Two seconds without a valid fix: the robot stands still, says LOST, the result
    reports the time, and the sweep then goes on without contact."""
    from shared import keys
    clean, _ = _planned_trial("box1", 4, 60.0)
    still = []  # true positions while the fault lasts, after half a second to brake
    result, plan = _planned_trial(
        "box1", 4, 60.0, wrap=lambda p: _Blackout(p, 20.0, 22.0),
        sinks=[lambda topic, msg: still.append((msg.x, msg.y))
               if topic == keys.POSE and 20.5 <= msg.t < 22.0 else None])
    assert len(still) > 50
    assert max(abs(x - still[0][0]) + abs(y - still[0][1]) for x, y in still) < 0.01
    assert result["lost_s"] == pytest.approx(2.0, abs=0.15)
    assert result["contacts"] == 0
    assert clean["swept_pct"] - 8.0 < result["swept_pct"] < clean["swept_pct"]
    assert plan.waypoint > 10  # it went on sweeping after the fault
