"""Campaigns on a real Dask cluster (started in-process, worker processes spawned): the
same trials as the local pool, trial for trial, with plug-in files shipped and a worker
killed mid-campaign; and a campaign followed over Zenoh wherever it runs."""

from __future__ import annotations

import io
import json
import os
import textwrap
import threading
import time
from dataclasses import replace
from pathlib import Path

import pytest

from services.trials.campaign import plugin_files, run_campaign, run_job
from services.trials.lockstep import deterministic_part
from services.trials.spec import CampaignSpec
from tests.conftest import client_config, free_port

distributed = pytest.importorskip("distributed")
pytestmark = pytest.mark.integration
SPEC = CampaignSpec(worlds=("simple", "box1"), presets=("paper",), trials=3, seed=5,
                    duration_s=20.0)
BOUNCER = """
    class Bouncer:
        def __init__(self, config, rng):
            self.turn = float(config.get("turn", 1.0))

        def step(self, obs):
            ahead = obs.points[abs(obs.points[:, 1]) < 0.3]
            near = len(ahead) and (ahead[:, 0] > 0).any() and ahead[ahead[:, 0] > 0, 0].min() < 0.8
            return (0.0, 0.0, self.turn) if near else (0.6, 0.0, 0.0)
"""


@pytest.fixture(scope="module")
def cluster():
    """Two single-threaded worker processes on free ports; its scheduler's address."""
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  scheduler_port=free_port(), dashboard_address=None,
                                  host="127.0.0.1") as local, \
            distributed.Client(local) as client:
        yield local.scheduler_address, client


def by_id(results: list[dict]) -> dict[str, dict]:
    return {r["trial_id"]: deterministic_part(json.loads(json.dumps(r))) for r in results}


@pytest.fixture(scope="module")
def local_reference(tmp_path_factory) -> dict[str, dict]:
    out = tmp_path_factory.mktemp("local")
    return by_id(run_campaign(SPEC, out, workers=2, stream=io.StringIO()))


def test_a_campaign_on_the_cluster_equals_the_local_one_trial_for_trial(
        cluster, local_reference, tmp_path: Path) -> None:
    address, _ = cluster
    out = tmp_path / "dask"
    results = run_campaign(SPEC, out, cluster=address, stream=io.StringIO())
    assert by_id(results) == local_reference
    lines = (out / "trials.jsonl").read_text().splitlines()
    assert len(lines) == len({json.loads(x)["trial_id"] for x in lines}) == 6
    assert len(list((out / "maps").glob("*.png"))) == 6  # written here, made on the workers
    rerun = run_campaign(SPEC, out, cluster=address, stream=io.StringIO())
    assert by_id(rerun) == local_reference
    assert (out / "trials.jsonl").read_text().splitlines() == lines  # nothing run twice


def test_a_worker_killed_mid_campaign_loses_and_duplicates_nothing(
        cluster, local_reference, tmp_path: Path) -> None:
    address, client = cluster
    out = tmp_path / "killed"
    done: dict = {}
    campaign = threading.Thread(target=lambda: done.update(results=run_campaign(
        SPEC, out, cluster=address, stream=io.StringIO())))
    campaign.start()
    deadline = time.monotonic() + 120
    while not client.processing() or not any(client.processing().values()):
        assert time.monotonic() < deadline, "no trial started on the cluster"
        time.sleep(0.05)
    busy = next(w for w, tasks in client.processing().items() if tasks)
    pid = client.run(os.getpid, workers=[busy])[busy]
    os.kill(pid, 9)  # the worker process dies in the middle of its trial
    campaign.join(timeout=300)
    assert not campaign.is_alive()
    assert by_id(done["results"]) == local_reference
    ids = [json.loads(x)["trial_id"] for x in (out / "trials.jsonl").read_text().splitlines()]
    assert len(ids) == len(set(ids)) == 6


def test_a_plug_in_file_runs_on_a_worker_that_has_no_copy_of_it(cluster, tmp_path) -> None:
    """The file is shipped with the trial: on the worker, its path exists nowhere."""
    address, client = cluster
    plugin = tmp_path / "bouncer.py"
    plugin.write_text(textwrap.dedent(BOUNCER))
    spec = CampaignSpec(worlds=("simple",), trials=1, seed=2, duration_s=10.0,
                        controllers=((f"{plugin}:Bouncer", ""),))
    files = plugin_files(spec)
    assert list(files) == [str(plugin)]
    here = run_job((spec.trial_specs()[0], files))[0]
    elsewhere = f"/nonexistent-{free_port()}/bouncer.py"
    trial = replace(spec.trial_specs()[0], controller=f"{elsewhere}:Bouncer")
    result, made = client.submit(run_job, (trial, {elsewhere: files[str(plugin)]}),
                                 pure=False).result(timeout=120)
    assert not result.get("failed"), result.get("error")
    assert result["distance_m"] > 1.0 and list(made) == [f"maps/{trial.trial_id}.png"]
    skip = ("controller",)
    assert {k: v for k, v in deterministic_part(result).items() if k not in skip} == \
        {k: v for k, v in deterministic_part(here).items() if k not in skip}


def test_a_published_campaign_is_followed_over_zenoh(cluster, router, tmp_path) -> None:
    """Progress and every result arrive on trials/<name>/..., the trials run on Dask."""
    import subprocess
    import sys

    import msgpack
    import zenoh

    from tests.conftest import ROOT
    address, _ = cluster
    seen: list[tuple[str, dict]] = []
    with zenoh.open(client_config(router)) as session:
        sub = session.declare_subscriber(
            "trials/followed/*", lambda s: seen.append((str(s.key_expr),
                                                        msgpack.unpackb(s.payload.to_bytes()))))
        done = subprocess.run(
            [sys.executable, "-m", "services", "campaign", "--worlds", "simple", "--presets",
             "paper", "--trials", "2", "--duration", "10", "--cluster", address, "--publish",
             "--name", "followed", "--out", str(tmp_path / "c"), "--connect", router],
            cwd=ROOT, capture_output=True, text=True, timeout=300)
        time.sleep(0.5)
        sub.undeclare()
    assert done.returncode == 0, done.stderr[-2000:]
    progress = [msg for key, msg in seen if key == "trials/followed/progress"]
    results = [json.loads(msg["result_json"]) for key, msg in seen
               if key == "trials/followed/result"]
    assert [p["done"] for p in progress] == [1, 2] and progress[-1]["total"] == 2
    assert sorted(r["trial_id"] for r in results) == \
        ["coverage-simple-paper-000", "coverage-simple-paper-001"]
