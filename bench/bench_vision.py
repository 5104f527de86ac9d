"""Perception cost per stereo view: rendering, descriptor extraction and pose estimation.

Workload: each object (pan, knife, basket) dropped at random on the platform (seed 0) DROPS
times; per view, the time to render the stereo pair (640 x 480, perception settings), to
extract the 3-D edge descriptors with the 2-D edge masks, and to estimate the pose (visual
models from the cache in assets/objects/visual/). Each view is perceived REPEATS times (the
same state, so the same images and estimate) and each stage keeps its fastest repeat, which
is the least disturbed by other processes on a shared machine; the table shows the medians
over the drops. Goal (issue 4): perception at most a few tens of milliseconds per trial.
Pose errors (median over the drops, mm/deg) are printed beside the timings as a sanity check.
"""

from __future__ import annotations

import time

import numpy as np

DROPS = 8
REPEATS = 3


def main() -> None:
    from graspexp.objects import load_object
    from graspexp.robot import Robot
    from graspexp.scene import build_scene
    from graspexp.supervisor import Supervisor
    from graspexp.vision.perception import Perception
    from graspexp.vision.pose import pose_error

    print(
        f"{'object':8s} {'render ms':>10s} {'extract ms':>11s} {'pose ms':>9s} "
        f"{'total ms':>9s} {'ok':>5s} {'med err mm/deg':>15s}"
    )
    for name in ("pan", "knife", "basket"):
        obj = load_object(name)
        scene = build_scene(obj)
        rng = np.random.default_rng(0)
        supervisor = Supervisor(scene, Robot(scene, rng=rng))
        with Perception(obj, scene) as perception:
            perception.estimator  # noqa: B018 (load the model outside the timings)
            perception.estimate(np.random.default_rng(0))  # warm up the renderer and caches
            times, errs, oks = [], [], 0
            for _ in range(DROPS):
                supervisor.drop_object_randomly(rng)
                best = np.full(4, np.inf)
                for _r in range(REPEATS):
                    t0 = time.perf_counter()
                    est = perception.estimate(rng=np.random.default_rng(1))
                    total = time.perf_counter() - t0
                    t = est.timing
                    best = np.minimum(best, (t["render"], t["extract"], t["pose"], total))
                times.append(best)
                if est.ok:
                    oks += 1
                    errs.append(pose_error(est.pose, supervisor.object_pose(), obj.symmetries))
        scene.close()
        med = np.median(np.array(times), axis=0) * 1e3
        e = np.median(np.array(errs), axis=0) if errs else (np.nan, np.nan)
        print(
            f"{name:8s} {med[0]:10.1f} {med[1]:11.1f} {med[2]:9.1f} {med[3]:9.1f} "
            f"{oks:>2d}/{DROPS:<2d} {e[0] * 1e3:7.2f}/{np.degrees(e[1]):<6.2f}"
        )
    print(f"(per view the fastest of {REPEATS} repeats, medians over {DROPS} drops)")


if __name__ == "__main__":
    main()
