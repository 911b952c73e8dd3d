"""What a trial and a campaign are: specs, ids and seeds (pure; no physics, no images).

The campaign coordinator and its lease book work with these alone, so they load
neither PyBullet nor OpenCV.
"""

from __future__ import annotations

import zlib
from dataclasses import asdict, dataclass
from pathlib import PurePath

import numpy as np

from services.core.registry import TASKS
from services.trials.engine import DEFAULT_ENGINE, engine
from shared.config import ConfigError
from shared.schedule import TRIAL_DURATION_S


@dataclass(frozen=True)
class TrialSpec:
    """Everything that determines a trial's outcome.

    The preset is checked against the task's controller when the trial is built
    (:func:`services.trials.lockstep.check_spec`), which needs the task loaded.
    """

    world: str
    seed: int
    preset: str = "paper"
    duration_s: float = TRIAL_DURATION_S
    task: str = "coverage"
    index: int | None = None  # position in a campaign, for a readable id
    controller: str = ""         # empty: the task's own; else NAME:PRESET or /abs/file.py:Class
    controller_config: str = ""  # a plug-in's TOML settings file
    engine: str = DEFAULT_ENGINE  # physics step and ray caster (services.trials.engine)

    def __post_init__(self) -> None:
        TASKS.check(self.task)
        engine(self.engine)
        if not self.duration_s > 0 or self.seed < 0:
            raise ConfigError("duration_s must be > 0 and seed >= 0")

    @property
    def controller_label(self) -> str:
        return controller_label(self.task, self.preset, self.controller)

    @property
    def trial_id(self) -> str:
        tail = f"{self.index:03d}" if self.index is not None else f"s{self.seed}"
        if self.engine != DEFAULT_ENGINE:
            tail = f"{tail}-{self.engine}"
        world = world_label(self.world)
        if not self.controller:
            return f"{self.task}-{world}-{self.preset}-{tail}"
        return f"{self.task}-{world}-{self.controller_label.replace(':', '-')}-{tail}"


def spec_fields(spec: TrialSpec) -> dict:
    """The spec as result fields (the controller fields only when a controller is named)."""
    fields = asdict(spec)
    if not spec.controller:
        del fields["controller"], fields["controller_config"]
    return fields


def world_label(world: str) -> str:
    """A world as a trial id names it: a file's name without folders or suffix
    (``rooms/office.toml`` is ``office``), a generated world's with ``-`` for ``:``."""
    if world.endswith(".toml") or "/" in world or "\\" in world:
        world = PurePath(world.replace("\\", "/")).stem
    return world.replace(":", "-")


def controller_label(task: str, preset: str, controller: str = "") -> str:
    """Who drives a trial: ``sweep:paper`` for the task's own, else the named controller
    (``waypoints:default``, or a plug-in's class name)."""
    if not controller:
        return f"{TASKS.get(task).controller}:{preset}"
    head, _, tail = controller.rpartition(":")
    return tail if head.endswith(".py") else controller


def trial_seed(campaign_seed: int, world: str, index: int) -> int:
    """The seed of trial ``index`` in ``world`` of a campaign (independent of workers)."""
    seq = np.random.SeedSequence(campaign_seed, spawn_key=(zlib.crc32(world.encode()), index))
    return int(seq.generate_state(1)[0])


@dataclass(frozen=True)
class CampaignSpec:
    """Which trials a campaign holds."""

    worlds: tuple[str, ...]
    presets: tuple[str, ...] = ("paper",)
    trials: int = 10
    seed: int = 1
    duration_s: float = TRIAL_DURATION_S
    task: str = "coverage"
    # (TrialSpec.controller, preset) pairs to compare; empty: the task's own with ``presets``
    controllers: tuple[tuple[str, str], ...] = ()
    controller_config: str = ""
    engine: str = DEFAULT_ENGINE

    def __post_init__(self) -> None:
        if not self.worlds or not self.presets or self.trials < 1 or self.seed < 0:
            raise ConfigError("a campaign needs worlds, presets, trials >= 1 and seed >= 0")
        TASKS.check(self.task)
        ids = [s.trial_id for s in self.trial_specs()]
        if len(set(ids)) != len(ids):
            raise ConfigError("two of the campaign's controllers share a name; give the "
                              "plug-in classes distinct names")

    def drivers(self) -> list[tuple[str, str]]:
        """(controller, preset) of each entrant; the same seeds face every one of them."""
        if self.controllers:
            return [(c, p or self.presets[0]) for c, p in self.controllers]
        return [("", p) for p in self.presets]

    def trial_specs(self) -> list[TrialSpec]:
        """Every trial, in a fixed order: world, then controller or preset, then index."""
        return [TrialSpec(world=w, seed=trial_seed(self.seed, w, i), preset=p,
                          duration_s=self.duration_s, task=self.task, index=i, controller=c,
                          controller_config=self.controller_config if c else "",
                          engine=self.engine)
                for w in self.worlds for c, p in self.drivers() for i in range(self.trials)]
