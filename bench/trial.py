"""One 180 s coverage trial in lock-step on one core: wall time, real-time factor, breakdown.

Optionally also times a whole campaign (``--campaign``) with the given worker count.
"""

from __future__ import annotations

import argparse
import io
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.report import emit  # noqa: E402
from services.trials.campaign import run_campaign  # noqa: E402
from services.trials.lockstep import run_trial  # noqa: E402
from services.trials.spec import CampaignSpec, TrialSpec  # noqa: E402
from shared.schedule import TRIAL_DURATION_S  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--world", default="box1")
    parser.add_argument("--seeds", type=int, default=3, help="trials to time (seeds 0..N-1)")
    parser.add_argument("--campaign", action="store_true",
                        help="also time simple,box1,box2 x 10 trials, paper preset")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    rows = []
    for seed in range(args.seeds):
        for preset in ("paper", "final"):
            r = run_trial(TrialSpec(world=args.world, seed=seed, preset=preset))
            rows.append({k: r[k] for k in ("preset", "seed", "wall_s", "real_time_factor",
                                           "cost_ms_per_tick", "tiles_pct")})
    results: dict = {"world": args.world, "sim_s": TRIAL_DURATION_S, "trials": rows,
                     "wall_s_max": max(r["wall_s"] for r in rows),
                     "real_time_factor_min": min(r["real_time_factor"] for r in rows)}
    if args.campaign:
        tmp = Path(tempfile.mkdtemp())
        t0 = time.perf_counter()
        run_campaign(CampaignSpec(worlds=("simple", "box1", "box2"), trials=10, seed=1),
                     tmp, workers=args.workers, stream=io.StringIO())
        results["campaign_30_trials_wall_s"] = round(time.perf_counter() - t0, 1)
        results["campaign_workers"] = args.workers
        shutil.rmtree(tmp)
    emit("trial_lockstep", results, args.out)


if __name__ == "__main__":
    main()
