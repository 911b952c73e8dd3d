"""Controller service: a registered autonomous controller (default: the sweeping FSM).

Subscribes: the controller's inputs (the sweep FSM: robot/<id>/lidar/scan, latest only)
Publishes:  robot/<id>/cmd/auto (VelocityCommand) and its state messages
            (the sweep FSM: robot/<id>/controller/state)
"""

from services.core.mains import controller_main

if __name__ == "__main__":
    raise SystemExit(controller_main(__doc__))
