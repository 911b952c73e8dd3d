"""The scoreboard: every controller of a campaign ranked per world on the task's score.

All entrants face the same seeds (the same starts). Per world and entrant: trials,
failed trials, the mean and spread of the task's score and a 95 % interval of the
mean (Student's t); entrants are ranked by mean, failed trials counting against
them only through the count shown. One plot per campaign compares them.
"""

from __future__ import annotations

import logging
import math
from collections import defaultdict
from pathlib import Path

import cv2
import numpy as np

from services.core.registry import TASKS
from services.trials.spec import CampaignSpec, controller_label
from shared.results import write_bytes_atomic, write_csv_atomic
from shared.summary import PALETTE, value_at

log = logging.getLogger("zencomp.campaign")


def entrant(result: dict) -> str:
    return controller_label(result["task"], result["preset"], result.get("controller", ""))


def interval95(values: list[float]) -> tuple[float, float]:
    """The 95 % t-interval of the mean (none, NaN, with fewer than two values)."""
    mean = float(np.mean(values))
    if len(values) < 2:
        return math.nan, math.nan
    from scipy.special import stdtrit  # Student's t quantile; imported here, as only the
    # summaries need it and campaign workers, which import this module, should start fast
    half = stdtrit(len(values) - 1, 0.975) * np.std(values, ddof=1) / math.sqrt(len(values))
    return mean - half, mean + half


def rank(results: list[dict], task_name: str) -> list[dict]:
    """One row per world and entrant, best first within each world."""
    field, higher = TASKS.get(task_name).score
    groups: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for r in results:
        groups[(r["world"], entrant(r))].append(r)
    rows = []
    for (world, who), rs in groups.items():
        values = [v for r in rs if not r.get("failed") and (v := value_at(r, field)) is not None]
        low, high = interval95(values) if values else (math.nan, math.nan)
        rows.append({"world": world, "controller": who, "trials": len(rs),
                     "failed": sum(bool(r.get("failed")) for r in rs), "score": field,
                     "mean": float(np.mean(values)) if values else math.nan,
                     "std": float(np.std(values, ddof=1)) if len(values) > 1 else math.nan,
                     "ci95_low": low, "ci95_high": high})
    rows.sort(key=lambda r: (r["world"], math.isnan(r["mean"]),
                             -r["mean"] if higher else r["mean"]))
    place: dict[str, int] = defaultdict(int)
    for r in rows:
        place[r["world"]] += 1
        r["rank"] = place[r["world"]]
    return rows


def _or_dash(value: float, fmt: str) -> str:
    """A figure, or ``-`` where there is none (one trial has no spread)."""
    return format(value, fmt) if math.isfinite(value) else "-"


def markdown(rows: list[dict], task_name: str) -> str:
    field, higher = TASKS.get(task_name).score
    lines = [f"# Scoreboard: {task_name}", "",
             f"Score: `{field}` ({'higher' if higher else 'lower'} is better); mean, standard "
             "deviation and 95 % t-interval of the mean over the trials that did not fail. "
             "Every controller faced the same seeds.", "",
             "| world | rank | controller | trials | failed | mean | std | 95 % interval |",
             "|---|---|---|---|---|---|---|---|"]
    lines += [f"| {r['world']} | {r['rank']} | {r['controller']} | {r['trials']} | {r['failed']} "
              f"| {r['mean']:.4g} | {_or_dash(r['std'], '.3g')} | "
              + (f"{r['ci95_low']:.4g} .. {r['ci95_high']:.4g}"
                 if math.isfinite(r["ci95_low"]) else "-") + " |"
              for r in rows]
    return "\n".join(lines) + "\n"


def plot(rows: list[dict], task_name: str) -> np.ndarray:
    """Per world, one bar per controller (mean) with its 95 % interval as a whisker."""
    worlds = sorted({r["world"] for r in rows})
    who = sorted({r["controller"] for r in rows})
    finite = [v for r in rows for v in (r["ci95_high"], r["mean"]) if math.isfinite(v)]
    top = max(finite, default=1.0) * 1.1 or 1.0
    w, h, left, bottom = 160 + 150 * len(worlds) * max(1, len(who)) // 2, 460, 70, 110
    w = max(w, 600)
    img = np.full((h, w, 3), 255, np.uint8)
    font = cv2.FONT_HERSHEY_SIMPLEX
    cv2.putText(img, f"{task_name}: {rows[0]['score'] if rows else ''} (mean, 95 % interval)",
                (left, 25), font, 0.6, (20, 20, 20), 1, cv2.LINE_AA)
    y = lambda v: int(h - bottom - (h - bottom - 50) * v / top)  # noqa: E731
    for k in range(6):
        v = top * k / 5
        cv2.line(img, (left, y(v)), (w - 10, y(v)), (225, 225, 225), 1)
        cv2.putText(img, f"{v:.3g}", (5, y(v) + 5), font, 0.4, (60, 60, 60), 1, cv2.LINE_AA)
    slot = (w - left - 20) / max(1, len(worlds))
    bar = slot / (len(who) + 1)
    by = {(r["world"], r["controller"]): r for r in rows}
    for i, world in enumerate(worlds):
        x0 = left + i * slot
        cv2.putText(img, world, (int(x0 + bar / 2), h - bottom + 20), font, 0.5, (20, 20, 20),
                    1, cv2.LINE_AA)
        for j, name in enumerate(who):
            r = by.get((world, name))
            if r is None or not math.isfinite(r["mean"]):
                continue
            colour = PALETTE[j % len(PALETTE)]
            xa, xb = int(x0 + bar * (j + 0.5)), int(x0 + bar * (j + 1.3))
            cv2.rectangle(img, (xa, y(r["mean"])), (xb, y(0)), colour, -1)
            mid = (xa + xb) // 2
            if math.isfinite(r["ci95_low"]):  # one trial: no interval to draw
                cv2.line(img, (mid, y(r["ci95_low"])), (mid, y(r["ci95_high"])), (0, 0, 0), 2)
    for j, name in enumerate(who):
        yy = h - bottom + 45 + 18 * (j % 3)
        xx = left + 260 * (j // 3)
        cv2.rectangle(img, (xx, yy - 10), (xx + 14, yy + 2), PALETTE[j % len(PALETTE)], -1)
        cv2.putText(img, name, (xx + 20, yy), font, 0.45, (20, 20, 20), 1, cv2.LINE_AA)
    return img


def write_scoreboard(results: list[dict], task_name: str, out: Path) -> list[dict]:
    """scoreboard.md, scoreboard.csv and scoreboard.png in ``out``; returns the rows."""
    rows = rank(results, task_name)
    write_bytes_atomic(out / "scoreboard.md", markdown(rows, task_name).encode())
    write_csv_atomic(out / "scoreboard.csv", rows)
    write_bytes_atomic(out / "scoreboard.png", cv2.imencode(".png", plot(rows, task_name))[1]
                       .tobytes())
    return rows


def write_summaries(results: list[dict], spec: CampaignSpec, out: Path) -> None:
    """The task's own tables and plots (trials that did not fail), and the scoreboard.

    The task summaries group by ``preset``; with several controllers, each
    controller is an entrant and takes that column.
    """
    done = [r for r in results if not r.get("failed")]
    if spec.controllers:
        done = [{**r, "preset": entrant(r)} for r in done]
    if done and (summary := TASKS.get(spec.task).summary) is not None:
        summary.write(done, out)
    write_scoreboard(results, spec.task, out)
    for r in results:
        if r.get("failed"):
            log.warning("%s failed: %s", r["trial_id"], r["error"])
