"""Regenerate every published campaign result under ``docs/activity*`` with one command.

Each campaign runs as ``zencomp campaign`` would (spawned workers, a fresh folder), and
its summary, plots, chosen maps and ``trials.jsonl`` are copied to their place in
``docs/``. The stored trial lines are what ``tests/test_golden.py`` reruns bit for bit.

    python bench/published.py                 # everything (about 8 minutes on 2 cores)
    python bench/published.py --only activity2
"""

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
COVERAGE = ["--task", "coverage", "--worlds", "simple,box1,box2", "--presets", "paper,final",
            "--trials", "10", "--seed", "1"]
# every generated-world regime, the same 15 seeds of each
GENERATED = ",".join(f"{prefix}:1-15" for prefix in (
    "gen", "gen-clutter", "gen-narrow", "gen-l", "gen-u", "gen-doors", "gen-doors3"))
COVERAGE_FILES = {"summary.md": "summary.md", "summary.csv": "summary.csv",
                  "trials.jsonl": "trials.jsonl"}


def localise(mode: str, maps: dict[str, str]) -> tuple:
    return ("activity2", ["--task", f"localise-{mode}", "--worlds", "simple,box1,box2",
                          "--presets", "seed,robust", "--trials", "10", "--seed", "1"],
            {"summary.md": f"{mode}-summary.md", "summary.csv": f"{mode}-summary.csv",
             "error_over_time.png": f"{mode}-error_over_time.png",
             "trials.jsonl": f"{mode}-trials.jsonl", **maps})


# (folder under docs/, campaign arguments, {file in the campaign's output: name in docs})
CAMPAIGNS = [
    ("activity1", [*COVERAGE, "--engine", "reference"],
     {**COVERAGE_FILES, "coverage_over_time.png": "coverage_over_time.png",
      "maps/coverage-box1-final-000-reference.png": "coverage-box1-final-000.png",
      "maps/coverage-box2-paper-000-reference.png": "coverage-box2-paper-000.png"}),
    ("activity1/fast", COVERAGE, COVERAGE_FILES),
    localise("static", {}),
    localise("moving", {
        "maps/localise-moving-box2-robust-000.png": "localise-moving-box2-robust-000.png",
        "maps/localise-moving-box2-seed-000.png": "localise-moving-box2-seed-000.png"}),
    localise("closed", {
        "maps/localise-closed-box1-robust-000.png": "localise-closed-box1-robust-000.png"}),
    ("planner", ["--task", "coverage", "--worlds", "simple,box1,box2", "--controllers",
                 "plan,plan:odometry,sweep:final,sweep:paper", "--trials", "10", "--seed", "1"],
     {"summary.md": "summary.md", "scoreboard.md": "scoreboard.md",
      "scoreboard.png": "scoreboard.png", "coverage_over_time.png": "coverage_over_time.png",
      "trials.jsonl": "trials.jsonl", "maps/coverage-box2-plan-default-000.png":
      "coverage-box2-plan-default-000.png"}),
    ("generated", ["--task", "coverage", "--worlds", GENERATED, "--controllers",
                   "plan,plan:odometry,sweep:final,sweep:paper", "--trials", "1", "--seed", "1"],
     {"summary.md": "summary.md", "scoreboard.md": "scoreboard.md",
      "trials.jsonl": "trials.jsonl"}),
    ("activity3/generated", ["--task", "doors", "--worlds", "gen-doors:1-40", "--controllers",
                             "doors:paper,doors:final,crossing", "--trials", "1", "--seed", "1"],
     {"summary.md": "summary.md", "scoreboard.md": "scoreboard.md",
      "trials.jsonl": "trials.jsonl"}),
    ("activity3/generated", ["--task", "doors", "--worlds", "gen-doors:41-100",
                             "--controllers", "crossing", "--trials", "1", "--seed", "1"],
     {"summary.md": "crossing-41-100-summary.md",
      "trials.jsonl": "crossing-41-100-trials.jsonl"}),
    ("activity3/generated", ["--task", "doors", "--worlds", "two_rooms,two_rooms_b",
                             "--controllers", "crossing", "--trials", "5", "--seed", "1"],
     {"summary.md": "crossing-summary.md", "trials.jsonl": "crossing-trials.jsonl"}),
    ("activity3", ["--task", "doors", "--worlds", "two_rooms", "--presets", "paper,final",
                   "--trials", "50", "--seed", "1"],
     {"summary.md": "summary.md", "summary.csv": "summary.csv",
      "milestones_over_time.png": "milestones_over_time.png",
      "trials.jsonl": "trials.jsonl",
      "maps/doors-two_rooms-final-000.png": "doors-two_rooms-final-000.png"}),
    ("activity3", ["--task", "doors", "--worlds", "two_rooms_b", "--presets", "paper,final",
                   "--trials", "20", "--seed", "2"],
     {"summary.md": "summary-two_rooms_b.md", "trials.jsonl": "trials-two_rooms_b.jsonl"}),
]


def rewrite_summary(folder: str, campaign: list[str], files: dict[str, str]) -> None:
    """The summary files of one stored campaign, written again from its stored trials."""
    from services.core.registry import TASKS
    task = TASKS.get(campaign[campaign.index("--task") + 1])
    trials = DOCS / folder / files["trials.jsonl"]
    results = [json.loads(line) for line in trials.read_text().splitlines() if line.strip()]
    if "--controllers" in campaign:  # each controller is an entrant, as the campaign wrote it
        from services.trials.scoreboard import entrant
        results = [{**r, "preset": entrant(r)} for r in results]
    with tempfile.TemporaryDirectory(prefix="zencomp-published-") as tmp:
        task.summary.write(results, Path(tmp))
        for source, name in files.items():
            if (Path(tmp) / source).exists():
                shutil.copyfile(Path(tmp) / source, DOCS / folder / name)
    print(f"docs/{folder}: summary of {len(results)} stored trials")


def write_regimes() -> None:
    """docs/generated/regimes.md: the coverage scoreboard per regime (bench/regimes.py)."""
    out = subprocess.run([sys.executable, str(ROOT / "bench" / "regimes.py"),
                          "docs/generated/trials.jsonl"], cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout
    (DOCS / "generated" / "regimes.md").write_text(out)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--only", help="one docs folder, e.g. activity2")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--summaries-only", action="store_true",
                        help="rewrite each summary from the stored trials.jsonl, run nothing")
    args = parser.parse_args()
    for folder, campaign, files in CAMPAIGNS:
        if args.only and folder != args.only:
            continue
        if args.summaries_only:
            rewrite_summary(folder, campaign, files)
            continue
        with tempfile.TemporaryDirectory(prefix="zencomp-published-") as tmp:
            t0 = time.monotonic()
            subprocess.run([sys.executable, "-m", "services", "campaign", *campaign,
                            "--workers", str(args.workers), "--out", tmp], cwd=ROOT,
                           check=True, stdout=subprocess.DEVNULL)
            target = DOCS / folder
            target.mkdir(parents=True, exist_ok=True)
            for source, name in files.items():
                shutil.copyfile(Path(tmp) / source, target / name)
            print(f"docs/{folder}: {' '.join(campaign)} in {time.monotonic() - t0:.0f} s")
        if folder == "generated" and "coverage" in campaign:
            write_regimes()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
