"""``zencomp up``: the command, the stack it starts, and what keeps that stack honest.

``command`` (flags and config), ``stack`` (every service and its settings, also the source of
``compose.yaml``), ``launcher`` (children as local processes), ``supervisor`` (restarts),
``preflight`` (checks before anything starts), ``given_up`` (the announcement of a service
that stopped for good) and ``results_owner`` (the compose one-shot that owns ``/results``).
"""
