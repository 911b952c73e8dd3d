"""Campaign summaries for every task: one engine, per-task columns.

A task describes its summary as data (:class:`Summary`): how trials are grouped, which
columns reduce each group and which curve is plotted over sim time. The engine groups
the results, reduces the columns and writes ``summary.md``, ``summary.csv`` and the
plot, each atomically.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from shared.results import write_bytes_atomic, write_csv_atomic, write_png_atomic

Cell = float | int | str | None
Reducer = Callable[[list[dict]], Cell]


def value_at(result: dict, path: str) -> float | None:
    """The dotted ``path`` of a result as a number (True counts 1); None if absent."""
    value: object = result
    for part in path.split("."):
        if not isinstance(value, dict) or part not in value:
            return None
        value = value[part]
    return float(value) if isinstance(value, int | float) else None


REDUCTIONS: dict[str, Callable[[np.ndarray], float]] = {
    "mean": np.mean, "min": np.min, "max": np.max, "sum": np.sum,
    "std": lambda v: float(np.std(v, ddof=1)) if len(v) > 1 else 0.0,
}


def stat(path: str, how: str = "mean", scale: float = 1.0) -> Reducer:
    """A reducer: ``how`` (mean, std, min, max, sum) of ``path`` over the trials that
    have it, times ``scale``; NaN when none has it."""
    reduce = REDUCTIONS[how]

    def column(results: list[dict]) -> float:
        values = np.array([v for r in results if (v := value_at(r, path)) is not None])
        return float(reduce(values)) * scale if len(values) else math.nan
    return column


def count(test: Callable[[dict], bool]) -> Reducer:
    """A reducer: how many trials pass ``test``."""
    return lambda results: sum(1 for r in results if test(r))


@dataclass(frozen=True)
class Column:
    """One column: its CSV name, its table label, how a group reduces to it, its format."""

    name: str
    label: str
    reduce: Reducer
    fmt: str = ".1f"

    def show(self, value: Cell) -> str:
        if value is None or (isinstance(value, float) and math.isnan(value)):
            return "-"
        return format(value, self.fmt) if isinstance(value, float) else str(value) or "-"


@dataclass(frozen=True)
class Curve:
    """A figure over sim time: the mean over each group's trials (and their range), each
    trial sampled at the same times; one that ended early holds its last value."""

    file: str                                        # e.g. coverage_over_time.png
    title: str
    series: Callable[[dict], np.ndarray | None]      # a trial's (t, value) rows
    ticks: tuple[tuple[float, str], ...]             # y values and their labels
    log_y: bool = False
    band: bool = False                               # shade min..max over the trials


PALETTE = [(200, 90, 30), (40, 150, 40), (30, 30, 200), (150, 60, 150), (0, 150, 200),
           (120, 120, 0), (0, 90, 160), (90, 90, 90)]  # BGR; the campaign plots' colours


def plot(curve: Curve, groups: dict[str, list[np.ndarray]]) -> np.ndarray:
    """The curve of every group on one white canvas."""
    import cv2  # only summaries draw; campaign bookkeeping never loads OpenCV
    w, h, left, bottom, top = 900, 520, 70, 50, 40
    img = np.full((h, w, 3), 255, np.uint8)
    t_max = max((float(s[-1, 0]) for ss in groups.values() for s in ss), default=1.0)
    y_lo, y_hi = curve.ticks[0][0], curve.ticks[-1][0]
    scale = math.log10 if curve.log_y else (lambda v: v)

    def px(t: float, y: float) -> tuple[int, int]:
        y = min(max(y, y_lo), y_hi)
        frac = (scale(y) - scale(y_lo)) / (scale(y_hi) - scale(y_lo))
        return (int(left + (w - left - 20) * t / max(t_max, 1e-9)),
                int(h - bottom - (h - bottom - top) * frac))

    text = cv2.FONT_HERSHEY_SIMPLEX
    for y, label in curve.ticks:
        cv2.line(img, px(0, y), px(t_max, y), (225, 225, 225), 1)
        cv2.putText(img, label, (8, px(0, y)[1] + 5), text, 0.45, (60, 60, 60), 1, cv2.LINE_AA)
    for t in np.linspace(0, t_max, 7):
        cv2.putText(img, f"{t:.0f} s", (px(t, y_lo)[0] - 15, h - bottom + 20), text, 0.45,
                    (60, 60, 60), 1, cv2.LINE_AA)
    cv2.putText(img, curve.title, (left, 25), text, 0.6, (20, 20, 20), 1, cv2.LINE_AA)
    for k, (name, series) in enumerate(groups.items()):
        colour = PALETTE[k % len(PALETTE)]
        longest = max(series, key=len)  # a trial that ended early holds its last value
        times = longest[:, 0]
        values = np.stack([np.concatenate([s[:, 1], np.full(len(longest) - len(s), s[-1, 1])])
                           for s in series])
        if curve.band:
            lo, hi = values.min(axis=0), values.max(axis=0)
            band = [px(t, v) for t, v in zip(times, hi, strict=True)] + \
                   [px(t, v) for t, v in zip(times[::-1], lo[::-1], strict=True)]
            overlay = img.copy()
            cv2.fillPoly(overlay, [np.array(band, np.int32)], colour)
            img = cv2.addWeighted(overlay, 0.18, img, 0.82, 0)
        line = np.array([px(t, v) for t, v in zip(times, values.mean(axis=0), strict=True)],
                        np.int32)
        cv2.polylines(img, [line], False, colour, 2, cv2.LINE_AA)
        cv2.putText(img, f"{name} (n={len(series)})", (w - 330, top + 20 + 18 * k), text, 0.45,
                    colour, 1, cv2.LINE_AA)
    return img


@dataclass(frozen=True)
class Summary:
    """What a task's campaign summary shows."""

    title: str
    intro: str
    group_by: tuple[str, ...]
    columns: tuple[Column, ...]
    curve: Curve | None = None

    def groups(self, results: list[dict]) -> dict[tuple, list[dict]]:
        """Trials by the ``group_by`` fields, in first-seen order."""
        out: dict[tuple, list[dict]] = defaultdict(list)
        for r in results:
            out[tuple(r[k] for k in self.group_by)].append(r)
        return out

    def rows(self, results: list[dict]) -> list[dict]:
        return [{**dict(zip(self.group_by, key, strict=True)),
                 **{c.name: c.reduce(rs) for c in self.columns}}
                for key, rs in self.groups(results).items()]

    def markdown(self, rows: list[dict]) -> str:
        head = [*self.group_by, *(c.label for c in self.columns)]
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for row in rows:
            cells = [str(row[k]) for k in self.group_by]
            cells += [c.show(row[c.name]) for c in self.columns]
            lines.append("| " + " | ".join(cells) + " |")
        return "\n".join(lines) + "\n"

    def write(self, results: list[dict], out: Path) -> None:
        """summary.md, summary.csv and the curve's picture in ``out``."""
        rows = self.rows(results)
        text = f"# {self.title}\n\n{self.intro}\n\n" + self.markdown(rows)
        write_bytes_atomic(out / "summary.md", text.encode())
        write_csv_atomic(out / "summary.csv", rows)
        if self.curve is not None:
            groups: dict[str, list[np.ndarray]] = defaultdict(list)
            for key, rs in self.groups(results).items():
                for r in rs:
                    if (s := self.curve.series(r)) is not None and len(s):
                        groups[" / ".join(map(str, key))].append(s)
            write_png_atomic(out / self.curve.file, plot(self.curve, groups))
