"""A top-down picture of a world: walls and boxes drawn, world metres mapped to pixels."""

from __future__ import annotations

import cv2
import numpy as np

from shared.world import World

OBSTACLE_BGR = (60, 60, 60)
TITLE_PX = 30  # room above the plan for a title line


class FloorPlan:
    """A white canvas around the world's walls and boxes (``margin_m`` beyond them)."""

    def __init__(self, world: World, px_per_m: float, margin_m: float = 0.3) -> None:
        corners = np.vstack([poly for _, poly in world.obstacles()])
        self.lo = corners.min(axis=0) - margin_m
        hi = corners.max(axis=0) + margin_m
        self.px_per_m = px_per_m
        w, self.h = (int(v) for v in np.ceil((hi - self.lo) * px_per_m))
        self.img = np.full((self.h + TITLE_PX, w, 3), 255, np.uint8)
        for _, poly in world.obstacles():
            cv2.fillConvexPoly(self.img, self.polygon(poly), OBSTACLE_BGR)

    def px(self, x: float, y: float) -> tuple[int, int]:
        """Pixel of a world point (image rows grow downward, world y upward)."""
        return (int((x - self.lo[0]) * self.px_per_m),
                int(self.h + TITLE_PX - (y - self.lo[1]) * self.px_per_m))

    def polygon(self, points) -> np.ndarray:
        return np.array([self.px(x, y) for x, y in points], np.int32)

    def title(self, text: str) -> None:
        cv2.putText(self.img, text, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (20, 20, 20), 1,
                    cv2.LINE_AA)


CAPTION_PX = 30
CAPTION_BGR = (0, 190, 255)  # amber: a result that did not run to its end


def with_caption(img: np.ndarray, text: str) -> np.ndarray:
    """``img`` with an amber band below it that holds ``text`` (why the picture is partial)."""
    band = np.full((CAPTION_PX, img.shape[1], 3), CAPTION_BGR, np.uint8)
    cv2.putText(band, text, (8, 21), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (20, 20, 20), 1,
                cv2.LINE_AA)
    return np.vstack([img, band])
