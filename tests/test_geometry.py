"""SE(2) laws and polygon helpers."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from shared.geometry import (
    Pose2D,
    convex_overlap_depth,
    points_polygon_distance,
    rectangle_corners,
    wrap_angle,
    wrap_angles,
)

COORD = st.floats(-50, 50)
ANGLE = st.floats(-20, 20)
poses = st.builds(lambda x, y, t: Pose2D.from_xyt((x, y, t)), COORD, COORD, ANGLE)


def close(a: Pose2D, b: Pose2D, tol: float = 1e-9) -> bool:
    return (math.isclose(a.x, b.x, abs_tol=tol) and math.isclose(a.y, b.y, abs_tol=tol)
            and abs(wrap_angle(a.yaw - b.yaw)) < tol)


@given(st.floats(-1e4, 1e4))
def test_wrap_angle_range_and_equivalence(angle: float) -> None:
    w = wrap_angle(angle)
    assert -math.pi <= w < math.pi
    assert math.isclose(math.cos(w), math.cos(angle), abs_tol=1e-9)
    assert math.isclose(math.sin(w), math.sin(angle), abs_tol=1e-9)


@given(poses)
def test_compose_with_inverse_is_identity(p: Pose2D) -> None:
    assert close(p.compose(p.inverse()), Pose2D.identity())
    assert close(p.inverse().compose(p), Pose2D.identity())
    assert close(p.inverse().inverse(), p)


@given(poses, poses, poses)
def test_compose_is_associative(a: Pose2D, b: Pose2D, c: Pose2D) -> None:
    assert close(a.compose(b).compose(c), a.compose(b.compose(c)), tol=1e-7)


@given(poses, poses)
def test_transform_points_agrees_with_compose(a: Pose2D, b: Pose2D) -> None:
    via_points = a.transform_points(np.array([[b.x, b.y]]))[0]
    composed = a.compose(b)
    np.testing.assert_allclose(via_points, [composed.x, composed.y], atol=1e-9)


def test_frames_follow_rep103() -> None:
    left_turn = Pose2D(0.0, 0.0, math.pi / 2)  # yaw counter-clockwise
    np.testing.assert_allclose(left_turn.transform_points(np.array([[1.0, 0.0]])),
                               [[0.0, 1.0]], atol=1e-12)


def test_rectangle_overlap_and_distance() -> None:
    a = rectangle_corners((0, 0), (2, 2))
    b = rectangle_corners((1.5, 0), (2, 2))
    far = rectangle_corners((5, 0), (2, 2))
    assert math.isclose(convex_overlap_depth(a, b), 0.5)
    assert convex_overlap_depth(a, far) < 0
    rotated = rectangle_corners((0, 0), (2, 2), math.pi / 4)
    np.testing.assert_allclose(points_polygon_distance(np.array([[0, 0], [3, 0], [1, 1]]), a),
                               [0.0, 2.0, 0.0])
    assert math.isclose(points_polygon_distance(np.array([[3.0, 0.0]]), rotated)[0],
                        3 - math.sqrt(2), rel_tol=1e-9)


@given(st.lists(st.floats(-1e3, 1e3), min_size=1, max_size=20))
def test_wrap_angles_gives_wrap_angle_s_numbers_element_by_element(angles) -> None:
    values = np.array([*angles, math.pi, -math.pi, 3 * math.pi])
    assert wrap_angles(values).tolist() == [wrap_angle(a) for a in values.tolist()]
