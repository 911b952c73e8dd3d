"""The ``zencomp`` command line: a dispatch over the command modules.

Each module in :data:`COMMANDS` adds its subcommands' parsers and sets ``run`` on each
to the function that runs it; :func:`main` parses, runs, and turns a
:class:`~shared.config.ConfigError` into one line and exit code 2, and a closed standard
output (``zencomp doctor | head``) into a quiet exit 141.
"""

from __future__ import annotations

import importlib
import os
import select
import sys

from shared.config import CommandParser, ConfigError

COMMANDS = (  # in the order of ``zencomp --help``
    "services.up.command",                # up
    "services.cli.tools",             # keys, echo
    "services.cli.teleop",            # teleop
    "services.cli.doctor",            # doctor
    "services.cli.health",            # health
    "services.cli.scaffold",          # new
    "services.cli.trial",   # trial, campaign, worker
    "services.cli.worlds",            # world list, world generate
    "services.record.commands",   # record, replay, info
    "services.foxglove.__main__",  # foxglove
    "services.ros2.__main__",  # ros2
)


# the service commands that are the service itself, with the service's own flags
OWN_PARSERS = {"foxglove": "services.foxglove.__main__", "ros2": "services.ros2.__main__"}


def parser() -> CommandParser:
    top = CommandParser(prog="zencomp", description="Simulate, run and evaluate mobile-robot "
                        "software as Zenoh services.")
    sub = top.add_subparsers(dest="command", required=True)
    for module in COMMANDS:
        importlib.import_module(module).add_parsers(sub)
    return top


SIGPIPE_EXIT = 141  # 128 + SIGPIPE: what a shell reports for a program a closed pipe ended


def _stdout_closed() -> bool:
    """Whether standard output is a pipe whose reader has gone (POLLERR on its end)."""
    try:
        poll = select.poll()
        poll.register(sys.stdout.fileno(), select.POLLOUT)
        return any(events & select.POLLERR for _, events in poll.poll(0))
    except (OSError, ValueError, AttributeError):  # no fd (a captured stream), or no poll
        return True


def main(argv: list[str] | None = None) -> int:
    """Run one command; a reader that stops early (``| head``) ends it quietly, exit 141."""
    try:
        try:
            return dispatch(sys.argv[1:] if argv is None else argv)
        finally:  # --help exits too: a closed pipe shows here, not at exit past this handler
            sys.stdout.flush()
    except BrokenPipeError:
        if not _stdout_closed():
            raise  # another pipe (a socket, a child's): a real error, with its traceback
        # Nobody reads standard output any more: point it at /dev/null so that Python's
        # own flush at exit finds nothing to complain about, and stop.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
        return SIGPIPE_EXIT


def dispatch(argv: list[str]) -> int:
    if argv[:1] and argv[0] in OWN_PARSERS:  # its own parser, flags and --help included
        return importlib.import_module(OWN_PARSERS[argv[0]]).main(argv[1:])
    args = parser().parse_args(argv)
    args.argv = argv
    try:
        return args.run(args)
    except ConfigError as exc:
        print(f"zencomp {args.command}: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
