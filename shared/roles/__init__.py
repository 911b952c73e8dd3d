"""The parts a trial is made of, as small interfaces: sensor, controller, evaluator, task.

Each role is a protocol with no Zenoh in it, plus the node that drives it on
messages. The lock-step harness (``services.trials.lockstep``) and the service shell
(``shared.bus.service.serve``) drive the very same nodes, so a part behaves alike in a
fast trial and behind the bus.
"""
