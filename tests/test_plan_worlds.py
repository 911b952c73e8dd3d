"""``plan`` in rooms it was never tuned for, in real lock-step trials: a passage just
wider than the body, one just too narrow, a turned desk, a blocked lane."""

from __future__ import annotations

from pathlib import Path

from shared import keys
from shared.robot import RobotConfig

ROBOT = RobotConfig()
OUTER = [("north", (-3.1, 2.05), (3.1, 2.05)), ("south", (-3.1, -2.05), (3.1, -2.05)),
         ("east", (3.05, -2.0), (3.05, 2.0)), ("west", (-3.05, -2.0), (-3.05, 2.0))]


def split_room(folder: Path, gap_m: float, desk: bool = False) -> Path:
    """A 6 x 4 m room split at x = 0 by a 0.1 m wall with a gap of ``gap_m`` at its
    middle (none if 0), the start in the west half; with ``desk``, a 1.6 x 0.5 m desk
    turned 30 degrees in the east half."""
    walls = list(OUTER)
    if gap_m > 0:
        walls += [("split_s", (0.0, -2.0), (0.0, -gap_m / 2)),
                  ("split_n", (0.0, gap_m / 2), (0.0, 2.0))]
    else:
        walls.append(("split", (0.0, -2.0), (0.0, 2.0)))
    text = ['name = "split"', "", "[[rooms]]", 'name = "room"', "center = [0.0, 0.0]",
            "size_m = [6.0, 4.0]", "", "[start]", "region_min = [-2.6, -1.5]",
            "region_max = [-0.8, 1.5]", "pose = [-1.5, 0.0, 0.0]", "clearance_m = 0.5"]
    for name, a, b in walls:
        text += ["", "[[walls]]", f'name = "{name}"', f"from = [{a[0]}, {a[1]}]",
                 f"to = [{b[0]}, {b[1]}]", "thickness_m = 0.1", "height_m = 1.0"]
    if desk:
        text += ["", "[[boxes]]", 'name = "desk"', "center = [1.6, 0.6]",
                 "size_m = [1.6, 0.5, 0.75]", "yaw_rad = 0.5235987755982988"]
    path = folder / f"split_{round(gap_m * 1000)}{'_desk' if desk else ''}.toml"
    path.write_text("\n".join(text) + "\n")
    return path


def _trial(world: Path, seed: int, duration_s: float, wrap=None):
    """A planned trial: the result, the planner, and the true x of every pose."""
    from services.core.registry import CONTROLLERS, TASKS
    from services.trials.lockstep import run_task
    from services.trials.spec import TrialSpec
    from shared.roles.plugin import PluginController
    from shared.seeding import stream
    from shared.world_loader import load_world
    planner = CONTROLLERS.get("plan").make("default", stream(seed, "controller"),
                                           load_world(str(world)))
    controller = PluginController(wrap(planner.plugin)) if wrap else planner
    xs: list[float] = []
    spec = TrialSpec(world=str(world), seed=seed, duration_s=duration_s, controller="plan")
    result = run_task(TASKS.get("coverage"), spec, controller=controller,
                      sinks=[lambda topic, msg: xs.append(msg.x) if topic == keys.POSE
                             else None])
    return result, planner.plugin, xs


def test_a_passage_three_cm_wider_than_the_body_is_closed_and_its_room_reported(tmp_path):
    """Body + 3 cm leaves less than the margins: the east half is reported unreachable,
    never driven to, and nothing is touched."""
    result, plan, xs = _trial(split_room(tmp_path, ROBOT.width_m + 0.03, desk=True), 2, 90.0)
    assert result["contacts"] == 0
    assert max(xs) < 0.0
    assert 9.0 < result["unreachable_m2"] < 11.6
    assert result["trial_id"].startswith("coverage-split_470_desk-")


def test_a_passage_a_little_wider_is_crossed_slowly_round_a_turned_desk(tmp_path):
    """Body + 20 cm: open, and narrow enough to be driven slowly; the east half with its
    desk turned 30 degrees is swept too, with no contact and no stall."""
    result, plan, xs = _trial(split_room(tmp_path, ROBOT.width_m + 0.2, desk=True), 2, 180.0)
    assert result["contacts"] == 0
    assert max(xs) > 2.5 and result["unreachable_m2"] == 0.0
    assert not plan.narrow.is_empty
    assert result["swept_pct"] >= 95.0
    assert result["stalls"] == 0 and result["no_progress_max_s"] < 3.0


class _StuckWheels:
    """Sends no motion between two sim times, whatever the planner commands: a lane
    the robot cannot move along."""

    def __init__(self, planner, start_s: float, end_s: float) -> None:
        self.planner, self.start_s, self.end_s = planner, start_s, end_s
        self.needs = planner.needs

    def step(self, obs):
        from dataclasses import replace
        cmd = self.planner.step(obs)
        return replace(cmd, vx=0.0, vy=0.0) if self.start_s <= obs.t < self.end_s else cmd


def test_the_watchdog_skips_a_waypoint_the_robot_makes_no_progress_to(tmp_path):
    result, plan, _ = _trial(split_room(tmp_path, 1.0), 3, 60.0,
                             wrap=lambda p: _StuckWheels(p, 15.0, 20.0))
    report = plan.report()
    assert report["stalls"] == 1                   # 5 s stuck: one stall, after 3 s
    assert 2.9 <= report["no_progress_max_s"] < 3.5
    assert report["skipped_m2"] > 0.0
    assert result["contacts"] == 0
    k_after = plan.waypoint
    assert k_after > 5 and result["swept_pct"] > 40.0  # the trial went on


def test_a_large_room_seen_from_near_a_wall_is_localised_from_its_walls() -> None:
    """gen:29's start (seed 1) is near a wall and a box of a 10 x 6.7 m room: one corner
    in sight, too few to solve. The localiser's first fix comes from the walls instead,
    and the planner starts at once (it had waited the whole trial)."""
    from services.trials.lockstep import run_trial
    from services.trials.spec import TrialSpec
    result = run_trial(TrialSpec(world="gen:29", seed=1, duration_s=10.0, controller="plan"))
    assert result["controller_states_s"].get("WAITING", 0.0) < 0.5
    assert result["distance_m"] > 3.0 and result["contacts"] == 0
