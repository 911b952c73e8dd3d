"""Evaluator service: scores a live trial of one task from the ground truth.

``--task`` picks the task (coverage, doors, localise-*); the service answers on the
bus under that task's evaluator name (coverage, crossing or accuracy).

Subscribes: what the task's evaluator reads (robot/<id>/sim/pose, sim/contact, ...)
Publishes:  the task's figures (robot/<id>/coverage/stats for coverage)
Writes:     <out>/<UTC>-<run>/<name>.json (and pictures) when the trial ends or on stop
"""

from services.evaluator.live import evaluator_main

if __name__ == "__main__":
    raise SystemExit(evaluator_main(__doc__))
