"""zencomp's Gymnasium environments: importing this module registers them.

``import services.gym`` makes ``zencomp/Coverage-v0`` and ``zencomp/Doors-v0`` known to
Gymnasium; in spawned vector-environment workers, the id ``services.gym:zencomp/Coverage-v0``
imports it first. The environments are in :mod:`services.trials.gym_env`.
"""

from services.registry import GYM_ENVS, register_gym_envs

__all__ = ["GYM_ENVS"]

register_gym_envs()
