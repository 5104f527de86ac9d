"""Rotations and rigid transforms.

Quaternions are (w, x, y, z) unit quaternions, MuJoCo's order, everywhere in graspexp. Every
function is vectorized over leading axes: a quaternion argument has shape (..., 4), a vector
(..., 3), a rotation matrix (..., 3, 3). q and -q are the same rotation; functions that compare
rotations are invariant to that sign.

A pose is named for its frames: `grasp_in_object` maps grasp-frame coordinates to object-frame
coordinates, p_object = R @ p_grasp + t.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = [
    "Pose",
    "axis_angle_to_quat",
    "canonical",
    "exp_so3",
    "matrix_to_quat",
    "quat_angle",
    "quat_conj",
    "quat_mul",
    "quat_normalize",
    "quat_rotate",
    "quat_to_axis_angle",
    "quat_to_matrix",
    "random_quaternions",
    "rot_z",
    "rotate_each",
    "skew",
]


def quat_normalize(q: np.ndarray) -> np.ndarray:
    """Unit quaternion(s) in the direction of q (..., 4)."""
    q = np.asarray(q, dtype=float)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def canonical(q: np.ndarray) -> np.ndarray:
    """The representative of {q, -q} with w >= 0 (..., 4)."""
    q = np.asarray(q, dtype=float)
    return np.where(q[..., :1] < 0.0, -q, q)


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a ⊗ b (..., 4): rotating by b, then by a."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_conj(q: np.ndarray) -> np.ndarray:
    """Conjugate (the inverse of a unit quaternion) (..., 4)."""
    q = np.asarray(q, dtype=float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors v (..., 3) by unit quaternions q (..., 4)."""
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4)."""
    w, x, y, z = np.moveaxis(quat_normalize(q), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4), w >= 0, of rotation matrices (..., 3, 3).

    Shepperd's method: the largest of the four squared components is computed from the
    trace, the others from off-diagonal sums, so no branch divides by a small number.
    """
    m = np.asarray(m, dtype=float)
    shape = m.shape[:-2]
    m = m.reshape(-1, 3, 3)
    tr = np.trace(m, axis1=1, axis2=2)
    diag = np.stack([tr, m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]], axis=1)
    k = np.argmax(diag, axis=1)
    q = np.empty((m.shape[0], 4))
    # Squared components: 4w^2 = 1+tr, 4x^2 = 1+2m00-tr, ...
    r = np.sqrt(np.maximum(1.0 + 2.0 * diag[np.arange(len(k)), k] - tr, 1e-300))
    s = 0.5 / r
    m01, m02, m10 = m[:, 0, 1], m[:, 0, 2], m[:, 1, 0]
    m12, m20, m21 = m[:, 1, 2], m[:, 2, 0], m[:, 2, 1]
    cases = [
        np.stack([0.5 * r, (m21 - m12) * s, (m02 - m20) * s, (m10 - m01) * s], 1),
        np.stack([(m21 - m12) * s, 0.5 * r, (m01 + m10) * s, (m02 + m20) * s], 1),
        np.stack([(m02 - m20) * s, (m01 + m10) * s, 0.5 * r, (m12 + m21) * s], 1),
        np.stack([(m10 - m01) * s, (m02 + m20) * s, (m12 + m21) * s, 0.5 * r], 1),
    ]
    for i, case in enumerate(cases):
        sel = k == i
        q[sel] = case[sel]
    return canonical(quat_normalize(q)).reshape(*shape, 4)


def axis_angle_to_quat(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Quaternions (..., 4) rotating by `angle` (radians, (...)) about unit `axis` (..., 3)."""
    axis = np.asarray(axis, dtype=float)
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    half = 0.5 * np.asarray(angle, dtype=float)[..., None]
    return np.concatenate([np.cos(half), np.sin(half) * axis], axis=-1)


def quat_to_axis_angle(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit axis (..., 3) and angle in [0, pi] (...) of quaternions (..., 4)."""
    q = canonical(quat_normalize(q))
    s = np.linalg.norm(q[..., 1:], axis=-1)
    angle = 2.0 * np.arctan2(s, q[..., 0])
    safe = np.where(s[..., None] > 1e-12, q[..., 1:] / np.maximum(s, 1e-300)[..., None], 0.0)
    axis = np.where(s[..., None] > 1e-12, safe, np.array([1.0, 0.0, 0.0]))
    return axis, angle


def quat_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle in radians, in [0, pi], of the rotation between a and b (...): sign-invariant."""
    a = quat_normalize(a)
    b = quat_normalize(b)
    # With b' the nearer sign of b, the quaternions are phi = theta/2 apart on S^3 and
    # atan2(|a - b'|, |a + b'|) = phi/2: exact near 0 and pi, unlike acos(|a.b|).
    bb = np.where(np.sum(a * b, axis=-1, keepdims=True) < 0, -b, b)
    return 4.0 * np.arctan2(np.linalg.norm(a - bb, axis=-1), np.linalg.norm(a + bb, axis=-1))


def random_quaternions(n: int | tuple[int, ...], rng: np.random.Generator) -> np.ndarray:
    """Uniformly distributed rotations (Haar measure on SO(3)) as (n, 4), w >= 0."""
    shape = (n,) if isinstance(n, int) else tuple(n)
    g = rng.standard_normal((*shape, 4))
    return canonical(quat_normalize(g))


def rot_z(angle: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) about +z by `angle` (radians, (...))."""
    c, s = np.cos(angle), np.sin(angle)
    r = np.zeros((*np.shape(angle), 3, 3))
    r[..., 0, 0] = c
    r[..., 0, 1] = -s
    r[..., 1, 0] = s
    r[..., 1, 1] = c
    r[..., 2, 2] = 1.0
    return r


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrices (..., 3, 3) of vectors v (..., 3): skew(v) @ u = v x u."""
    z = np.zeros(v.shape[:-1])
    return np.stack(
        [
            np.stack([z, -v[..., 2], v[..., 1]], -1),
            np.stack([v[..., 2], z, -v[..., 0]], -1),
            np.stack([-v[..., 1], v[..., 0], z], -1),
        ],
        -2,
    )


def exp_so3(w: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of rotation vectors w (..., 3) (radians along the axis).

    Rodrigues: exp(skew(w)) = I + sin(t) K + (1 - cos(t)) K^2, t = |w|, K = skew(w / t);
    I + skew(w) where t < 1e-12.
    """
    th = np.linalg.norm(w, axis=-1)
    small = th < 1e-12
    k = skew(w / np.where(small, 1.0, th)[..., None])
    s = np.where(small, 0.0, np.sin(th))[..., None, None]
    c = np.where(small, 0.0, 1 - np.cos(th))[..., None, None]
    out = np.eye(3) + s * k + c * np.matmul(k, k)
    out[small] = np.eye(3) + skew(w[small])
    return out


def rotate_each(rot: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Vector sets v (..., N, 3), each turned by its rotation matrix rot (..., 3, 3):
    rot[h] @ v[h, n]."""
    return np.matmul(v, np.swapaxes(rot, -1, -2))


class Pose(NamedTuple):
    """A rigid transform named for its frames: maps child coordinates to parent coordinates.

    position (..., 3) in metres; quaternion (..., 4) unit (w, x, y, z).
    """

    position: np.ndarray
    quaternion: np.ndarray

    @classmethod
    def identity(cls) -> Pose:
        return cls(np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))

    @classmethod
    def from_matrix(cls, m: np.ndarray) -> Pose:
        """From homogeneous matrices (..., 4, 4)."""
        m = np.asarray(m, dtype=float)
        return cls(m[..., :3, 3].copy(), matrix_to_quat(m[..., :3, :3]))

    @classmethod
    def from_arrays(cls, position, quaternion) -> Pose:
        return cls(np.asarray(position, dtype=float), quat_normalize(quaternion))

    def as_matrix(self) -> np.ndarray:
        """Homogeneous matrices (..., 4, 4)."""
        p = np.asarray(self.position, dtype=float)
        m = np.zeros((*p.shape[:-1], 4, 4))
        m[..., :3, :3] = quat_to_matrix(self.quaternion)
        m[..., :3, 3] = p
        m[..., 3, 3] = 1.0
        return m

    def __matmul__(self, other: Pose) -> Pose:
        """Composition: (a_to_b @ c_to_a) is c_to_b."""
        return Pose(
            quat_rotate(self.quaternion, other.position) + self.position,
            quat_normalize(quat_mul(self.quaternion, other.quaternion)),
        )

    def inverse(self) -> Pose:
        qi = quat_conj(self.quaternion)
        return Pose(-quat_rotate(qi, self.position), qi)

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Map child-frame points (..., 3) to the parent frame."""
        return quat_rotate(self.quaternion, points) + self.position

    def to_dict(self) -> dict:
        """JSON form: {"position": [x, y, z], "quaternion": [w, x, y, z]}."""
        return {
            "position": [float(v) for v in np.asarray(self.position).reshape(3)],
            "quaternion": [float(v) for v in np.asarray(self.quaternion).reshape(4)],
        }

    @classmethod
    def from_dict(cls, d: dict) -> Pose:
        return cls.from_arrays(d["position"], d["quaternion"])
