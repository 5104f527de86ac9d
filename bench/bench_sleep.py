"""MuJoCo's sleeping of a body at rest (issue 17): what it costs the physics, and what it gains.

Per shipped object, the same random drops (the supervisor's drop area) in two scenes, one
with `physics.sleep` on and one with it off: the settle (which ends when the object falls
asleep, or after the awake rule's window), then 2 s of the arm holding still. Printed per
object: how far the awake object lies from the one that froze asleep after those 2 s (the
error sleeping makes, max and median over the drops), the settle's simulated time in each
scene, and the wall time per simulated second of the 2 s hold side by side (the resting
scene: the object's contacts with the foam drop out of the pipeline while it sleeps).
"""

from __future__ import annotations

import time

import numpy as np

from graspexp.config import load_platform
from graspexp.objects import load_object
from graspexp.robot import Robot
from graspexp.scene import build_scene
from graspexp.se3 import Pose, quat_angle, random_quaternions
from graspexp.supervisor import Supervisor

OBJECTS = ("pan", "knife", "basket")
DROPS = 10
HOLD_S = 2.0


def main() -> None:
    base = load_platform()
    da = base.drop_area
    tol = base.physics.sleep_tolerance
    print(f"   sleep_tolerance {tol} m/s; {DROPS} drops per object, then {HOLD_S} s of holding")
    print(f"   {'object':<8}{'dp max':>9}{'dp med':>9}{'turn max':>10}{'settle asleep':>15}"
          f"{'settle awake':>14}{'hold awake/asleep':>19}")  # fmt: skip
    for name in OBJECTS:
        obj = load_object(name)
        supervisors = {}
        for sleep in (True, False):
            physics = base.physics.model_copy(update={"sleep": sleep})
            scene = build_scene(obj, base.model_copy(update={"physics": physics}))
            supervisors[sleep] = Supervisor(scene, Robot(scene, rng=np.random.default_rng(0)))
        rng = np.random.default_rng(1)
        shift, turn = [], []
        settle = {True: 0.0, False: 0.0}
        hold = {True: 0.0, False: 0.0}
        for _ in range(DROPS):
            position = [rng.uniform(*da.x), rng.uniform(*da.y), rng.uniform(*da.release_height)]
            release = Pose(np.array(position), random_quaternions(1, rng)[0])
            for sleep, sup in supervisors.items():
                sup.scene.reset(object_pose=release)
                settle[sleep] += sup.settle().time
                t0 = time.perf_counter()
                sup.robot.hold(HOLD_S)
                hold[sleep] += time.perf_counter() - t0
            asleep, awake = (supervisors[s].object_pose() for s in (True, False))
            shift.append(1e3 * np.linalg.norm(asleep.position - awake.position))
            turn.append(np.degrees(quat_angle(asleep.quaternion, awake.quaternion)))
        asleep_s, awake_s = settle[True] / DROPS, settle[False] / DROPS
        print(f"   {name:<8}{max(shift):>6.3f} mm{np.median(shift):>6.3f} mm"
              f"{max(turn):>7.3f} deg{asleep_s:>13.2f} s{awake_s:>12.2f} s"
              f"{hold[False] / hold[True]:>18.2f}x")  # fmt: skip
    print(
        "   (dp, turn: the awake object's pose against the asleep one's after the hold; "
        "settle: mean simulated time)"
    )
