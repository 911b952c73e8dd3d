"""Validation shared by the typed configuration dataclasses."""

from __future__ import annotations

import dataclasses
import math
from typing import Any


def check_numbers(config: Any, *, nonnegative: tuple[str, ...] = (),
                  unchecked: tuple[str, ...] = ()) -> None:
    """Every numeric field of ``config`` must be finite and > 0 (>= 0 if listed)."""
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if f.name in unchecked or isinstance(value, bool) or not isinstance(value, int | float):
            continue
        low_ok = value >= 0 if f.name in nonnegative or "*" in nonnegative else value > 0
        if not math.isfinite(value) or not low_ok:
            bound = ">= 0" if f.name in nonnegative or "*" in nonnegative else "> 0"
            raise ValueError(f"{type(config).__name__}.{f.name} must be a finite number "
                             f"{bound}, got {value!r}")
