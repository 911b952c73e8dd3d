"""The ``zencomp`` command line: ``main`` dispatches, each other module is a command.

``tools`` (keys, echo), ``teleop``, ``doctor``, ``health``, ``scaffold`` (new), ``trial``
(trial, campaign, worker), ``worlds`` (world list, world generate). ``up`` is in
:mod:`services.up`; ``record``, ``replay`` and ``info`` in :mod:`services.record.commands`;
``foxglove`` and ``ros2`` are those services' own ``__main__``.
"""
