"""Campaign summaries: a Markdown and a CSV table per world and preset, and a plot.

The paper reported the best coverage of several runs per world (70 / 67 / 59 %),
so its figure sits beside our maximum as well as our mean.
"""

from __future__ import annotations

import statistics
from collections import defaultdict
from pathlib import Path

import cv2
import numpy as np

from services.coverage.render import write_png_atomic
from shared.results import write_bytes_atomic, write_csv_atomic

PAPER_BEST_TILES_PCT = {"simple": 70.0, "box1": 67.0, "box2": 59.0}
METRICS = ("tiles_pct", "swept_pct", "distance_m", "contacts")


def _stats(values: list[float]) -> dict[str, float]:
    return {"mean": statistics.fmean(values),
            "std": statistics.stdev(values) if len(values) > 1 else 0.0,
            "min": min(values), "max": max(values)}


def summarize(results: list[dict]) -> list[dict]:
    """One row per (world, preset), in first-seen order."""
    groups: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for r in results:
        groups[(r["world"], r["preset"])].append(r)
    rows = []
    for (world, preset), rs in groups.items():
        row = {"world": world, "preset": preset, "trials": len(rs),
               "best_tiles_pct": statistics.fmean(r["best_tiles_pct"] for r in rs),
               "paper_best_tiles_pct": PAPER_BEST_TILES_PCT.get(world)}
        for metric in METRICS:
            for k, v in _stats([float(r[metric]) for r in rs]).items():
                row[f"{metric}_{k}"] = v
        rows.append(row)
    return rows


def markdown_table(rows: list[dict]) -> str:
    head = ("| world | preset | trials | tiles_pct mean ± std | tiles_pct min - max | "
            "paper (best run) | best achievable tiles | swept_pct mean ± std | "
            "swept_pct min - max | distance m | contacts |")
    lines = [head, "|" + "---|" * 11]
    for r in rows:
        paper = "-" if r["paper_best_tiles_pct"] is None else f"{r['paper_best_tiles_pct']:.0f}"
        lines.append(
            f"| {r['world']} | {r['preset']} | {r['trials']} "
            f"| {r['tiles_pct_mean']:.1f} ± {r['tiles_pct_std']:.1f} "
            f"| {r['tiles_pct_min']:.1f} - {r['tiles_pct_max']:.1f} | {paper} "
            f"| {r['best_tiles_pct']:.1f} "
            f"| {r['swept_pct_mean']:.1f} ± {r['swept_pct_std']:.1f} "
            f"| {r['swept_pct_min']:.1f} - {r['swept_pct_max']:.1f} "
            f"| {r['distance_m_mean']:.0f} | {r['contacts_mean']:.1f} |")
    return "\n".join(lines) + "\n"


def write_summary(results: list[dict], out: Path) -> None:
    """summary.md, summary.csv and coverage_over_time.png in ``out``."""
    rows = summarize(results)
    text = ("# Coverage campaign\n\n"
            "tiles_pct: 0.5 m tiles visited by the robot centre, of all room tiles (the "
            "original's metric). swept_pct: floor swept by the footprint, of the reachable "
            "free floor. Paper: best run reported by the original paper.\n\n"
            + markdown_table(rows))
    write_bytes_atomic(out / "summary.md", text.encode())
    write_csv_atomic(out / "summary.csv", rows)
    write_png_atomic(out / "coverage_over_time.png", plot_over_time(results))


PALETTE = [(200, 90, 30), (40, 150, 40), (30, 30, 200), (150, 60, 150), (0, 150, 200),
           (120, 120, 0), (0, 90, 160), (90, 90, 90)]  # BGR


def plot_over_time(results: list[dict], metric_index: int = 1) -> np.ndarray:
    """tiles_pct over sim time per world and preset: mean line, min-max band."""
    w, h, left, bottom, top = 900, 520, 70, 50, 40
    img = np.full((h, w, 3), 255, np.uint8)
    groups: dict[str, list[np.ndarray]] = defaultdict(list)
    for r in results:
        groups[f"{r['world']} / {r['preset']}"].append(np.array(r["timeline"], float))
    t_max = max((float(tl[-1, 0]) for tls in groups.values() for tl in tls), default=1.0)

    def px(t: float, pct: float) -> tuple[int, int]:
        return (int(left + (w - left - 20) * t / max(t_max, 1e-9)),
                int(h - bottom - (h - bottom - top) * pct / 100.0))

    for pct in range(0, 101, 20):
        cv2.line(img, px(0, pct), px(t_max, pct), (225, 225, 225), 1)
        cv2.putText(img, f"{pct}%", (10, px(0, pct)[1] + 5), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                    (60, 60, 60), 1, cv2.LINE_AA)
    for t in np.linspace(0, t_max, 7):
        cv2.putText(img, f"{t:.0f} s", (px(t, 0)[0] - 15, h - bottom + 20),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.45, (60, 60, 60), 1, cv2.LINE_AA)
    cv2.putText(img, "tiles_pct over sim time (mean, band = min..max)", (left, 25),
                cv2.FONT_HERSHEY_SIMPLEX, 0.6, (20, 20, 20), 1, cv2.LINE_AA)
    for k, (name, tls) in enumerate(groups.items()):
        colour = PALETTE[k % len(PALETTE)]
        n = min(len(tl) for tl in tls)
        stack = np.stack([tl[:n] for tl in tls])
        times, values = stack[0, :, 0], stack[:, :, metric_index]
        lo, hi, mean = values.min(axis=0), values.max(axis=0), values.mean(axis=0)
        band = [px(t, v) for t, v in zip(times, hi, strict=True)] + \
               [px(t, v) for t, v in zip(times[::-1], lo[::-1], strict=True)]
        overlay = img.copy()
        cv2.fillPoly(overlay, [np.array(band, np.int32)], colour)
        img = cv2.addWeighted(overlay, 0.18, img, 0.82, 0)
        line = np.array([px(t, v) for t, v in zip(times, mean, strict=True)], np.int32)
        cv2.polylines(img, [line], False, colour, 2, cv2.LINE_AA)
        cv2.putText(img, f"{name} (n={len(tls)})", (w - 260, top + 20 + 20 * k),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.5, colour, 1, cv2.LINE_AA)
    return img
