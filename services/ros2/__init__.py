"""ROS 2 sees and drives the robot: rmw_zenoh's topics on the same bus.

Run as ``python -m services.ros2`` or ``zencomp ros2``.
"""
