"""A node: what the lock-step loop and the service shell both drive.

A node declares the topics it receives, takes one message at a time and returns
the messages it produces. It never publishes by itself, so the same node runs
in-process (messages routed by the harness) or behind the bus (``serve``).
"""

from __future__ import annotations

from typing import Protocol

from shared.keys import Topic
from shared.messages import Message

Output = tuple[Topic, Message]


class Node(Protocol):
    """One part of a running system, seen from whatever moves its messages."""

    name: str                    # service name: liveliness token, logs, timing
    inputs: tuple[Topic, ...]    # topics it receives; ties in time go in this order
    latest_only: bool            # True: only the newest message of each topic matters

    def receive(self, topic: Topic, msg: Message) -> list[Output]:
        """Take one message; return what to publish because of it."""
        ...

    @property
    def done(self) -> bool:
        """True once the node has nothing more to do (an evaluator whose trial ended)."""
        ...

    def close(self) -> None:
        """Release what the node holds (physics clients, files)."""
        ...
