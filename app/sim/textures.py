"""Procedural object textures: random ellipses, rectangles, lines and text on a base colour (OpenCV).

Deterministic per seed: the same seed gives the same image bit for bit, different seeds differ.
Rich, non-periodic texture gives the stereo matcher and the bag-of-features SIFT keypoints
(FACTS: 35-55 per object at 640x480).
"""

from __future__ import annotations

import string

import cv2
import numpy as np
from numpy.typing import NDArray

from app.world import Texture

TEXTURE_SIZE_PX = 512
_FONTS = (cv2.FONT_HERSHEY_SIMPLEX, cv2.FONT_HERSHEY_DUPLEX, cv2.FONT_HERSHEY_COMPLEX, cv2.FONT_HERSHEY_TRIPLEX)
_LETTERS = string.ascii_uppercase + string.digits


def texture_seed(world_seed: int, object_index: int, texture: Texture) -> int:
    """The texture's own seed, or one derived from the world seed and the object's index."""
    if texture.seed is not None:
        return int(texture.seed)
    return int(np.random.SeedSequence([int(world_seed), 0x7E47, int(object_index)]).generate_state(1)[0])


def make_texture(
    texture: Texture, color: tuple[float, float, float], seed: int, size_px: int = TEXTURE_SIZE_PX
) -> NDArray[np.uint8]:
    """An RGB image (size, size, 3) uint8: ``texture.shapes`` shapes and ``texture.text_lines`` lines of text."""
    rng = np.random.default_rng(seed)
    base = np.clip(np.asarray(color, dtype=float) * 255.0, 0, 255)
    image = np.empty((size_px, size_px, 3), dtype=np.uint8)
    image[:] = base.astype(np.uint8)

    def colour() -> tuple[int, int, int]:
        # Mostly contrasting shades of the base colour, sometimes dark or light accents.
        if rng.random() < 0.3:
            value = rng.choice([20.0, 235.0])
            c = np.full(3, value) + rng.normal(0, 15, 3)
        else:
            c = base * rng.uniform(0.15, 1.6) + rng.normal(0, 40, 3)
        c = np.clip(c, 0, 255)
        return int(c[0]), int(c[1]), int(c[2])

    for _ in range(texture.shapes):
        kind = rng.integers(3)
        centre = (int(rng.integers(size_px)), int(rng.integers(size_px)))
        thickness = int(rng.choice([-1, -1, -1, 4, 8]))
        if kind == 0:
            axes = (int(rng.integers(12, size_px // 6)), int(rng.integers(12, size_px // 6)))
            cv2.ellipse(image, centre, axes, float(rng.uniform(0, 180)), 0, 360, colour(), thickness, cv2.LINE_AA)
        elif kind == 1:
            corner = (centre[0] + int(rng.integers(16, size_px // 4)), centre[1] + int(rng.integers(16, size_px // 4)))
            cv2.rectangle(image, centre, corner, colour(), thickness, cv2.LINE_AA)
        else:
            end = (int(rng.integers(size_px)), int(rng.integers(size_px)))
            cv2.line(image, centre, end, colour(), int(rng.integers(6, 16)), cv2.LINE_AA)
    for _ in range(texture.text_lines):
        text = "".join(rng.choice(list(_LETTERS), int(rng.integers(3, 8))))
        origin = (int(rng.integers(0, size_px // 2)), int(rng.integers(size_px // 8, size_px)))
        font = _FONTS[int(rng.integers(len(_FONTS)))]
        cv2.putText(image, text, origin, font, float(rng.uniform(1.0, 2.2)), colour(), int(rng.integers(2, 5)), cv2.LINE_AA)
    return image
