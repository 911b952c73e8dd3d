"""Pictures and tables of door trials: the path on the map, a success table with intervals."""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path

import cv2
import numpy as np

from services.coverage.render import encode_png
from services.plan_image import FloorPlan
from shared.results import write_bytes_atomic, write_csv_atomic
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


def summarize(results: list[dict]) -> list[dict]:
    groups: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for r in results:
        groups[(r["world"], r["preset"])].append(r)
    rows = []
    for (world, preset), rs in groups.items():
        ok = [r for r in rs if r["success"]]
        lo, hi = wilson(len(ok), len(rs))
        legs = {}
        for a, b, name in ((None, "reached_B", "to_B_s"), ("reached_B", "back_in_A", "cross_s"),
                           ("back_in_A", "reached_A", "to_A_s")):
            values = [r["milestones_s"][b] - (r["milestones_s"][a] if a else 0.0) for r in ok]
            legs[name] = float(np.mean(values)) if values else math.nan
        clearances = [r["crossing_clearance_m"] for r in rs
                      if r["crossing_clearance_m"] is not None]
        rows.append({"world": world, "preset": preset, "trials": len(rs), "successes": len(ok),
                     "success_rate": len(ok) / len(rs), "ci95_low": lo, "ci95_high": hi, **legs,
                     "contacts": sum(r["contacts"] for r in rs),
                     "min_crossing_clearance_m": min(clearances) if clearances else math.nan,
                     "failures": "; ".join(sorted({r["failure"].split(" after")[0]
                                                   for r in rs if r["failure"]}))})
    return rows


def plot_times(results: list[dict]) -> np.ndarray:
    """Each successful trial's milestone times (sorted by the total), one line per preset."""
    w, h, left, bottom, top = 900, 420, 70, 50, 40
    img = np.full((h, w, 3), 255, np.uint8)
    groups: dict[str, list[dict]] = defaultdict(list)
    for r in results:
        if r["success"]:
            groups[f"{r['world']} {r['preset']}"].append(r["milestones_s"])
    t_max = max((ms["reached_A"] for g in groups.values() for ms in g), default=1.0)
    n_max = max((len(g) for g in groups.values()), default=1)

    def px(k: float, t: float) -> tuple[int, int]:
        return (int(left + (w - left - 20) * k / max(1, n_max - 1)),
                int(h - bottom - (h - bottom - top) * t / t_max))

    for t in np.linspace(0, t_max, 6):
        cv2.line(img, px(0, t), px(n_max - 1, t), (225, 225, 225), 1)
        cv2.putText(img, f"{t:.0f} s", (8, px(0, t)[1] + 5), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                    (60, 60, 60), 1, cv2.LINE_AA)
    cv2.putText(img, "milestone times per trial (sorted): reached B, back in A, reached A",
                (left, 25), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (20, 20, 20), 1, cv2.LINE_AA)
    palette = [(200, 90, 30), (30, 30, 200), (40, 150, 40), (150, 60, 150)]
    for g, (name, rows) in enumerate(groups.items()):
        rows = sorted(rows, key=lambda ms: ms["reached_A"])
        colour = palette[g % len(palette)]
        for milestone in ("reached_B", "back_in_A", "reached_A"):
            line = np.array([px(k, ms[milestone]) for k, ms in enumerate(rows)], np.int32)
            cv2.polylines(img, [line], False, colour, 2, cv2.LINE_AA)
        cv2.putText(img, name, (w - 250, top + 20 + 18 * g), cv2.FONT_HERSHEY_SIMPLEX, 0.5,
                    colour, 1, cv2.LINE_AA)
    return img


def write_door_summary(results: list[dict], out: Path) -> None:
    """summary.md, summary.csv and times.png in ``out``."""
    rows = summarize(results)
    lines = ["| world | preset | trials | success (95 % CI) | to B (s) | B -> A (s) "
             "| to A centre (s) | contacts | min clearance crossing (m) | failures |",
             "|" + "---|" * 10]
    for r in rows:
        lines.append(f"| {r['world']} | {r['preset']} | {r['trials']} | {r['successes']} "
                     f"({100 * r['ci95_low']:.0f}-{100 * r['ci95_high']:.0f} %) "
                     f"| {r['to_B_s']:.1f} | {r['cross_s']:.1f} | {r['to_A_s']:.1f} "
                     f"| {r['contacts']} | {r['min_crossing_clearance_m']:.3f} "
                     f"| {r['failures'] or '-'} |")
    text = "# Door campaign\n\n" + "\n".join(lines) + "\n"
    write_bytes_atomic(out / "summary.md", text.encode())
    write_csv_atomic(out / "summary.csv", rows)
    write_bytes_atomic(out / "times.png", encode_png(plot_times(results)))
