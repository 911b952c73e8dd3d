"""Generated worlds: valid and reproducible for hundreds of seeds, runnable, and named."""

from __future__ import annotations

import subprocess
import sys
import tomllib

import numpy as np
import pytest

from services.trials.lockstep import run_trial
from services.trials.spec import TrialSpec
from shared.config import ConfigError
from shared.geometry import points_polygons_distance
from shared.world_gen import GenSpec, expand_names, generate, parse_name, to_toml
from shared.world_loader import load_world
from shared.world_schema import parse_world
from tests.conftest import ROOT


@pytest.mark.parametrize("rooms, seeds", [(1, range(140)), (2, range(60))])
def test_generated_worlds_pass_validation_and_repeat_exactly(rooms, seeds, tmp_path) -> None:
    boxes = []
    for seed in seeds:
        doc = generate(GenSpec(seed=seed, rooms=rooms))
        world = parse_world(doc, tmp_path / "w.toml")   # raises on any overlap or bad start
        assert to_toml(generate(GenSpec(seed=seed, rooms=rooms))) == to_toml(doc)
        assert tomllib.loads(to_toml(doc)) == doc
        boxes.append(len(world.boxes))
        assert len(world.rooms) == rooms
        if rooms == 2:
            assert len(world.doors) == 1 and 0.9 <= world.doors[0].width_m <= 1.3
            assert {p.name for p in world.patches} == {"red", "green"}
        for box in world.boxes:  # every box leaves a passage round it
            others = np.array([p for n, p in world.obstacles() if n != f"boxes.{box.name}"])
            mine = box.footprint()
            gap = min(points_polygons_distance(mine, others).min(),
                      points_polygons_distance(others.reshape(-1, 2), mine[None]).min())
            assert gap >= GenSpec(seed=0).passage_m - 1e-6, (seed, box.name, gap)
    assert 0 < np.mean(boxes) < 3 and max(boxes) <= 3  # 0-3 drawn, a few left out


def test_sizes_and_counts_can_be_given_and_nonsense_is_refused() -> None:
    doc = generate(GenSpec(seed=4, size_m=(8.0, 5.0), boxes=0))
    assert doc["rooms"][0]["size_m"] == [8.0, 5.0] and doc["boxes"] == []
    with pytest.raises(ConfigError):
        GenSpec(seed=-1)
    with pytest.raises(ConfigError, match="gen:42"):
        parse_name("gen:abc")
    assert parse_name("box1") is None and parse_name("gen:7") == GenSpec(seed=7)
    assert expand_names(("gen:1-3", "box1")) == ("gen:1", "gen:2", "gen:3", "box1")


# what a 15 s trial of the final sweep swept in each (6.05, 5.89, 3.67, 3.79 %), less 15 %
SHORT_TRIAL_FLOOR_PCT = {"gen:1": 5.1, "gen:2": 5.0, "gen:3": 3.1, "gen-doors:1": 3.2}


@pytest.mark.parametrize("world", list(SHORT_TRIAL_FLOOR_PCT))
def test_a_short_trial_runs_in_a_generated_world(world) -> None:
    """The trial runs in the world the name stands for (its floor, its start region),
    touches nothing, and sweeps what the body can sweep along the distance it drove."""
    result = run_trial(TrialSpec(world=world, seed=1, duration_s=15.0, preset="final"))
    assert not result.get("failed")
    assert result["trial_id"] == f"coverage-{world.replace(':', '-')}-final-s1"
    assert load_world(world).name == world
    doc = generate(parse_name(world))  # the generator's own document, not the evaluator's
    floor_m2 = sum(r["size_m"][0] * r["size_m"][1] for r in doc["rooms"]) \
        - sum(b["size_m"][0] * b["size_m"][1] for b in doc["boxes"])
    assert result["reachable_floor_m2"] == pytest.approx(floor_m2, rel=0.015)
    (x0, y0), (x1, y1) = doc["start"]["region_min"], doc["start"]["region_max"]
    x, y, _ = result["start"]
    assert x0 <= x <= x1 and y0 <= y <= y1
    assert result["contacts"] == 0 and result["distance_m"] > 2.0
    assert result["swept_pct"] >= SHORT_TRIAL_FLOOR_PCT[world]
    # a body reaching 0.349 m from its centre sweeps at most 2 r per metre driven + its disc
    swept_m2 = result["swept_pct"] / 100 * result["reachable_floor_m2"]
    assert swept_m2 <= 2 * 0.349 * result["distance_m"] + np.pi * 0.349 ** 2


def test_the_command_writes_the_file_a_seed_stands_for(tmp_path) -> None:
    out = tmp_path / "w.toml"
    done = subprocess.run([sys.executable, "-m", "services", "world", "generate", "--seed",
                           "9", "--rooms", "2", "--door", "--out", str(out)], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert out.read_text() == to_toml(generate(GenSpec(seed=9, rooms=2)))
    assert load_world(out).doors
    bad = subprocess.run([sys.executable, "-m", "services", "world", "generate", "--seed", "1",
                          "--door"], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "--door needs --rooms 2" in bad.stderr
