"""The colour patch detector (the original's ``check_color_patch_in_image``), with OpenCV.

The panorama is cropped to the original's region of interest (an eighth of the width
off each side, a quarter of the height off top and bottom), thresholded in HSV, and
the blob's centroid decides: found if enough pixels match, centred if the centroid
lies within a tenth of the ROI's width of its middle, and on which side it lies.
The original's minimum pixel counts (1000 for red, 200 for green) were counted in the
ROI of its 1920 x 960 panorama (1440 x 480 pixels); they are kept here as those
fractions of the ROI, so they mean the same at any image size.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from shared.config import ConfigError, check_numbers


@dataclass(frozen=True)
class HsvRange:
    """OpenCV HSV (H in 0..179): hue intervals and saturation and value minimums."""

    hues: tuple[tuple[int, int], ...]
    s_min: int
    v_min: int


COLOURS = {"red": HsvRange(((0, 10), (160, 179)), 100, 100),
           "green": HsvRange(((40, 80),), 50, 50)}
ORIGINAL_ROI_PX = 1440 * 480  # the ROI of the original's 1920 x 960 panorama
MIN_FRACTION = {"red": 1000 / ORIGINAL_ROI_PX, "green": 200 / ORIGINAL_ROI_PX}


@dataclass(frozen=True)
class PatchConfig:
    """ROI margins, minimum blob sizes and the centred rule."""

    roi_side_fraction: float = 1 / 8
    roi_top_fraction: float = 1 / 4
    centred_fraction: float = 1 / 10
    min_fraction_red: float = MIN_FRACTION["red"]
    min_fraction_green: float = MIN_FRACTION["green"]

    def __post_init__(self) -> None:
        check_numbers(self)
        if self.roi_side_fraction >= 0.5 or self.roi_top_fraction >= 0.5:
            raise ConfigError("PatchConfig: ROI margins must leave part of the image")

    def min_fraction(self, colour: str) -> float:
        return self.min_fraction_red if colour == "red" else self.min_fraction_green


@dataclass(frozen=True)
class PatchResult:
    """What the detector saw of one colour."""

    found: bool
    centred: bool
    direction: int              # -1: the blob is left of the middle (turn left), +1: right
    pixels: int
    box: tuple[int, int, int, int] = (0, 0, 0, 0)  # x, y, w, h in panorama pixels
    bearing_rad: float = 0.0    # robot-frame azimuth of the centroid (+ = left)


def colour_mask(bgr: np.ndarray, colour: str) -> np.ndarray:
    """Pixels of ``colour`` (uint8 0/255) in a BGR image."""
    if colour not in COLOURS:
        raise ConfigError(f"unknown patch colour {colour!r}; use one of {sorted(COLOURS)}")
    spec = COLOURS[colour]
    hsv = cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV)
    mask = np.zeros(bgr.shape[:2], np.uint8)
    for lo, hi in spec.hues:
        mask |= cv2.inRange(hsv, (lo, spec.s_min, spec.v_min), (hi, 255, 255))
    return mask


def detect_patch(bgr: np.ndarray, colour: str, config: PatchConfig) -> PatchResult:
    """Find the ``colour`` patch in a panorama (centre column = robot forward)."""
    h, w = bgr.shape[:2]
    x0, y0 = int(w * config.roi_side_fraction), int(h * config.roi_top_fraction)
    roi = bgr[y0:h - y0, x0:w - x0]
    mask = colour_mask(roi, colour)
    pixels = int(cv2.countNonZero(mask))
    if pixels < config.min_fraction(colour) * mask.size or pixels == 0:
        return PatchResult(False, False, 1, pixels)
    moments = cv2.moments(mask, binaryImage=True)
    cx = moments["m10"] / moments["m00"]
    half = roi.shape[1] / 2
    bx, by, bw, bh = cv2.boundingRect(mask)
    bearing = math.pi - 2 * math.pi * (cx + x0 + 0.5) / w
    return PatchResult(found=True, centred=abs(cx - half) <= config.centred_fraction * roi.shape[1],
                       direction=-1 if cx < half else 1, pixels=pixels,
                       box=(bx + x0, by + y0, bw, bh), bearing_rad=bearing)
