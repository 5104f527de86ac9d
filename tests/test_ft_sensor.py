"""The F/T sensor as the robot reads it (graspexp/robot.py): the datasheet's noise on every
reading, the tare's offset per monitored motion, the controller's low-pass, and the exact
sensor of the ideal profile; the supervisor's watch of a monitored motion, the truth of the
F/T calibration (graspexp/ft_calibration.py)."""

from __future__ import annotations

import numpy as np
import pytest

from graspexp.audit import SLIGHT_PUSH_M, benign
from graspexp.config import load_platform
from graspexp.errors import ConfigError
from graspexp.kinematics import TOP_DOWN
from graspexp.robot import Robot
from graspexp.scene import build_scene
from graspexp.se3 import Pose
from graspexp.supervisor import ContactWatch, Supervisor, robot_contacts

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def scene(pan, platform):
    return build_scene(pan, platform)


def _at_home(scene, platform, seed=0) -> Robot:
    """A robot of `platform` on `scene`, the arm still at home, the pan lying out of reach of
    its motions."""
    scene.reset(
        arm_q=np.asarray(platform.arm.home),
        object_pose=Pose(np.array([0.45, -0.2, 0.0]), IDENTITY),
    )
    robot = Robot(scene, platform, rng=np.random.default_rng(seed))
    robot.hold(0.3)
    return robot


def _sigma(platform) -> np.ndarray:
    s = platform.ft.sensor
    return np.array([*s.noise_force_n, *s.noise_torque_nm])


def test_each_reading_carries_the_datasheets_noise(scene, platform):
    """At rest the load model is exact, so the residual is the sensor's noise (and the tare's
    offset): each axis's standard deviation over 4,000 readings is the configured one (the
    datasheet's resolution), the axes uncorrelated; the reading's own noise is the same."""
    robot = _at_home(scene, platform)
    exact = robot.load.residual_map @ scene.data.sensordata[robot._sens]
    r = np.array([robot.residual() for _ in range(4000)]) - exact
    sigma = _sigma(platform)
    assert np.allclose(r.std(axis=0), sigma, rtol=0.05)
    corr = np.corrcoef(r.T)
    assert np.abs(corr[~np.eye(6, dtype=bool)]).max() < 0.06
    w = np.array([robot.wrench() for _ in range(4000)]) - scene.data.sensordata[robot._sens][:6]
    assert np.allclose(w.std(axis=0), sigma, rtol=0.05)
    assert np.allclose(w.mean(axis=0), 0.0, atol=4 * sigma / np.sqrt(4000))


def test_the_tare_leaves_the_mean_of_its_readings_noise(scene, platform):
    """Each tare (before each monitored motion) leaves an offset that lasts the motion, of
    std sigma / sqrt(tare_samples) per axis: the residual's mean over many readings after one
    tare is that offset, and offsets of 2,000 tares have that spread."""
    robot = _at_home(scene, platform)
    n = platform.ft.sensor.tare_samples
    sigma = _sigma(platform)
    offsets = []
    for _ in range(2000):
        robot.tare()
        offsets.append(robot.tare_offset)
    assert np.allclose(np.std(offsets, axis=0), sigma / np.sqrt(n), rtol=0.07)
    exact = robot.load.residual_map @ scene.data.sensordata[robot._sens]
    mean = np.mean([robot.residual() for _ in range(20000)], axis=0) - exact
    assert np.allclose(mean, robot.tare_offset, atol=4 * sigma / np.sqrt(20000))


def test_the_controller_low_passes_the_residual(scene, platform):
    """A monitored hold at rest: what the rule reads (the logged residual, every 5th check)
    is the sensor's white noise through the first-order filter at ft.filter_cutoff_hz, whose
    variance is a / (2 - a) of the input's, a = 1 - exp(-2 pi f_c T); around the motion's one
    tare offset."""
    robot = _at_home(scene, platform)
    res = robot.hold(10.0, monitor=True)
    assert res.ended == "done"
    y = res.samples.residual[1:]  # the first check starts the filter at its input
    exact = robot.load.residual_map @ scene.data.sensordata[robot._sens]
    a = 1.0 - np.exp(-2.0 * np.pi * platform.ft.filter_cutoff_hz * robot.dt * robot.check_steps)
    sigma = _sigma(platform)
    assert len(y) > 900
    assert np.allclose(y.std(axis=0), sigma * np.sqrt(a / (2.0 - a)), rtol=0.1)
    assert np.allclose(y.mean(axis=0) - exact, robot.tare_offset, atol=4 * sigma / np.sqrt(len(y)))


@pytest.mark.parametrize("override", ["profile=ideal", "imperfections.ft_sensor=false"])
def test_the_exact_sensor_reads_the_simulators_wrench(scene, override):
    """Without the sensor's imperfections the reading is MuJoCo's sensor value, the residual
    the load model's of it, the tare leaves nothing, and no random number is drawn."""
    exact = load_platform(overrides=[override])
    robot = _at_home(scene, exact)
    before = robot.rng.bit_generator.state
    s = scene.data.sensordata[robot._sens]
    robot.tare()
    assert np.array_equal(robot.tare_offset, np.zeros(6))
    assert np.array_equal(robot.wrench(), s[:6])
    assert np.array_equal(robot.residual(), robot.load.residual_map @ s)
    robot.hold(0.2, monitor=True)
    assert robot.rng.bit_generator.state == before


def test_the_filter_cutoff_must_lie_below_the_checks_nyquist_frequency():
    with pytest.raises(ConfigError, match="Nyquist"):
        load_platform(overrides=["ft.filter_cutoff_hz=250"])
    assert load_platform(overrides=["ft.filter_cutoff_hz=249"]).ft.filter_cutoff_hz == 249


def test_the_calibrations_watch_sees_the_fingers_pushed_into_the_foam(scene, platform):
    """The F/T calibration's ground truth: called after every check of a monitored motion,
    the watch gathers the robot's true contacts, the deepest push into the foam and the largest
    floor force; a top-down push of the fingertips 2 cm into the foam (the TCP, midway along
    the 20 mm pads, driven 3 cm below the surface; the rule out of the way) is no benign
    contact, a move in the air touches nothing."""
    blind = platform.model_copy(
        update={"ft": platform.ft.model_copy(update={"force_threshold_n": 1e9,
                                                     "torque_threshold_nm": 1e9})}
    )  # fmt: skip
    robot = _at_home(scene, blind)
    watch = ContactWatch(Supervisor(scene, robot))
    robot.watch = watch
    above = Pose(np.array([0.40, 0.20, 0.08]), TOP_DOWN)
    robot.move_joints(robot.kin.solve(above, scene.arm_q(), robot.rng).q, monitor=True)
    assert watch.contacts == set() and watch.floor_force_n == watch.foam_depth_m == 0.0
    res = robot.move_line(Pose(np.array([0.40, 0.20, -0.03]), TOP_DOWN), 0.08, monitor=True,
                          name="approach")  # fmt: skip
    assert res.ended == "done"
    assert any(c.startswith("finger_") and c.endswith("/floor") for c in watch.contacts)
    # deeper than the slight push, at most as deep as the fingertips were driven (4 cm)
    assert SLIGHT_PUSH_M < watch.foam_depth_m <= 0.04
    assert not benign(watch.contacts, watch.foam_depth_m, squeezing=False)
    # what the watch gathered holds the truth of the last check (supervisor.robot_contacts)
    now = robot_contacts(scene, include_pads_on_object=True)
    assert {f"{c.robot_geom}/{c.other_geom}" for c in now} <= watch.contacts
    assert max(c.depth for c in now) <= watch.foam_depth_m
    pushed = np.linalg.norm(res.samples.residual[:, :3], axis=1).max()
    assert pushed > 0.5 * watch.floor_force_n  # the sensor reads the push
