"""Bilinear sampling of images and grids at float pixel coordinates, clamped to the border.

`_corners` and `_blend` are the two halves (the corner indices and fractions, the blend of the
four gathered values) for callers that gather values of their own (vision/edges.py's gradient
magnitude, vision/pose.py's distance maps).
"""

from __future__ import annotations

import numpy as np


def _corners(x: np.ndarray, y: np.ndarray, h: int, w: int):
    """Bilinear sampling of an (h, w) grid at float pixels (x, y) (n,), clamped to the border:
    the flat index (n,) of each sample's top-left grid point and its fractions fx, fy (n,)."""
    x = np.clip(x, 0.0, w - 1.001)
    y = np.clip(y, 0.0, h - 1.001)
    x0 = x.astype(np.int32)
    y0 = y.astype(np.int32)
    return y0 * w + x0, x - x0, y - y0


def _blend(a, b, c, d, fx, fy):
    """The bilinear blend of the four corner values (top-left, top-right, bottom-left,
    bottom-right) with the fractions fx, fy of `_corners`."""
    return (a * (1 - fx) + b * fx) * (1 - fy) + (c * (1 - fx) + d * fx) * fy


def _bilinear(img: np.ndarray, x: np.ndarray, y: np.ndarray, scale: float | None = None):
    """img (h, w) or (h, w, c) sampled at float coordinates (n,), clamped to the border.

    With `scale`, the gathered values are first converted to float32 and multiplied by it
    (the same as sampling img.astype(float32) * scale, without converting the whole image)."""
    h, w = img.shape[:2]
    i, fx, fy = _corners(x, y, h, w)
    if img.ndim == 3:
        fx = fx[:, None]
        fy = fy[:, None]
    flat = img.reshape(h * w, *img.shape[2:])
    v = np.take(flat, np.concatenate((i, i + 1, i + w, i + w + 1)), axis=0)
    if scale is not None:
        v = v.astype(np.float32) * scale
    a, b, c, d = v.reshape(4, len(i), *img.shape[2:])
    return _blend(a, b, c, d, fx, fy)
