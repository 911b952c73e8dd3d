"""Coverage service (the original "Aspirator"): scores a trial from ground truth.

Subscribes: robot/<id>/sim/pose (all poses, in order), robot/<id>/sim/contact
Publishes:  robot/<id>/coverage/stats (CoverageStats, 1 Hz of sim time)
Writes:     <out>/<name>.json and <out>/<name>.png when the trial ends (or on stop)
"""

from services.shells import evaluator_main

if __name__ == "__main__":
    raise SystemExit(evaluator_main("coverage", __doc__))
