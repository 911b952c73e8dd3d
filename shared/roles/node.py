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


class RunWatch:
    """Notices a new simulator run: a new ``run`` identity, or sim time going backwards."""

    def __init__(self) -> None:
        self.run: str | None = None
        self.last_t: float | None = None

    def check(self, msg: Message) -> str | None:
        """Why ``msg`` belongs to another run than the messages before it, or None.

        Messages without a ``run`` field (scans, images) are judged by time alone.
        """
        run = getattr(msg, "run", None)
        reason = None
        if run is not None and self.run is not None and run != self.run:
            reason = (f"the simulator restarted (run {self.run or '-'} -> {run or '-'}) "
                      f"after t={self.last_t:.2f} s")
        elif self.last_t is not None and msg.t < self.last_t - 1e-9:
            reason = f"sim time went back from {self.last_t:.2f} s to {msg.t:.2f} s"
        self.run = run if run is not None else self.run
        self.last_t = msg.t
        return reason
