"""Mirrors trials and campaigns onto Zenoh so anyone can watch them wherever they run.

:class:`TrialMirror`, a sink of the lock-step dispatcher, publishes every message a
trial's parts produce, unchanged, under ``trials/<campaign>/<trial>/robot/<id>/...``.
:class:`CampaignMirror` publishes a campaign's progress and results under
``trials/<campaign>/progress`` and ``.../result``.
"""

from __future__ import annotations

import json

import zenoh

from shared import campaign_messages as cm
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


class CampaignMirror:
    """Publishes a campaign's progress and each result it records, for any Zenoh client."""

    def __init__(self, session: zenoh.Session, campaign: str, total: int) -> None:
        self.progress = session.declare_publisher(keys.campaign_key(campaign, "progress"))
        self.results = session.declare_publisher(keys.campaign_key(campaign, "result"))
        self.total, self.done, self.failed = total, 0, 0

    def __call__(self, result: dict) -> None:
        self.done += 1
        self.failed += bool(result.get("failed"))
        trial_id = result["trial_id"]
        self.results.put(cm.TrialOutcome(t=0.0, trial_id=trial_id,
                                         result_json=json.dumps(result)).to_bytes())
        self.progress.put(cm.CampaignProgress(t=0.0, done=self.done, total=self.total,
                                              failed=self.failed, trial_id=trial_id).to_bytes())
