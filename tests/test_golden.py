"""Published results are reproducible: stored trials of every activity rerun bit for bit.

The trial lines come from the campaigns that made ``docs/activity*`` (regenerated with
``python bench/published.py``); each chosen line is run again from its spec, on the
engine it names, and must equal the stored line in every deterministic field.
"""

from __future__ import annotations

import json

import pytest

from services.trials.lockstep import deterministic_part, run_trial
from services.trials.spec import TrialSpec
from shared.provenance import made_with, rerun_verdict
from tests.conftest import ROOT

DOCS = ROOT / "docs"
GOLDEN = [  # (stored campaign, trial id): the default engine unless the file says otherwise
    ("activity1/fast/trials.jsonl", "coverage-box1-final-000"),
    ("activity1/fast/trials.jsonl", "coverage-box2-paper-003"),
    ("activity1/fast/trials.jsonl", "coverage-simple-final-007"),
    ("activity2/static-trials.jsonl", "localise-static-box1-robust-000"),
    ("activity2/moving-trials.jsonl", "localise-moving-box2-seed-000"),
    ("activity2/closed-trials.jsonl", "localise-closed-box1-robust-000"),
    ("planner/trials.jsonl", "coverage-box2-plan-default-003"),
    ("activity3/trials.jsonl", "doors-two_rooms-paper-000"),
    ("activity3/trials.jsonl", "doors-two_rooms-final-000"),
]
SPEC_FIELDS = ("world", "seed", "preset", "duration_s", "task", "index", "engine", "controller",
               "controller_config")


def stored(path: str, trial_id: str) -> dict:
    for line in (DOCS / path).read_text().splitlines():
        if json.loads(line)["trial_id"] == trial_id:
            return json.loads(line)
    raise AssertionError(f"{trial_id} is not in docs/{path}: run python bench/published.py")


@pytest.mark.parametrize("path, trial_id", GOLDEN, ids=[t for _, t in GOLDEN])
def test_a_published_trial_reruns_bit_for_bit(path: str, trial_id: str) -> None:
    whole = stored(path, trial_id)
    line = deterministic_part(whole)
    spec = TrialSpec(**{k: line[k] for k in SPEC_FIELDS if k in line})
    fresh = json.loads(json.dumps(deterministic_part(run_trial(spec))))
    verdict = rerun_verdict({**line, "made_with": whole.get("made_with")}, fresh)
    if verdict.startswith("other versions"):
        pytest.skip(f"{trial_id} was made under {verdict}: not comparable bit for bit")
    # fields added to results since the line was stored are new, not different
    assert json.dumps({k: fresh.get(k) for k in line}, sort_keys=True) \
        == json.dumps(line, sort_keys=True)


def test_a_result_made_under_other_versions_is_reported_as_such_not_as_a_regression():
    now = made_with()
    line = {"swept_pct": 96.0, "made_with": now}
    assert rerun_verdict(line, {"swept_pct": 96.0}) == "same"
    assert rerun_verdict(line, {"swept_pct": 95.0}) == "regression"
    older = {**now, "packages": {**now["packages"], "numpy": "1.26.4"}}
    verdict = rerun_verdict({**line, "made_with": older}, {"swept_pct": 95.0})
    assert verdict == f"other versions: numpy 1.26.4 -> {now['packages']['numpy']}"
    assert rerun_verdict({"swept_pct": 96.0}, {"swept_pct": 95.0}) == "regression"


def test_the_published_summaries_hold_every_trial_of_their_campaign_once() -> None:
    for path, expected in (("activity1/fast/trials.jsonl", 60), ("activity1/trials.jsonl", 60),
                           ("activity2/static-trials.jsonl", 60),
                           ("activity2/moving-trials.jsonl", 60),
                           ("activity2/closed-trials.jsonl", 60),
                           ("activity3/trials.jsonl", 100), ("planner/trials.jsonl", 120),
                           ("activity3/trials-two_rooms_b.jsonl", 40)):
        ids = [json.loads(line)["trial_id"] for line in (DOCS / path).read_text().splitlines()]
        assert len(ids) == len(set(ids)) == expected, path
