"""Tracking on the known walls: point-to-line matching from the predicted pose."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from services.perception.walls import WallTrackConfig, map_edges, track
from shared.geometry import Pose2D, wrap_angle
from shared.world_loader import load_world
from tests.test_localiser import room_scan

EDGES = map_edges(load_world("simple"))  # the 10 x 5 m room that room_scan draws
CONFIG = WallTrackConfig()


def error(a: Pose2D, b: Pose2D) -> tuple[float, float]:
    return a.distance_to(b), abs(wrap_angle(a.yaw - b.yaw))


@given(x=st.floats(-4.0, 4.0), y=st.floats(-1.8, 1.8), yaw=st.floats(-3.1, 3.1),
       dx=st.floats(-0.1, 0.1), dy=st.floats(-0.1, 0.1), dyaw=st.floats(-0.05, 0.05))
def test_a_prediction_within_10_cm_and_3_degrees_is_pulled_onto_the_walls(
        x, y, yaw, dx, dy, dyaw) -> None:
    truth = Pose2D(x, y, yaw)
    got = track(room_scan(truth)[:, :2], Pose2D(x + dx, y + dy, yaw + dyaw), EDGES, CONFIG)
    assert got.ok
    dist, turn = error(got.pose, truth)
    assert dist < 0.003 and turn < math.radians(0.1)


def test_a_point_past_the_inner_face_never_matches_the_wall_s_far_side() -> None:
    """Predicted 10 cm toward the east wall (8 cm thick), its points land beyond the
    inner face, nearer the outer one; the outer face cannot be seen from inside."""
    truth = Pose2D(4.0, 0.3, 0.4)
    got = track(room_scan(truth)[:, :2], Pose2D(4.1, 0.3, 0.4), EDGES, CONFIG)
    assert got.ok and error(got.pose, truth)[0] < 0.003


def test_walls_in_one_direction_only_do_not_pin_the_pose() -> None:
    truth = Pose2D(0.0, 0.0, 0.0)
    scan = room_scan(truth)[:, :2]
    corridor = scan[np.abs(scan[:, 0]) < 4.0]  # the long walls only: x is free
    assert not track(corridor, Pose2D(0.05, 0.0, 0.0), EDGES, CONFIG).ok


def test_a_scan_of_somewhere_else_is_refused() -> None:
    far = room_scan(Pose2D(0.0, 0.0, 0.0))[:, :2] * 0.6  # a smaller room than the map's
    assert not track(far, Pose2D(0.0, 0.0, 0.0), EDGES, CONFIG).ok


def test_its_settings_are_checked() -> None:
    from shared.config import ConfigError
    with pytest.raises(ConfigError):
        WallTrackConfig(rounds=0)
