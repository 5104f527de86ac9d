"""The F/T sensor's model of its load: what the wrench at the sensor should be for the gripper,
its fingers and a held payload, from the sensor's own readings and the arm's motion.

Collision detection uses the F/T sensor only (paper §5.1). The sensor, at `ft_site`, measures the
wrench the flange exerts on everything below it; with the accelerometer co-located with it
(sensor `ft_accel`, reading A = R^T (a - g) in the sensor frame) the wrench expected of a rigid
load of mass m with centre of mass c (sensor frame) is

    F_expected = m A + alpha x (m c) + omega x (omega x (m c)),
    tau_expected = c x (m A) + I alpha + omega x (I omega)

with omega the gyro's reading (sensor `ft_gyro`), alpha the sensor frame's angular
acceleration and I the load's inertia about the sensor. alpha is the arm's own motion, what the
paper's "model of the arm dynamics" supplies from the joints (§5.1); it is read from the same
physics pass as the F/T reading (`mj_objectAcceleration`), with which it then agrees exactly.
(The gyro's change over a step does not: the implicit integrator's velocity update is not the
acceleration the sensors are computed from, and reads ~60% of it.) The residual is one 6x21
matrix product with the sensor readings, alpha and the six products of omega's components.
The rotational terms matter at the corners of a planned path, where the wrist's angular
acceleration reaches 50-100 rad/s^2 and alpha x (m c) alone 5-8 N (the F/T alarms of the
approach with no contact at all in the label audit of a full protocol, graspexp/audit.py,
were these).

While closing, the squeeze is expected too: `LoadModel.closing_map` removes from the residual
any force along the closing line through the TCP and the torque it makes (graspexp/robot.py,
`Robot.close_gripper`).

Frames and units: the sensor frame (site `ft_site`); metres, kilograms, newtons, seconds.
"""

from __future__ import annotations

import mujoco
import numpy as np

from graspexp.scene import Scene


def _skew(v: np.ndarray) -> np.ndarray:
    """The cross-product matrix [v]x (3, 3) of v (3,)."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def omega_products(omega: np.ndarray) -> tuple[float, ...]:
    """The six products of an angular velocity's components (xx, yy, zz, xy, xz, yz)."""
    wx, wy, wz = (float(v) for v in omega)
    return (wx * wx, wy * wy, wz * wz, wx * wy, wx * wz, wy * wz)


class LoadModel:
    """The rigid load below the F/T sensor of `scene` (the gripper body's subtree, measured
    from the model at its current state) and a held payload, and the maps from the sensor's
    readings to the residual (measured minus expected wrench, sensor frame):

    residual_map (6, 12): the readings (force, torque, accelerometer, gyro) -> the residual of
        F = m A, tau = c x m A (exact with the arm at rest);
    rotating_map (6, 21): the readings, alpha (3) and `omega_products` (6) -> the residual of
        the whole rigid-body model above;
    closing_map() (6, 12): residual_map with the squeeze removed (`squeeze`).

    mass (kg), com (3,) and inertia (3, 3) about the sensor are the load's own;
    payload_mass and payload_com add a point mass (`set_payload`).
    """

    def __init__(self, scene: Scene) -> None:
        m, d, ids = scene.model, scene.data, scene.ids
        mujoco.mj_forward(m, d)
        rot = d.site_xmat[ids.ft_site].reshape(3, 3)
        origin = d.site_xpos[ids.ft_site]
        b = ids.gripper_body
        self.mass = float(m.body_subtreemass[b])
        self.com = rot.T @ (d.subtree_com[b] - origin)
        self.inertia = _subtree_inertia(m, d, b, rot, origin)
        self.squeeze = _squeeze_projection(d, ids, rot)
        self.payload_mass = 0.0
        self.payload_com = np.zeros(3)
        self._update()

    def set_payload(self, mass: float, com_in_sensor: np.ndarray | None = None) -> None:
        """A held payload (kg, centre of mass in the sensor frame, m); 0 clears it."""
        self.payload_mass = float(mass)
        self.payload_com = (
            np.zeros(3) if com_in_sensor is None else np.asarray(com_in_sensor, float)
        )
        self._update()

    def closing_map(self) -> np.ndarray:
        """The (6, 12) map from the readings to the closing residual: the residual with the
        squeeze removed. The closing collision rule compares it with `ft.closing_*`."""
        return self.squeeze @ self.residual_map

    def _update(self) -> None:
        m_tot = self.mass + self.payload_mass
        mc = self.mass * self.com + self.payload_mass * self.payload_com
        c = self.payload_com
        inertia = self.inertia + self.payload_mass * (float(c @ c) * np.eye(3) - np.outer(c, c))
        skew = _skew(mc)
        w = np.zeros((6, 12))
        w[:3, :3] = np.eye(3)
        w[3:, 3:6] = np.eye(3)
        w[:3, 6:9] = -m_tot * np.eye(3)
        w[3:, 6:9] = -skew
        self.residual_map = w

        # With the sensor frame's angular acceleration alpha and the products of the gyro's
        # components appended to the readings: the expected force gains alpha x (m c) =
        # -[m c]x alpha and omega x (omega x m c), the torque I alpha and omega x (I omega),
        # both quadratic in omega, so linear in its six products (fitted exactly on six).
        def centripetal(omega: np.ndarray) -> np.ndarray:
            return np.concatenate([np.cross(omega, np.cross(omega, mc)),
                                   np.cross(omega, inertia @ omega)])  # fmt: skip

        omegas = np.random.default_rng(0).normal(size=(12, 3))
        products = np.array([omega_products(o) for o in omegas])
        quad = np.linalg.lstsq(products, np.array([centripetal(o) for o in omegas]), rcond=None)
        self.rotating_map = np.hstack([w, np.vstack([skew, -inertia]), -quad[0].T])


def _subtree_inertia(m, d, root: int, rot: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """Inertia tensor (3, 3), kg m^2, of body `root`'s subtree about `origin` (world, m), in
    the frame `rot` (3, 3, world from frame), with the bodies where they are now."""
    total = np.zeros((3, 3))
    for b in range(m.nbody):
        a = b
        while a > 0 and a != root:
            a = int(m.body_parentid[a])
        if a != root:
            continue
        r_b = rot.T @ d.ximat[b].reshape(3, 3)  # the body's principal inertia frame
        p = rot.T @ (d.xipos[b] - origin)
        total += r_b @ np.diag(m.body_inertia[b]) @ r_b.T
        total += m.body_mass[b] * (float(p @ p) * np.eye(3) - np.outer(p, p))
    return total


def _squeeze_projection(d, ids, rot: np.ndarray) -> np.ndarray:
    """The (6, 6) map P of a residual (sensor frame `rot`) to the closing residual: P r removes
    any force along the closing line u (the TCP's y axis) applied at the TCP p, the line of
    action of the fingers' squeeze, and the torque p x f_u it makes about the sensor:
    f' = (I - u u^T) f, tau' = tau - p x (u u^T f). (Both fingers squeezing a free object
    cancel; one finger pushing an object that resists, before the other arrives, reads as
    such a force, up to the actuator's limit.)"""
    u = rot.T @ d.site_xmat[ids.tcp_site].reshape(3, 3)[:, 1]
    p = rot.T @ (d.site_xpos[ids.tcp_site] - d.site_xpos[ids.ft_site])
    uu = np.outer(u, u)
    out = np.eye(6)
    out[:3, :3] -= uu
    out[3:, :3] = -_skew(p) @ uu
    return out
