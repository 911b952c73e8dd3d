"""``zencomp keys`` and ``zencomp echo``: look at the key space and at live traffic."""

from __future__ import annotations

import argparse
import sys
import threading
from typing import Any, TextIO

from shared import keys
from shared.bus import add_zenoh_args, open_session, options_from_args, until_signalled
from shared.messages import Message, MessageError
from shared.terminal import shown


def print_keys(markdown: bool, out: TextIO = sys.stdout) -> None:
    """The key table: Markdown (as in docs/keys.md) or a compact text listing."""
    if markdown:
        out.write(keys.key_table_markdown())
        return
    for topic in keys.TOPICS:
        out.write(f"{topic.key('<id>'):<22} {topic.message.__name__:<16} "
                  f"from {topic.publisher}: {topic.summary}\n")
        for name, kind, unit, rng, doc in topic.message.describe():
            out.write(f"    {name:<10} {kind:<8} {unit or '-':<6} {rng:<22} {doc}\n")


def summarize(msg: Message) -> dict[str, Any]:
    """Field map fit for one printed line (points shown by their count only)."""
    fields = msg.to_dict()
    if "points" in fields:
        fields["points"] = f"<{len(fields['points']) // 12} points, float32 x y z>"
    return {k: round(v, 4) if isinstance(v, float) else v for k, v in fields.items()}


class _Echo:
    """Collects raw samples from a wildcard subscription for the printing loop."""

    def __init__(self) -> None:
        self.samples: list[tuple[str, bytes]] = []
        self.ready = threading.Condition()

    def on_sample(self, sample: Any) -> None:
        with self.ready:
            self.samples.append((str(sample.key_expr), sample.payload.to_bytes()))
            self.ready.notify()

    def take(self, timeout_s: float) -> list[tuple[str, bytes]]:
        with self.ready:
            if not self.samples:
                self.ready.wait(timeout_s)
            taken, self.samples = self.samples, []
        return taken


def echo(args: argparse.Namespace, stop: threading.Event, out: TextIO = sys.stdout) -> int:
    """Print decoded messages on ``args.key`` (wildcards allowed) until count or stop."""
    printed = 0
    sink = _Echo()
    with open_session(options_from_args(args), stop) as session:
        sub = session.declare_subscriber(args.key, sink.on_sample)
        while not stop.is_set() and (args.count == 0 or printed < args.count):
            for key, payload in sink.take(0.2):
                topic, name = keys.topic_for_key(key), shown(key)
                if topic is None:
                    out.write(f"{name}: {len(payload)} bytes (not a zencomp key)\n")
                else:
                    try:
                        out.write(f"{name}: {summarize(topic.message.from_bytes(payload))}\n")
                    except MessageError as exc:
                        out.write(f"{name}: MALFORMED ({shown(exc)})\n")
                out.flush()
                printed += 1
                if args.count and printed >= args.count:
                    break
        sub.undeclare()
    return 0


def add_parsers(sub: argparse._SubParsersAction) -> None:
    keys_cmd = sub.add_parser("keys", help="print the key table with fields and units")
    keys_cmd.add_argument("--markdown", action="store_true", help="Markdown, as in docs/keys.md")
    keys_cmd.set_defaults(run=lambda args: print_keys(args.markdown) or 0)
    echo_cmd = sub.add_parser("echo", help="print decoded messages live, like ros2 topic echo")
    echo_cmd.add_argument("key", help="key expression, e.g. robot/r0/sim/pose or robot/r0/**")
    echo_cmd.add_argument("--count", type=int, default=0,
                          help="stop after N messages (0 = never)")
    add_zenoh_args(echo_cmd)
    echo_cmd.set_defaults(run=run_echo)


def run_echo(args: argparse.Namespace) -> int:
    """``zencomp echo``: until Ctrl-C, SIGTERM or --count messages."""
    return until_signalled(echo, args)
