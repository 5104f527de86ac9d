"""The robot's skills: the motion primitives of a trial, F/T collision detection and the
closure checks, on what the robot itself senses (joint encoders, the F/T sensor and its
accelerometer, the finger gap). Nothing here reads the object's true state or the true
contacts: that is the supervisor's (graspexp/supervisor.py).

Frames and units: world z up, metres, radians, seconds, newtons. The TCP frame (site `tcp`):
+z approach, +y closing line. Quaternions (w, x, y, z).

Control: every arm joint has a stiff position servo (`act_joint<i>`, gravity-compensated links);
a motion is a joint trajectory sampled every control period (a few physics steps) and written
to `data.ctrl`. Point-to-point and path moves follow a minimum-jerk time law
s(u) = 10u^3 - 15u^4 + 6u^5 (peak speed MIN_JERK_PEAK = 15/8 x distance / duration; see
graspexp/kinematics.py).

Collision detection uses the F/T sensor only (paper §5.1): the residual of its reading against
the wrench its load should make (graspexp/ft_model.py), low-passed by the controller, above the
thresholds of configs/platform.yaml during the approach (and the closing, with
`ft.closing_rule` on) is a collision. MuJoCo contacts are never used for this; the supervisor
lists them separately (`supervisor.robot_contacts`) for its own checks and the logs.

The sensor (`ft.sensor`, modelled when `platform.imperfect("ft_sensor")`; exact otherwise):
white Gaussian noise of the datasheet's size on each axis of every reading, and an offset per
monitored motion: the controller tares the sensor with the arm at rest before each one (the
mean residual of `tare_samples` readings subtracted), which leaves the mean of their noise,
N(0, sigma / sqrt(tare_samples)) per axis, for the whole motion. The filter (`ft.filter_cutoff_hz`,
modelled always: it is the controller's) is first order at the checks' rate 1/T,
y_k = y_(k-1) + a (r_k - y_(k-1)), a = 1 - exp(-2 pi f_c T), started at the motion's first
residual; the rule compares |y[:3]| and |y[3:]| with the thresholds.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import mujoco
import numpy as np

from graspexp.config import PlatformConfig
from graspexp.errors import PlanningError
from graspexp.ft_model import LoadModel
from graspexp.kinematics import MIN_JERK_PEAK, Kinematics, min_jerk, path_trajectory
from graspexp.primitive_result import Collision, PrimitiveResult, Samples, concat_samples
from graspexp.scene import Scene
from graspexp.se3 import Pose, matrix_to_quat, quat_to_matrix

_IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])
#: Seconds the arm holds still after the lift before it weighs the payload and checks closure
#: (the 0.2 s hold that preceded the earlier check, kept).
LIFT_SETTLE_S = 0.2


def _squared_norms(r: np.ndarray) -> tuple[float, float]:
    """|r[:3]|^2 and |r[3:]|^2 of a wrench (6,) (in floats: this runs every physics step)."""
    a, b, c, x, y, z = r.tolist()
    return a * a + b * b + c * c, x * x + y * y + z * z


# --- the robot --------------------------------------------------------------------------------


class Robot:
    """The arm, its F/T sensor and its gripper acting on a Scene.

    Every primitive steps the scene's physics and returns a result with decimated samples
    (every `motion.sample_period` s). `rng` feeds the F/T noise and tare offset (when
    modelled) and seeds the inverse kinematics of an arm without a closed form; a trial gives
    the robot its own generator (`rng` is a plain attribute). `watch`, when set, is called
    after every control period of a monitored motion (an observer's hook, for the F/T
    calibration's ground truth: graspexp/ft_calibration.py; None in trials).
    """

    def __init__(
        self,
        scene: Scene,
        platform: PlatformConfig | None = None,
        *,
        rng: np.random.Generator,
    ) -> None:
        self.scene = scene
        self.platform = platform or scene.platform
        self.model = scene.model
        self.data = scene.data
        self.ids = scene.ids
        self.kin = Kinematics(scene)
        self.rng = rng
        m = self.model
        self.dt = float(m.opt.timestep)
        ft = self.platform.ft
        self.check_steps = int(ft.check_every)
        self.free_steps = max(self.check_steps, 5)
        self._f2 = ft.force_threshold_n**2
        self._t2 = ft.torque_threshold_nm**2
        sensor = ft.sensor
        self._noise = (
            np.array([*sensor.noise_force_n, *sensor.noise_torque_nm])
            if self.platform.imperfect("ft_sensor")
            else np.zeros(6)
        )  # the std of each axis's noise (N, N m)
        self._tare_std = self._noise / np.sqrt(sensor.tare_samples)
        self._offset = np.zeros(6)  # the tare's error, kept through a monitored motion
        self._alpha = 1.0 - float(
            np.exp(-2.0 * np.pi * ft.filter_cutoff_hz * self.check_steps * self.dt)
        )
        self.watch: Callable[[], None] | None = None
        ids = self.ids
        spans = [ids.ft_force, ids.ft_torque, ids.ft_accel, ids.ft_gyro]
        if [s.start for s in spans] != [spans[0].start + 3 * i for i in range(4)]:
            raise PlanningError(
                "ft_force, ft_torque, ft_accel, ft_gyro must be consecutive sensors"
            )
        self._sens = slice(spans[0].start, spans[0].start + 12)
        self._arm_ctrl = slice(int(ids.arm_act.min()), int(ids.arm_act.max()) + 1)
        if list(ids.arm_act) != list(range(self._arm_ctrl.start, self._arm_ctrl.stop)):
            raise PlanningError("the arm actuators must be consecutive")
        self._grip_ctrl = int(ids.gripper_act)
        self.load = LoadModel(scene)  # the F/T sensor's model of what it carries
        self._gap_target = float(self.data.ctrl[self._grip_ctrl])

    # -- F/T sensing -----------------------------------------------------------------------

    def set_payload(self, mass: float, com_in_sensor: np.ndarray | None = None) -> None:
        """Add a held payload (kg, centre of mass in the sensor frame, m) to the F/T model."""
        self.load.set_payload(mass, com_in_sensor)

    def _readings(self) -> np.ndarray:
        """The sensor's readings (12,): force, torque (with the sensor's noise, when modelled),
        accelerometer, gyro."""
        s = self.data.sensordata[self._sens].copy()
        if self._noise.any():
            s[:6] += self.rng.normal(0.0, 1.0, 6) * self._noise
        return s

    def wrench(self) -> np.ndarray:
        """F/T reading (6,): force (N) then torque (N m) in the sensor frame (noise included)."""
        return self._readings()[:6]

    def expected_wrench(self) -> np.ndarray:
        """Wrench (6,) expected from gravity and motion of the gripper (+ payload)."""
        s = self.data.sensordata[self._sens].copy()
        s[:6] = 0.0
        return -(self.load.residual_map @ s)

    def residual(self) -> np.ndarray:
        """Measured minus expected wrench (6,), sensor frame, of the linear model (F = m A,
        tau = c x m A: exact for an arm at rest; a moving arm's check adds the rotational
        terms, see the module's docstring), with the offset the last tare left (the
        sensor's noise and offset when modelled)."""
        return self.load.residual_map @ self._readings() + self._offset

    @property
    def tare_offset(self) -> np.ndarray:
        """The offset (6,) (N, N m) the last tare left in the residual (zeros: exact sensor)."""
        return self._offset.copy()

    def tare(self) -> None:
        """Zero the sensor with the arm at rest, as the controller does before each monitored
        motion: the mean of `ft.sensor.tare_samples` readings' residual is subtracted from what
        follows, which leaves their noise's mean, N(0, sigma / sqrt(n)) per axis (exact
        sensor: no offset)."""
        self._offset = (
            -self.rng.normal(0.0, 1.0, 6) * self._tare_std if self._noise.any() else np.zeros(6)
        )

    # -- execution -------------------------------------------------------------------------

    def _execute(
        self,
        arm: np.ndarray,
        gap: np.ndarray | float,
        *,
        monitor: bool,
        name: str,
        steps: int | None = None,
        thresholds: tuple[float, float] | None = None,
        residual_map: np.ndarray | None = None,
    ) -> tuple[str, Collision | None, Samples, tuple[float, float]]:
        """Follow arm targets (n, 6) and gripper gap targets ((n,) or scalar), one row per
        control period of `steps` physics steps; stop at an F/T collision when monitoring
        (the sensor tared first; the low-passed residual of `residual_map` (6, 12), default
        the free-motion one, against `thresholds`, default the free-motion ones). Returns how
        it ended, the collision, the samples (the monitored residual low-passed, as the rule
        reads it), and the peak |force| (N) and |torque| (N m) of the low-passed residual."""
        m, d = self.model, self.data
        steps = steps or (self.check_steps if monitor else self.free_steps)
        arm = np.atleast_2d(arm)
        n = len(arm)
        gaps = np.broadcast_to(np.asarray(gap, dtype=float), (n,))
        period = steps * self.dt
        dec = max(1, round(self.platform.motion.sample_period / period))
        k = (n + dec - 1) // dec + 1  # every dec-th row, and the row of a collision
        t_log = np.empty(k)
        q_log = np.empty((k, 6))
        ft_log = np.empty((k, 6))
        gap_log = np.empty(k)
        res_log = np.empty((k, 6))
        ctrl = d.ctrl
        arm_ctrl = ctrl[self._arm_ctrl]  # views into the live buffers
        sens = d.sensordata[self._sens]  # F/T reading (6) and the gripper's motion (6)
        ft = sens[:6]
        arm_q = self.ids.arm_qpos
        q0 = int(arm_q[0])
        arm_qpos = (  # a view when the joints' qpos are consecutive (they are for the arm)
            d.qpos[q0 : q0 + 6] if np.array_equal(arm_q, np.arange(q0, q0 + 6)) else None
        )
        w = self.load.residual_map if residual_map is None else residual_map
        rotating = residual_map is None  # the closing map is used with the arm still
        w_rot = self.load.rotating_map
        readings = np.zeros(21)  # the sensor readings (12), alpha (3), the gyro's products (6)
        accel6 = np.zeros(6)  # the sensor frame's angular, then linear acceleration
        site, site_type = self.ids.ft_site, mujoco.mjtObj.mjOBJ_SITE
        object_acceleration = mujoco.mj_objectAcceleration
        peak_f2 = peak_t2 = 0.0
        f2, t2 = (
            (self._f2, self._t2) if thresholds is None else (thresholds[0] ** 2, thresholds[1] ** 2)
        )
        gi = self._grip_ctrl
        gap_i = self.ids.finger_gap
        sensordata = d.sensordata
        noisy = bool(self._noise.any())
        if monitor:
            self.tare()
        offset = self._offset
        noise = self._noise
        normal = self.rng.normal
        alpha = self._alpha
        watch = self.watch
        step = mujoco.mj_step
        ended = "done"
        collision = None
        j = 0
        y = None  # the low-passed residual
        for i in range(n):
            arm_ctrl[:] = arm[i]
            ctrl[gi] = gaps[i]
            step(m, d, steps)
            if monitor:
                if rotating:
                    object_acceleration(m, d, site_type, site, accel6, 1)
                    readings[:12] = sens
                    readings[12:15] = accel6[:3]
                    wx, wy, wz = sens[9:12].tolist()
                    readings[15:] = (wx * wx, wy * wy, wz * wz, wx * wy, wx * wz, wy * wz)
                    r = w_rot @ readings
                else:
                    r = w @ sens
                if noisy:
                    r += normal(0.0, 1.0, 6) * noise + offset
                if y is None:
                    y = r
                else:
                    y += alpha * (r - y)
                rf, rt = _squared_norms(y)
                if rf > peak_f2:
                    peak_f2 = rf
                if rt > peak_t2:
                    peak_t2 = rt
                if watch is not None:
                    watch()
                if rf > f2 or rt > t2:
                    collision = Collision(float(d.time), y[:3].copy(), y[3:].copy(), name)
                    ended = "collision"
            if i % dec == 0 or collision is not None:
                t_log[j] = d.time
                q_log[j] = d.qpos[arm_q] if arm_qpos is None else arm_qpos
                ft_log[j] = ft
                gap_log[j] = sensordata[gap_i]
                if monitor:
                    res_log[j] = y
                else:  # (unmonitored: the linear model only, for the log)
                    np.dot(w, sens, out=res_log[j])
                j += 1
            if collision is not None:
                # Stop: hold the arm where it is.
                arm_ctrl[:] = d.qpos[arm_q]
                break
        self._gap_target = float(gaps[min(i, n - 1)]) if n else self._gap_target
        samples = Samples(t_log[:j], q_log[:j], ft_log[:j], gap_log[:j], res_log[:j])
        return ended, collision, samples, (float(np.sqrt(peak_f2)), float(np.sqrt(peak_t2)))

    def commanded_q(self) -> np.ndarray:
        """The arm's current joint targets (6,): where every new trajectory starts, so that the
        servo targets never jump (the measured q lags them by the tracking error)."""
        return self.data.ctrl[self._arm_ctrl].copy()

    def _result(self, primitive, ended, ok, t0, samples, collision=None, payload=None):
        return PrimitiveResult(
            primitive=primitive,
            ended=ended,
            ok=ok,
            t_start=t0,
            t_end=float(self.data.time),
            gap=self.scene.finger_gap(),
            samples=samples,
            collision=collision,
            payload_mass=payload,
        )

    def follow_path(
        self,
        waypoints: np.ndarray,
        *,
        monitor: bool = False,
        name: str = "move",
        duration: float | None = None,
    ) -> PrimitiveResult:
        """Follow joint waypoints (k, 6) from the current configuration (min-jerk along the
        path, peak joint speed from the config); the gripper holds its gap target. Monitored,
        the result holds the peak low-passed residual (`PrimitiveResult.peak_residual`)."""
        t0 = float(self.data.time)
        q0 = self.commanded_q()
        path = np.vstack([q0, np.atleast_2d(waypoints)])
        seg = np.max(np.abs(np.diff(path, axis=0)), axis=1)
        if duration is None:
            arm = self.platform.arm
            duration = max(arm.min_move_time, MIN_JERK_PEAK * float(seg.sum()) / arm.joint_speed)
        steps = self.check_steps if monitor else self.free_steps
        traj = path_trajectory(path, duration, steps * self.dt)
        ended, col, samples, peak = self._execute(
            traj, self._gap_target, monitor=monitor, name=name
        )
        res = self._result(name, ended, ended == "done", t0, samples, col)
        return _with_peak(res, peak) if monitor else res

    def move_joints(
        self, q: np.ndarray, *, monitor: bool = False, name: str = "move"
    ) -> PrimitiveResult:
        """Point-to-point joint move to q (6,)."""
        return self.follow_path(np.asarray(q, dtype=float)[None], monitor=monitor, name=name)

    def hold(
        self, duration: float, *, monitor: bool = False, name: str = "hold"
    ) -> PrimitiveResult:
        """Keep the current targets for `duration` s."""
        t0 = float(self.data.time)
        steps = self.check_steps if monitor else self.free_steps
        n = max(1, int(np.ceil(duration / (steps * self.dt))))
        target = self.data.ctrl[self._arm_ctrl].copy()
        arm = np.repeat(target[None], n, axis=0)
        ended, col, samples, _ = self._execute(arm, self._gap_target, monitor=monitor, name=name)
        return self._result(name, ended, ended == "done", t0, samples, col)

    def move_line(self, target: Pose, speed: float, *, monitor: bool, name: str) -> PrimitiveResult:
        """Straight-line TCP motion to `target` (tcp_to_world) at peak speed `speed` (m/s)."""
        t0 = float(self.data.time)
        q0 = self.commanded_q()
        way = self.kin.line(q0, target, self.platform.motion.line_step)
        if way is None:
            return self._result(name, "no_ik", False, t0, Samples.empty())
        length = float(np.linalg.norm(self.kin.fk(q0).position - np.asarray(target.position)))
        duration = max(0.1, MIN_JERK_PEAK * length / speed)
        steps = self.check_steps if monitor else self.free_steps
        traj = path_trajectory(way, duration, steps * self.dt)
        ended, col, samples, _ = self._execute(traj, self._gap_target, monitor=monitor, name=name)
        return self._result(name, ended, ended == "done", t0, samples, col)

    def _gripper_move(
        self,
        target_gap: float,
        full_time: float,
        settle: float,
        *,
        monitor: bool,
        name: str,
        thresholds: tuple[float, float] | None = None,
        residual_map: np.ndarray | None = None,
    ):
        steps = self.check_steps if monitor else self.free_steps
        period = steps * self.dt
        start = self._gap_target
        duration = full_time * abs(target_gap - start) / self.platform.gripper.max_opening
        n_move = max(1, int(np.ceil(duration / period)))
        n_hold = max(1, int(np.ceil(settle / period)))
        gaps = np.concatenate(
            [
                start + (target_gap - start) * min_jerk(np.arange(1, n_move + 1) / n_move),
                np.full(n_hold, target_gap),
            ]
        )
        arm = np.repeat(self.data.ctrl[self._arm_ctrl][None], len(gaps), axis=0)
        return self._execute(
            arm, gaps, monitor=monitor, name=name, thresholds=thresholds,
            residual_map=residual_map,
        )  # fmt: skip

    # -- primitives of a trial -------------------------------------------------------------

    def approach_line(
        self, grasp_in_world: Pose, q_seed: np.ndarray, rng: np.random.Generator
    ) -> np.ndarray | None:
        """Joint waypoints (k, 6) of the straight approach to `grasp_in_world` (tcp_to_world):
        from the pre-grasp pose, `motion.pregrasp_distance` back along the TCP's -z, to the
        grasp, one every `motion.line_step` m (`Kinematics.line`); row 0 is the pre-grasp's IK
        solution nearest to `q_seed` (6,). None when either has no solution. Moves nothing."""
        mo = self.platform.motion
        pre = grasp_in_world @ Pose(np.array([0.0, 0.0, -mo.pregrasp_distance]), _IDENTITY)
        sol = self.kin.solve(pre, q_seed, rng)
        if sol is None:
            return None
        return self.kin.line(sol.q, grasp_in_world, mo.line_step)

    def lift_line(self, q_grasp: np.ndarray) -> np.ndarray | None:
        """Joint waypoints (k, 6) of the lift from the grasp configuration q_grasp (6,): the
        TCP `motion.lift_height` m straight up (`Kinematics.line`); None when it has no IK
        solution. Moves nothing."""
        mo = self.platform.motion
        start = self.kin.fk(np.asarray(q_grasp, float))
        top = Pose(start.position + np.array([0.0, 0.0, mo.lift_height]), start.quaternion)
        return self.kin.line(np.asarray(q_grasp, float), top, mo.line_step)

    def approach(
        self,
        path: np.ndarray,
        line: np.ndarray,
        *,
        after_part: Callable[[PrimitiveResult], None] | None = None,
    ) -> PrimitiveResult:
        """Follow `path`, joint waypoints (k, 6) from the current configuration to the
        pre-grasp `line[0]` (a planner's path without its start; `line[:1]` for a joint-space
        move), then `line` (m, 6) (see `approach_line`) to the grasp, its length of
        `motion.pregrasp_distance` at the peak speed `motion.approach_speed`. F/T-monitored
        throughout; ends 'done' or 'collision' (the line is not started after a collision on
        the path). Each part's own result goes to `after_part` as the part ends, before the
        next starts; the result returned spans both, with the larger of their peak residuals."""
        t0 = float(self.data.time)
        mo = self.platform.motion
        first = self.follow_path(path, monitor=True, name="approach")
        if after_part is not None:
            after_part(first)
        if not first.ok:
            res = self._result("approach", first.ended, False, t0, first.samples, first.collision)
            return _with_peak(res, first.peak_residual)
        duration = max(0.1, MIN_JERK_PEAK * mo.pregrasp_distance / mo.approach_speed)
        second = self.follow_path(line[1:], monitor=True, name="approach", duration=duration)
        if after_part is not None:
            after_part(second)
        samples = concat_samples(first.samples, second.samples)
        res = self._result("approach", second.ended, second.ok, t0, samples, second.collision)
        (f1, t1), (f2, t2) = first.peak_residual, second.peak_residual
        peak = (max(f1, f2), max(t1, t2))
        return _with_peak(res, peak)

    def close_gripper(self) -> PrimitiveResult:
        """Close the fingers (force-limited) and check closure: 'holding' when the gap stays
        above `void_gap` (something between the fingers), 'void' otherwise.

        The residual is watched as a controller that knows it squeezes would (paper §5.1: the
        object may shift while the gripper closes): the squeeze, a force along the closing
        line through the TCP, is expected, so it reads the residual without it
        (`LoadModel.closing_map`); its peak is the result's `peak_residual`. With
        `ft.closing_rule` on, a residual over the closing thresholds is a collision; off (the
        default), it raises nothing: the fingers are all that moves, and whatever they touch
        they press with the same actuator as the squeeze (docs/calibration.md)."""
        t0 = float(self.data.time)
        g, ft = self.platform.gripper, self.platform.ft
        thresholds = (
            (ft.closing_force_threshold_n, ft.closing_torque_threshold_nm)
            if ft.closing_rule
            else (np.inf, np.inf)
        )
        ended, col, samples, peak = self._gripper_move(
            0.0, g.close_time, 0.15, monitor=True, name="close", thresholds=thresholds,
            residual_map=self.load.closing_map(),
        )  # fmt: skip
        if ended == "collision":
            res = self._result("close", ended, False, t0, samples, col)
        else:
            holding = self.scene.finger_gap() > g.void_gap
            res = self._result("close", "holding" if holding else "void", holding, t0, samples)
        return _with_peak(res, peak)

    def open_gripper(self, settle: float = 0.1) -> PrimitiveResult:
        """Open the fingers fully; the payload model is cleared."""
        t0 = float(self.data.time)
        g = self.platform.gripper
        ended, col, samples, _ = self._gripper_move(
            g.max_opening, g.open_time, settle, monitor=False, name="open"
        )
        self.set_payload(0.0)
        return self._result("open", ended, ended == "done", t0, samples, col)

    def weigh(self, duration: float = 0.1) -> float:
        """Mass (kg) the F/T sensor carries beyond the gripper, from the force along the
        accelerometer's reading averaged over `duration` s of holding still."""
        self.hold(duration)
        steps = 10
        acc = 0.0
        for _ in range(steps):
            mujoco.mj_step(self.model, self.data)
            s = self._readings()
            a = s[6:9]
            acc += float(s[0:3] @ a) / float(a @ a) - self.load.mass
        return acc / steps

    def lift(self, height: float | None = None) -> PrimitiveResult:
        """Raise the TCP `height` m straight up (ends 'no_ik' when the line has no IK), then
        the paper's check (§5.1): "the fingers cannot be brought closer to each other".

        The fingers keep squeezing (their target stays closed) with the arm still. After
        LIFT_SETTLE_S, the payload is weighed; then the gap is watched in windows of
        `gripper.hold_check_time` s: 'held' at the first window in which it closes by less
        than `gripper.closer_gap` (and stays above `void_gap`); 'slipped' when it falls to
        `void_gap`, or still closes after `gripper.hold_check_max_time` s of windows (an object
        turning in the fingers comes to rest in them or falls out). The gap may change during
        the lift itself, as an object turns in the fingers; that alone is not a slip. The
        weighed payload is added to the F/T model when held."""
        t0 = float(self.data.time)
        mo, g = self.platform.motion, self.platform.gripper
        height = mo.lift_height if height is None else height
        start = self.scene.tcp_pose()
        target = Pose(start.position + np.array([0.0, 0.0, height]), start.quaternion)
        move = self.move_line(target, mo.lift_speed, monitor=False, name="lift")
        if not move.ok:
            return self._result("lift", move.ended, False, t0, move.samples)
        parts = [move.samples, self.hold(LIFT_SETTLE_S, name="lift").samples]
        mass = self.weigh()
        windows = max(1, round(g.hold_check_max_time / g.hold_check_time))
        held = False
        for _ in range(windows):
            before = self.scene.finger_gap()
            parts.append(self.hold(g.hold_check_time, name="lift").samples)
            gap = self.scene.finger_gap()
            if gap <= g.void_gap:
                break
            if gap > before - g.closer_gap:
                held = True
                break
        samples = parts[0]
        for more in parts[1:]:
            samples = concat_samples(samples, more)
        if held:
            self.set_payload(max(mass, 0.0), self._payload_com_estimate())
        ended = "held" if held else "slipped"
        return self._result("lift", ended, held, t0, samples, payload=mass if held else 0.0)

    def _payload_com_estimate(self) -> np.ndarray:
        """Payload centre of mass (sensor frame) from the static torque: tau = c x F gives c
        up to its component along F; that component is set to the TCP's depth."""
        s = self._readings()
        f = s[0:3] - self.load.mass * s[6:9]
        tau = s[3:6] - np.cross(self.load.mass * self.load.com, s[6:9])
        ff = float(f @ f)
        if ff < 1e-6:
            return np.zeros(3)
        c_perp = np.cross(f, tau) / ff
        tcp = self.data.site_xpos[self.ids.tcp_site] - self.data.site_xpos[self.ids.ft_site]
        tcp_s = self.data.site_xmat[self.ids.ft_site].reshape(3, 3).T @ tcp
        u = f / np.sqrt(ff)
        return c_perp + u * float(tcp_s @ u)

    def drop_pose(self) -> Pose:
        """TCP pose for dropping: above the drop position at `motion.drop_height`, pointing
        down, keeping the current yaw of the closing line."""
        mo = self.platform.motion
        cur = quat_to_matrix(self.scene.tcp_pose().quaternion)
        y = cur[:, 1].copy()
        y[2] = 0.0
        if np.linalg.norm(y) < 1e-6:
            y = np.array([0.0, 1.0, 0.0])
        y /= np.linalg.norm(y)
        z = np.array([0.0, 0.0, -1.0])
        x = np.cross(y, z)
        quat = matrix_to_quat(np.column_stack([x, y, z]))
        return Pose(np.array([*mo.drop_position, mo.drop_height]), quat)

    def move_to_drop(self) -> PrimitiveResult:
        """Joint-space move to the drop pose (about 0.5 m above the floor)."""
        t0 = float(self.data.time)
        sol = self.kin.solve(self.drop_pose(), self.scene.arm_q(), self.rng)
        if sol is None:
            return self._result("drop_move", "no_ik", False, t0, Samples.empty())
        res = self.move_joints(sol.q, name="drop_move")
        return self._result("drop_move", res.ended, res.ok, t0, res.samples)

    def park(self) -> PrimitiveResult:
        """Joint move to the park configuration (out of the cameras' view)."""
        return self.move_joints(np.asarray(self.platform.arm.park), name="park")


def _with_peak(res: PrimitiveResult, peak: tuple[float, float]) -> PrimitiveResult:
    return replace(res, peak_residual=peak)
