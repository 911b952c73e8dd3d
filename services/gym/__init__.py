"""zencomp's Gymnasium environments: importing this package registers them.

``import services.gym`` makes ``zencomp/Coverage-v0`` and ``zencomp/Doors-v0`` known to
Gymnasium; in spawned vector-environment workers, the id ``services.gym:zencomp/Coverage-v0``
imports it first. The environments are in :mod:`services.gym.envs`, which Gymnasium imports
on the first ``make``; the native vector environments (``make_vec(...,
vectorization_mode="vector_entry_point")``) in :mod:`services.gym.vector`.
"""

import gymnasium

NAMESPACE = "zencomp"  # Gymnasium ids are namespace/Name-vN (not Zenoh keys)
GYM_ENVS = {f"{NAMESPACE}/Coverage-v0": "Coverage", f"{NAMESPACE}/Doors-v0": "Doors"}

for _env_id, _name in GYM_ENVS.items():
    if _env_id not in gymnasium.registry:
        gymnasium.register(_env_id, entry_point=f"services.gym.envs:{_name}Env",
                           vector_entry_point=f"services.gym.vector:{_name}VectorEnv")
