"""Foxglove: zencomp runs in Foxglove or Lichtblick, recorded and live."""
