"""The ground and object classes a pixel or a ground point can have, and their colours.

The classes are the paper's dominant colours (Fig. 3b): black road, white lines, red
obstacles (the other E-pucks' bounding boxes), green grass, blue boundary markers; ``SKY`` is
what a ray meets when it meets nothing (above the horizon or beyond the far clip).
"""

from __future__ import annotations

import numpy as np

ROAD, LINE, OBSTACLE, GRASS, MARKER, SKY = range(6)
CLASS_NAMES = ("road", "line", "obstacle", "grass", "marker", "sky")
N_CLASSES = len(CLASS_NAMES)

#: The classes that make up a region's state, in this order (markers and sky are left out).
STATE_CLASSES = (ROAD, LINE, OBSTACLE, GRASS)

#: RGB of each class, as drawn in the PyBullet scene and in pictures.
COLOURS = np.array(
    [
        (20, 20, 20),  # road: black
        (245, 245, 245),  # line: white
        (220, 30, 30),  # obstacle: red
        (40, 150, 40),  # grass: green
        (30, 60, 220),  # marker: blue
        (150, 200, 240),  # sky: light blue (the background of pictures)
    ],
    dtype=np.uint8,
)

#: The colours a rendered pixel is compared with (sky is the background, told by segmentation).
_CLASSIFY = COLOURS[:SKY].astype(np.int32)


def classify_rgb(rgb: np.ndarray) -> np.ndarray:
    """Class of each pixel of an (H, W, 3) image by its nearest palette colour."""
    diff = rgb[..., None, :3].astype(np.int32) - _CLASSIFY
    return np.argmin((diff * diff).sum(-1), axis=-1).astype(np.uint8)


def colour_of(classes: np.ndarray) -> np.ndarray:
    """(…, 3) uint8 RGB image of a class map."""
    return COLOURS[classes]
