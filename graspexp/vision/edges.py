"""3-D edge descriptors from a stereo pair, in the spirit of the paper's ECV descriptors (§4.3).

Pipeline (all on the rectified pair, see camera.StereoCalibration):

1. 2-D edges: Canny on the colour gradient (per pixel, the channel where it is strongest);
   each edge pixel gets a sub-pixel position along its gradient (parabola through the
   gradient magnitude), a unit normal n (the gradient direction) and the colours sampled
   `colour_offset_px` pixels on either side along +n and -n.
2. Stereo matching along epipolar lines (rectified rows): a left edge pixel is matched to the
   right edge pixels of the same row within the disparity range, with the same polarity, a
   similar normal and similar side colours; the best one must be clearly better than the
   second best. Edges nearly parallel to the rows (ambiguous along the epipolar line) are
   skipped.
3. Triangulation: depth Z = f b / d. The 3-D tangent is the intersection of the two planes
   back-projected from the left and the right 2-D edge lines, t = (K^T l_L) x (K^T l_R).
4. Descriptors: edge points are pooled in voxels of `voxel` metres; each voxel gives one
   descriptor: the mean position, the principal direction of the tangents (structure tensor)
   and the mean colours. Voxels with too few points or inconsistent tangents are dropped.

Floor removal uses the floor plane (known from the world calibration: z = 0; or fitted with
RANSAC by `fit_plane_ransac`) and never the object's pose.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import cv2
import numpy as np

from graspexp.vision.camera import StereoCalibration

__all__ = [
    "Descriptors",
    "EdgeParams",
    "Edges2D",
    "StereoEdges",
    "detect_edges",
    "edge_mask",
    "extract_descriptors",
    "fit_plane_ransac",
    "floor_mask",
    "match_stereo",
]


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


class StereoEdges(NamedTuple):
    """2-D edge masks (h, w) bool of the rectified left and right images."""

    left: np.ndarray
    right: np.ndarray


class Descriptors(NamedTuple):
    """3-D edge descriptors in some frame (world for a scene, object for a model).

    positions (n, 3) metres; tangents (n, 3) unit, sign arbitrary; colours (n, 2, 3) in [0, 1],
    the two sides of the edge (their order is view-dependent: compare both pairings).
    """

    positions: np.ndarray
    tangents: np.ndarray
    colours: np.ndarray

    def __len__(self) -> int:  # type: ignore[override]
        return int(self.positions.shape[0])

    def select(self, mask: np.ndarray) -> Descriptors:
        return Descriptors(self.positions[mask], self.tangents[mask], self.colours[mask])

    def transformed(self, rotation: np.ndarray, translation: np.ndarray) -> Descriptors:
        """Descriptors mapped by x -> R x + t (R (3, 3), t (3,))."""
        return Descriptors(
            self.positions @ rotation.T + translation, self.tangents @ rotation.T, self.colours
        )

    @staticmethod
    def concatenate(items: list[Descriptors]) -> Descriptors:
        if not items:
            return Descriptors(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 2, 3)))
        return Descriptors(
            np.concatenate([d.positions for d in items]),
            np.concatenate([d.tangents for d in items]),
            np.concatenate([d.colours for d in items]),
        )

    def save(self, path) -> None:
        np.savez_compressed(
            path, positions=self.positions, tangents=self.tangents, colours=self.colours
        )

    @classmethod
    def load(cls, path) -> Descriptors:
        with np.load(path) as z:
            return cls(z["positions"], z["tangents"], z["colours"])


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


def _row_candidates(
    query_x: np.ndarray,
    query_y: np.ndarray,
    lo_x: np.ndarray,
    hi_x: np.ndarray,
    target: Edges2D,
    k: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Up to k target edge pixels on the query's row with column in [lo_x, hi_x].

    Returns indices (n, k) into `target` and a validity mask (n, k).
    """
    big = 1 << 14
    n = len(query_x)
    if len(target.x) == 0 or n == 0:
        return np.zeros((n, k), int), np.zeros((n, k), bool)
    key = target.y.astype(np.float64) * big + target.x
    order = np.argsort(key, kind="stable")
    key_sorted = key[order]
    row = query_y.astype(np.float64) * big
    lo = np.searchsorted(key_sorted, row + lo_x, side="left")
    hi = np.searchsorted(key_sorted, row + hi_x, side="right")
    cand = lo[:, None] + np.arange(k)[None, :]
    valid = cand < hi[:, None]
    cand = np.minimum(cand, len(key_sorted) - 1)
    return order[cand], valid


def _similar(a: Edges2D, b: Edges2D, ib: np.ndarray, valid: np.ndarray, params: EdgeParams):
    """Edge pixels a[i] against their candidates b[ib[i, j]] where valid (n, k): rows and
    columns (m,) of the valid candidates that are similar (normal and colours), and their
    normal cosines and colour differences (m,). Only the valid candidates are compared."""
    r, c = np.nonzero(valid)
    jb = ib[r, c]
    cos_n = np.sum(a.normal[r] * b.normal[jb], axis=-1)
    col = np.mean(np.abs(a.colours[r] - b.colours[jb]), axis=(-1, -2))
    ok = (cos_n > np.cos(np.radians(params.max_normal_diff_deg))) & (col < params.max_colour_diff)
    return r[ok], c[ok], cos_n[ok], col[ok]


def match_stereo(
    left: Edges2D,
    right: Edges2D,
    d_min: np.ndarray,
    d_max: np.ndarray,
    params: EdgeParams = EdgeParams(),
    max_candidates: int = 24,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Match left edge pixels to right ones along rows (rectified pair).

    d_min, d_max (nl,) bound the disparity x_l - x_r (pixels) of each left pixel. The best
    candidate (same polarity, similar normal and colours) must beat the second best (other
    than the neighbouring pixels of the same edge) by the uniqueness ratio. Returns left
    indices (m,), right indices (m,) and the matching costs (m,).
    """
    nl = len(left.x)
    if nl == 0 or len(right.x) == 0:
        return np.zeros(0, int), np.zeros(0, int), np.zeros(0)
    ridx, valid = _row_candidates(
        left.x,
        left.y,
        left.x - np.asarray(d_max),
        left.x - np.asarray(d_min),
        right,
        max_candidates,
    )
    all_idx = np.arange(nl)
    r, c, cos_n, col = _similar(left, right, ridx, valid, params)
    cost = np.full(ridx.shape, np.inf)
    cost[r, c] = col + 0.5 * (1.0 - cos_n)
    best = np.argmin(cost, axis=1)
    c1 = cost[all_idx, best]
    rbest = ridx[all_idx, best]
    near = np.abs(right.x[ridx] - right.x[rbest][:, None]) < 1.5
    c2 = np.min(np.where(near, np.inf, cost), axis=1)
    keep = np.isfinite(c1) & (c1 + 0.01 < params.uniqueness * (c2 + 0.01))
    li = all_idx[keep]
    ri = rbest[keep]
    cc = c1[keep]
    return li, ri, cc


def _plane_disparity(
    stereo: StereoCalibration, x: np.ndarray, y: np.ndarray, height: float
) -> np.ndarray:
    """Disparity (n,) of the horizontal world plane z = height seen at left pixels (x, y)."""
    rot, centre = stereo.rect_to_world
    f = stereo.Kr[0, 0]
    ray = np.stack(
        [(x - stereo.Kr[0, 2]) / f, (y - stereo.Kr[1, 2]) / stereo.Kr[1, 1], np.ones_like(x)],
        1,
    )
    nr = rot[2]  # world z in rectified coordinates: z_w = nr . X_r + centre_z
    c = height - centre[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        d = f * stereo.baseline * (ray @ nr) / c
    return d


def _floor_edges(
    query: Edges2D, target: Edges2D, disparity: np.ndarray, params: EdgeParams
) -> np.ndarray:
    """True (n,) for query pixels with a similar target pixel at the floor's disparity.

    `disparity` is the signed column shift from the query to the target image (n,).
    """
    tol = params.floor_tolerance_px
    x_t = query.x + disparity
    idx, valid = _row_candidates(query.x, query.y, x_t - tol, x_t + tol, target, 4)
    out = np.zeros(len(query.x), bool)
    out[_similar(query, target, idx, valid, params)[0]] = True
    return out


def _pool(
    points: np.ndarray, tangents: np.ndarray, colours: np.ndarray, params: EdgeParams
) -> Descriptors:
    """One descriptor per occupied voxel: mean position, principal direction of the tangents
    (eigenvector of the mean t t^T, so tangent signs do not matter) and mean colours. Voxels
    with fewer than `min_points` points or tangents that disagree (largest eigenvalue below
    `min_linearity`) are dropped."""
    if len(points) == 0:
        return Descriptors.concatenate([])
    keys = np.floor(points / params.voxel).astype(np.int64)
    keys -= keys.min(axis=0)
    dims = keys.max(axis=0) + 1
    flat = (keys[:, 0] * dims[1] + keys[:, 1]) * dims[2] + keys[:, 2]
    uniq, inv, counts = np.unique(flat, return_inverse=True, return_counts=True)
    n = len(uniq)

    def bmean(v: np.ndarray) -> np.ndarray:
        return np.bincount(inv, weights=v, minlength=n) / counts

    pos = np.stack([bmean(points[:, i]) for i in range(3)], 1)
    tt = np.zeros((n, 3, 3))
    for i in range(3):
        for j in range(i, 3):
            s = bmean(tangents[:, i] * tangents[:, j])
            tt[:, i, j] = s
            tt[:, j, i] = s
    evals, evecs = np.linalg.eigh(tt)
    col = np.stack([np.stack([bmean(colours[:, s, c]) for c in range(3)], 1) for s in range(2)], 1)
    keep = (counts >= params.min_points) & (evals[:, 2] >= params.min_linearity)
    return Descriptors(pos[keep], evecs[keep, :, 2], col[keep])


def _fit_along_edges(
    shape: tuple[int, int],
    x: np.ndarray,
    y: np.ndarray,
    normal: np.ndarray,
    disp: np.ndarray,
    params: EdgeParams,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Line fit of disparity along each matched edge pixel's 2-D tangent.

    For pixel i with 2-D tangent t = (-n_y, n_x), the disparities of matched pixels at
    round(p_i + s t), |s| <= half_window, are fitted by d(s) = d0 + g s (least squares, then
    refitted without the samples more than `max_disparity_residual` px off the line). Returns the
    smoothed disparity d0 (n,), the slope g (n,) in px per px, and a mask (n,) of pixels with
    enough support.
    """
    h, w = shape
    dmap = np.full((h, w), np.nan, np.float32)
    xi = np.clip(np.round(x).astype(np.int32), 0, w - 1)
    dmap[y.astype(np.int32), xi] = disp
    k = params.half_window
    s = np.arange(-k, k + 1, dtype=float)
    tx = -normal[:, 1]
    ty = normal[:, 0]
    sx = np.clip(np.round(x[:, None] + s[None] * tx[:, None]).astype(np.int32), 0, w - 1)
    sy = np.clip(
        np.round(y[:, None].astype(float) + s[None] * ty[:, None]).astype(np.int32), 0, h - 1
    )
    ds = dmap.ravel().take(sy * w + sx).astype(float)  # (n, 2k+1)
    finite = np.isfinite(ds)
    ok = finite
    dz = np.where(ok, ds, 0.0)
    for _ in range(3):
        wgt = ok.astype(float)
        cnt = ok.sum(axis=1)
        sm = (wgt * s).sum(1) / np.maximum(cnt, 1)
        dm = (wgt * dz).sum(1) / np.maximum(cnt, 1)
        s_c = s - sm[:, None]
        sxx = (wgt * s_c**2).sum(1)
        sxd = (wgt * s_c * (dz - dm[:, None])).sum(1)
        g = np.where(sxx > 1e-9, sxd / np.maximum(sxx, 1e-9), 0.0)
        d0 = dm - g * sm
        resid = np.abs(dz - (d0[:, None] + g[:, None] * s))
        ok = finite & (resid < params.max_disparity_residual)
    support = (cnt >= params.min_support) & (sxx > 1e-9)
    return d0, g, support


def _roi_mask(stereo: StereoCalibration, params: EdgeParams, floor: float | None):
    """Rectangle (x0, y0, x1, y1) in rectified pixels covering the workspace, or None."""
    if params.workspace is None:
        return None
    x0, x1, y0, y1 = params.workspace
    z0 = 0.0 if floor is None else floor
    corners = np.array(
        [[x, y, z] for x in (x0, x1) for y in (y0, y1) for z in (z0, z0 + params.max_object_height)]
    )
    rot, centre = stereo.rect_to_world
    pr = (corners - centre) @ rot  # world -> rectified: X_r = rot^T (X_w - c)
    if np.any(pr[:, 2] <= 1e-6):
        return None
    uv = pr[:, :2] / pr[:, 2:3] * np.diag(stereo.Kr)[:2] + stereo.Kr[:2, 2]
    return uv.min(axis=0), uv.max(axis=0)


def _in_roi(e: Edges2D, roi, shift: float = 0.0) -> np.ndarray:
    if roi is None:
        return np.ones(len(e.x), bool)
    (u0, v0), (u1, v1) = roi
    return (e.x >= u0 - shift) & (e.x <= u1) & (e.y >= v0) & (e.y <= v1)


def _clear_outside(m: np.ndarray, rows: slice, cols: slice) -> None:
    """Set m (h, w) to False outside m[rows, cols] (in place; Python's slice rules)."""
    h, w = m.shape
    r0, r1, _ = rows.indices(h)
    c0, c1, _ = cols.indices(w)
    if r1 <= r0 or c1 <= c0:
        m[:] = False
        return
    m[:r0] = False
    m[r1:] = False
    m[r0:r1, :c0] = False
    m[r0:r1, c1:] = False


def _unshared(every: Edges2D, kept: np.ndarray) -> np.ndarray:
    """True (n,) for the pixels of `every` whose key (row, column rounded to 1/8 px) no pixel
    every[kept] has. The kept ones have their own key; the others are looked up among the
    sorted keys of the kept ones."""
    out = np.ones(len(every.x), bool)
    if len(kept) == 0:
        return out
    key = every.y.astype(np.int64) * 100000 + np.round(every.x * 8).astype(np.int64)
    out[kept] = False
    rest = np.flatnonzero(out)
    if len(rest):
        sorted_keys = np.sort(key[kept])
        pos = np.minimum(np.searchsorted(sorted_keys, key[rest]), len(sorted_keys) - 1)
        out[rest[sorted_keys[pos] == key[rest]]] = False
    return out


def _subset(e: Edges2D, m: np.ndarray) -> Edges2D:
    return Edges2D(e.x[m], e.y[m], e.normal[m], e.colours[m])


def extract_descriptors(
    stereo: StereoCalibration,
    left_image: np.ndarray,
    right_image: np.ndarray,
    params: EdgeParams = EdgeParams(),
    floor: float | None = 0.0,
    return_points: bool = False,
    return_edges: bool = False,
):
    """3-D edge descriptors (world frame) of a stereo pair (RGB uint8 (h, w, 3) each).

    `floor` is the height (m) of the horizontal floor plane from the world calibration: edge
    pixels that match at the floor's disparity are floor texture and are dropped before
    matching, and the disparity search spans the floor up to `max_object_height` above it.
    With floor=None (no floor in view) the search spans min_depth..max_depth.

    With `return_points`, also returns the triangulated edge points (m, 3) in the world and
    their left-image pixels (m, 2) (in the original, unrectified left image), for drawing.
    With `return_edges`, also returns a StereoEdges: the 2-D edge masks of the rectified pair
    inside the workspace, without the pixels found to be floor texture (edges close to the
    rows cannot be told from the floor and stay).
    """
    left_r, right_r = stereo.rectify(left_image, right_image)
    canny_l = _canny(left_r, params)
    canny_r = _canny(right_r, params)
    el = detect_edges(left_r, params, canny_l)
    er = detect_edges(right_r, params, canny_r)
    el_all, er_all = el, er
    kl, kr = np.arange(len(el.x)), np.arange(len(er.x))  # the kept ones in el_all, er_all
    roi = _roi_mask(stereo, params, floor)
    f = stereo.Kr[0, 0]
    cx, cy = stereo.Kr[0, 2], stereo.Kr[1, 2]
    fb = f * stereo.baseline
    if roi is not None:
        ml, mr = _in_roi(el, roi), _in_roi(er, roi, shift=fb / params.min_depth)
        el, er, kl, kr = _subset(el, ml), _subset(er, mr), kl[ml], kr[mr]
    if floor is not None:
        d_floor_l = _plane_disparity(stereo, el.x, el.y.astype(float), floor)
        ml = ~_floor_edges(el, er, -d_floor_l, params)
        el, kl = _subset(el, ml), kl[ml]
        # For a right pixel at x_r the floor disparity solves d = a (x_r + d) + b y + e.
        yr = er.y.astype(float)
        d0 = _plane_disparity(stereo, er.x, yr, floor)
        d1 = _plane_disparity(stereo, er.x + 1.0, yr, floor)
        slope = d1 - d0
        d_floor_r = d0 / (1.0 - slope)
        mr = ~_floor_edges(er, el, d_floor_r, params)
        er, kr = _subset(er, mr), kr[mr]
        yl = el.y.astype(float)
        d_min = _plane_disparity(stereo, el.x, yl, floor + params.floor_band)
        d_max = _plane_disparity(stereo, el.x, yl, floor + params.max_object_height)
        d_min = np.maximum(d_min, fb / params.max_depth)
        d_max = np.minimum(np.where(d_max > 0, d_max, np.inf), fb / params.min_depth)
    else:
        d_min = np.full(len(el.x), fb / params.max_depth)
        d_max = np.full(len(el.x), fb / params.min_depth)
    li, ri, _cost = match_stereo(el, er, d_min, d_max, params)
    xl = el.x[li]
    yl = el.y[li].astype(float)
    xr = er.x[ri]
    nl = el.normal[li]
    d0, g, good = _fit_along_edges(left_r.shape[:2], xl, yl, nl, xl - xr, params)
    fy = stereo.Kr[1, 1]

    def back_project(u: np.ndarray, v: np.ndarray, d: np.ndarray) -> np.ndarray:
        zz = fb / np.maximum(d, 0.5)
        return np.stack([(u - cx) * zz / f, (v - cy) * zz / fy, zz], 1)

    good &= (d0 > 0.5) & (np.abs(g) * 2.0 < 0.5 * d0)
    tx, ty = -nl[:, 1], nl[:, 0]
    step = 2.0
    pts = back_project(xl, yl, d0)
    fwd = back_project(xl + step * tx, yl + step * ty, d0 + step * g)
    bwd = back_project(xl - step * tx, yl - step * ty, d0 - step * g)
    tan = fwd - bwd
    tn = np.linalg.norm(tan, axis=1)
    good &= tn > 1e-9
    pts = pts[good]
    tan = tan[good] / tn[good, None]
    cols = el.colours[li][good]
    rot, centre = stereo.rect_to_world
    pts_w = pts @ rot.T + centre
    desc = _pool(pts_w, tan @ rot.T, cols, params)
    out = [desc]
    if return_points:
        pix = np.stack([xl[good], yl[good]], 1)
        if stereo.maps_left is not None:
            uvw = (pts @ stereo.R1) @ stereo.left.K.T  # X_left = R1^T X_rect
            pix = uvw[:, :2] / uvw[:, 2:3]
        out += [pts_w, pix]
    if return_edges:
        masks = []
        for (mask, _g, _p), kept, every in ((canny_l, kl, el_all), (canny_r, kr, er_all)):
            m = mask > 0
            if roi is not None:
                (u0, v0), (u1, v1) = roi
                lo_u = 0 if mask is canny_r[0] else max(int(u0), 0)
                _clear_outside(m, slice(max(int(v0), 0), int(v1) + 1), slice(lo_u, int(u1) + 1))
            if floor is not None:
                floor_px = _unshared(every, kept)
                xi = np.clip(np.round(every.x[floor_px]).astype(int), 0, m.shape[1] - 1)
                m[every.y[floor_px], xi] = False
            masks.append(m)
        out.append(StereoEdges(masks[0], masks[1]))
    return out[0] if len(out) == 1 else tuple(out)


def floor_mask(
    desc: Descriptors,
    plane: tuple[np.ndarray, float] = (np.array([0.0, 0.0, 1.0]), 0.0),
    band: float = EdgeParams.floor_band,
) -> np.ndarray:
    """True (n,) for descriptors within `band` metres of the plane n . x = c (or below it)."""
    normal, offset = plane
    height = desc.positions @ np.asarray(normal, float) - offset
    return height < band


def fit_plane_ransac(
    points: np.ndarray,
    rng: np.random.Generator,
    threshold: float = 0.002,
    iterations: int = 200,
    up: np.ndarray | None = None,
) -> tuple[np.ndarray, float, np.ndarray]:
    """Dominant plane of points (n, 3): unit normal (3,), offset c (n . x = c) and inlier mask.

    With `up`, the normal is oriented to have a positive component along it. The winner of
    RANSAC is refined by least squares on its inliers.
    """
    pts = np.asarray(points, float)
    if len(pts) < 3:
        raise ValueError("need at least 3 points to fit a plane")
    idx = rng.integers(0, len(pts), size=(iterations, 3))
    a, b, c = pts[idx[:, 0]], pts[idx[:, 1]], pts[idx[:, 2]]
    nrm = np.cross(b - a, c - a)
    ln = np.linalg.norm(nrm, axis=1)
    ok = ln > 1e-12
    nrm = nrm[ok] / ln[ok, None]
    off = np.sum(nrm * a[ok], axis=1)
    counts = np.sum(np.abs(pts @ nrm.T - off) < threshold, axis=0)
    k = int(np.argmax(counts))
    inl = np.abs(pts @ nrm[k] - off[k]) < threshold
    centroid = pts[inl].mean(axis=0)
    _, _, vt = np.linalg.svd(pts[inl] - centroid, full_matrices=False)
    normal = vt[2]
    if up is not None and normal @ np.asarray(up, float) < 0:
        normal = -normal
    offset = float(normal @ centroid)
    inl = np.abs(pts @ normal - offset) < threshold
    return normal, offset, inl
