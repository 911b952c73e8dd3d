"""Camera service: a 360-degree colour panorama rendered from the latest ground-truth pose.

Subscribes: robot/<id>/sim/pose (Pose, latest only)
Publishes:  robot/<id>/camera/image (CameraImage, JPEG by default), stamped with the pose's t
"""

from services.core.mains import sensor_main

if __name__ == "__main__":
    raise SystemExit(sensor_main("camera", __doc__))
