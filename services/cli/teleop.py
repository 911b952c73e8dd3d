"""``zencomp teleop``: drive the robot from a terminal, like ROS's teleop_twist_keyboard.

W/S forward and back, A/D left and right, Q/E turn left and right; Shift (capitals)
for fast; space stops; X latches or releases the emergency stop; Ctrl-C quits.
Terminals report key presses, not releases, so a key counts as held while its
auto-repeat keeps arriving: with none for ``HOLD_S``, the robot is told to stop.
"""

from __future__ import annotations

import argparse
import os
import select
import sys
import termios
import threading
import time
import tty
from dataclasses import dataclass, field

from shared import keys
from shared import messages as m
from shared.bus import Bus, add_zenoh_args, open_session, options_from_args, until_signalled
from shared.faults import Faults
from shared.keys import DEFAULT_ROBOT_ID
from shared.robot import TELEOP_FAST, TELEOP_SLOW, Twist

HOLD_S = 0.6        # longer than a terminal's first auto-repeat delay
PERIOD_S = 0.1      # commands at 10 Hz while a key is held
SLOW, FAST = TELEOP_SLOW, TELEOP_FAST
MOTION = {"w": (1, 0, 0), "s": (-1, 0, 0), "a": (0, 1, 0), "d": (0, -1, 0),
          "q": (0, 0, 1), "e": (0, 0, -1)}


@dataclass
class KeyTeleop:
    """Keys in, commands out (pure: time is passed in)."""

    command: Twist = field(default_factory=Twist)
    estop: bool = False
    last_key_s: float = -1e9
    sent_zero: bool = True

    def key(self, ch: str, now_s: float) -> bool | None:
        """Take one key; returns the new emergency-stop state if this key changed it."""
        if ch in ("x", "X"):
            self.estop = not self.estop
            self.command, self.sent_zero = Twist(), False
            return self.estop
        if ch == " ":
            self.command, self.sent_zero = Twist(), False
        elif ch.lower() in MOTION:
            lin, ang = FAST if ch.isupper() else SLOW
            dx, dy, dw = MOTION[ch.lower()]
            self.command = Twist(lin * dx, lin * dy, ang * dw)
            self.last_key_s = now_s
        return None

    def tick(self, now_s: float) -> Twist | None:
        """The command to publish now, or None (nothing held and the stop already sent)."""
        if not self.command.is_zero() and now_s - self.last_key_s > HOLD_S:
            self.command, self.sent_zero = Twist(), False
        if self.command.is_zero():
            if self.sent_zero:
                return None
            self.sent_zero = True
        return self.command


def run(args: argparse.Namespace, stop: threading.Event) -> int:
    fd = sys.stdin.fileno()
    saved = termios.tcgetattr(fd) if os.isatty(fd) else None
    teleop, faults = KeyTeleop(), Faults("teleop")
    try:
        if saved is not None:
            tty.setraw(fd)  # keys arrive one by one; Ctrl-C arrives as a key
        with open_session(options_from_args(args), stop) as session:
            bus = Bus(session, args.robot)
            token = bus.declare_alive("teleop")
            print("W/S A/D Q/E to drive (capitals: fast), space: stop, X: emergency stop, "
                  "Ctrl-C: quit\r", flush=True)
            while not stop.is_set():
                ready, _, _ = select.select([fd], [], [], PERIOD_S)
                now = time.monotonic()
                for ch in (os.read(fd, 32).decode(errors="ignore") if ready else ""):
                    if ch in ("\x03", "\x04"):
                        stop.set()
                    with faults.guard("key %r", ch):
                        latched = teleop.key(ch, now)
                        if latched is not None:
                            bus.publish(keys.CMD_ESTOP, m.EmergencyStop(t=0.0,
                                                                        engaged=int(latched)))
                cmd = teleop.tick(now)
                if cmd is not None:
                    bus.publish(keys.CMD_TELEOP, m.VelocityCommand(t=0.0, vx=cmd.vx, vy=cmd.vy,
                                                                   wz=cmd.wz))
                state = "ESTOP " if teleop.estop else ""
                print(f"\r{state}vx {teleop.command.vx:+.2f} vy {teleop.command.vy:+.2f} "
                      f"wz {teleop.command.wz:+.2f}   ", end="", flush=True)
            bus.publish(keys.CMD_TELEOP, m.VelocityCommand(t=0.0, vx=0.0, vy=0.0, wz=0.0))
            token.undeclare()
    finally:
        if saved is not None:
            termios.tcsetattr(fd, termios.TCSADRAIN, saved)
        print("\r")
    return 0


def add_parsers(sub: argparse._SubParsersAction) -> None:
    teleop = sub.add_parser("teleop", help="drive the robot from this terminal (W/A/S/D/Q/E)")
    teleop.add_argument("--robot", default=os.environ.get("ZENCOMP_ROBOT", DEFAULT_ROBOT_ID))
    add_zenoh_args(teleop)
    teleop.set_defaults(run=run_command)


def run_command(args: argparse.Namespace) -> int:
    """``zencomp teleop``: until Ctrl-C or SIGTERM."""
    return until_signalled(run, args)
