"""zencomp's shared core: keys, messages, bus helper, geometry, worlds and LiDAR filters."""
