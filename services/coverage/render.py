"""Draws a coverage trial as a PNG map: room, obstacles, tiles, swept floor, trajectory."""

from __future__ import annotations

import cv2
import numpy as np

from services.coverage.evaluator import CoverageEvaluator

PX_PER_M = 80
COLOURS = {  # BGR
    "background": (255, 255, 255), "unreachable": (225, 225, 225), "obstacle": (60, 60, 60),
    "swept": (245, 215, 170), "tile": (0, 140, 255), "trajectory": (160, 60, 0),
    "start": (0, 160, 0), "text": (20, 20, 20),
}


def render_map(ev: CoverageEvaluator, title: str) -> np.ndarray:
    """An image of the trial, world +y up."""
    grid = ev.grid
    h, w = grid.rows * grid.cell_m * PX_PER_M, grid.cols * grid.cell_m * PX_PER_M
    img = np.full((int(h), int(w), 3), COLOURS["background"], dtype=np.uint8)
    scale = grid.cell_m * PX_PER_M

    def px(x: float, y: float) -> tuple[int, int]:
        return (int(round((x - grid.x0_m) * PX_PER_M)),
                int(round(h - (y - grid.y0_m) * PX_PER_M)))

    def paint(mask: np.ndarray, colour: tuple[int, int, int]) -> None:
        big = cv2.resize(mask, (img.shape[1], img.shape[0]), interpolation=cv2.INTER_NEAREST)
        img[np.flipud(big) > 0] = colour

    paint(1 - ev.reach.floor, COLOURS["unreachable"])
    paint(ev.swept & ev.reach.floor, COLOURS["swept"])
    for tiles, visited in zip(ev.tiles, ev.visited, strict=True):
        x0, y0 = tiles.origin
        for row, col in zip(*np.nonzero(visited), strict=True):
            a = px(x0 + col * tiles.tile_m, y0 + (row + 1) * tiles.tile_m)
            b = px(x0 + (col + 1) * tiles.tile_m, y0 + row * tiles.tile_m)
            cv2.rectangle(img, a, b, COLOURS["tile"], 2)
    for _, poly in ev.world.obstacles():
        cv2.fillConvexPoly(img, np.array([px(x, y) for x, y in poly], np.int32),
                           COLOURS["obstacle"])
    if len(ev.trajectory) > 1:
        line = np.array([px(x, y) for _, x, y in ev.trajectory], np.int32)
        cv2.polylines(img, [line], False, COLOURS["trajectory"], 2, cv2.LINE_AA)
    cv2.circle(img, px(ev.start.x, ev.start.y), int(scale * 3), COLOURS["start"], -1)
    cv2.putText(img, title, (10, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.6, COLOURS["text"], 1,
                cv2.LINE_AA)
    return img
