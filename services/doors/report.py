"""Pictures and tables of door trials: the path on the map, a success table with intervals."""

from __future__ import annotations

import math

import cv2
import numpy as np

from shared.floor_plan import FloorPlan
from shared.results import encode_png
from shared.summary import Column, Curve, Reducer, Summary, count, stat
from shared.world import World

PX_PER_M = 60


def render_door_trial(world: World, path: list[tuple[float, float]], title: str) -> bytes:
    """PNG: walls, boxes, the door, the patches and the robot's path."""
    plan = FloorPlan(world, PX_PER_M)
    for door in world.doors:
        d = np.array([math.cos(door.yaw_rad), math.sin(door.yaw_rad)]) * door.width_m / 2
        c = np.array(door.center)
        cv2.line(plan.img, plan.px(*(c - d)), plan.px(*(c + d)), (0, 160, 255), 3)
    for patch in world.patches:
        colour = tuple(int(255 * v) for v in patch.rgb[::-1])
        cv2.circle(plan.img, plan.px(patch.center[0], patch.center[1]), 8, colour, -1)
    if len(path) > 1:
        cv2.polylines(plan.img, [plan.polygon(path)], False, (160, 60, 0), 2, cv2.LINE_AA)
        cv2.circle(plan.img, plan.px(*path[0]), 6, (0, 160, 0), -1)
    plan.title(title)
    return encode_png(plan.img)


def wilson(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a success rate."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


LEGS = ((None, "reached_B", "to_B_s", "to B (s)"),
        ("reached_B", "back_in_A", "cross_s", "B -> A (s)"),
        ("back_in_A", "reached_A", "to_A_s", "to A centre (s)"))
MILESTONES = ("reached_B", "back_in_A", "reached_A")


def leg_mean(start: str | None, end: str) -> Reducer:
    """Mean time of one leg over the successful trials."""
    def column(results: list[dict]) -> float:
        times = [r["milestones_s"][end] - (r["milestones_s"][start] if start else 0.0)
                 for r in results if r["success"]]
        return float(np.mean(times)) if times else math.nan
    return column


def interval(end: int) -> Reducer:
    return lambda results: wilson(sum(bool(r["success"]) for r in results), len(results))[end]


def failures(results: list[dict]) -> str:
    return "; ".join(sorted({r["failure"].split(" after")[0] for r in results if r["failure"]}))


def milestones_over_time(result: dict) -> np.ndarray:
    """Milestones passed (0 to 3) at each sim second of the trial."""
    times = sorted(t for k in MILESTONES
                   if (t := (result.get("milestones_s") or {}).get(k)) is not None)
    end = max(result.get("sim_duration_s") or 0.0, times[-1] if times else 0.0)
    grid = np.arange(0.0, end + 1.0, 1.0)
    return np.column_stack([grid, np.searchsorted(times, grid, side="right")]).astype(float)


DOOR_SUMMARY = Summary(
    title="Door campaign",
    intro="Success: B reached, back in A and at A's centre within the time limit, no contact. "
          "Legs: mean times over the successful trials; 95 % Wilson intervals.",
    group_by=("world", "preset"),
    columns=(Column("trials", "trials", len),
             Column("successes", "successes", count(lambda r: bool(r["success"]))),
             Column("ci95_low", "success 95 % low", interval(0), ".2f"),
             Column("ci95_high", "success 95 % high", interval(1), ".2f"),
             *(Column(name, label, leg_mean(a, b)) for a, b, name, label in LEGS),
             Column("contacts", "contacts", stat("contacts", "sum"), ".0f"),
             Column("min_crossing_clearance_m", "min clearance crossing (m)",
                    stat("crossing_clearance_m", "min"), ".3f"),
             Column("failures", "failures", failures)),
    curve=Curve("milestones_over_time.png",
                "milestones passed over sim time (mean over trials: B, back in A, A)",
                milestones_over_time, ((0.0, "0"), (1.0, "B"), (2.0, "in A"), (3.0, "A"))),
)
