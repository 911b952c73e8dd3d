"""Pictures and tables of localisation trials: trajectory maps, error plots, summaries."""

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


COLUMNS = [
    ("trials", "trials"), ("valid_rate", "valid rate"),
    ("converged_50cm_s", "t < 0.5 m (s)"), ("converged_5cm_s", "t < 5 cm (s)"),
    ("converged_pos_err_m.mean", "err mean (cm)"), ("converged_pos_err_m.p95", "err p95 (cm)"),
    ("converged_pos_err_m.max", "err max (cm)"),
    ("converged_yaw_err_deg.mean", "yaw mean (°)"),
    ("converged_yaw_err_deg.p95", "yaw p95 (°)"),
    ("lost_events", "lost"), ("odom_err_m.max", "odometry err max (cm)"),
    ("arrival_err_m.mean", "arrival err mean (cm)"),
    ("arrival_err_m.max", "arrival err max (cm)"),
    ("timing.solve_ms.p99", "solve p99 (ms)"),
]
CENTIMETRES = {"converged_pos_err_m.mean", "converged_pos_err_m.p95", "converged_pos_err_m.max",
               "odom_err_m.max", "arrival_err_m.mean", "arrival_err_m.max"}


def _get(result: dict, path: str) -> float:
    value: object = result
    for part in path.split("."):
        value = value.get(part) if isinstance(value, dict) else None
    return math.nan if value is None else float(value)


def summarize(results: list[dict]) -> list[dict]:
    """One row per (task, world, preset): means over trials (max for *.max columns)."""
    groups: dict[tuple[str, str, str], list[dict]] = defaultdict(list)
    for r in results:
        groups[(r["task"], r["world"], r["preset"])].append(r)
    rows = []
    for (task, world, preset), rs in groups.items():
        row: dict = {"task": task, "world": world, "preset": preset, "trials": len(rs)}
        for path, _ in COLUMNS[1:]:
            values = np.array([_get(r, path) for r in rs])
            ok = values[np.isfinite(values)]
            if not len(ok):
                row[path] = math.nan
                continue
            agg = ok.max() if path.endswith(".max") else ok.mean()
            row[path] = float(agg) * (100 if path in CENTIMETRES else 1)
        row["never_converged"] = sum(r.get("converged_5cm_s") is None for r in rs)
        rows.append(row)
    return rows


def markdown_table(rows: list[dict]) -> str:
    head = ["task", "world", "preset"] + [label for _, label in COLUMNS] + ["never < 5 cm"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [r["task"], r["world"], r["preset"], str(r["trials"])]
        cells += ["-" if r[p] != r[p] else f"{r[p]:.2f}" for p, _ in COLUMNS[1:]]
        lines.append("| " + " | ".join(cells + [str(r["never_converged"])]) + " |")
    return "\n".join(lines) + "\n"


def plot_errors(results: list[dict]) -> np.ndarray:
    """Mean position error over sim time per (task, world, preset), log scale 1 mm..2 m."""
    w, h, left, bottom, top = 900, 520, 70, 50, 40
    img = np.full((h, w, 3), 255, np.uint8)
    groups: dict[str, list[np.ndarray]] = defaultdict(list)
    for r in results:
        if r.get("timeline"):
            groups[f"{r['task']} {r['world']} {r['preset']}"].append(np.array(r["timeline"]))
    t_max = max((float(tl[-1, 0]) for tls in groups.values() for tl in tls), default=1.0)

    def px(t: float, err: float) -> tuple[int, int]:
        frac = (math.log10(max(err, 1e-3)) + 3) / (math.log10(2.0) + 3)
        return (int(left + (w - left - 20) * t / max(t_max, 1e-9)),
                int(h - bottom - (h - bottom - top) * min(1.0, frac)))

    for err, label in ((0.001, "1 mm"), (0.01, "1 cm"), (0.05, "5 cm"), (0.5, "0.5 m")):
        cv2.line(img, px(0, err), px(t_max, err), (225, 225, 225), 1)
        cv2.putText(img, label, (8, px(0, err)[1] + 5), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                    (60, 60, 60), 1, cv2.LINE_AA)
    for t in np.linspace(0, t_max, 7):
        cv2.putText(img, f"{t:.0f} s", (px(t, 1e-3)[0] - 15, h - bottom + 20),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.45, (60, 60, 60), 1, cv2.LINE_AA)
    cv2.putText(img, "position error over sim time (mean over trials, log scale)", (left, 25),
                cv2.FONT_HERSHEY_SIMPLEX, 0.6, (20, 20, 20), 1, cv2.LINE_AA)
    palette = [(200, 90, 30), (40, 150, 40), (30, 30, 200), (150, 60, 150), (0, 150, 200),
               (120, 120, 0), (0, 90, 160), (90, 90, 90)]
    for k, (name, tls) in enumerate(groups.items()):
        n = min(len(tl) for tl in tls)
        stack = np.stack([tl[:n] for tl in tls])
        line = np.array([px(t, e) for t, e in zip(stack[0, :, 0], stack[:, :, 1].mean(axis=0),
                                                  strict=True)], np.int32)
        colour = palette[k % len(palette)]
        cv2.polylines(img, [line], False, colour, 2, cv2.LINE_AA)
        cv2.putText(img, name, (w - 330, top + 20 + 18 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                    colour, 1, cv2.LINE_AA)
    return img


def write_localise_summary(results: list[dict], out: Path) -> None:
    """summary.md, summary.csv and error_over_time.png in ``out``."""
    rows = summarize(results)
    text = ("# Localisation campaign\n\nErrors after convergence to < 5 cm, against ground "
            "truth at each scan; odometry error: dead reckoning from the true start.\n\n"
            + markdown_table(rows))
    write_bytes_atomic(out / "summary.md", text.encode())
    write_csv_atomic(out / "summary.csv", rows)
    write_bytes_atomic(out / "error_over_time.png", encode_png(plot_errors(results)))
