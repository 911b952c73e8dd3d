"""The door-crossing state machine on real scans and images, its trials, and a live run."""

from __future__ import annotations

import json
import math
import re
import threading
import time

import msgpack
import numpy as np
import pytest
import zenoh

from services.camera.model import CameraConfig, CameraModel
from services.camera.sensor import encode_image
from services.controller.doors import FINAL, PAPER, DoorCrosser
from services.core.registry import TASKS
from services.lidar.model import LidarModel
from services.trials.lockstep import deterministic_part, run_task, run_trial
from services.trials.spec import TrialSpec
from shared import keys
from shared import messages as m
from shared.geometry import Pose2D
from shared.roles.plugin import Observation
from shared.world_loader import load_world
from tests.conftest import client_config, free_port

WORLD = load_world("two_rooms")
A, B = WORLD.rooms[0].center, WORLD.rooms[1].center
DOOR = WORLD.doors[0].center
RED = (-0.53, -5.168)


@pytest.fixture(scope="module")
def sensors():
    with LidarModel(WORLD, seed=1) as lidar, CameraModel(WORLD) as camera:
        yield lidar, camera


def inputs(sensors, pose: Pose2D, t: float = 1.0, image: bool = True) -> dict:
    lidar, camera = sensors
    points = lidar.scan(pose)
    out = {keys.SCAN: m.LidarScan(t=t, n=len(points), points=points, layers=3,
                                  range_max=12.0),
           keys.ODOM: m.Odometry(t=t, x=0.0, y=0.0, yaw=pose.yaw, vx=0, vy=0, wz=0)}
    if image:
        out[keys.CAMERA_IMAGE] = encode_image(camera.render(pose), CameraConfig(), t)
    return out


def step(fsm: DoorCrosser, t: float, latest: dict):
    """One period of the FSM, as the plug-in harness calls it."""
    return fsm.step(Observation(t, latest))


def crosser(state: str, **attrs) -> DoorCrosser:
    fsm = DoorCrosser(FINAL, np.random.default_rng(0), WORLD)
    fsm.state = state
    for k, v in attrs.items():
        setattr(fsm, k, v)
    return fsm


def test_idle_starts_toward_the_room_centre(sensors) -> None:
    fsm = crosser("IDLE")
    step(fsm, 1.0, inputs(sensors, Pose2D(1.2, -4.3, 2.0)))
    assert fsm.state == "GOTO_ROOM_CENTER"
    cmd = step(fsm, 1.1, inputs(sensors, Pose2D(1.2, -4.3, 2.0)))
    bearing = math.remainder(math.atan2(A[1] + 4.3, A[0] - 1.2) - 2.0, 2 * math.pi)
    assert cmd.vx > 0.0 and math.copysign(1, cmd.wz) == math.copysign(1, bearing)


def test_at_the_centre_it_starts_turning(sensors) -> None:
    fsm = crosser("GOTO_ROOM_CENTER")
    step(fsm, 2.0, inputs(sensors, Pose2D(*A, 0.3)))
    assert fsm.state == "TURN" and fsm.turn_t0 == 2.0


@pytest.mark.parametrize("offset_deg, sign", [(60.0, 1), (-60.0, -1)])
def test_turn_goes_toward_the_patch_side(sensors, offset_deg: float, sign: int) -> None:
    yaw = math.atan2(RED[1] - A[1], RED[0] - A[0]) - math.radians(offset_deg)
    fsm = crosser("TURN", turn_t0=0.5)
    cmd = step(fsm, 1.0, inputs(sensors, Pose2D(*A, yaw)))
    assert fsm.state == "TURN" and math.copysign(1, cmd.wz) == sign
    assert abs(cmd.wz) == FINAL.turn_radps and cmd.vx == 0.0


def test_turn_ends_when_the_patch_is_centred_and_ignores_old_images(sensors) -> None:
    facing = Pose2D(*A, math.atan2(RED[1] - A[1], RED[0] - A[0]))
    stale = crosser("TURN", turn_t0=1.0)
    step(stale, 1.0, inputs(sensors, facing, t=1.0))  # taken as the turn began: not used
    assert stale.state == "TURN"
    fsm = crosser("TURN", turn_t0=0.5)
    step(fsm, 1.0, inputs(sensors, facing))
    assert fsm.state == "GOTO_DOOR"


def test_goto_door_searches_by_turning_when_no_door_is_in_view(sensors) -> None:
    fsm = crosser("GOTO_DOOR")
    walls_only = inputs(sensors, Pose2D(*A, 0.0), image=False)
    walls_only[keys.SCAN] = m.LidarScan(t=1.0, n=0, points=np.zeros((0, 3), np.float32),
                                        layers=3, range_max=12.0)
    cmd = step(fsm, 1.0, walls_only)
    assert fsm.state == "GOTO_DOOR" and cmd.wz == -FINAL.search_radps and cmd.vx == 0.0


@pytest.mark.parametrize("room, yaw", [(0, math.pi / 2), (0, -math.pi / 2), (1, math.pi / 2),
                                       (1, -math.pi / 2)])
def test_the_orient_target_faces_out_of_the_room(sensors, room: int, yaw: float) -> None:
    side = -1.0 if room == 0 else 1.0  # room A lies south of the door, room B north
    approach = Pose2D(DOOR[0], DOOR[1] + side * 1.0, yaw)
    fsm = crosser("GOTO_DOOR", room=room)
    step(fsm, 1.0, inputs(sensors, approach, image=False))
    assert fsm.state == "ORIENT_TO_DOOR"
    assert fsm.heading_goal == pytest.approx(-side * math.pi / 2, abs=0.1)


def test_orient_then_cross_then_the_other_room(sensors) -> None:
    fsm = crosser("ORIENT_TO_DOOR", heading_goal=math.pi / 2)
    pose = Pose2D(DOOR[0], DOOR[1] - 1.0, math.pi / 2 - 0.5)
    assert step(fsm, 1.0, inputs(sensors, pose, image=False)).wz == 0.2
    step(fsm, 1.1, inputs(sensors, Pose2D(pose.x, pose.y, math.pi / 2 - 0.05), image=False))
    assert fsm.state == "CROSS_DOOR"
    crossing = inputs(sensors, pose, image=False)
    for k in range(50):  # 5 s at 0.4 m/s, open loop
        assert step(fsm, 1.1 + 0.1 * k, crossing).vx == 0.4
    step(fsm, 6.1, crossing)
    assert fsm.state == "GOTO_ROOM_CENTER" and fsm.room == 1


def test_the_presets_differ_where_the_original_code_and_paper_do() -> None:
    assert (PAPER.turn_radps, FINAL.turn_radps) == (0.2, 0.4)
    assert (PAPER.orient_tol_rad, FINAL.orient_tol_rad) == (0.2, 0.1)
    assert (PAPER.law, FINAL.law) == ("paper", "final")


@pytest.mark.parametrize("world", ["two_rooms", "two_rooms_b"])
def test_a_trial_goes_a_b_a_without_contact(world: str) -> None:
    result = run_trial(TrialSpec(world=world, seed=4, preset="final", duration_s=300.0,
                                 task="doors"))
    assert result["success"], result["failure"]
    assert result["contacts"] == 0 and result["crossing_clearance_m"] > 0.05
    t = result["milestones_s"]
    assert 0 < t["reached_B"] < t["back_in_A"] < t["reached_A"] < 300


def test_rendering_on_demand_gives_the_same_trial_bit_for_bit() -> None:
    spec = TrialSpec(world="two_rooms", seed=9, preset="paper", duration_s=45.0, task="doors")
    always = run_task(TASKS.get("doors"), spec, on_demand=False)
    lazy, again = (run_task(TASKS.get("doors"), spec) for _ in range(2))
    assert json.dumps(deterministic_part(lazy), sort_keys=True) == \
        json.dumps(deterministic_part(always), sort_keys=True) == \
        json.dumps(deterministic_part(again), sort_keys=True)
    assert lazy["cost_ms_per_tick"]["camera"] < always["cost_ms_per_tick"]["camera"] / 2


@pytest.mark.integration
def test_live_robot_crosses_the_door(services) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    common = ("--connect", endpoint, "--world", "two_rooms", "--seed", "3")
    services("router", "--listen", endpoint)
    for name in ("lidar", "camera"):
        services(name, *common)
    controller = services("controller", *common, "--behaviour", "doors", "--preset", "final")
    time.sleep(1.0)
    services("sim", *common, "--speed", "2", "--start=-0.4,-3.2,0.5")
    ys: list[float] = []
    lock = threading.Lock()

    def on_pose(sample: zenoh.Sample) -> None:
        with lock:
            ys.append(msgpack.unpackb(sample.payload.to_bytes())["y"])

    with zenoh.open(client_config(endpoint)) as session:
        sub = session.declare_subscriber("robot/r0/sim/pose", on_pose)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            with lock:
                if ys and ys[-1] > DOOR[1] + 0.6:
                    break
            session.put("robot/r0/camera/image", b"\x00 not an image")
            time.sleep(0.5)
        sub.undeclare()
    with lock:
        assert ys and ys[-1] > DOOR[1] + 0.6, f"still at y={ys[-1] if ys else None}"
    controller.terminate()
    counted = re.search(r"messages in \((\d+) malformed", controller.output())
    assert counted and int(counted.group(1)) >= 1, controller.output()
    assert "Traceback" not in controller.output()
