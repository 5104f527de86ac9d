"""Staged trials: outcome classification of the whole state machine on the simulated robot.

The pose estimate is given (the true resting pose) so that these tests isolate the trial's
classification from vision, which tests/test_vision_*.py test on their own. Each density has a
single, very narrow kernel: the trial's grasp is the staged one.
"""

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from graspexp.config import load_experiment
from graspexp.density import GraspDensity
from graspexp.discriminative import SuccessModel
from graspexp.experiment import RunSpec
from graspexp.kinematics import TOP_DOWN
from graspexp.log import TrialLog
from graspexp.records import TrialRecord
from graspexp.se3 import Pose, axis_angle_to_quat, quat_mul
from graspexp.supervisor import SUPERVISOR_TURN_RAD
from graspexp.trial import GraspTrials
from graspexp.vision.obstacles import fit_boxes

ACROSS_HANDLE = quat_mul(TOP_DOWN, axis_angle_to_quat([0, 0, 1], np.pi / 2))


@pytest.fixture(scope="module")
def config():
    return load_experiment()


def with_platform(config, **sections):
    """The config with platform sections' fields replaced: with_platform(c, ft={"k": v})."""
    platform = config.platform.model_copy(update={
        name: getattr(config.platform, name).model_copy(update=fields)
        for name, fields in sections.items()
    })  # fmt: skip
    return config.model_copy(update={"platform": platform})


def staged(tmp_path: Path, config, grasp_position, quaternion=ACROSS_HANDLE, mode="initial",
           weights=None, success_model=None):  # fmt: skip
    path = tmp_path / "density.npz"
    GraspDensity(
        np.atleast_2d(grasp_position), np.atleast_2d(quaternion), weights,
        position_bandwidth=0.0005, orientation_bandwidth=math.radians(0.5),
    ).save(path)  # fmt: skip
    spec = RunSpec(object="pan", mode=mode, run_dir=tmp_path / "run", density_path=path, seed=0,
                   workers=1, max_trials=10, trials=1, config=config,
                   success_model_path=success_model)  # fmt: skip
    runner = GraspTrials(spec)
    runner.scene.set_object_pose(Pose(np.array([0.45, 0.05, 0.01]), np.array([1.0, 0, 0, 0])))
    runner.supervisor.settle()
    runner.estimate = runner.scene.object_pose()  # staged: vision is tested elsewhere
    runner.start, runner.relocate = "sample_grasp", False
    return runner


def run_one(runner, seed=1):
    tlog = TrialLog(0)
    return runner.run(tlog, seed), tlog


def test_handle_grasp_succeeds_and_lifts_the_pan(tmp_path, config):
    runner = staged(tmp_path, config, [0.0, 0.15, 0.019])
    rec, tlog = run_one(runner)
    assert (rec.outcome, rec.reason) == ("s", "success")
    assert rec.path == ("sample_grasp", "plan", "approach", "close", "lift", "drop", "success")
    assert rec.payload_mass == pytest.approx(runner.obj.mass, rel=0.1)
    # After the drop the next trial estimates the pose anew.
    assert runner.start == "estimate_pose"
    topics = {m[0] for m in tlog.messages}
    assert {"/graspexp/state", "/graspexp/joints", "/graspexp/ft", "/tf"} <= topics


def test_grasp_into_the_floor_is_a_planner_error(tmp_path, config):
    runner = staged(tmp_path, config, [0.0, 0.15, -0.04])
    rec, _ = run_one(runner)
    assert (rec.outcome, rec.reason) == ("e_p", "planner_collision_floor")
    assert rec.sim_s == 0.0  # rejected before the arm moved
    assert runner.start == "sample_grasp"  # the object did not move: same estimate, new grasp


def test_grasp_into_the_pan_bottom_is_a_planner_error(tmp_path, config):
    rec, _ = run_one(staged(tmp_path, config, [0.0, 0.0, 0.0]))
    assert (rec.outcome, rec.reason) == ("e_p", "planner_collision_object")


def test_grasp_into_thin_air_is_void(tmp_path, config):
    rec, _ = run_one(staged(tmp_path, config, [0.0, 0.30, 0.03]))
    assert (rec.outcome, rec.reason) == ("e_r", "void_grasp")
    assert rec.path[-2] == "close"


def test_a_wrong_estimate_drives_the_fingers_into_the_handle_ft_collision(tmp_path, config):
    runner = staged(tmp_path, config, [0.0, 0.15, 0.019])
    true = runner.estimate
    # The estimate lies 3 cm too low: the planner sees a free grasp, the fingers hit the handle.
    runner.estimate = Pose(true.position - np.array([0.0, 0.0, 0.03]), true.quaternion)
    rec, tlog = run_one(runner)
    assert (rec.outcome, rec.reason) == ("e_r", "ft_collision")
    assert rec.path[-2] == "approach"
    logged = [m[3]["message"] for m in tlog.messages if m[0] == "/graspexp/log"]
    assert any("F/T collision" in text for text in logged)
    # The collision was caught early: the pan barely moved.
    moved = np.linalg.norm(runner.scene.object_pose().position - true.position)
    assert moved < 0.005


def test_a_real_trial_logs_reads_back_and_replays(tmp_path, config):
    import re
    import subprocess
    import sys

    from graspexp.log import RunLog, read_messages, read_trials
    from graspexp.replay import replay

    runner = staged(tmp_path, config, [0.0, 0.15, 0.019])
    rec, tlog = run_one(runner)
    log = tmp_path / "trials.mcap"
    with RunLog(log, {"object": "pan", "mode": "initial", "seed": 0}) as run_log:
        stored = run_log.write_trial(tlog, replace(rec, seed=1))
    (back,) = read_trials(log)
    assert back == stored and back.outcome == "s" and back.trial == 0
    assert back.grasp_in_object.position == pytest.approx([0.0, 0.15, 0.019], abs=0.005)
    n_joints = sum(1 for _ in read_messages(log, ["/graspexp/joints"]))
    assert n_joints == sum(1 for m in tlog.messages if m[0] == "/graspexp/joints") > 50
    rrd = tmp_path / "trial.rrd"
    replay(log, rrd)
    rerun = str(Path(sys.executable).with_name("rerun"))
    verify = subprocess.run([rerun, "rrd", "verify", str(rrd)], capture_output=True, text=True)
    assert verify.returncode == 0, verify.stderr
    printed = subprocess.run([rerun, "rrd", "print", str(rrd)], capture_output=True, text=True)
    paths = set(re.findall(r" - (/[^ ]+) - ", printed.stdout))
    assert {"/world/robot/link6", "/world/object/true/mesh", "/world/grasp", "/ft/force/z"} <= paths


def test_best_achievable_skips_unreachable_modes(tmp_path, config):
    # The heavier particle grasps the handle from under the floor; the lighter one from above.
    from_below = quat_mul(ACROSS_HANDLE, axis_angle_to_quat([1, 0, 0], np.pi))
    runner = staged(
        tmp_path, config, [[0.0, 0.15, 0.019], [0.0, 0.15, 0.019]],
        np.stack([from_below, ACROSS_HANDLE]), mode="best_achievable", weights=[10.0, 1.0],
    )  # fmt: skip
    rec, _ = run_one(runner)
    assert (rec.outcome, rec.reason) == ("s", "success")
    assert rec.candidate_rank > 0  # the likelier grasps from below were passed over
    top_down = rec.grasp_in_world
    assert top_down.apply(np.array([0.0, 0.0, 1.0]))[2] < top_down.position[2]  # +z points down


def test_the_discriminative_row_executes_the_sample_p_s_x_prefers(tmp_path, config):
    # Two particles as likely as each other: the handle grasp and one into the floor. p(s | x)
    # learned from trials that succeeded at one and failed at the other executes the first,
    # whichever it is (10 candidates hold both particles but for 1 seed in 512; the seed is
    # fixed).
    handle, floor = np.array([0.0, 0.15, 0.019]), np.array([0.0, 0.15, -0.04])
    for liked, other, outcome in ((handle, floor, ("s", "success")),
                                  (floor, handle, ("e_p", "planner_collision_floor"))):  # fmt: skip
        tried = [(liked, "s")] * 3 + [(other, "e_r")] * 3
        trials = [TrialRecord(outcome=o, reason="r", worker_trial=k,
                              grasp_in_object=Pose(x, ACROSS_HANDLE))
                  for k, (x, o) in enumerate(tried)]  # fmt: skip
        path = SuccessModel.from_records(trials).save(tmp_path / "model.npz")
        runner = staged(tmp_path, config, np.stack([handle, floor]),
                        np.stack([ACROSS_HANDLE, ACROSS_HANDLE]), mode="discriminative",
                        success_model=path)  # fmt: skip
        rec, _ = run_one(runner)
        assert (rec.outcome, rec.reason) == outcome
        assert np.linalg.norm(rec.grasp_in_object.position - liked) < 0.005
        runner.shutdown()


def test_estimate_pose_from_the_cameras_logs_the_stereo_pair(tmp_path, config):
    log = config.experiment.log.model_copy(update={"images": True})
    cfg = config.model_copy(
        update={"experiment": config.experiment.model_copy(update={"log": log})}
    )
    runner = staged(tmp_path, cfg, [0.0, 0.15, 0.019])
    true = runner.estimate
    runner.estimate, runner.start = None, "estimate_pose"
    rec, tlog = run_one(runner)
    assert rec.path[:2] == ("estimate_pose", "sample_grasp")
    est = rec.object_to_world_estimated
    # The paper profile's calibration error alone puts an estimate ~5 mm off (graspexp
    # perceive pan --drops 30: median 5.1 mm on seed 0, the run's seed here).
    assert np.linalg.norm(est.position - true.position) < 0.008
    images = [m for m in tlog.messages if m[0].startswith("/camera/")]
    assert {m[0] for m in images} == {"/camera/stereo_left/image", "/camera/stereo_right/image"}
    assert rec.timing.perception_s > 0


def test_an_unchanged_scene_keeps_its_estimate_and_a_moved_object_is_estimated_anew(
    tmp_path, config
):
    from graspexp.trial import TrialContext

    runner = staged(tmp_path, config, [0.0, 0.15, 0.019])
    true = runner.estimate

    def estimate():
        ctx = TrialContext(TrialLog(0), np.random.default_rng(0), float(runner.scene.data.time))
        assert runner.estimate_pose(ctx) == "ok"
        return runner.estimate, ctx.perception or {}

    first, ev = estimate()
    assert not ev.get("unchanged_scene")
    # The paper profile's calibration errors put the estimate ~5 mm off (docs/calibration.md),
    # the same offset for every estimate of the run: the tracked one is checked against it.
    bias = first.position - true.position
    assert np.linalg.norm(bias) < 0.01
    # The arm moves away and back: the same images, the same estimate, no pose estimation.
    runner.robot.move_joints(np.asarray(runner.platform.arm.home))
    again, ev = estimate()
    assert ev.get("unchanged_scene") and again == first
    # The object moved by 2 mm: the pair differs, so the pose is estimated anew, by refining
    # the standing estimate (tracked).
    moved = Pose(true.position + np.array([0.002, 0.0, 0.0]), true.quaternion)
    runner.scene.set_object_pose(moved)
    third, ev = estimate()
    assert not ev.get("unchanged_scene") and ev.get("tracked")
    assert np.linalg.norm(third.position - bias - moved.position) < 0.0015
    assert np.linalg.norm(third.position - first.position) > 0.0005  # a new estimate


def test_an_object_still_in_the_fingers_is_let_go_and_seen_at_rest(tmp_path, config):
    """After a lift, whatever the fingers hold is let go before the park (it does not ride
    along to the park pose), and the stereo pair is taken once the object is still: the
    record's true pose is the one the pair shows, and the estimate matches it (the exact rig:
    on the paper profile the calibration errors alone put it ~5 mm off, docs/calibration.md)."""
    from graspexp.trial import TrialContext

    ideal = config.model_copy(update={
        "platform": config.platform.model_copy(update={"profile": "ideal"})})  # fmt: skip
    runner = staged(tmp_path, ideal, [0.0, 0.15, 0.019])
    rec, _ = run_one(runner)
    assert rec.outcome == "s"
    # Stage a grasp that holds: the same handle grasp, lifted, then a new estimate.
    runner.estimate = runner.scene.object_pose()
    runner.start = "sample_grasp"
    ctx = TrialContext(TrialLog(0), np.random.default_rng(0), float(runner.scene.data.time))
    for state in ("sample_grasp", "plan", "approach", "close", "lift"):
        assert runner.handlers[state](ctx) == "ok", state
    assert runner.scene.object_pose().position[2] > 0.1  # in the air, in the fingers
    assert runner.estimate_pose(ctx) == "ok"
    d, dof = runner.scene.data, runner.scene.ids.object_dof
    now = runner.scene.object_pose()
    assert runner.scene.finger_gap() > runner.platform.gripper.max_opening - 0.002
    assert now.position[2] < 0.05  # on the floor, not at the park pose
    assert np.linalg.norm(d.qvel[dof : dof + 3]) < 0.02  # at rest when the pair was taken
    assert np.allclose(ctx.object_true.position, now.position)
    # The estimate is of the object where it came to rest (its xy: this resting pose is one
    # where the pan's face-up and face-down hypotheses are hard to tell apart).
    assert np.linalg.norm(runner.estimate.position[:2] - now.position[:2]) < 0.005


def test_unchanged_counts_pixels_over_the_level_in_any_channel():
    """The rule of UNCHANGED_LEVELS / UNCHANGED_PIXELS, at its boundaries, and against a
    direct per-pixel count on random changes."""
    from graspexp.trial import UNCHANGED_LEVELS, UNCHANGED_PIXELS, _unchanged

    rng = np.random.default_rng(0)
    base = rng.integers(30, 200, (48, 64, 3), dtype=np.uint8)

    def changed(pixels, channels, by):
        img = base.copy()
        rows, cols = np.divmod(rng.choice(48 * 64, pixels, replace=False), 64)
        img[rows, cols, :channels] += np.uint8(by)
        return img

    over = UNCHANGED_LEVELS + 1
    assert _unchanged(base, changed(200, 3, UNCHANGED_LEVELS))  # at the level: not a change
    assert _unchanged(base, changed(UNCHANGED_PIXELS, 3, over))
    assert not _unchanged(base, changed(UNCHANGED_PIXELS + 1, 1, over))
    assert not _unchanged(base, changed(UNCHANGED_PIXELS + 1, 3, over))
    for _ in range(200):
        img = changed(int(rng.integers(0, 12)), int(rng.integers(1, 4)), int(rng.integers(1, 20)))
        diff = np.abs(img.astype(int) - base.astype(int)).max(axis=2)
        assert _unchanged(base, img) == (np.count_nonzero(diff > UNCHANGED_LEVELS)
                                         <= UNCHANGED_PIXELS)  # fmt: skip


def test_the_supervisor_moves_an_object_that_offers_no_executable_grasp(
    tmp_path, config, monkeypatch
):
    """Trials in a row rejected by the planner (or out of reach) leave the object where it is;
    after MAX_IDLE_STREAK of them the supervisor moves it, and says so in the record."""
    from graspexp import supervisor as supervisor_module

    monkeypatch.setattr(supervisor_module, "MAX_IDLE_STREAK", 3)
    runner = staged(tmp_path, config, [0.0, 0.15, -0.04])  # into the floor: always E_p
    recs = [run_one(runner, seed)[0] for seed in range(3)]
    assert [r.reason for r in recs] == ["planner_collision_floor"] * 3
    assert recs[0].supervisor_moves_object is None and recs[1].supervisor_moves_object is None
    assert recs[2].supervisor_moves_object == "no executable grasp"
    assert runner.relocate and runner.supervisor.idle_streak == 0


def test_a_collision_the_ft_sensor_misses_is_seen_by_the_supervisor(tmp_path, config):
    """The estimate 3 cm off across the handle and 2 cm low: the left finger comes down on the
    handle's side and tips the pan. With an F/T sensor blind to it (thresholds out of reach)
    the approach ends, and the supervisor sees the pan visibly turned: the trial ends
    supervisor_collision (E_r) after the approach, naming the finger plate that touched it."""
    blind = with_platform(config, ft={"force_threshold_n": 1e6, "torque_threshold_nm": 1e6})
    runner = staged(tmp_path, blind, [0.0, 0.15, 0.019])
    true = runner.estimate
    runner.estimate = Pose(true.position - np.array([0.03, 0.0, 0.02]), true.quaternion)
    rec, _ = run_one(runner)
    assert (rec.outcome, rec.reason) == ("e_r", "supervisor_collision")
    assert rec.path[-2] == "approach" and rec.ft_collision is None
    assert rec.supervisor["moved"] and rec.supervisor["turn_rad"] > SUPERVISOR_TURN_RAD
    contacts = rec.supervisor["contacts"]
    assert any(c.startswith("finger_left_plate/object_") for c in contacts), contacts
    assert runner.start == "estimate_pose"


def test_a_finger_resting_on_the_handle_is_not_a_notified_collision(tmp_path, config):
    """The estimate 3.5 cm off across the handle: the left finger comes down on the handle
    without moving the pan. A person watching sees nothing, so the supervisor notifies
    nothing; the trial goes on to close, where the F/T sensor judges it."""
    blind = with_platform(config, ft={"force_threshold_n": 1e6, "torque_threshold_nm": 1e6})
    runner = staged(tmp_path, blind, [0.0, 0.15, 0.019])
    true = runner.estimate
    runner.estimate = Pose(true.position - np.array([0.035, 0.0, 0.0]), true.quaternion)
    rec, _ = run_one(runner)
    assert "close" in rec.path and rec.reason != "supervisor_collision"
    assert rec.supervisor is None


def test_an_object_dropped_out_of_the_area_is_moved_by_the_supervisor(
    tmp_path, config, monkeypatch
):
    """A successful trial whose drop leaves the object outside the drop area (here: an area
    shrunk to x in [0.30, 0.36] m after staging; the drop pose is at x = 0.45 m): the
    supervisor moves it before the next trial, which starts with a random drop in the area
    and a new estimate."""
    runner = staged(tmp_path, config, [0.0, 0.15, 0.019])
    sup = runner.supervisor
    area = sup.platform.drop_area.model_copy(update={"x": (0.30, 0.36)})
    sup.platform = sup.platform.model_copy(update={"drop_area": area})
    rec, _ = run_one(runner)
    assert (rec.outcome, rec.reason) == ("s", "success") and "drop" in rec.path
    assert "outside" in sup.check_placement(np.random.default_rng(0))
    assert runner.relocate
    drops = []
    drop = sup.drop_object_randomly

    def spy(rng):
        drops.append(drop(rng))
        return drops[-1]

    monkeypatch.setattr(sup, "drop_object_randomly", spy)
    rec, _ = run_one(runner, seed=2)
    assert len(drops) == 1 and drops[0].ok
    centre = drops[0].object_pose.apply(runner.obj.mesh.centroid)
    assert 0.30 <= centre[0] <= 0.36
    assert rec.path[0] == "estimate_pose"


def test_an_object_dropped_in_the_area_stays_where_it_lands(tmp_path, config):
    """The same trial with the area as configured: nothing to move."""
    runner = staged(tmp_path, config, [0.0, 0.15, 0.019])
    rec, _ = run_one(runner)
    assert rec.outcome == "s" and "drop" in rec.path
    assert runner.supervisor.check_placement(np.random.default_rng(0)) == ()
    assert not runner.relocate


def test_the_supervisor_moves_an_object_out_of_reach_after_a_streak_of_no_ik(
    tmp_path, config, monkeypatch
):
    """Grasps the arm cannot reach (1.5 m beyond the object): trials in a row end no_ik and
    leave the object where it is; after MAX_NO_IK_STREAK of them the supervisor moves it (out
    of reach), says so in the record, and the streak starts over."""
    from graspexp import supervisor as supervisor_module

    monkeypatch.setattr(supervisor_module, "MAX_NO_IK_STREAK", 3)
    runner = staged(tmp_path, config, [1.5, 0.0, 0.019])
    recs = []
    for seed in range(3):
        recs.append(run_one(runner, seed)[0])
        assert runner.relocate == (seed == 2)
    assert [r.reason for r in recs] == ["no_ik"] * 3
    assert recs[0].supervisor_moves_object is None and recs[1].supervisor_moves_object is None
    assert recs[2].supervisor_moves_object == "out of reach"
    assert runner.relocate and runner.supervisor.no_ik_streak == 0


def _weak_grip(runner, newtons: float):
    """The gripper's force limit set to `newtons` (restored by the caller)."""
    act = runner.scene.ids.gripper_act
    saved = runner.scene.model.actuator_forcerange[act].copy()
    runner.scene.model.actuator_forcerange[act] = [-newtons, newtons]
    return saved


@pytest.mark.parametrize(
    ("grasp", "shift", "grip_n", "reason"),
    [
        ([0.0, 0.15, 0.019], None, None, "success"),
        ([0.0, 0.30, 0.03], None, None, "void_grasp"),
        ([0.0, 0.15, 0.019], [0.0, 0.0, 0.03], None, "ft_collision"),
        ([0.0, 0.218, 0.019], None, 0.25, "slipped"),
    ],
)
def test_staged_labels_agree_with_the_truth_the_record_holds(
    tmp_path, config, grasp, shift, grip_n, reason
):
    """Trials whose truth is known by construction (a firm handle grasp, thin air, fingers
    driven into the handle by a low estimate, a 0.25 N grip on the handle's tip that lets the
    pan slip out): each gets its label, its record holds the supervisor's truth, and the
    label audit finds no disagreement."""
    from graspexp.audit import LIFTED_RISE_M, PADS, disagrees, held

    runner = staged(tmp_path, config, grasp)
    if shift is not None:
        true = runner.estimate
        runner.estimate = Pose(true.position - np.asarray(shift), true.quaternion)
    saved = None if grip_n is None else _weak_grip(runner, grip_n)
    try:
        rec, _ = run_one(runner)
    finally:
        if saved is not None:
            runner.scene.model.actuator_forcerange[runner.scene.ids.gripper_act] = saved
    assert rec.reason == reason
    assert disagrees(rec) is False
    if reason in ("success", "slipped"):
        lift = rec.truth["lift"]
        assert held(lift) is (reason == "success")
        assert (lift["rise_m"] > LIFTED_RISE_M) is (reason == "success")
    if reason == "void_grasp":
        assert rec.truth["close"]["pads"] == [] and rec.closing["peak_force_n"] < 1.0
        assert rec.truth["close"]["between_pads"] is False
    if reason == "success":
        assert rec.truth["close"]["between_pads"] and rec.truth["lift"]["between_pads"]
    if reason == "success":
        assert sorted(rec.truth["lift"]["pads"]) == list(PADS)
        assert rec.closing["peak_force_n"] < config.platform.ft.closing_force_threshold_n


def test_the_lift_check_holds_an_object_whose_gap_changes_during_the_lift(tmp_path, config):
    """The paper's check asks whether the fingers can close further after the lift, not how
    much the gap changed on the way up: a handle grasp whose gap closes by 2.4 mm at the top
    of the lift (both pads made 1.2 mm thinner there, as an object turning in the fingers
    presents a thinner part) is held; the fingers stop on the handle again before the check."""
    runner = staged(tmp_path, config, [0.0, 0.15, 0.019])
    m, pads = runner.scene.model, runner.scene.ids.pad_geoms
    original = runner.robot.move_line
    thinned = []

    def lift_then_thin(target, speed, *, monitor, name):
        res = original(target, speed, monitor=monitor, name=name)
        if name == "lift":
            m.geom_size[pads, 1] -= 0.0012
            thinned.append(runner.scene.finger_gap())
        return res

    runner.robot.move_line = lift_then_thin
    try:
        rec, _ = run_one(runner)
    finally:
        if thinned:
            m.geom_size[pads, 1] += 0.0012
    assert thinned and rec.reason == "success", rec.reason
    assert rec.truth["lift"]["rise_m"] > 0.1


def test_the_planner_sees_boxes_fitted_to_the_edges_unless_the_platform_is_ideal(tmp_path, config):
    paper = staged(tmp_path, config, [0.0, 0.15, 0.019])
    names = [paper.planner.model.geom(g).name for g in range(paper.planner.model.ngeom)]
    boxes = [n for n in names if n.startswith("object_box_")]
    assert boxes and not any(n.startswith("object_hull_") for n in names)
    pc = config.experiment.planner
    edges = paper.perception.visual_model().positions
    assert len(boxes) == len(fit_boxes(edges, pc.box_cell_mm / 1e3, pc.box_margin_mm / 1e3))
    ideal = config.model_copy(update={
        "platform": config.platform.model_copy(update={"profile": "ideal"})})  # fmt: skip
    exact = staged(tmp_path, ideal, [0.0, 0.15, 0.019])
    names = [exact.planner.model.geom(g).name for g in range(exact.planner.model.ngeom)]
    assert not any(n.startswith("object_box_") for n in names)
    assert sum(n.startswith("object_hull_") for n in names) == len(exact.obj.hulls)
