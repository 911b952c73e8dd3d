"""Crossing service: scores a door-crossing trial live from the ground truth (the doors task).

Subscribes: robot/<id>/sim/pose, robot/<id>/sim/contact, robot/<id>/controller/state
Writes:     <out>/<name>.json and <out>/<name>.png when the trial ends (or on stop)
"""

from services.shells import evaluator_main

if __name__ == "__main__":
    raise SystemExit(evaluator_main("crossing", __doc__))
