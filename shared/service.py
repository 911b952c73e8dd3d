"""What every service shell shares: its command line, logging and sim-time pacing."""

from __future__ import annotations

import argparse
import logging
import os
import sys
import time
from collections.abc import Callable

from shared.bus import SessionAbortedError, StopFlag, add_zenoh_args
from shared.keys import DEFAULT_ROBOT_ID
from shared.world import WorldError

log = logging.getLogger(__name__)


def service_parser(prog: str, description: str, default_mode: str = "client"
                   ) -> argparse.ArgumentParser:
    """An argument parser with --robot, --log-level and the Zenoh flags."""
    parser = argparse.ArgumentParser(prog=prog, description=description,
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--robot", default=os.environ.get("ZENCOMP_ROBOT", DEFAULT_ROBOT_ID),
                        help="robot id; keys live under robot/<id>/ (env ZENCOMP_ROBOT)")
    parser.add_argument("--log-level", default=os.environ.get("ZENCOMP_LOG_LEVEL", "INFO"),
                        choices=["DEBUG", "INFO", "WARNING", "ERROR"], help="log level")
    add_zenoh_args(parser, default_mode)
    return parser


def add_world_args(parser: argparse.ArgumentParser, seed_help: str) -> None:
    """--world and --seed, defaulting to ZENCOMP_WORLD and ZENCOMP_SEED."""
    env = os.environ
    parser.add_argument("--world", default=env.get("ZENCOMP_WORLD", "simple"),
                        help="world name or .toml path (env ZENCOMP_WORLD)")
    parser.add_argument("--seed", type=int, default=int(env.get("ZENCOMP_SEED", "0")),
                        help=f"{seed_help} (env ZENCOMP_SEED)")


def run_service(level: str, body: Callable[[StopFlag], None]) -> int:
    """Set up logging and signals, run ``body``; bad configuration exits 2 with its message."""
    configure_logging(level)
    stop = StopFlag().install()
    try:
        body(stop)
    except SessionAbortedError:
        log.info("stopped while waiting for the bus")
    except (WorldError, ValueError) as exc:
        log.error("%s", exc)
        return 2
    return 0


def configure_logging(level: str) -> None:
    """One-line log records on stderr; the launcher prefixes them with the service name."""
    logging.basicConfig(level=level, stream=sys.stderr,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")


class Pacer:
    """Holds a loop to ``speed`` sim seconds per wall second (0 = no waiting)."""

    def __init__(self, speed: float, max_lag_s: float = 0.5) -> None:
        if speed < 0:
            raise ValueError(f"speed must be >= 0, got {speed}")
        self.speed = speed
        self.max_lag_s = max_lag_s
        self._origin: tuple[float, float] | None = None  # (wall, sim) at the anchor
        self.resyncs = 0

    def wait(self, sim_t: float, stop: StopFlag) -> None:
        """Sleep until wall time catches up with ``sim_t``; re-anchor if far behind."""
        if self.speed == 0:
            return
        now = time.monotonic()
        if self._origin is None:
            self._origin = (now, sim_t)
            return
        wall0, sim0 = self._origin
        due = wall0 + (sim_t - sim0) / self.speed
        if now - due > self.max_lag_s:
            self.resyncs += 1
            log.warning("running %.2f s behind real time; re-anchoring pacing", now - due)
            self._origin = (now, sim_t)
            return
        stop.wait(due - now)
