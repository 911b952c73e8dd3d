"""LiDAR service: casts a 3D scan from the latest ground-truth pose at a sim-time rate.

Subscribes: robot/<id>/sim/pose (Pose, latest only)
Publishes:  robot/<id>/lidar/scan (LidarScan), stamped with the pose's sim time
"""

from services.core.mains import sensor_main

if __name__ == "__main__":
    raise SystemExit(sensor_main("lidar", __doc__))
