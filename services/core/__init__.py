"""What every part stands on: the registry of parts, plug-in loading, the part services'
mains (``python -m services.<part>``) and the PyBullet scene the simulator and sensors share.
"""
