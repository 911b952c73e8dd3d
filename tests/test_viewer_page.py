"""The viewer's page in a real headless Chromium, against a real ``zencomp up`` stack.

Skipped where Chromium is missing; ``ZENCOMP_REQUIRE_BROWSER=1`` (set by .ci/run)
turns the skip into a failure. With ``ZENCOMP_SCREENSHOT_DIR`` set, the activity
screenshots are written there (that is how ``docs/screenshots/`` is made).
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import msgpack
import numpy as np
import pytest
import zenoh

from shared import keys
from shared.world_loader import load_world
from tests.browser import Chromium, Page, browser_required, chromium_path
from tests.conftest import Up, client_config, free_port

if chromium_path() is None:
    if browser_required():
        raise RuntimeError("ZENCOMP_REQUIRE_BROWSER=1 but chromium is not installed")
    pytest.skip("no chromium here (set ZENCOMP_REQUIRE_BROWSER=1 to fail)",
                allow_module_level=True)

pytestmark = pytest.mark.integration
ROBOT_BGR = (192, 101, 21)   # COLOURS.robot in draw.js
LIDAR_BGR = (53, 57, 229)    # COLOURS.lidar


class Stack:
    """``zencomp up`` on free ports, with a subscriber recording what the tests check."""

    def __init__(self, tmp: Path, *args: str) -> None:
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}/"
        self.up = Up("--viewer-port", str(self.port), "--results", str(tmp / "results"), *args)
        self.endpoint = self.up.endpoint
        self.lock = threading.Lock()
        self.poses: list[tuple[float, dict]] = []
        self.teleop: list[tuple[float, dict]] = []
        self.estop: list[dict] = []
        try:
            self.session = zenoh.open(client_config(self.endpoint))
        except zenoh.ZError:
            self.up.close()
            raise
        self.subs = [self.session.declare_subscriber("robot/r0/**", self._on_sample)]

    def _on_sample(self, sample: zenoh.Sample) -> None:
        key, now = str(sample.key_expr), time.monotonic()
        if key.endswith(keys.POSE.leaf):
            with self.lock:
                self.poses.append((now, msgpack.unpackb(sample.payload.to_bytes())))
        elif key.endswith(keys.CMD_TELEOP.leaf):
            with self.lock:
                self.teleop.append((now, msgpack.unpackb(sample.payload.to_bytes())))
        elif key.endswith(keys.CMD_ESTOP.leaf):
            with self.lock:
                self.estop.append(msgpack.unpackb(sample.payload.to_bytes()))

    def pose(self) -> dict:
        with self.lock:
            return self.poses[-1][1]

    def close(self) -> None:
        for sub in self.subs:
            sub.undeclare()
        self.session.close()
        self.up.close()


@pytest.fixture(scope="module")
def chromium() -> Iterator[Chromium]:
    browser = Chromium(width=1440, height=1000)
    yield browser
    browser.close()


def open_page(chromium: Chromium, stack: Stack, ready: str) -> tuple[Page, str]:
    deadline = time.monotonic() + 40
    while True:  # the viewer may still be starting
        try:
            page, target = chromium.open(stack.url)
            if page.evaluate("document.title") == "zencomp viewer":
                break
            page.close()
            chromium.close_target(target)
        except (RuntimeError, TimeoutError):
            pass
        if time.monotonic() > deadline:
            raise TimeoutError(f"no viewer page at {stack.url}")
        time.sleep(0.5)
    page.wait_for(f"window.zencomp && zencomp.state.frame && ({ready})", timeout_s=60)
    return page, target


def to_world(page: Page, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Screenshot pixels -> world metres, through the page's own view transform."""
    left, top, ox, oy, scale, dpr = page.evaluate(
        "(() => { const r = zencomp.view.canvas.getBoundingClientRect(), w = zencomp.view;"
        " return [r.left, r.top, w.ox, w.oy, w.scale, w.dpr]; })()")
    cu, cv = (u - left) * dpr, (v - top) * dpr
    return np.column_stack([(cu - ox) / scale, (oy - cv) / scale])


def mask_of(shot: np.ndarray, bgr: tuple[int, int, int], tol: int = 12) -> np.ndarray:
    return np.all(np.abs(shot.astype(int) - np.array(bgr)) <= tol, axis=2)


def moved_since(stack: Stack, t0: float) -> float:
    with stack.lock:
        after = [p for t, p in stack.poses if t >= t0]
    return math.dist((after[0]["x"], after[0]["y"]), (after[-1]["x"], after[-1]["y"]))


def wait_until(check, timeout_s: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if check():
            return True
        time.sleep(0.05)
    return False


@pytest.fixture(scope="module")
def bare(tmp_path_factory) -> Iterator[Stack]:
    stack = Stack(tmp_path_factory.mktemp("bare"), "--world", "box1", "--behaviour", "none")
    yield stack
    stack.close()


def test_page_draws_lidar_on_the_walls_and_the_robot_at_its_true_pose(chromium, bare) -> None:
    page, target = open_page(chromium, bare, "zencomp.state.frame.scan")
    try:
        page.pump(1.5)
        truth = bare.pose()
        shot = page.screenshot()
        u, v = page.evaluate(f"zencomp.toPage({truth['x']}, {truth['y']})")
        patch = mask_of(shot[int(v) - 2:int(v) + 3, int(u) - 2:int(u) + 3], ROBOT_BGR)
        assert patch.mean() > 0.8, "the robot is not drawn at its true pose"
        far_u, far_v = page.evaluate(f"zencomp.toPage({truth['x']} + 1.0, {truth['y']})")
        assert not mask_of(shot[int(far_v):int(far_v) + 1, int(far_u):int(far_u) + 1],
                           ROBOT_BGR).any()
        rows, cols = np.nonzero(mask_of(shot, LIDAR_BGR))
        assert len(rows) > 200, "too few LiDAR points drawn"
        clearance = load_world("box1").clearance(to_world(page, cols + 0.5, rows + 0.5))
        assert np.quantile(clearance, 0.95) < 0.1, "LiDAR points drawn away from the walls"
        assert page.errors == []
    finally:
        page.close()
        chromium.close_target(target)


def test_keys_drive_release_stops_stop_latches_and_closing_stops(chromium, bare) -> None:
    page, target = open_page(chromium, bare, "zencomp.state.frame.pose")
    timeout_s = 0.5  # the base's teleop timeout: every stop below must come before it
    try:
        start = bare.pose()
        page.key("w", down=True)
        page.pump(1.5)
        now = bare.pose()
        heading = (math.cos(start["yaw"]), math.sin(start["yaw"]))
        forward = (now["x"] - start["x"]) * heading[0] + (now["y"] - start["y"]) * heading[1]
        assert forward > 0.2, f"W moved the robot {forward:.3f} m forward"
        released = time.monotonic()
        page.key("w", down=False)
        assert wait_until(lambda: any(t > released and d["vx"] == 0 for t, d in bare.teleop))
        with bare.lock:
            stop_t = next(t for t, d in bare.teleop if t > released and d["vx"] == 0)
        assert stop_t - released < timeout_s, "release did not stop the robot before the timeout"
        page.pump(1.0)
        assert abs(bare.pose()["vx"]) < 0.02

        page.click("#stop")
        assert wait_until(lambda: bare.estop and bare.estop[-1]["engaged"] == 1)
        t0 = time.monotonic()
        page.key("w", down=True)
        page.pump(1.0)
        page.key("w", down=False)
        assert moved_since(bare, t0) < 0.02, "the emergency stop did not hold the robot"
        page.click("#release")
        assert wait_until(lambda: bare.estop[-1]["engaged"] == 0)

        page.key("w", down=True)
        assert wait_until(lambda: bare.pose()["vx"] > 0.1)
        closed = time.monotonic()
        page.close()
        chromium.close_target(target)
        target = None
        assert wait_until(lambda: any(t > closed and d["vx"] == 0 for t, d in bare.teleop))
        with bare.lock:
            stop_t = next(t for t, d in bare.teleop if t > closed and d["vx"] == 0)
        assert stop_t - closed < timeout_s, "closing the page did not stop the robot at once"
        assert wait_until(lambda: abs(bare.pose()["vx"]) < 0.02, timeout_s=2.0)
    finally:
        if target is not None:
            page.close()
            chromium.close_target(target)


ACTIVITIES = {
    "activity1-coverage": (("--world", "box1", "--speed", "2"), "zencomp.state.frame.coverage"
                           " && zencomp.state.frame.coverage.elapsed > 40", "hud-panel"),
    "activity2-localiser": (("--world", "box1", "--behaviour", "waypoints", "--speed", "1"),
                            "zencomp.state.frame.features && zencomp.state.frame.t > 15",
                            "error-panel"),
    "activity3-doors": (("--world", "two_rooms", "--behaviour", "doors", "--speed", "2"),
                        "zencomp.state.image && zencomp.state.frame.markers &&"
                        " zencomp.state.frame.markers.boxes.length", "camera-panel"),
}


@pytest.mark.parametrize("name", sorted(ACTIVITIES))
def test_each_activity_shows_its_panels(chromium, tmp_path, name) -> None:
    args, ready, panel = ACTIVITIES[name]
    stack = Stack(tmp_path, *args)
    try:
        page, target = open_page(chromium, stack, ready)
        page.pump(0.3)
        out = Path(os.environ.get("ZENCOMP_SCREENSHOT_DIR", tmp_path))
        shot = page.screenshot(out / f"{name}.png")
        assert page.evaluate(f"!document.getElementById('{panel}').hidden")
        assert mask_of(shot, ROBOT_BGR).sum() > 50
        assert page.errors == []
        page.close()
        chromium.close_target(target)
    finally:
        stack.close()
