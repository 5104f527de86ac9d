"""Cost of the robot primitives over the physics they drive.

A trial-like sequence on the pan (approach the handle by the trial's approach primitive: a joint
move to the pre-grasp, then the straight line; close, lift, move to the drop pose, open, park,
and the supervisor's wait for the object to settle) runs once while its mj_step calls and
controls are recorded, once more
timed (the sequence's wall time, IK included), and then the recorded steps are replayed from
the same initial state as bare mj_step calls. Prints the stepping rate, both times and their
ratio (goal: <= 1.5); each timing is the best of three runs.
"""

from __future__ import annotations

import time
import types

import mujoco
import numpy as np

import graspexp.robot as robot_module
import graspexp.supervisor as supervisor_module
from graspexp.objects import load_object
from graspexp.robot import Robot
from graspexp.scene import build_scene
from graspexp.se3 import Pose, matrix_to_quat
from graspexp.supervisor import Supervisor

ACROSS_Y = matrix_to_quat(np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]))
REPEATS = 3
PAN_AT = Pose(np.array([0.45, -0.05, 0.0]), np.array([1.0, 0.0, 0.0, 0.0]))


def _start(scene) -> Supervisor:
    scene.reset(arm_q=np.asarray(scene.platform.arm.home), object_pose=PAN_AT)
    return Supervisor(scene, Robot(scene, rng=np.random.default_rng(0)))


def _sequence(supervisor: Supervisor) -> list[str]:
    robot = supervisor.robot
    handle = Pose(PAN_AT.position + np.array([0.0, 0.15, 0.019]), ACROSS_Y)
    line = robot.approach_line(handle, robot.scene.arm_q(), robot.rng)
    ended = [robot.approach(line[:1], line).ended, robot.close_gripper().ended]
    ended += [robot.lift().ended, robot.move_to_drop().ended, robot.open_gripper().ended]
    ended.append(robot.park().ended)
    ended.append("settled" if supervisor.settle().settled else "moving")
    return ended


class _Recorder(types.ModuleType):
    """Stands in for `mujoco` inside graspexp.robot and graspexp.supervisor and records every
    mj_step call."""

    def __init__(self) -> None:
        super().__init__("mujoco_recorder")
        self.calls: list[tuple[np.ndarray, int]] = []

    def __getattr__(self, name):
        return getattr(mujoco, name)

    def mj_step(self, m, d, nstep=1):
        self.calls.append((d.ctrl.copy(), int(nstep)))
        mujoco.mj_step(m, d, nstep)


def main() -> None:
    scene = build_scene(load_object("pan"))
    m, d = scene.model, scene.data

    recorder = _Recorder()
    robot_module.mujoco = supervisor_module.mujoco = recorder
    try:
        _sequence(_start(scene))
    finally:
        robot_module.mujoco = supervisor_module.mujoco = mujoco
    calls = recorder.calls
    steps = sum(n for _, n in calls)
    reference = d.qpos.copy()

    # The machine is shared: the best of a few runs of each is the cost itself.
    walls, bares = [], []
    for _ in range(REPEATS):
        supervisor = _start(scene)
        t0 = time.perf_counter()
        ended = _sequence(supervisor)
        walls.append(time.perf_counter() - t0)

        _start(scene)
        ctrl = d.ctrl
        step = mujoco.mj_step
        t0 = time.perf_counter()
        for c, n in calls:
            ctrl[:] = c
            step(m, d, n)
        bares.append(time.perf_counter() - t0)
    wall, bare = min(walls), min(bares)
    drift = float(np.max(np.abs(d.qpos - reference)))

    sim = steps * m.opt.timestep
    print(f"   sequence: {' -> '.join(ended)}")
    print(f"   {steps} physics steps ({sim:.2f} s simulated), {len(calls)} mj_step calls")
    print(
        f"   stepping rate (bare mj_step): {steps / bare:,.0f} steps/s ({sim / bare:.0f}x realtime)"
    )
    print(
        f"   sequence wall time {wall:.3f} s vs bare mj_step {bare:.3f} s: ratio {wall / bare:.2f}"
    )
    print(f"   replay matches the recorded run: max |dq| = {drift:.1e}")


if __name__ == "__main__":
    main()
