"""Activity 3 perception: the rendered camera, colour patches, doors and the room centre."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from services.camera.model import CameraConfig, CameraModel, column_azimuth
from services.camera.sensor import encode_image
from services.lidar.model import LidarModel
from services.perception.door_detector import Door, DoorConfig, detect_doors, drop_seen_through
from services.perception.lines import LineConfig, extract_lines
from services.perception.patches import PatchConfig, colour_mask, detect_patch
from services.perception.room_centre import room_centre
from shared import messages as m
from shared.geometry import Pose2D
from shared.images import decode_image
from shared.lidar_filters import preprocess
from shared.world_loader import load_world

TWO_ROOMS = load_world("two_rooms")
A_CENTRE = TWO_ROOMS.rooms[0].center
RED_PATCH = (-0.53, -5.168)


@pytest.fixture(scope="module")
def camera():
    with CameraModel(TWO_ROOMS) as cam:
        yield cam


def facing(target: tuple[float, float], offset_rad: float) -> Pose2D:
    """The pose at room A's centre whose heading is ``offset_rad`` left of the target."""
    yaw = math.atan2(target[1] - A_CENTRE[1], target[0] - A_CENTRE[0]) - offset_rad
    return Pose2D(*A_CENTRE, yaw)


@pytest.mark.parametrize("offset_deg, centred, direction", [
    (0.0, True, None), (60.0, False, -1), (-60.0, False, 1)])
def test_the_red_patch_in_a_rendered_panorama(camera, offset_deg, centred, direction) -> None:
    # offset 60: the robot looks 60 degrees right of the patch, so the patch is on its left
    img = camera.render(facing(RED_PATCH, math.radians(offset_deg)))
    got = detect_patch(img, "red", PatchConfig())
    assert got.found and got.centred == centred
    if direction is not None:
        assert got.direction == direction
    assert got.bearing_rad == pytest.approx(math.radians(offset_deg), abs=math.radians(3))


def test_no_patch_when_it_is_behind_the_robot(camera) -> None:
    img = camera.render(facing(RED_PATCH, math.pi))
    assert not detect_patch(img, "red", PatchConfig()).found


def test_panorama_columns_follow_the_robot_frame() -> None:
    az = column_azimuth(CameraConfig())
    assert az[0] == pytest.approx(math.pi, abs=0.02) and az[-1] == pytest.approx(-math.pi, abs=0.02)
    assert az[len(az) // 2] == pytest.approx(0.0, abs=0.02)


def synthetic(colour_bgr: tuple[int, int, int], pixels: int, x: int = 160) -> np.ndarray:
    """A 320 x 80 grey panorama with a square blob of ``pixels`` pixels centred at column x."""
    img = np.full((80, 320, 3), 128, np.uint8)
    side = int(round(math.sqrt(pixels)))
    img[40 - side // 2:40 - side // 2 + side, x - side // 2:x - side // 2 + side] = colour_bgr
    return img


def test_thresholds_at_their_edges() -> None:
    config = PatchConfig()
    need = config.min_fraction("red") * 240 * 40  # the ROI of a 320 x 80 panorama
    assert detect_patch(synthetic((0, 0, 200), int(need * 1.3)), "red", config).found
    assert not detect_patch(synthetic((0, 0, 200), int(need * 0.7)), "red", config).found
    # saturation just under and over the original's minimum of 100 (BGR of HSV(0, s, 200))
    dull = cv2.cvtColor(np.full((1, 1, 3), (0, 99, 200), np.uint8), cv2.COLOR_HSV2BGR)
    vivid = cv2.cvtColor(np.full((1, 1, 3), (0, 101, 200), np.uint8), cv2.COLOR_HSV2BGR)
    assert colour_mask(dull, "red")[0, 0] == 0
    assert colour_mask(vivid, "red")[0, 0] == 255
    # centred: within a tenth of the ROI's width (24 px) of its middle
    assert detect_patch(synthetic((0, 0, 200), 400, x=160 + 20), "red", config).centred
    off = detect_patch(synthetic((0, 0, 200), 400, x=160 + 30), "red", config)
    assert not off.centred and off.direction == 1


def test_images_round_trip_as_jpeg_and_raw(camera) -> None:
    img = camera.render(Pose2D(*A_CENTRE, 0.0))
    for encoding in ("jpeg", "bgr8"):
        msg = encode_image(img, CameraConfig(encoding=encoding), 1.5)
        back = decode_image(m.CameraImage.from_bytes(msg.to_bytes()))
        assert back.shape == img.shape and np.abs(back.astype(int) - img).mean() < 3
    with pytest.raises(m.MessageError, match="not a JPEG"):
        decode_image(m.CameraImage(t=0.0, width=320, height=80, encoding="jpeg", data=b"xx"))


def wall_with_gap(gap_m: float, n: int = 900) -> np.ndarray:
    """Robot at the origin facing a wall 2 m ahead with a gap; a far wall 5 m behind the gap."""
    y = np.linspace(-3, 3, n)
    near = np.abs(y) > gap_m / 2
    x = np.where(near, 2.0, 5.0)
    back = np.column_stack([np.full(200, -2.0), np.linspace(-3, 3, 200)])
    return np.vstack([np.column_stack([x, y]), back])


@pytest.mark.parametrize("gap_m, found", [(0.7, False), (1.0, True), (1.3, False)])
def test_only_a_door_wide_gap_is_a_door(gap_m: float, found: bool) -> None:
    doors = detect_doors(wall_with_gap(gap_m), DoorConfig())
    assert bool(doors) == found
    if found:
        assert doors[0].width_m == pytest.approx(1.0, abs=0.03)
        assert doors[0].centre == pytest.approx((2.0, 0.0), abs=0.03)


def test_the_door_in_a_real_scan_of_the_two_room_world() -> None:
    truth = Pose2D(0.9, -2.8, 0.4)
    with LidarModel(TWO_ROOMS, seed=3) as lidar:
        pts = preprocess(lidar.scan(truth).astype(float), 12.0, 0.01, 0.2, "planar")
    doors = detect_doors(pts, DoorConfig())
    assert len(doors) == 1
    centre = truth.transform_points(doors[0].centre[None])[0]
    assert centre == pytest.approx(TWO_ROOMS.doors[0].center, abs=0.05)
    # without what is seen through it, the walls give room A's centre
    lines = extract_lines(drop_seen_through(pts, doors[0]), LineConfig(min_points=30),
                          np.random.default_rng(0))
    found = truth.transform_points(room_centre(lines)[None])[0]
    assert found == pytest.approx(A_CENTRE, abs=0.08)


@pytest.mark.parametrize("robot", [(0.0, -1.0), (0.0, 1.0)])
def test_center_before_is_on_the_robot_side(robot: tuple[float, float]) -> None:
    door = Door(np.array([-0.5, 0.0]), np.array([0.5, 0.0]))
    before = door.center_before(np.array(robot), 1.0)
    assert before == pytest.approx((0.0, math.copysign(1.0, robot[1])))
    assert door.normal_toward(np.array(robot)) @ np.array(robot) > 0
