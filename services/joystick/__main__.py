"""Joystick service: a Linux joystick drives the robot (the original JoystickPublish).

Reads:      the device's 8-byte event records (a FIFO works too)
Publishes:  robot/<id>/cmd/teleop (VelocityCommand) at 10 Hz while a stick is deflected,
            one zero command when it is released; nothing while the device is gone
"""

from __future__ import annotations

import argparse
import logging
import os
import threading

from services.joystick.mapping import EVENT, JoystickConfig, JoystickState
from shared import keys
from shared import messages as m
from shared.bus import StopFlag
from shared.bus.service import on_bus, run_service, service_parser
from shared.faults import Faults

log = logging.getLogger("zencomp.joystick")
PERIOD_S = 0.1


class DeviceReader:
    """Reads event records on its own thread; reopens the device when it comes back."""

    def __init__(self, path: str, state: JoystickState, stop: StopFlag) -> None:
        self.path, self.state, self.stop = path, state, stop
        self.lock = threading.Lock()
        self.connected = False
        self.faults = Faults("joystick")
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while not self.stop.is_set():
            try:
                with open(self.path, "rb", buffering=0) as dev:
                    log.info("joystick %s open", self.path)
                    self.connected = True
                    while not self.stop.is_set():
                        record = dev.read(EVENT.size)
                        if len(record) < EVENT.size:
                            break  # the device went away (or the FIFO's writer closed)
                        with self.lock, self.faults.guard("an event record"):
                            self.state.apply(record)
            except OSError as exc:
                if self.connected:
                    log.warning("joystick %s: %s", self.path, exc)
            if self.connected:
                log.warning("joystick %s gone; waiting for it", self.path)
            self.connected = False
            with self.lock:
                self.state.reset()
            self.stop.wait(0.5)


def run(args: argparse.Namespace, stop: StopFlag) -> None:
    state = JoystickState(JoystickConfig(deadman_button=args.deadman_button))
    reader = DeviceReader(args.device, state, stop)
    with on_bus("joystick", args, stop) as bus:
        moving = False
        while not stop.wait(PERIOD_S):
            with reader.lock:
                cmd = state.command()
            if cmd.is_zero() and not moving:
                continue
            bus.publish(keys.CMD_TELEOP, m.VelocityCommand(t=0.0, vx=cmd.vx, vy=cmd.vy,
                                                           wz=cmd.wz))
            moving = not cmd.is_zero()


def main(argv: list[str] | None = None) -> int:
    parser = service_parser("python -m services.joystick", __doc__)
    parser.add_argument("--device", default=os.environ.get("ZENCOMP_JOYSTICK", "/dev/input/js0"),
                        help="joystick device (env ZENCOMP_JOYSTICK; default %(default)s)")
    parser.add_argument("--deadman-button", type=int, default=-1,
                        help="button that must be held for commands to go out (-1: none)")
    args = parser.parse_args(argv)
    return run_service(args.log_level, lambda stop: run(args, stop))


if __name__ == "__main__":
    raise SystemExit(main())
