"""3-D edge descriptors from a stereo pair, in the spirit of the paper's ECV descriptors (§4.3).

Pipeline (all on the rectified pair, see camera.StereoCalibration):

1. 2-D edges (vision/edges.py): Canny on the colour gradient, sub-pixel positions, normals and
   the colours on either side.
2. Stereo matching along epipolar lines (rectified rows): a left edge pixel is matched to the
   right edge pixels of the same row within the disparity range, with the same polarity, a
   similar normal and similar side colours; the best one must be clearly better than the
   second best. Edges nearly parallel to the rows (ambiguous along the epipolar line) are
   skipped.
3. Triangulation: depth Z = f b / d. The 3-D tangent is the intersection of the two planes
   back-projected from the left and the right 2-D edge lines, t = (K^T l_L) x (K^T l_R).
4. Descriptors (vision/descriptors.py): edge points are pooled in voxels of `voxel` metres;
   each voxel gives one descriptor: the mean position, the principal direction of the tangents
   (structure tensor) and the mean colours. Voxels with too few points or inconsistent tangents
   are dropped.

Edge pixels that match at the floor's disparity (the floor plane from the world calibration,
never the object's pose) are floor texture and are dropped before matching.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from graspexp.vision.camera import StereoCalibration
from graspexp.vision.descriptors import _pool
from graspexp.vision.edges import EdgeParams, Edges2D, _canny, detect_edges

__all__ = ["StereoEdges", "edge_points", "extract_descriptors", "match_stereo"]


class StereoEdges(NamedTuple):
    """2-D edge masks (h, w) bool of the rectified left and right images."""

    left: np.ndarray
    right: np.ndarray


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
    pts_w, tan_w, cols, pix, masks = edge_points(
        stereo, left_image, right_image, params, floor, return_points, return_edges
    )
    desc = _pool(pts_w, tan_w, cols, params)
    out = [desc]
    if return_points:
        out += [pts_w, pix]
    if return_edges:
        out.append(masks)
    return out[0] if len(out) == 1 else tuple(out)


def edge_points(
    stereo: StereoCalibration,
    left_image: np.ndarray,
    right_image: np.ndarray,
    params: EdgeParams = EdgeParams(),
    floor: float | None = 0.0,
    with_pixels: bool = False,
    with_edges: bool = False,
):
    """The triangulated edge points of a stereo pair before pooling (see `extract_descriptors`):
    positions (m, 3) and unit tangents (m, 3) in the world, side colours (m, 2, 3), and, when
    asked, their left-image pixels (m, 2) (unrectified) and the StereoEdges (else None)."""
    left_r, right_r = stereo.rectify(left_image, right_image)
    canny_l = _canny(left_r, params)
    canny_r = _canny(right_r, params)
    el_all = detect_edges(left_r, params, canny_l)
    er_all = detect_edges(right_r, params, canny_r)
    roi = _roi_mask(stereo, params, floor)
    el, er, kl, kr, d_min, d_max = _matchable(stereo, el_all, er_all, roi, params, floor)
    li, ri, _cost = match_stereo(el, er, d_min, d_max, params)
    pts, tan, good = _triangulate(stereo, left_r.shape[:2], el, er, li, ri, params)
    cols = el.colours[li][good]
    rot, centre = stereo.rect_to_world
    pts_w = pts @ rot.T + centre
    pix = masks = None
    if with_pixels:
        pix = np.stack([el.x[li][good], el.y[li].astype(float)[good]], 1)
        if stereo.maps_left is not None:
            uvw = (pts @ stereo.R1) @ stereo.left.K.T  # X_left = R1^T X_rect
            pix = uvw[:, :2] / uvw[:, 2:3]
    if with_edges:
        sides = ((canny_l[0], kl, el_all), (canny_r[0], kr, er_all))
        masks = _edge_masks(sides, roi, floor)
    return pts_w, tan @ rot.T, cols, pix, masks


def _matchable(
    stereo: StereoCalibration,
    el: Edges2D,
    er: Edges2D,
    roi,
    params: EdgeParams,
    floor: float | None,
) -> tuple[Edges2D, Edges2D, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The edge pixels to match: those of the left and right images inside the workspace's
    image (`roi`, see `_roi_mask`) and, with a `floor` height (m), not matching at the floor's
    disparity. Returns them, their indices into el and er, and the disparity bounds d_min,
    d_max (n,) of the left ones (pixels): the floor (plus `floor_band`) up to
    `max_object_height` above it, within min_depth..max_depth.
    """
    kl, kr = np.arange(len(el.x)), np.arange(len(er.x))
    fb = stereo.Kr[0, 0] * stereo.baseline
    if roi is not None:
        ml, mr = _in_roi(el, roi), _in_roi(er, roi, shift=fb / params.min_depth)
        el, er, kl, kr = _subset(el, ml), _subset(er, mr), kl[ml], kr[mr]
    if floor is None:
        d_min = np.full(len(el.x), fb / params.max_depth)
        d_max = np.full(len(el.x), fb / params.min_depth)
        return el, er, kl, kr, d_min, d_max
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
    return el, er, kl, kr, d_min, d_max


def _triangulate(
    stereo: StereoCalibration,
    shape: tuple[int, int],
    el: Edges2D,
    er: Edges2D,
    li: np.ndarray,
    ri: np.ndarray,
    params: EdgeParams,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Edge points of the matches el[li] <-> er[ri] (m,) in rectified camera coordinates (m):
    depth Z = f b / d from the disparity smoothed along the edge (`_fit_along_edges`), and the
    unit 3-D tangent from the points back-projected 2 px along the 2-D tangent either side.
    Returns the points (k, 3), the tangents (k, 3) and the mask (m,) of the matches kept (enough
    support, positive disparity, a disparity slope below a quarter of the disparity per px).
    """
    f = stereo.Kr[0, 0]
    cx, cy = stereo.Kr[0, 2], stereo.Kr[1, 2]
    fb = f * stereo.baseline
    xl = el.x[li]
    yl = el.y[li].astype(float)
    xr = er.x[ri]
    nl = el.normal[li]
    d0, g, good = _fit_along_edges(shape, xl, yl, nl, xl - xr, params)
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
    return pts[good], tan[good] / tn[good, None], good


def _edge_masks(sides, roi, floor: float | None) -> StereoEdges:
    """The 2-D edge masks (h, w) bool of the rectified pair for `extract_descriptors`.

    sides: (Canny mask (h, w) uint8, indices (k,) of the pixels kept for matching, all edge
    pixels (Edges2D)) of the left, then the right image. Pixels outside the workspace's image
    `roi` are cleared (in the right image, only to the right of it: its pixels shift left), and
    with a `floor`, the edge pixels dropped as floor texture (`_unshared`).
    """
    masks = []
    for right, (mask, kept, every) in enumerate(sides):
        m = mask > 0
        if roi is not None:
            (u0, v0), (u1, v1) = roi
            lo_u = 0 if right else max(int(u0), 0)
            _clear_outside(m, slice(max(int(v0), 0), int(v1) + 1), slice(lo_u, int(u1) + 1))
        if floor is not None:
            floor_px = _unshared(every, kept)
            xi = np.clip(np.round(every.x[floor_px]).astype(int), 0, m.shape[1] - 1)
            m[every.y[floor_px], xi] = False
        masks.append(m)
    return StereoEdges(masks[0], masks[1])
