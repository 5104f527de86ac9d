"""The 2-D edges of a rectified stereo pair as the pose estimate sees them: their distance
transforms and gradients (chamfer residuals), the object's image region and how much of its
edges a set of projected world points explains.

Rectified projection: X_r = rot^T (X_w - c_left), the right camera at +baseline along x;
pixels u = fx x / z + cx, v = fy y / z + cy.
"""

from __future__ import annotations

import cv2
import numpy as np

from graspexp.vision.bilinear import _blend, _corners
from graspexp.vision.camera import StereoCalibration
from graspexp.vision.stereo_edges import StereoEdges

__all__ = ["EdgeImages"]

_DT_MARGIN = 32  # px: the distance transforms' window around the object's region


def _bilinear(img: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """img (h, w) or (h, w, c) sampled at float pixels (u, v) (n,), clamped to the border;
    returns (n,) or (n, c) float64."""
    h, w = img.shape[:2]
    i, fu, fv = _corners(u, v, h, w)
    if img.ndim == 2:
        flat = img.reshape(-1)
    else:
        flat = img.reshape(h * w, -1)
        fu, fv = fu[:, None], fv[:, None]
    a, b, c, d = (np.take(flat, j, axis=0) for j in (i, i + 1, i + w, i + w + 1))
    return _blend(a, b, c, d, fu, fv)


class EdgeImages:
    """Distance transforms (px) of the 2-D edges of both rectified images and their gradients,
    with the rectified projection: X_r = rot^T (X_w - c_left); right camera at +baseline x.

    Given the object's region (`world`, `radius_px`: see `set_region`), the transforms are
    computed only in a window `_DT_MARGIN` px around it: there they equal those of the whole
    image wherever the nearest edge is closer than the margin (farther than any score or
    residual looks); samples outside the window take its border's values."""

    def __init__(
        self,
        stereo: StereoCalibration,
        edges: StereoEdges,
        world: np.ndarray | None = None,
        radius_px: float = 25.0,
    ) -> None:
        self.rot, self.centre = stereo.rect_to_world
        self.K = stereo.Kr
        self.baseline = stereo.baseline
        self.masks = (edges.left, edges.right)
        self.region: list = []
        self._discs: dict[int, np.ndarray] = {}
        h, w = edges.left.shape
        windows = [(0, 0, w, h), (0, 0, w, h)]
        if world is not None:
            self.set_region(world, radius_px)
            for cam, ((u0, v0, u1, v1), e) in enumerate(self.region):
                if len(e):
                    windows[cam] = (
                        max(u0 - _DT_MARGIN, 0),
                        max(v0 - _DT_MARGIN, 0),
                        min(u1 + _DT_MARGIN, w),
                        min(v1 + _DT_MARGIN, h),
                    )
        self.origin = []  # per image: (u, v) of the window's first pixel
        self.dt = []
        self.dtg = []  # per image (h, w, 3) float32: distance, d/du, d/dv (one gather for all)
        for m, (u0, v0, u1, v1) in zip(self.masks, windows, strict=True):
            dt = cv2.distanceTransform((~m[v0:v1, u0:u1]).astype(np.uint8), cv2.DIST_L2, 5)
            gx = cv2.Sobel(dt, cv2.CV_32F, 1, 0, ksize=3) / 8.0
            gy = cv2.Sobel(dt, cv2.CV_32F, 0, 1, ksize=3) / 8.0
            self.origin.append(np.array([u0, v0], float))
            self.dt.append(dt)
            self.dtg.append(cv2.merge([dt, gx, gy]))

    def set_region(self, world: np.ndarray, radius_px: float) -> None:
        """The object's image region: within radius_px of the projections of world points
        (n, 3), by a distance transform (3 x 3 chamfer approximation of the Euclidean
        distance); its edge pixels are what a hypothesis must explain. Per image: the crop box
        (u0, v0, u1, v1) and the edge pixels (k, 2) as integer (u, v) inside it."""
        self.region = []
        xr = self.rect(world)
        for cam in (0, 1):
            uv, _ = self.project(xr, cam)
            edge = self.masks[cam]
            h, w = edge.shape
            pad = int(radius_px) + 2
            u0, v0 = np.maximum(np.floor(uv.min(axis=0)).astype(int) - pad, 0)
            u1 = int(min(np.ceil(uv[:, 0].max()) + pad, w))
            v1 = int(min(np.ceil(uv[:, 1].max()) + pad, h))
            if u1 - u0 < 2 or v1 - v0 < 2:
                self.region.append(((0, 0, 1, 1), np.zeros((0, 2), int)))
                continue
            free = np.full((v1 - v0, u1 - u0), 255, np.uint8)
            ij = np.round(uv).astype(int) - [u0, v0]
            ok = (ij[:, 0] >= 0) & (ij[:, 0] < u1 - u0) & (ij[:, 1] >= 0) & (ij[:, 1] < v1 - v0)
            free[ij[ok, 1], ij[ok, 0]] = 0
            near = cv2.distanceTransform(free, cv2.DIST_L2, 3) <= int(radius_px)
            vs, us = np.nonzero(near & edge[v0:v1, u0:u1])
            self.region.append(((int(u0), int(v0), u1, v1), np.stack([us, vs], 1)))

    def sample(self, cam: int, uv: np.ndarray) -> np.ndarray:
        """Distance, d/du and d/dv (n, 3) at pixels uv (n, 2) of image `cam` (bilinear)."""
        o = self.origin[cam]
        return _bilinear(self.dtg[cam], uv[:, 0] - o[0], uv[:, 1] - o[1])

    def explained(self, world: np.ndarray, tol_px: float) -> float:
        """Fraction of the region's edge pixels (both images) within about tol_px of a
        projected world point (n, 3) (points drawn into the crop, dilated by a disc)."""
        w = np.asarray(world, float)
        return float(self.explained_batch(w[None], np.ones((1, len(w)), bool), tol_px)[0])

    def explained_batch(self, world: np.ndarray, valid: np.ndarray, tol_px: float) -> np.ndarray:
        """`explained` of H point sets at once: world (H, N, 3), of which the points valid
        (H, N) count; returns (H,). The H crops are stacked in one image, separated by empty
        rows wider than the disc, and dilated in one call."""
        nh = world.shape[0]
        k = 2 * round(tol_px) + 1
        disc = self._discs.get(k)
        if disc is None:
            disc = self._discs[k] = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
        xr = self.rect(world.reshape(-1, 3))
        hit = np.zeros(nh)
        tot = 0
        for cam, ((u0, v0, u1, v1), e) in enumerate(self.region):
            if len(e) == 0 or world.shape[1] == 0:
                continue
            uv = self.pixels(xr, cam)
            ij = np.round(uv).astype(int).reshape(nh, -1, 2) - [u0, v0]
            cw, ch = u1 - u0, v1 - v0
            ok = valid & (ij[..., 0] >= 0) & (ij[..., 0] < cw) & (ij[..., 1] >= 0)
            ok &= ij[..., 1] < ch
            hh, nn = np.divmod(np.flatnonzero(ok), ok.shape[1])
            stride = ch + k // 2 + 1
            canvas = np.zeros((nh * stride, cw), np.uint8)
            canvas[hh * stride + ij[hh, nn, 1], ij[hh, nn, 0]] = 1
            canvas = cv2.dilate(canvas, disc).reshape(nh, stride, cw)
            hit += canvas[:, e[:, 1], e[:, 0]].sum(axis=1)
            tot += len(e)
        return hit / tot if tot else np.zeros(nh)

    def rect(self, world: np.ndarray) -> np.ndarray:
        """Rectified-left coordinates (n, 3) of world points (n, 3)."""
        return (world - self.centre) @ self.rot

    def project(self, xr: np.ndarray, cam: int) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (n, 2) and the Jacobian (n, 2, 3) d(pixel)/d(X_r) in camera `cam`."""
        uv = self.pixels(xr, cam)
        x = xr[:, 0] - (self.baseline if cam == 1 else 0.0)
        y, z = xr[:, 1], np.maximum(xr[:, 2], 1e-6)
        fx, fy = self.K[0, 0], self.K[1, 1]
        jac = np.zeros((len(z), 2, 3))
        jac[:, 0, 0] = fx / z
        jac[:, 0, 2] = -fx * x / z**2
        jac[:, 1, 1] = fy / z
        jac[:, 1, 2] = -fy * y / z**2
        return uv, jac

    def pixels(self, xr: np.ndarray, cam: int) -> np.ndarray:
        """Pixels (n, 2) in camera `cam` of rectified-left points xr (n, 3)."""
        x = xr[:, 0] - (self.baseline if cam == 1 else 0.0)
        y, z = xr[:, 1], np.maximum(xr[:, 2], 1e-6)
        fx, fy, cx, cy = self.K[0, 0], self.K[1, 1], self.K[0, 2], self.K[1, 2]
        return np.stack([fx * x / z + cx, fy * y / z + cy], 1)

    def distances(self, world: np.ndarray) -> np.ndarray:
        """Distance (n, 2) in px from each world point's projection to the nearest 2-D edge
        in the left and the right image."""
        xr = self.rect(world)
        out = []
        for cam in (0, 1):
            uv = self.pixels(xr, cam) - self.origin[cam]
            out.append(_bilinear(self.dt[cam], uv[:, 0], uv[:, 1]))
        return np.stack(out, 1)
