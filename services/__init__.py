"""zencomp services: each sub-package runs as ``python -m services.<name>``.

Code that has imported Gymnasium finds zencomp's environments (``zencomp/Coverage-v0``,
``zencomp/Doors-v0``) registered on import of this package; the id prefixed with
``services:`` registers them itself, in any import order and in spawned vector-environment
workers. Nothing here loads Gymnasium for anyone else.
"""

import sys

if "gymnasium" in sys.modules:
    from services.registry import register_gym_envs

    register_gym_envs()
