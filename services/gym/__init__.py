"""zencomp's Gymnasium environments: importing this package registers them.

``import services.gym`` makes ``zencomp/Coverage-v0`` and ``zencomp/Doors-v0`` known to
Gymnasium; in spawned vector-environment workers, the id ``services.gym:zencomp/Coverage-v0``
imports it first. The environments are in :mod:`services.gym.envs`, which Gymnasium imports
on the first ``make``.
"""

import gymnasium

NAMESPACE = "zencomp"  # Gymnasium ids are namespace/Name-vN (not Zenoh keys)
GYM_ENVS = {f"{NAMESPACE}/Coverage-v0": "services.gym.envs:CoverageEnv",
            f"{NAMESPACE}/Doors-v0": "services.gym.envs:DoorsEnv"}

for _env_id, _entry_point in GYM_ENVS.items():
    if _env_id not in gymnasium.registry:
        gymnasium.register(_env_id, entry_point=_entry_point)
