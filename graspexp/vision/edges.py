"""2-D edges of a rectified image (step 1 of the 3-D edge descriptors, see
vision/stereo_edges.py) and the settings of the whole pipeline (`EdgeParams`).

Canny on the colour gradient (per pixel, the channel where it is strongest); each edge pixel
gets a sub-pixel position along its gradient (parabola through the gradient magnitude), a unit
normal n (the gradient direction) and the colours sampled `colour_offset_px` pixels on either
side along +n and -n.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import cv2
import numpy as np

from graspexp.vision.bilinear import _bilinear, _blend, _corners

__all__ = ["EdgeParams", "Edges2D", "detect_edges", "edge_mask"]


@dataclass(frozen=True)
class EdgeParams:
    """Settings of edge detection, stereo matching and descriptor pooling (pixels, metres)."""

    canny_low: float = 20.0
    canny_high: float = 60.0
    colour_offset_px: float = 3.0
    min_chain: int = 12  # connected edge chains shorter than this (pixels) are texture specks
    min_row_angle_deg: float = 15.0  # edges closer than this to the epipolar rows are skipped
    max_normal_diff_deg: float = 20.0
    max_colour_diff: float = 0.12  # mean absolute difference, colours in [0, 1]
    uniqueness: float = 0.7  # best cost < uniqueness * second best
    min_depth: float = 0.25
    max_depth: float = 2.0
    voxel: float = 0.004
    min_points: int = 2
    min_linearity: float = 0.8
    half_window: int = 8  # pixels each side along the 2-D edge for the disparity line fit
    max_disparity_residual: float = 0.6  # px from the window's median
    min_support: int = 5  # matched pixels needed in the window
    floor_band: float = 0.003  # descriptors below this height (m) are floor
    floor_tolerance_px: float = 0.6  # edge pixels this close to the floor's disparity are floor
    max_object_height: float = 0.30  # m above the floor: the top of the disparity search
    workspace: tuple[float, float, float, float] | None = (0.15, 0.75, -0.40, 0.40)
    # (x_min, x_max, y_min, y_max) world metres: edges outside its image are ignored


class Edges2D(NamedTuple):
    """Edge pixels of one rectified image: n of them."""

    x: np.ndarray  # (n,) sub-pixel column
    y: np.ndarray  # (n,) row (integer valued, the epipolar line)
    normal: np.ndarray  # (n, 2) unit gradient direction (towards brighter)
    colours: np.ndarray  # (n, 2, 3) colours in [0, 1] on the +normal and -normal sides


class _Gradient(NamedTuple):
    """Sobel gradient (3 x 3) of an RGB image, each channel: gx, gy (h, w, 3) int16 (exact
    integers). Per pixel, the channel where the gradient is strongest gives the gradient (a
    red object on a grey-green floor can have no contrast in grey); ties go to the first
    channel. Evaluated only at the pixels asked for."""

    gx: np.ndarray
    gy: np.ndarray

    def _pick(self, i: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """gx, gy (n,) int32 of the strongest channel at flat pixel indices i (n,) and the
        squared magnitude (n,) int32."""
        h, w = self.gx.shape[:2]
        gx = np.take(self.gx.reshape(h * w, 3), i, axis=0).astype(np.int32)
        gy = np.take(self.gy.reshape(h * w, 3), i, axis=0).astype(np.int32)
        sq = gx * gx + gy * gy
        s0, s1, s2 = sq.T
        k = np.where((s0 >= s1) & (s0 >= s2), 0, np.where(s1 >= s2, 1, 2))  # first of equal maxima
        rows = np.arange(len(k))
        return gx[rows, k], gy[rows, k], sq[rows, k]

    def _top(self, i: np.ndarray) -> np.ndarray:
        """The strongest channel's squared magnitude (n,) int32 at flat pixel indices i."""
        h, w = self.gx.shape[:2]
        gx = np.take(self.gx.reshape(h * w, 3), i, axis=0).astype(np.int32)
        gy = np.take(self.gy.reshape(h * w, 3), i, axis=0).astype(np.int32)
        sq = gx * gx + gy * gy
        return np.maximum(np.maximum(sq[:, 0], sq[:, 1]), sq[:, 2])

    def at(self, ys: np.ndarray, xs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """gx, gy and the magnitude (n,) float32 at pixels (ys, xs)."""
        gx, gy, sq = self._pick(ys * self.gx.shape[1] + xs)
        return gx.astype(np.float32), gy.astype(np.float32), np.sqrt(sq.astype(np.float32))

    def magnitude(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """The float32 magnitude sampled bilinearly at float pixels (x, y) (n,), clamped to
        the border (as `_bilinear` samples an image of it); (n,) float64."""
        h, w = self.gx.shape[:2]
        i, fx, fy = _corners(x, y, h, w)
        corners = np.concatenate((i, i + 1, i + w, i + w + 1))
        a, b, c, d = np.sqrt(self._top(corners).astype(np.float32)).reshape(4, len(i))
        return _blend(a, b, c, d, fx, fy)


def _colour_gradient(image: np.ndarray) -> _Gradient:
    """The per-channel Sobel gradient of an RGB image (h, w, 3) uint8 (see `_Gradient`)."""
    gx = cv2.Sobel(image, cv2.CV_16S, 1, 0, ksize=3)
    gy = cv2.Sobel(image, cv2.CV_16S, 0, 1, ksize=3)
    return _Gradient(gx, gy)


def _canny(image: np.ndarray, params: EdgeParams, gradient: bool = True):
    """Chain-filtered Canny mask (h, w) uint8 of the colour gradient (OpenCV's Canny of a
    colour image takes, per pixel, the channel with the largest gradient), and the gradient of
    the slightly blurred image (`_Gradient`; None without `gradient`) used for normals and
    sub-pixel positions, and the mask's pixels (rows, columns) in row-major order."""
    edges = cv2.Canny(image, params.canny_low, params.canny_high, L2gradient=True)
    grad = _colour_gradient(cv2.GaussianBlur(image, (3, 3), 0)) if gradient else None
    border = int(np.ceil(params.colour_offset_px)) + 2
    edges[:border] = 0
    edges[-border:] = 0
    edges[:, :border] = 0
    edges[:, -border:] = 0
    ys, xs = _nonzero(edges)
    if params.min_chain > 1 and len(ys):
        # Chain sizes: the pixels per 8-connected component (its label), counted over the
        # edge pixels (cheaper than connectedComponentsWithStats' boxes and centroids).
        # (16-bit labels where there cannot be 2^16 components: half the memory.)
        ltype = cv2.CV_16U if len(ys) < (1 << 16) - 1 else cv2.CV_32S
        n_cc, labels = cv2.connectedComponents(edges, connectivity=8, ltype=ltype)
        lab = labels[ys, xs]
        small = np.bincount(lab, minlength=n_cc) < params.min_chain
        small[0] = False
        drop = small[lab]
        edges[ys[drop], xs[drop]] = 0
        keep = ~drop
        return edges, grad, (ys[keep], xs[keep])
    return edges, grad, (ys, xs)


def _nonzero(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows and columns (n,) of the non-zero pixels of a uint8 mask, in row-major order (as
    np.nonzero gives them)."""
    pts = cv2.findNonZero(mask)
    if pts is None:
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    pts = pts.reshape(-1, 2).astype(np.intp)
    return pts[:, 1], pts[:, 0]


def edge_mask(image: np.ndarray, params: EdgeParams = EdgeParams()) -> np.ndarray:
    """2-D edge pixels (h, w) bool of an RGB image: Canny without short chains, all directions."""
    return _canny(image, params, gradient=False)[0] > 0


def detect_edges(image: np.ndarray, params: EdgeParams = EdgeParams(), _canny_out=None) -> Edges2D:
    """Edge pixels of an RGB image (h, w, 3) uint8, with sub-pixel columns (see module doc)."""
    _edges, grad, (ys, xs) = _canny_out if _canny_out is not None else _canny(image, params)
    ngx, ngy, m0 = grad.at(ys, xs)
    keep = m0 > 1e-3
    ys, xs, ngx, ngy, m0 = ys[keep], xs[keep], ngx[keep], ngy[keep], m0[keep]
    nx = ngx / m0
    ny = ngy / m0
    row_sin = np.sin(np.radians(params.min_row_angle_deg))
    keep = np.abs(nx) > row_sin
    ys, xs, nx, ny, m0 = ys[keep], xs[keep], nx[keep], ny[keep], m0[keep]
    xf = xs.astype(float)
    yf = ys.astype(float)
    mp, mm = grad.magnitude(
        np.concatenate((xf + nx, xf - nx)), np.concatenate((yf + ny, yf - ny))
    ).reshape(2, len(xf))
    denom = mp - 2.0 * m0 + mm
    with np.errstate(divide="ignore", invalid="ignore"):
        delta = np.where(denom < -1e-6, 0.5 * (mm - mp) / denom, 0.0)
    delta = np.clip(delta, -0.75, 0.75)
    # The edge line n . (q - (p + delta n)) = 0 crosses row y at x = px + delta / nx.
    x_sub = xf + delta / nx
    k = params.colour_offset_px
    kx, ky = k * nx, k * ny
    colours = _bilinear(
        image, np.concatenate((xf + kx, xf - kx)), np.concatenate((yf + ky, yf - ky)), 1.0 / 255.0
    )  # (2n, 3): the +normal side, then the -normal side
    return Edges2D(
        x_sub,
        ys.astype(np.int32),
        np.stack([nx, ny], 1),
        colours.reshape(2, len(xf), 3).transpose(1, 0, 2).copy(),
    )
