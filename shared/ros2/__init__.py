"""The ROS 2 side of the bus: rmw_zenoh's names, attachments and messages, with no Zenoh in it.

``names`` spells rmw_zenoh's data keys, liveliness tokens and QoS strings; ``attachment``
packs the 33 bytes every sample carries; ``convert`` turns zencomp's messages into ROS 2
messages (``rosbags`` holds the definitions, serialises CDR and computes the type hashes).
"""
