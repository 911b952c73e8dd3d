"""The ``plan`` controller: a localised sweep along lanes, in real lock-step trials."""

from __future__ import annotations

import pytest

from services.launcher import UpConfig
from services.registry import CONTROLLERS
from services.trials.lockstep import deterministic_part, run_trial
from services.trials.spec import TrialSpec


@pytest.mark.parametrize(("world", "swept_pct"), [("simple", 33.0), ("box1", 30.0),
                                                  ("box2", 25.0)])
def test_a_minute_of_planned_sweep_covers_its_lanes_without_touching_anything(
        world, swept_pct) -> None:
    """60 s of 180: a third of the floor (the lanes take about 130 s), never a contact."""
    result = run_trial(TrialSpec(world=world, seed=3, duration_s=60.0, controller="plan"))
    assert not result.get("failed"), result.get("error")
    assert result["contacts"] == 0
    assert result["swept_pct"] >= swept_pct


def test_the_same_seed_gives_the_same_planned_trial() -> None:
    spec = TrialSpec(world="box1", seed=5, duration_s=20.0, controller="plan")
    assert deterministic_part(run_trial(spec)) == deterministic_part(run_trial(spec))


def test_odometry_alone_is_a_preset_and_the_localiser_runs_for_the_planner() -> None:
    kind = CONTROLLERS.get("plan")
    assert kind.preset("odometry").use_localiser is False
    names = [s.name for s in UpConfig(behaviour="plan").services()]
    assert "localiser" in names and names.index("localiser") < names.index("controller")
    result = run_trial(TrialSpec(world="simple", seed=3, duration_s=30.0,
                                 controller="plan:odometry"))
    assert not result.get("failed") and result["swept_pct"] > 5.0  # drifting: it may touch


def test_a_start_outside_the_free_space_is_brought_to_its_nearest_point() -> None:
    from shapely.geometry import box

    from services.controller.transfers import nearest_free
    assert nearest_free(box(0, 0, 1, 1), (2.0, 0.5)) == (1.0, 0.5)
    assert nearest_free(box(0, 0, 1, 1), (0.5, 0.5)) == (0.5, 0.5)
