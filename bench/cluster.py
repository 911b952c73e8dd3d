"""Campaigns on the local spawn pool against a local Dask cluster (wall seconds).

- overhead: a no-op task's round trip through the Dask scheduler, one at a time, and a
  campaign of short trials on one Dask worker against the sum of its trials' own time;
- scaling: 60 trials of 180 s (the coverage campaign, 3 worlds x 20) on 1 and 2 workers,
  on each executor;
- protocol: the seed's 30-trial protocol (3 worlds x 10, one preset) on 2 workers, each;
- recovery: 20 trials on 2 Dask workers with one worker process killed mid-trial,
  against the same campaign unharmed.

    python bench/cluster.py --out docs/bench/cluster.json     # about 12 minutes on 2 cores
"""

from __future__ import annotations

import argparse
import io
import os
import signal
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from distributed import Client, LocalCluster  # noqa: E402

from bench.report import emit  # noqa: E402
from services.trials.campaign import run_campaign  # noqa: E402
from services.trials.spec import CampaignSpec  # noqa: E402

WORLDS = ("simple", "box1", "box2")


def noop() -> int:
    return 0


def campaign_s(spec: CampaignSpec, workers: int = 1, cluster: str = "") -> tuple[float, list]:
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        results = run_campaign(spec, Path(out), workers=workers, cluster=cluster,
                               stream=io.StringIO())
        return time.perf_counter() - t0, results


def dask(workers: int) -> LocalCluster:
    return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                        dashboard_address=None, host="127.0.0.1")


def overhead(trials: int) -> dict:
    with dask(1) as local, Client(local) as client:
        client.submit(noop, pure=False).result()
        t0 = time.perf_counter()
        for _ in range(200):
            client.submit(noop, pure=False).result()
        round_trip_ms = (time.perf_counter() - t0) / 200 * 1e3
        spec = CampaignSpec(worlds=("simple",), presets=("final",), trials=trials, seed=7,
                            duration_s=5.0)
        wall, results = campaign_s(spec, cluster=local.scheduler_address)
    own = sum(r["wall_s"] for r in results)
    return {"noop_round_trip_ms": round(round_trip_ms, 2), "trials": trials,
            "campaign_wall_s": round(wall, 2), "trials_own_wall_s": round(own, 2),
            "overhead_ms_per_trial": round((wall - own) / trials * 1e3, 1)}


def scaling(per_world: int) -> dict:
    spec = CampaignSpec(worlds=WORLDS, presets=("final",), trials=per_world, seed=11)
    out = {}
    for workers in (1, 2):
        out[f"pool_{workers}_s"] = round(campaign_s(spec, workers)[0], 1)
        with dask(workers) as local:
            out[f"dask_{workers}_s"] = round(campaign_s(spec, cluster=local.scheduler_address)[0],
                                             1)
    out["pool_speedup"] = round(out["pool_1_s"] / out["pool_2_s"], 2)
    out["dask_speedup"] = round(out["dask_1_s"] / out["dask_2_s"], 2)
    out["trials"] = len(spec.trial_specs())
    return out


def protocol() -> dict:
    spec = CampaignSpec(worlds=WORLDS, presets=("final",), trials=10, seed=1)
    pool_s = campaign_s(spec, 2)[0]
    with dask(2) as local:
        dask_s = campaign_s(spec, cluster=local.scheduler_address)[0]
    return {"trials": 30, "pool_2_s": round(pool_s, 1), "dask_2_s": round(dask_s, 1),
            "dask_over_pool": round(dask_s / pool_s, 3)}


def recovery() -> dict:
    spec = CampaignSpec(worlds=WORLDS[:2], presets=("final",), trials=10, seed=13)
    with dask(2) as local:
        clean_s, results = campaign_s(spec, cluster=local.scheduler_address)
    with dask(2) as local, Client(local) as client:
        done: dict = {}
        runner = threading.Thread(target=lambda: done.update(out=campaign_s(
            spec, cluster=local.scheduler_address)))
        runner.start()
        while not any(client.processing().values()):
            time.sleep(0.01)
        time.sleep(1.0)  # well into a trial
        busy = next(w for w, tasks in client.processing().items() if tasks)
        os.kill(client.run(os.getpid, workers=[busy])[busy], signal.SIGKILL)
        runner.join()
    killed_s, again = done["out"]
    trial_s = [r["wall_s"] for r in results]
    ids = [r["trial_id"] for r in again]
    return {"trials": len(ids), "unique": len(set(ids)), "clean_s": round(clean_s, 1),
            "killed_s": round(killed_s, 1), "extra_s": round(killed_s - clean_s, 1),
            "trial_wall_s_mean": round(statistics.mean(trial_s), 2),
            "trial_wall_s_max": round(max(trial_s), 2)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-world", type=int, default=20, help="scaling trials per world")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    results = {"overhead": overhead(40), "recovery": recovery(), "protocol": protocol(),
               "scaling": scaling(args.per_world)}
    emit("cluster", results, args.out)


if __name__ == "__main__":
    main()
