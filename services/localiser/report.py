"""Pictures and tables of localisation trials: trajectory maps, error plots, summaries."""

from __future__ import annotations

import cv2
import numpy as np

from shared.floor_plan import FloorPlan
from shared.results import encode_png
from shared.summary import Column, Curve, Summary, count, stat
from shared.world import World

PX_PER_M = 60
COLOURS = {"truth": (40, 150, 40), "estimate": (30, 30, 220), "odom": (150, 150, 150),
           "goal": (200, 90, 30)}  # BGR


def render_trajectories(world: World, track: list[tuple[float, ...]],
                        goals: list[tuple[float, float]], title: str) -> bytes:
    """PNG: walls and boxes, the true (green), estimated (red) and odometry (grey) paths."""
    plan = FloorPlan(world, PX_PER_M)
    for gx, gy in goals:
        cv2.drawMarker(plan.img, plan.px(gx, gy), COLOURS["goal"], cv2.MARKER_CROSS, 14, 2)
    for cols, colour in (((4, 5), "odom"), ((0, 1), "truth"), ((2, 3), "estimate")):
        if len(track) > 1:
            line = plan.polygon([(r[cols[0]], r[cols[1]]) for r in track])
            cv2.polylines(plan.img, [line], False, COLOURS[colour], 2, cv2.LINE_AA)
    plan.title(f"{title}  (green truth, red estimate, grey odometry)")
    return encode_png(plan.img)


def error_series(result: dict) -> np.ndarray | None:
    """A trial's (t, position error) rows."""
    return np.array(result["timeline"], float)[:, :2] if result.get("timeline") else None


def _column(path: str, label: str) -> Column:
    """Means over trials (the maximum for *.max), errors in centimetres."""
    how = "max" if path.endswith(".max") else "mean"
    return Column(path, label, stat(path, how, 100.0 if path in CENTIMETRES else 1.0), ".2f")


CENTIMETRES = {"converged_pos_err_m.mean", "converged_pos_err_m.p95", "converged_pos_err_m.max",
               "odom_err_m.max", "arrival_err_m.mean", "arrival_err_m.max"}
LOCALISE_SUMMARY = Summary(
    title="Localisation campaign",
    intro="Errors after convergence to < 5 cm, against ground truth at each scan; odometry "
          "error: dead reckoning from the true start.",
    group_by=("task", "world", "preset"),
    columns=(Column("trials", "trials", len),
             *(_column(path, label) for path, label in (
                 ("valid_rate", "valid rate"),
                 ("converged_50cm_s", "t < 0.5 m (s)"), ("converged_5cm_s", "t < 5 cm (s)"),
                 ("converged_pos_err_m.mean", "err mean (cm)"),
                 ("converged_pos_err_m.p95", "err p95 (cm)"),
                 ("converged_pos_err_m.max", "err max (cm)"),
                 ("converged_yaw_err_deg.mean", "yaw mean (°)"),
                 ("converged_yaw_err_deg.p95", "yaw p95 (°)"),
                 ("lost_events", "lost"), ("odom_err_m.max", "odometry err max (cm)"),
                 ("arrival_err_m.mean", "arrival err mean (cm)"),
                 ("arrival_err_m.max", "arrival err max (cm)"),
                 ("timing.solve_ms.p99", "solve p99 (ms)"))),
             Column("never_converged", "never < 5 cm",
                    count(lambda r: r.get("converged_5cm_s") is None))),
    curve=Curve("error_over_time.png",
                "position error over sim time (mean over trials, log scale)", error_series,
                ((0.001, "1 mm"), (0.01, "1 cm"), (0.05, "5 cm"), (0.5, "0.5 m"), (2.0, "2 m")),
                log_y=True),
)
