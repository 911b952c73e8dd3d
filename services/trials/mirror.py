"""Mirrors a lock-step trial onto Zenoh so anyone can watch a fast trial live.

A sink of the lock-step router: it publishes every message the trial's parts
produce, unchanged, under ``trials/<campaign>/<trial>/robot/<id>/...``.
"""

from __future__ import annotations

import zenoh

from shared import keys
from shared.bus import Bus
from shared.keys import Topic
from shared.messages import Message


class TrialMirror:
    """Publishes each routed message on the trial's mirrored key."""

    def __init__(self, session: zenoh.Session, campaign: str, trial_id: str,
                 robot_id: str = keys.DEFAULT_ROBOT_ID) -> None:
        self.bus = Bus(session, robot_id, prefix=keys.trial_prefix(campaign, trial_id))

    def __call__(self, topic: Topic, msg: Message) -> None:
        self.bus.publish(topic, msg)
