"""Vision: 6-D pose estimation of the three objects on the platform (resting, and tilted as when
held or leaning: no resting-pose prior), failure without the object, errors up to symmetries,
the whole-sphere view-aware model, the pair-feature votes, the perceive summary."""

import importlib
from dataclasses import replace

import numpy as np
import pose_reference as ref
import pytest
from scipy.spatial import cKDTree

from graspexp import se3
from graspexp.perceive import summarize
from graspexp.stable_poses import stable_poses  # the test places objects: the supervisor's side
from graspexp.vision.descriptors import Descriptors
from graspexp.vision.pose import pose_error

# graspexp sets MUJOCO_GL=egl on import: mujoco must come after it.
mujoco = importlib.import_module("mujoco")

# Median targets of issue 4.
MAX_POSITION = 0.005
MAX_ROTATION = np.radians(3.0)


@pytest.fixture(scope="module", params=["pan", "knife", "basket"])
def setup(request):
    from graspexp.objects import load_object
    from graspexp.robot import Robot
    from graspexp.scene import build_scene
    from graspexp.supervisor import Supervisor
    from graspexp.vision.perception import Perception

    obj = load_object(request.param)
    scene = build_scene(obj)
    perception = Perception(obj, scene)  # cached visual models (assets/objects/visual/)
    perception.estimator  # noqa: B018 (loads the view-aware model)
    yield obj, scene, Supervisor(scene, Robot(scene, rng=np.random.default_rng(0))), perception
    perception.close()
    scene.close()


def _rest(scene, supervisor, stable_pose, yaw, xy):
    """The object settled from a resting pose turned by yaw (rad) at xy (m)."""
    qz = se3.axis_angle_to_quat(np.array([0.0, 0.0, 1.0]), yaw)
    q = se3.quat_mul(qz, stable_pose.quaternion)
    p = se3.quat_to_matrix(qz) @ np.asarray(stable_pose.position, float)
    p[:2] += xy
    p[2] += 0.002
    scene.set_object_pose(se3.Pose(p, q))
    supervisor.settle(1.5)
    return scene.object_pose()


def test_pose_estimation_recovers_resting_poses(setup):
    obj, scene, supervisor, perception = setup
    stable = stable_poses(obj)
    rng = np.random.default_rng(7)
    cases = [(0, 0.4, (0.40, 0.08)), (0, 2.5, (0.52, -0.12)), (1, 4.0, (0.47, 0.02))]
    errors = []
    for k, yaw, xy in cases:
        truth = _rest(scene, supervisor, stable[k][0], yaw, np.array(xy))
        est = perception.estimate(rng=rng)
        assert est.pose is not None and set(est.timing) == {"render", "extract", "pose"}
        ep, er = pose_error(est.pose, truth, obj.symmetries)
        assert est.ok, est.reason
        errors.append((ep, er))
    pos, rot = np.array(errors).T
    assert np.median(pos) <= MAX_POSITION and np.median(rot) <= MAX_ROTATION, errors
    assert np.all(pos < 2 * MAX_POSITION) and np.all(rot < 2 * MAX_ROTATION), errors


def _held(scene, rest, tilt_axis, tilt_deg: float, yaw: float, xy, clearance: float = 0.01):
    """A pose no resting pose gives: a resting pose turned by tilt_deg about the horizontal
    tilt_axis and by yaw about the vertical, at xy (m), its lowest hull vertex `clearance` m
    above the floor (held there, as in the gripper or leaning on something)."""
    axis = np.asarray(tilt_axis, float) / np.linalg.norm(tilt_axis)
    q = se3.quat_mul(se3.axis_angle_to_quat(axis, np.radians(tilt_deg)), rest.quaternion)
    q = se3.quat_mul(se3.axis_angle_to_quat(np.array([0.0, 0.0, 1.0]), yaw), q)
    verts = np.vstack([h.vertices for h in scene.obj.hulls]) @ se3.quat_to_matrix(q).T
    pose = se3.Pose(np.array([xy[0], xy[1], clearance - verts[:, 2].min()]), q)
    scene.set_object_pose(pose)
    mujoco.mj_forward(scene.model, scene.data)
    return scene.object_pose()


def test_pose_estimation_recovers_tilted_poses(setup):
    """Tilted 25-90 degrees off a resting pose and held 1 cm above the floor (no resting pose
    of the mesh, which the search never sees), the object's pose is found within the resting
    poses' tolerances."""
    obj, scene, _supervisor, perception = setup
    rest = stable_poses(obj)[0][0]
    rng = np.random.default_rng(11)
    cases = [((1.0, 0.0, 0.0), 30.0, 0.5, (0.42, 0.05)), ((0.0, 1.0, 0.0), -25.0, 2.0,
             (0.50, -0.08)), ((0.0, 1.0, 0.0), 90.0, 3.0, (0.40, -0.05))]  # fmt: skip
    for axis, tilt, yaw, xy in cases:
        truth = _held(scene, rest, axis, tilt, yaw, xy)
        est = perception.estimate(rng=rng)
        assert est.ok, (axis, tilt, est.reason)
        ep, er = pose_error(est.pose, truth, obj.symmetries)
        assert ep < 2 * MAX_POSITION and er < 2 * MAX_ROTATION, (axis, tilt, ep, np.degrees(er))


def test_pair_votes_find_any_rotation_of_the_model(setup):
    """The pair-feature votes alone, on the model's own descriptors seen from a random view,
    turned by a random rotation (any of SO(3)), with 1.5 mm noise and random tangent signs:
    one of the three pose clusters with most votes lies within 15 mm and 10 degrees (up to
    the object's symmetries)."""
    obj, _scene, _supervisor, perception = setup
    est = perception.estimator
    vm, pairs = est.vm, est.search.pairs
    rng = np.random.default_rng(5)
    for _ in range(6):
        q = se3.random_quaternions(1, rng)[0]
        rot, t = se3.quat_to_matrix(q), np.array([0.45, 0.0, 0.1])
        idx = np.flatnonzero(vm.visible[:, rng.integers(vm.visible.shape[1])])
        d = vm.descriptors.select(np.sort(rng.choice(idx, min(250, len(idx)), replace=False)))
        sign = rng.choice([-1.0, 1.0], (len(d), 1))
        noise = rng.normal(0.0, 0.0015, d.positions.shape)
        scene = Descriptors(d.positions @ rot.T + t + noise, sign * (d.tangents @ rot.T), d.colours)
        n = len(scene)
        refs = np.unique(np.linspace(0, n - 1, 40).astype(int))
        r, tr, votes = pairs.vote(scene, refs, np.arange(n))
        assert np.all(np.diff(votes) <= 0)
        errs = [pose_error(se3.Pose(tr[k], se3.matrix_to_quat(r[k])), se3.Pose(t, q),
                           obj.symmetries) for k in range(min(3, len(r)))]  # fmt: skip
        assert any(e[0] < 0.015 and e[1] < np.radians(10.0) for e in errs), errs


def test_view_without_the_object_reports_failure(setup):
    _obj, scene, _supervisor, perception = setup
    scene.set_object_pose(se3.Pose(np.array([3.0, 3.0, -1.0]), np.array([1.0, 0, 0, 0])))
    est = perception.estimate(np.random.default_rng(0))
    assert not est.ok and est.reason


def test_visible_model_depends_on_the_side_seen(setup):
    """A resting pose and its flip see different model edges (the view-aware model)."""
    _obj, _scene, _supervisor, perception = setup
    est = perception.estimator
    up = se3.Pose(np.array([0.45, 0.0, 0.0]), np.array([1.0, 0.0, 0.0, 0.0]))
    down = se3.Pose(np.array([0.45, 0.0, 0.0]), np.array([0.0, 1.0, 0.0, 0.0]))
    a = {tuple(p) for p in est.visible_descriptors(up).positions}
    b = {tuple(p) for p in est.visible_descriptors(down).positions}
    assert len(a) > 20 and len(b) > 20
    assert len(a & b) < 0.8 * min(len(a), len(b))


def test_pose_error_is_invariant_to_the_symmetries():
    from graspexp.objects import load_object

    knife = load_object("knife")
    rng = np.random.default_rng(3)
    truth = se3.Pose(np.array([0.4, 0.1, 0.01]), se3.random_quaternions(1, rng)[0])
    for q in knife.symmetries:
        flipped = se3.Pose(truth.position, se3.quat_mul(truth.quaternion, q))
        ep, er = pose_error(flipped, truth, knife.symmetries)
        assert ep == 0.0 and er < 1e-6
    turned = se3.Pose(
        truth.position + np.array([0.003, 0, 0]),
        se3.quat_mul(truth.quaternion, se3.axis_angle_to_quat(np.array([0, 0, 1.0]), 0.1)),
    )
    ep, er = pose_error(turned, truth, knife.symmetries)
    assert abs(ep - 0.003) < 1e-12 and abs(er - 0.1) < 1e-6
    assert pose_error(turned, truth)[1] == pytest.approx(0.1)


def test_summary_counts_failures_and_percentiles():
    errs = [(True, 0.001 * i, np.radians(i - 0.5)) for i in range(1, 11)] + [
        (False, np.nan, np.nan)
    ]
    s = summarize(errs, 11)
    assert s["drops"] == 11 and s["failures"] == 1
    assert s["median_position_error_mm"] == pytest.approx(5.5)
    assert s["p90_rotation_error_deg"] == pytest.approx(8.6)
    assert s["wrong_5mm_3deg"] == 7


@pytest.mark.parametrize("with_images", [True, False])
def test_batched_refinement_matches_one_hypothesis_at_a_time(setup, with_images):
    """The kept hypotheses refined and scored together end where each refined alone ends."""
    obj, scene, supervisor, perception = setup
    est = perception.estimator
    _rest(scene, supervisor, stable_poses(obj)[0][0], 1.0, np.array([0.45, 0.03]))
    view, _t = perception.look()
    near, images = est.prepare(view.descriptors, view.edges, np.random.default_rng(0))
    images = images if with_images else None
    kept = est.search.search(near, images)
    # Pushed off their coarse poses so that the steps move them (and some lose their matches).
    rng = np.random.default_rng(1)
    rots = np.stack([se3.quat_to_matrix(se3.random_quaternions(1, rng)[0]) @ r for r, _ in kept])
    rots[: len(kept) // 2] = [r for r, _ in kept[: len(kept) // 2]]
    trs = np.stack([t for _, t in kept]) + rng.normal(0.0, 0.004, (len(kept), 3))
    rb, tb = est.refinement.refine(rots, trs, near, images)
    tree = cKDTree(near.positions)
    inl, fs, fm, fe, score = est.judge.scores(rb, tb, near, tree, images)
    for k in range(len(kept)):
        r1, t1 = ref.refine(est, rots[k], trs[k], near, images)
        np.testing.assert_allclose(rb[k], r1, atol=1e-9)
        np.testing.assert_allclose(tb[k], t1, atol=1e-9)
        inl1, fs1, fm1 = ref.score3d(est, r1, t1, near, tree)
        assert (inl[k], fs[k], fm[k]) == (inl1.sum(), pytest.approx(fs1), pytest.approx(fm1))
        fe1 = 1.0
        if images is not None:
            idx = est.visible_descriptors(se3.Pose(t1, se3.matrix_to_quat(r1))).positions
            mw = idx @ r1.T + t1
            d = images.distances(mw[mw[:, 2] > est.params.model_floor_band])
            on = np.all(d <= est.params.edge_tolerance_px, axis=1)
            fe1 = float(np.mean(on)) if len(on) else 0.0
        assert fe[k] == pytest.approx(fe1)
    assert np.all((score >= 0) & (score <= fs * fm * fe + 1e-12)) and score[0] > 0


def test_stacked_tree_finds_the_nearest_visible_descriptor(setup):
    """The one-query nearest visible model descriptor equals a brute-force search per view."""
    _obj, _scene, _supervisor, perception = setup
    est = perception.estimator
    rng = np.random.default_rng(3)
    model = est.visible.model.positions
    local = model[rng.integers(0, len(model), 400)] + rng.normal(0.0, 0.006, (400, 3))
    views = rng.integers(0, est.vm.visible.shape[1], 400)
    gate = 0.008
    dist, mi = est.visible.nearest(local, views, gate)
    for i in range(len(local)):
        idx = np.flatnonzero(est.visible.dense[:, views[i]])
        d = np.linalg.norm(model[idx] - local[i], axis=1)
        j = int(np.argmin(d))
        if d[j] < gate:
            assert mi[i] == idx[j] and dist[i] == pytest.approx(d[j], abs=1e-9)
        else:
            assert not np.isfinite(dist[i])


def test_a_pushed_object_is_tracked_from_the_prior_and_a_wrong_prior_falls_back(setup):
    """After a small push the refined prior is the estimate (`tracked`), as accurate as the
    full search; a prior far from the object, or one that scored much better than anything
    the new view can give, is not taken, and the full search still finds the pose."""
    obj, scene, supervisor, perception = setup
    stable = stable_poses(obj)
    truth0 = _rest(scene, supervisor, stable[0][0], 1.0, np.array([0.45, 0.05]))
    e0 = perception.estimate(rng=np.random.default_rng(0))
    assert e0.ok and not e0.tracked
    # A push: 6 mm and 3 degrees about the vertical.
    qz = se3.axis_angle_to_quat(np.array([0.0, 0.0, 1.0]), np.radians(3.0))
    pushed = se3.Pose(truth0.position + np.array([0.006, -0.002, 0.0]),
                      se3.quat_mul(qz, truth0.quaternion))  # fmt: skip
    scene.set_object_pose(pushed)
    mujoco.mj_forward(scene.model, scene.data)
    truth = scene.object_pose()
    view, _t = perception.look()
    full = perception.estimate_view(view, np.random.default_rng(0))
    tracked = perception.estimate_view(view, np.random.default_rng(0), prior=e0)
    assert full.ok and not full.tracked
    assert tracked.ok and tracked.tracked
    ep, er = pose_error(tracked.pose, truth, obj.symmetries)
    fp, fr = pose_error(full.pose, truth, obj.symmetries)
    # Within twice the full search's error, or within what the paper accepts (§5.3: "a few
    # degrees"; 3°): the knife's turn about its own long axis is barely seen by either.
    assert ep < max(2 * fp, 0.002) and er < max(2 * fr, np.radians(3.0))
    # A prior 5 cm away is beyond the refinement's reach: the search runs.
    far = se3.Pose(e0.pose.position + np.array([0.05, 0.0, 0.0]), e0.pose.quaternion)
    est = perception.estimate_view(view, np.random.default_rng(0), prior=replace(e0, pose=far))
    assert est.ok and not est.tracked
    assert pose_error(est.pose, truth, obj.symmetries)[0] < MAX_POSITION
    # A prior that scored far better than this view can: not taken either.
    est = perception.estimate_view(
        view, np.random.default_rng(0), prior=replace(e0, score=2.0 * e0.score + 1.0)
    )
    assert est.ok and not est.tracked
    # A failed estimate is no prior.
    est = perception.estimate_view(view, np.random.default_rng(0), prior=replace(e0, ok=False))
    assert not est.tracked


def test_the_yaw_search_turns_a_round_object_about_its_axis(setup):
    """A pose off by a few degrees of yaw about the object's own axis (the pan's disk, the
    basket) is turned back by the yaw search, which also pivots about the object frame's
    origin; about the visible centroid alone, the turn would move the round part away."""
    obj, scene, supervisor, perception = setup
    if obj.name == "knife":
        pytest.skip("the knife is not round about its frame's origin")
    est = perception.estimator
    truth = _rest(scene, supervisor, stable_poses(obj)[0][0], 2.0, np.array([0.45, -0.10]))
    view, _t = perception.look()
    _near, images = est.prepare(view.descriptors, view.edges, np.random.default_rng(0))
    off = np.radians(6.0)
    rot = se3.quat_to_matrix(se3.axis_angle_to_quat(np.array([0.0, 0.0, 1.0]), off))
    r0 = rot @ se3.quat_to_matrix(truth.quaternion)
    r1, t1 = est.refinement.yaw_search(r0[None], np.asarray(truth.position, float)[None], images)
    r1, t1 = r1[0], t1[0]
    ep, er = pose_error(se3.Pose(t1, se3.matrix_to_quat(r1)), truth, obj.symmetries)
    assert er < np.radians(2.0) and ep < 0.002
