"""Is another engine's science the reference engine's? Each task's statistics, side by side.

Runs the same campaigns (same seeds) on the ``reference`` engine and on another one
(``kinematic`` by default) and compares, per task, world and controller, the mean of each
published statistic with the reference engine's 95 % interval of the mean (Student's t,
as the scoreboards give it):
coverage swept and tiles for ``sweep:paper``, ``sweep:final`` and ``plan`` in the five
worlds; the localiser's final position error; door success and time. Contacts are
compared as means (same order, not within an interval: the engines find them
differently).

Falling outside the other's interval is not itself a difference: the mean of a second
sample from the very same distribution falls outside the first one's 95 % interval about
one time in six. Each row therefore also gives Welch's two-sample t-test (``welch_p``,
scipy), the probability of a gap at least this large between two engines whose
statistic has the same mean.

    python bench/engines.py --trials 30 --keep runs/ --out docs/bench/engines.json  # full
    python bench/engines.py --trials 4 --only coverage                   # a quick look
    python bench/engines.py --judge runs/ --out docs/bench/engines.json  # judge kept runs
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from scipy import stats  # noqa: E402

from bench.report import emit  # noqa: E402
from services.trials.scoreboard import interval95  # noqa: E402

WORLDS = "simple,box1,box2,two_rooms,two_rooms_b"
WALL_FILE = "wall_s.txt"  # a kept campaign's wall time, beside its trials
# (name, campaign arguments, statistics compared within the interval)
CAMPAIGNS = [
    ("coverage", ["--task", "coverage", "--worlds", WORLDS,
                  "--controllers", "sweep:paper,sweep:final,plan"], ("swept_pct", "tiles_pct")),
    ("localise-static", ["--task", "localise-static", "--worlds", "simple,box1,box2",
                         "--presets", "robust"], ("final_pos_err_m",)),
    ("localise-closed", ["--task", "localise-closed", "--worlds", "simple,box1,box2",
                         "--presets", "robust"], ("final_pos_err_m",)),
    ("doors", ["--task", "doors", "--worlds", "two_rooms,two_rooms_b"],
     ("success", "sim_duration_s")),
]


def campaign(args: list[str], engine: str, trials: int, workers: int, out: Path
             ) -> tuple[float, list[dict]]:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "services", "campaign", *args, "--trials",
                    str(trials), "--seed", "1", "--workers", str(workers), "--engine", engine,
                    "--out", str(out)], cwd=ROOT, check=True, capture_output=True)
    wall_s = time.perf_counter() - t0
    (out / WALL_FILE).write_text(f"{wall_s:.1f}\n")
    return kept(out)


def kept(out: Path) -> tuple[float | None, list[dict]]:
    """A campaign's wall time (None if not recorded) and its trials, from its folder."""
    wall = out / WALL_FILE
    rows = [json.loads(line) for line in (out / "trials.jsonl").read_text().splitlines()]
    return (float(wall.read_text()) if wall.exists() else None), rows


def welch_p(a: list[float], b: list[float]) -> float:
    """Welch's two-sided t-test p-value (1 for two equal constants, 0 for two different)."""
    if len(set(a)) == 1 and len(set(b)) == 1:
        return 1.0 if a[0] == b[0] else 0.0
    return float(stats.ttest_ind(a, b, equal_var=False).pvalue)


def _group(row: dict) -> str:
    who = row.get("controller") or row.get("preset") or ""
    return f"{row['world']} {who}".strip()


def _interval(values: list[float]) -> tuple[float, float, float]:
    """Mean and its 95 % interval (a point when every value is the same)."""
    mean = statistics.fmean(values)
    if len(set(values)) == 1:
        return mean, mean, mean
    lo, hi = interval95(values)
    return mean, float(lo), float(hi)


def compare(ref: list[dict], other: list[dict], names: tuple[str, ...]) -> list[dict]:
    """One row per group and statistic: the reference's mean and interval, the other's mean."""
    rows = []
    for group in sorted({_group(r) for r in ref}):
        mine = [r for r in ref if _group(r) == group and not r.get("failed")]
        theirs = [r for r in other if _group(r) == group and not r.get("failed")]
        for name in (*names, "contacts"):
            a = [float(r[name]) for r in mine if name in r]
            b = [float(r[name]) for r in theirs if name in r]
            if not a or not b:
                continue
            mean, lo, hi = _interval(a)
            other_mean = statistics.fmean(b)
            row = {"group": group, "statistic": name, "trials": [len(a), len(b)],
                   "reference_mean": round(mean, 4), "reference_95": [round(lo, 4), round(hi, 4)],
                   "other_mean": round(other_mean, 4)}
            if name != "contacts":
                row["inside"] = bool(lo - 1e-9 <= other_mean <= hi + 1e-9)
            row["welch_p"] = round(welch_p(a, b), 4)
            rows.append(row)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--engine", default="kinematic", help="the engine to check")
    parser.add_argument("--trials", type=int, default=30, help="trials per world and controller")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--only", default="", help="comma-separated campaign names")
    parser.add_argument("--keep", default=None, help="a folder to keep the campaigns' outputs in")
    parser.add_argument("--judge", default=None,
                        help="judge the campaigns kept in this folder instead of running them")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    chosen = [c for c in CAMPAIGNS if not args.only or c[0] in args.only.split(",")]
    results: dict = {"engine": args.engine, "trials": args.trials, "campaigns": {}}
    with tempfile.TemporaryDirectory() as scratch:
        tmp = args.keep or scratch
        for name, flags, names in chosen:
            walls, runs = {}, {}
            for engine in ("reference", args.engine):
                out = Path(args.judge or tmp) / f"{name}-{engine}"
                walls[engine], runs[engine] = kept(out) if args.judge else \
                    campaign(flags, engine, args.trials, args.workers, out)
            rows = compare(runs["reference"], runs[args.engine], names)
            judged = [r for r in rows if "inside" in r]
            results["campaigns"][name] = {
                "wall_s": {k: v and round(v, 1) for k, v in walls.items()},
                "inside": int(sum(r["inside"] for r in judged)), "judged": len(judged),
                "welch_p_below_0.05": sum(r["welch_p"] < 0.05 for r in judged),
                "rows": rows}
    emit("engine_equivalence", results, args.out)


if __name__ == "__main__":
    main()
