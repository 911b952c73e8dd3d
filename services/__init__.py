"""zencomp services: each sub-package runs as ``python -m services.<name>``.

The Gymnasium environments register on ``import services.gym`` (see that module).
"""
