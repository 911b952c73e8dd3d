"""The task role: which sensors, evaluator, default controller and summary make a trial.

A task is data: names of registered parts and two factories. The lock-step harness
builds a trial from it, ``zencomp up`` starts its services from it, and a campaign
writes its summary with it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from shared.roles.evaluator import Evaluator
from shared.schedule import TRIAL_DURATION_S
from shared.summary import Summary
from shared.world import World


@dataclass(frozen=True)
class Task:
    """One kind of trial."""

    name: str
    sensors: tuple[str, ...]                          # registered sensor names
    controller: str                                   # the default registered controller
    evaluator: Callable[[World, float], Evaluator]    # (world, duration_s) -> evaluator
    service: str                                      # service that runs the evaluator live
    summary: Summary | None = None                   # campaign tables and plot
    duration_s: float = TRIAL_DURATION_S
    description: str = ""
    estimators: tuple[str, ...] = ()                  # registered estimators (a localiser)
    preset_of: str = "controller"                     # the part a trial's preset selects
    controller_preset: str | None = None              # when the preset selects an estimator
    score: tuple[str, bool] = ("", True)              # (result field, higher is better)
