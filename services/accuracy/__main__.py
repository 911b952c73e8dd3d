"""Accuracy service: scores a localiser live against the ground truth (the localise tasks).

Subscribes: robot/<id>/sim/pose, robot/<id>/odom, robot/<id>/localiser/pose,
            robot/<id>/controller/state (waypoint arrivals in closed loop), all in order
Writes:     <out>/<name>.json and <out>/<name>.png when the trial ends (or on stop)
"""

from services.shells import evaluator_main

if __name__ == "__main__":
    raise SystemExit(evaluator_main("accuracy", __doc__))
