"""Localiser service: the robot's pose in the known room from LiDAR corners.

Subscribes: robot/<id>/lidar/scan (LidarScan, latest only), robot/<id>/odom (Odometry)
Publishes:  robot/<id>/localiser/pose (LocaliserPose), robot/<id>/localiser/features
            (LocaliserFeatures), stamped with the scan's sim time
"""

from services.core.mains import estimator_main

if __name__ == "__main__":
    raise SystemExit(estimator_main("localiser", __doc__))
