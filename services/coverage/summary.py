"""The coverage campaign's summary: tiles and swept floor per world and preset.

The paper reported the best coverage of several runs per world (70 / 67 / 59 %),
so its figure sits beside our maximum as well as our mean.
"""

from __future__ import annotations

import numpy as np

from shared.summary import Column, Curve, Summary, stat

PAPER_BEST_TILES_PCT = {"simple": 70.0, "box1": 67.0, "box2": 59.0}


def paper_best(results: list[dict]) -> float | None:
    return PAPER_BEST_TILES_PCT.get(results[0]["world"])


def spread(metric: str, fmt: str = ".1f") -> tuple[Column, ...]:
    """Mean, standard deviation, minimum and maximum of one metric."""
    return tuple(Column(f"{metric}_{how}", f"{metric} {how}", stat(metric, how), fmt)
                 for how in ("mean", "std", "min", "max"))


def time_to(swept_pct: float) -> Column:
    """Mean sim time at which the trials that got there first swept ``swept_pct``."""
    def reduce(results: list[dict]) -> float | None:
        times = [next((t for t, _, swept in r.get("timeline", ()) if swept >= swept_pct), None)
                 for r in results]
        reached = [t for t in times if t is not None]
        return float(np.mean(reached)) if reached else None
    return Column(f"t{swept_pct:g}_s", f"s to {swept_pct:g} % swept", reduce, ".0f")


def tiles_over_time(result: dict) -> np.ndarray | None:
    """A trial's (t, tiles_pct) rows."""
    return np.array(result["timeline"], float)[:, :2] if result.get("timeline") else None


COVERAGE_SUMMARY = Summary(
    title="Coverage campaign",
    intro="tiles_pct: 0.5 m tiles visited by the robot centre, of all room tiles (the "
          "original's metric). swept_pct: floor swept by the footprint, of the reachable "
          "free floor. Paper: best run reported by the original paper. s to 90 / 95 % swept: "
          "mean over the trials that got there. Swept twice: share of the swept floor "
          "swept in two or more passes. Lost s: time the controller stood lost. Limit %: "
          "the most a body this wide at the base's top speed sweeps in the time. Transfer "
          "%, stalls, longest s without progress: what the controller reports (plan).",
    group_by=("world", "preset"),
    columns=(Column("trials", "trials", len),
             *spread("tiles_pct"),
             Column("paper_best_tiles_pct", "paper (best run)", paper_best, ".0f"),
             Column("best_tiles_pct", "best achievable tiles", stat("best_tiles_pct")),
             *spread("swept_pct"),
             time_to(90.0), time_to(95.0),
             Column("overlap_pct_mean", "swept twice %", stat("overlap_pct")),
             Column("distance_m_mean", "distance m", stat("distance_m"), ".0f"),
             Column("lost_s_mean", "lost s", stat("lost_s")),
             Column("limit_pct_mean", "limit %", stat("limit_pct")),
             Column("transfer_pct_mean", "transfer %", stat("transfer_pct")),
             Column("stalls_sum", "stalls", stat("stalls", "sum"), ".0f"),
             Column("no_progress_max_s", "longest s without progress",
                    stat("no_progress_max_s", "max")),
             Column("contacts_mean", "contacts", stat("contacts"))),
    curve=Curve("coverage_over_time.png", "tiles_pct over sim time (mean, band = min..max)",
                tiles_over_time, tuple((float(p), f"{p}%") for p in range(0, 101, 20)),
                band=True),
)
