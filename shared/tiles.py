"""The original's coverage tiles: a grid over each room, shared by the evaluator and the views.

The coverage evaluator counts visits on these tiles; the web view and the Foxglove
bridge draw the same grid, so all three agree tile for tile.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.world import Room, World

TILE_M = 0.5  # side of the original's tiles (200 in the 10 x 5 m room)


@dataclass(frozen=True)
class TileGrid:
    """The tiles of one room: index <-> the region a point must be in to count."""

    room: Room
    tile_m: float
    original: bool

    @property
    def shape(self) -> tuple[int, int]:
        nx, ny = (int(round(s / self.tile_m)) for s in self.room.size_m)
        return ny, nx

    @property
    def origin(self) -> tuple[float, float]:
        """World position of tile (0, 0)'s lower-left corner."""
        left = self.room.center[0] - self.room.size_m[0] / 2
        bottom = self.room.center[1] - self.room.size_m[1] / 2
        shift = self.tile_m / 2 if self.original else 0.0
        return left - shift, bottom - shift

    def tile_of(self, x: float, y: float) -> tuple[int, int] | None:
        """(row, col) of the tile holding one point, or None outside the grid."""
        x0, y0 = self.origin
        col, row = int((x - x0) // self.tile_m), int((y - y0) // self.tile_m)
        ny, nx = self.shape
        return (row, col) if 0 <= row < ny and 0 <= col < nx else None

    def index(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(row, col, valid) of the tile holding each point."""
        x0, y0 = self.origin
        col = np.floor((np.asarray(x) - x0) / self.tile_m).astype(int)
        row = np.floor((np.asarray(y) - y0) / self.tile_m).astype(int)
        ny, nx = self.shape
        return row, col, (row >= 0) & (row < ny) & (col >= 0) & (col < nx)


def room_tiles(world: World, tile_m: float = TILE_M, original: bool = True) -> list[TileGrid]:
    """One grid per room, as the coverage evaluator lays them by default."""
    return [TileGrid(room, tile_m, original) for room in world.rooms]
