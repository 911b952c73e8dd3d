"""A live trial stopped before its end (Ctrl-C) writes a PNG that says it is partial."""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from services.coverage.task import CoverageTrial, coverage_evaluator
from services.evaluator.live import save
from shared import keys
from shared import messages as m
from shared.floor_plan import CAPTION_BGR, CAPTION_PX
from shared.world_loader import load_world


def stopped_trial(seconds: float) -> CoverageTrial:
    """A coverage trial of 180 s fed ``seconds`` of a robot driving along the room."""
    trial = coverage_evaluator(load_world("box1"), 180.0)
    for k in range(int(seconds * 10) + 1):
        t = k / 10
        trial.feed(keys.POSE, m.Pose(t=t, x=-4.0 + 0.1 * t, y=-1.5, yaw=0.0, vx=0.1, vy=0.0,
                                     wz=0.0, run="a"))
    return trial


def saved_png(tmp_path: Path, name: str, result: dict, png: bytes) -> np.ndarray:
    args = argparse.Namespace(out=str(tmp_path / name), name="coverage", duration=180.0)
    save(args, "a", result, {".png": png})
    [path] = (tmp_path / name).glob("*-a/coverage.png")
    return cv2.imread(str(path), cv2.IMREAD_COLOR)


def test_a_partial_result_png_carries_a_caption_band_and_a_whole_one_none(tmp_path) -> None:
    trial = stopped_trial(42.3)
    assert not trial.done
    png = trial.artefacts("box1")[".png"]
    drawn = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    head = {"world": "box1", **trial.result()}
    whole = saved_png(tmp_path, "whole", {**head, "complete": True}, png)
    partial = saved_png(tmp_path, "partial", {**head, "complete": False}, png)
    assert np.array_equal(whole, drawn)  # a complete trial's picture is written as drawn
    assert partial.shape == (drawn.shape[0] + CAPTION_PX, drawn.shape[1], 3)
    assert np.array_equal(partial[:drawn.shape[0]], drawn)  # the map itself is unchanged
    band = partial[drawn.shape[0]:]
    amber = np.all(band == CAPTION_BGR, axis=2).mean()
    dark = np.all(band < 80, axis=2).sum()
    assert amber > 0.8 and dark > 200  # an amber band with text written on it


def test_the_caption_says_when_the_trial_stopped(tmp_path, monkeypatch) -> None:
    import services.evaluator.live as live
    said = []
    monkeypatch.setattr(live, "with_caption", lambda img, text: said.append(text) or img)
    trial = stopped_trial(42.3)
    saved_png(tmp_path, "p", {**trial.result(), "complete": False, "valid": False},
              trial.artefacts("box1")[".png"])
    assert said == ["partial: stopped at 42.3 s of 180 s (invalid)"]
