"""Lock-step coverage trials: inside-the-trial and whole-process speed, and a campaign.

``--compare`` measures the ``reference`` engine (240 Hz physics, PyBullet's ray test), the
``fast`` one and the ``kinematic`` one (no physics solver) side by side in one run;
``--before REV`` also times the code of a git revision (checked out into a temporary
worktree) with the same commands, so the figures before and after a change come from the
same machine in the same minutes. ``--profile`` adds where one trial's time goes on each
engine (cProfile, seed 0, in this process: the functions with the most own time, in ms
per 0.1 s period, profiler's overhead included).
"""

from __future__ import annotations

import argparse
import cProfile
import json
import pstats
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.report import emit  # noqa: E402
from shared.schedule import TRIAL_DURATION_S  # noqa: E402

PROTOCOL = ["--worlds", "simple,box1,box2", "--trials", "10", "--seed", "1"]
OUTCOMES = ("tiles_pct", "distance_m", "success")  # what each trial's row quotes


def _zencomp(code: Path, args: list[str], out: Path) -> tuple[float, list[dict]]:
    """Run ``python -m services ARGS --out OUT`` with ``code``'s sources; (wall s, results)."""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "services", *args, "--out", str(out)], cwd=code,
                   check=True, capture_output=True)
    wall_s = time.perf_counter() - t0
    jsonl = out / "trials.jsonl"
    if jsonl.exists():
        return wall_s, [json.loads(line) for line in jsonl.read_text().splitlines() if line]
    return wall_s, [json.loads(p.read_text()) for p in sorted(out.glob("*.json"))]


def _variants(args: argparse.Namespace, tmp: Path) -> list[tuple[str, Path, list[str]]]:
    """(label, source tree, extra flags) of every variant to time."""
    variants = []
    if args.before:
        tree = tmp / "before"
        subprocess.run(["git", "worktree", "add", "--detach", str(tree), args.before],
                       cwd=ROOT, check=True, capture_output=True)
        variants.append((f"before ({args.before})", tree, []))
    if args.compare:
        variants.append(("reference engine", ROOT, ["--engine", "reference"]))
    variants.append(("fast engine" if args.compare else "this tree", ROOT, []))
    if args.compare:
        variants.append(("kinematic engine", ROOT, ["--engine", "kinematic"]))
    return variants


def _ratios(variants: dict) -> dict:
    """Each engine's speed against the reference engine's: real-time factors inside the
    trial (best of the seeds) and, with --campaign, the protocol's wall time."""
    ref = variants.get("reference engine")
    if ref is None:
        return {}
    out = {}
    for label, row in variants.items():
        best = max(r["sim_s"] / r["inside_s"] for r in row["trials"] if r["sim_s"])
        best_ref = max(r["sim_s"] / r["inside_s"] for r in ref["trials"] if r["sim_s"])
        out[label] = {"best_x_real_time": round(best, 1),
                      "best_x_over_reference": round(best / best_ref, 2)}
        if "campaign_30_trials_wall_s" in row:
            out[label]["campaign_wall_over_reference"] = round(
                row["campaign_30_trials_wall_s"] / ref["campaign_30_trials_wall_s"], 3)
    return out


def _trial_row(label: str, code: Path, flags: list[str], seed: int, args, tmp: Path) -> dict:
    out = tmp / f"{label}-{seed}".replace(" ", "_")
    process_s, [result] = _zencomp(code, ["trial", "--task", args.task, "--world", args.world,
                                          "--seed", str(seed), *flags], out)
    return {"seed": seed, "inside_s": result["wall_s"], "process_s": process_s,
            "sim_s": result.get("sim_duration_s"),
            **{k: result[k] for k in OUTCOMES if k in result},
            "cost_ms_per_period": result.get("cost_ms_per_tick")}


def _summary(rows: list[dict]) -> dict:
    inside = statistics.median(r["inside_s"] for r in rows)
    process = statistics.median(r["process_s"] for r in rows)
    sim_s = statistics.median(r["sim_s"] or TRIAL_DURATION_S for r in rows)
    return {"trials": rows, "inside_s_median": round(inside, 3),
            "inside_x_real_time": round(sim_s / inside, 1),
            "process_s_median": round(process, 3),
            "process_x_real_time": round(sim_s / process, 1)}


def _profile(engine: str, args: argparse.Namespace, top: int = 12) -> list[dict]:
    """The ``top`` functions by own time in one profiled trial, per control period."""
    from services.trials.lockstep import run_trial
    from services.trials.spec import TrialSpec
    profile = cProfile.Profile()
    profile.enable()
    result = run_trial(TrialSpec(world=args.world, seed=0, task=args.task, engine=engine))
    profile.disable()
    periods = max(1.0, result["sim_duration_s"] / 0.1)
    stats = sorted(pstats.Stats(profile).stats.items(), key=lambda kv: -kv[1][2])[:top]
    return [{"function": f"{Path(file).name}:{line}({name})",
             "own_ms_per_period": round(v[2] * 1e3 / periods, 4)}
            for (file, line, name), v in stats]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--task", default="coverage")
    parser.add_argument("--world", default="box1")
    parser.add_argument("--seeds", type=int, default=3, help="trials to time (seeds 0..N-1)")
    parser.add_argument("--compare", action="store_true",
                        help="time the reference engine and the fast one in the same run")
    parser.add_argument("--before", default="", metavar="REV",
                        help="also time the code of this git revision")
    parser.add_argument("--campaign", action="store_true",
                        help="also time the 30-trial protocol (simple,box1,box2 x 10)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--profile", action="store_true",
                        help="also profile one trial on each engine")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    results: dict = {"task": args.task, "world": args.world, "variants": {}}
    with tempfile.TemporaryDirectory() as name:
        tmp = Path(name)
        variants = _variants(args, tmp)
        try:
            # seed by seed, every variant in turn: a machine whose speed drifts during the run
            # (a shared one does) shifts all of them alike
            rows: dict[str, list[dict]] = {label: [] for label, _, _ in variants}
            for seed in range(args.seeds):
                for label, code, flags in variants:
                    rows[label].append(_trial_row(label, code, flags, seed, args, tmp))
            for label, code, flags in variants:
                row = _summary(rows[label])
                if args.campaign:
                    out = tmp / f"campaign-{len(results['variants'])}"
                    wall_s, done = _zencomp(code, ["campaign", *PROTOCOL, "--workers",
                                                   str(args.workers), *flags], out)
                    row["campaign_30_trials_wall_s"] = round(wall_s, 1)
                    row["campaign_trials"] = len(done)
                    row["campaign_workers"] = args.workers
                results["variants"][label] = row
        finally:
            if args.before:
                subprocess.run(["git", "worktree", "remove", "--force", str(tmp / "before")],
                               cwd=ROOT, capture_output=True)
    results["against_reference"] = _ratios(results["variants"])
    if args.profile:
        engines = ("reference", "fast", "kinematic") if args.compare else ("fast",)
        results["profile_one_trial"] = {e: _profile(e, args) for e in engines}
    emit("trial_lockstep", results, args.out)


if __name__ == "__main__":
    main()
