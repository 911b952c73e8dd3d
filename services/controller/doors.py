"""The door-crossing state machine (the original Activity 3), on LiDAR, camera and odometry.

IDLE -> GOTO_ROOM_CENTER -> TURN -> GOTO_DOOR -> ORIENT_TO_DOOR -> CROSS_DOOR -> (next room)
GOTO_ROOM_CENTER. The room centre comes from the walls, the door from range jumps,
the patch (red in the first room, green in the second) from the camera. Aligning the
heading with the door's outward normal uses odometry's heading, where the original
used its localiser's pose. REP-103: the original's clockwise-positive ``rot`` is ``-wz``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from services.perception.door_detector import Door, DoorConfig, detect_doors, drop_seen_through
from services.perception.lines import LineConfig, extract_lines
from services.perception.patches import PatchConfig, PatchResult, detect_patch
from services.perception.room_centre import room_centre
from shared import messages as m
from shared.config import ConfigError, check_numbers
from shared.geometry import wrap_angle
from shared.images import decode_image
from shared.lidar_filters import preprocess
from shared.robot import Twist
from shared.roles.controller import ControllerKind
from shared.roles.plugin import Command, Observation, built_in
from shared.world import World

COLOURS = ("red", "green")  # the patch of room 0 and of room 1


@dataclass(frozen=True)
class DoorParams:
    """Every constant of the state machine; ``law`` picks the motion law."""

    centre_tol_m: float = 0.1
    turn_radps: float = 0.2
    search_radps: float = 0.2
    approach_m: float = 1.0
    orient_radps: float = 0.2
    orient_tol_rad: float = 0.2
    cross_mps: float = 0.4
    cross_s: float = 5.0
    law: str = "paper"            # paper: 0.8 e, exp(-e^2 / (pi/4)) min(1, d / 0.5); final: 0.5 e,
    v_max_mps: float = 1.0        # exp(-e^2 / (pi/6)), no distance term
    lines: LineConfig = field(default_factory=lambda: LineConfig(min_points=30))
    doors: DoorConfig = field(default_factory=DoorConfig)
    patch: PatchConfig = field(default_factory=PatchConfig)

    def __post_init__(self) -> None:
        check_numbers(self)
        if self.law not in ("paper", "final"):
            raise ConfigError("DoorParams.law must be paper or final")


PAPER = DoorParams()
FINAL = replace(PAPER, turn_radps=0.4, orient_tol_rad=0.1, law="final")
PRESETS = {"paper": PAPER, "final": FINAL}


def motion_law(target: np.ndarray, p: DoorParams) -> Twist:
    """Forward speed falling off with the bearing error, turn proportional to it."""
    e = math.atan2(target[1], target[0])
    if p.law == "final":
        return Twist(p.v_max_mps * math.exp(-e * e / (math.pi / 6)), 0.0, 0.5 * e)
    d = float(np.hypot(*target))
    return Twist(p.v_max_mps * math.exp(-e * e / (math.pi / 4)) * min(1.0, d / 0.5), 0.0, 0.8 * e)


class DoorCrosser:
    """The state machine; ``room`` is 0 in the start room, 1 after one crossing, ..."""

    needs = ("lidar", "camera", "odom")

    def __init__(self, params: DoorParams, rng: np.random.Generator, world: World) -> None:
        self.p, self.rng = params, rng
        self.state, self.room = "IDLE", 0
        self.heading_goal: float | None = None
        self.cross_t0 = self.turn_t0 = 0.0
        self.bad_images = 0  # images whose data did not decode

    def _say(self, t: float, cmd: Twist, seen: dict) -> Command:
        return Command(cmd.vx, cmd.vy, cmd.wz, state=f"{self.state} {self.room}",
                       markers=markers(t, **seen))

    def wants(self, source: str) -> bool:
        """Camera images matter only while turning toward the patch (so a trial renders less)."""
        return source != "camera" or self.state == "TURN"

    def _see(self, obs: Observation, need_centre: bool):
        """Doors, and the room centre from the walls (without what the door lets through)."""
        p = self.p
        pts = preprocess(np.asarray(obs.raw_points, float), metric="planar")
        doors = detect_doors(pts, p.doors)
        door = doors[0] if doors else None
        if not need_centre:
            return door, None
        walls = drop_seen_through(pts, door) if door is not None else pts
        return door, room_centre(extract_lines(walls, p.lines, self.rng))

    def _patch(self, image: m.Message | None):
        """This room's patch in an image taken since the turn began (None: no such image)."""
        if image is None or image.t <= self.turn_t0:
            return None
        try:
            pixels = decode_image(image)
        except m.MessageError:
            self.bad_images += 1
            return None
        return detect_patch(pixels, COLOURS[self.room % 2], self.p.patch)

    def step(self, obs: Observation) -> Command:
        p, t = self.p, obs.t
        door = centre = target = patch = None
        if self.state in ("IDLE", "GOTO_ROOM_CENTER"):
            door, centre = self._see(obs, need_centre=True)
        elif self.state == "GOTO_DOOR":
            door, _ = self._see(obs, need_centre=False)
        odom = obs.odom
        heading = odom.yaw if odom is not None else 0.0
        cmd = Twist()
        if self.state == "IDLE" and centre is not None:
            self.state = "GOTO_ROOM_CENTER"
        elif self.state == "GOTO_ROOM_CENTER" and centre is not None:
            if np.hypot(*centre) < p.centre_tol_m:
                self.state, self.turn_t0 = "TURN", t
            else:
                target, cmd = centre, motion_law(centre, p)
        elif self.state == "TURN":
            patch = self._patch(obs.camera)
            if patch is not None and patch.found and patch.centred:
                self.state = "GOTO_DOOR"
            else:  # toward the patch's side; without a patch, clockwise (the original's +1)
                direction = patch.direction if patch is not None else 1
                cmd = Twist(0.0, 0.0, -p.turn_radps * direction)
        elif self.state == "GOTO_DOOR":
            if door is None:
                cmd = Twist(0.0, 0.0, -p.search_radps)
            else:
                target = door.center_before(np.zeros(2), p.approach_m)
                if np.hypot(*target) >= p.centre_tol_m:
                    cmd = motion_law(target, p)
                else:  # face through the door: its normal pointing away from the room
                    _, centre = self._see(obs, need_centre=True)
                    inward = centre if centre is not None else -door.centre
                    out = -door.normal_toward(inward)
                    self.heading_goal = wrap_angle(heading + math.atan2(out[1], out[0]))
                    self.state = "ORIENT_TO_DOOR"
        elif self.state == "ORIENT_TO_DOOR":
            err = wrap_angle(self.heading_goal - heading)
            if abs(err) < p.orient_tol_rad:
                self.state, self.cross_t0 = "CROSS_DOOR", t
            else:
                cmd = Twist(0.0, 0.0, math.copysign(p.orient_radps, err))
        elif self.state == "CROSS_DOOR":
            if t - self.cross_t0 < p.cross_s - 1e-9:
                cmd = Twist(p.cross_mps, 0.0, 0.0)
            else:
                self.state, self.room, self.heading_goal = "GOTO_ROOM_CENTER", self.room + 1, None
        return self._say(t, cmd, {"door": door, "centre": centre, "target": target,
                                  "patch": patch})


def markers(t: float, door: Door | None, centre: np.ndarray | None,
            target: np.ndarray | None, patch: PatchResult | None) -> m.ControllerMarkers:
    """The door, room centre, target and patch box of one step, for viewers."""
    named = [(n, p) for n, p in (("centre", centre), ("target", target)) if p is not None]
    points = np.array([[*p[:2], 0.0] for _, p in named]).reshape(-1, 3)
    segment = (np.array([[*door.p1[:2], 0.0], [*door.p2[:2], 0.0]]) if door is not None
               else np.zeros((0, 3)))
    boxes = np.zeros((0, 3))
    if patch is not None and patch.found:
        x, y, w, h = patch.box
        boxes = np.array([[x, y, 0.0], [x + w, y + h, 0.0]])
    return m.ControllerMarkers(t=t, points=points, labels=",".join(n for n, _ in named),
                               segments=segment, image_boxes=boxes)


DOORS = ControllerKind("doors", PRESETS, built_in(DoorCrosser), default_preset="final",
                       summary="the original door-crossing state machine (Activity 3)")
