"""`graspexp replay`: the batched converter (send_columns per entity) against a per-message
reference loop (one `rr.log` per entity and message, as replay.py did before), both on the same
synthetic log in the same run.

The log mirrors a learn run's message mix (per trial: ~36 motion samples of /tf with 10 robot
links, joints, F/T and gripper; FSM transitions, plan, poses, the trial record). Ratios are what
to compare across machines; absolute times are information only. BENCH_REPLAY_LOG=PATH also
times the whole replay of a real log (e.g. a full learn run's trials.mcap).
"""

from __future__ import annotations

import itertools
import os
import tempfile
import time
import uuid
from pathlib import Path

import numpy as np
import rerun as rr

from graspexp import replay as replay_mod
from graspexp.log import (
    FT_TOPIC,
    GRIPPER_TOPIC,
    JOINTS_TOPIC,
    POSE_TOPIC_PREFIX,
    TF_TOPIC,
    TRIAL_TOPIC,
    LogMessage,
    RunLog,
    TrialLog,
    read_messages,
)
from graspexp.replay_converter import AXIS_LENGTH, FT_FIELDS, Converter
from graspexp.se3 import Pose, axis_angle_to_quat

TRIALS = 150
SAMPLES = 36  # motion samples per trial
REFERENCE_TRIALS = 20  # the reference converts the first ones only (its cost per message is flat)
LINKS = ["base", *(f"link{j}" for j in range(1, 7)), "gripper", "finger_left", "finger_right"]
REFERENCE_MESSAGES = 5000  # of a real log (BENCH_REPLAY_LOG), for the reference's time


def synthetic_log(path: Path, rng: np.random.Generator) -> None:
    with RunLog(path, {"object": "bench_object", "mode": "initial", "seed": 0}) as log:
        for i in range(TRIALS):
            tl = TrialLog(i)
            obj = Pose(np.array([0.45, 0.0, 0.0]), axis_angle_to_quat(np.array([0, 0, 1.0]), i))
            est = Pose(obj.position + rng.normal(0, 0.003, 3), obj.quaternion)
            grasp = Pose(np.array([0.45, 0.0, 0.1]), np.array([0.0, 1.0, 0.0, 0.0]))
            tl.state(0.0, "estimate_pose", "ok", "sample_grasp")
            tl.pose(0.0, "object_true", obj)
            tl.pose(0.0, "object_estimated", est)
            tl.pose(0.0, "grasp", grasp)
            tl.state(0.0, "sample_grasp", "ok", "plan")
            tl.plan(0.01, "ok", planning_s=0.02)
            for k in range(SAMPLES):
                t = 0.02 + 0.04 * k
                positions = rng.normal(0, 0.3, (len(LINKS), 3))
                quats = rng.normal(0, 1, (len(LINKS), 4))
                quats /= np.linalg.norm(quats, axis=1, keepdims=True)
                tl.frames(
                    t, {n: Pose(p, q) for n, p, q in zip(LINKS, positions, quats, strict=True)}
                )
                tl.joints(t, rng.normal(0, 1, 6))
                force, torque = rng.normal(0, 5, 3), rng.normal(0, 0.1, 3)
                tl.ft(t, force, torque, residual_force=0.01 * force, residual_torque=0.01 * torque)
                tl.gripper(t, 0.08 - 0.001 * k)
            tl.state(1.5, "lift", "ok", "drop")
            log.write_trial(
                tl,
                {
                    "trial": i, "seed": i, "mode": "initial", "outcome": "s", "reason": "success",
                    "grasp_in_object": obj.inverse() @ grasp, "grasp_in_world": grasp,
                    "object_to_world_true": obj, "object_to_world_estimated": est,
                    "density_value": 0.5, "wall_s": 0.1,
                },
            )  # fmt: skip


def reference(messages: list[LogMessage], rec: rr.RecordingStream) -> None:
    """The per-message path: set the three times, then one rr.log per entity of the message."""
    for msg in messages:
        d = msg.data
        rec.set_time("sim_time", duration=msg.log_time / 1e9)
        rec.set_time("wall_time", timestamp=msg.publish_time / 1e9)
        rec.set_time("trial", sequence=d.get("trial", 0))
        if msg.topic == TF_TOPIC:
            links = []
            for tf in d["transforms"]:
                p, q = tf["translation"], tf["rotation"]
                entity = "world/robot/" + tf["child_frame_id"]
                xyz = [p["x"], p["y"], p["z"]]
                rec.log(
                    entity,
                    rr.Transform3D(
                        translation=xyz,
                        quaternion=rr.Quaternion(xyzw=[q["x"], q["y"], q["z"], q["w"]]),
                    ),
                )
                rec.log(entity, rr.TransformAxes3D(AXIS_LENGTH))
                links.append(xyz)
            rec.log("world/robot/skeleton", rr.LineStrips3D([np.array(links)]))
        elif msg.topic == JOINTS_TOPIC:
            for j, v in enumerate(d["positions"]):
                rec.log(f"joints/joint{j + 1}", rr.Scalars(v))
        elif msg.topic == FT_TOPIC:
            for name in FT_FIELDS:
                for axis, v in zip("xyz", d.get(name) or [], strict=False):
                    rec.log(f"ft/{name}/{axis}", rr.Scalars(v))
        elif msg.topic == GRIPPER_TOPIC:
            rec.log("gripper/gap", rr.Scalars(d["gap"]))
        elif msg.topic.startswith(POSE_TOPIC_PREFIX):
            p, q = d["pose"]["position"], d["pose"]["orientation"]
            rec.log(
                "world/pose/" + msg.topic[len(POSE_TOPIC_PREFIX) :],
                rr.Transform3D(
                    translation=[p["x"], p["y"], p["z"]],
                    quaternion=rr.Quaternion(xyzw=[q["x"], q["y"], q["z"], q["w"]]),
                ),
            )
        else:
            rec.log("text", rr.TextLog(f"{msg.topic}: {d.get('trial')}"))


def batched(messages: list[LogMessage], rec: rr.RecordingStream) -> None:
    conv = Converter(rec, {})
    replay_mod.convert(messages, conv)
    conv.columns.flush()


def timed(convert, messages: list[LogMessage], path: Path) -> float:
    """Seconds to convert `messages` into a recording saved at `path` (sink flushed)."""
    rec = rr.RecordingStream("bench_replay", recording_id=uuid.uuid4())
    rec.save(path)
    t0 = time.perf_counter()
    convert(messages, rec)
    rec.flush()
    seconds = time.perf_counter() - t0
    rec.disconnect()
    return seconds


def compare(messages: list[LogMessage], root: Path, label: str, reference_n: int) -> None:
    """Per-message times of the reference (on the first `reference_n` messages) and of the
    batched converter (on all of them: its fixed cost per entity and chunk is amortised as on a
    real log)."""
    n = len(messages)
    head = messages[:reference_n]
    t_ref = timed(reference, head, root / "reference.rrd") / len(head)
    t_new = timed(batched, messages, root / "batched.rrd") / n
    print(f"   {label}: {n} messages ({sum(m.topic == TRIAL_TOPIC for m in messages)} trials)")
    print(f"   per-message reference {1e6 * t_ref:8.1f} us/message   (first {len(head)})")
    print(f"   batched converter     {1e6 * t_new:8.1f} us/message   (all)")
    print(f"   reference / batched   {t_ref / t_new:8.1f} x          (conversion, in memory)")


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        log = root / "trials.mcap"
        synthetic_log(log, np.random.default_rng(0))
        messages = list(read_messages(log))
        per_trial = len(messages) // TRIALS
        compare(messages, root, "synthetic log", REFERENCE_TRIALS * per_trial)
        t0 = time.perf_counter()
        n = sum(1 for _ in read_messages(log))
        t_read = (time.perf_counter() - t0) / n
        t0 = time.perf_counter()
        summary = replay_mod.replay(log, root / "replay.rrd", mesh=False)
        t_all = (time.perf_counter() - t0) / summary.messages
        print(f"   reading the log       {1e6 * t_read:8.1f} us/message   (both pay it)")
        print(f"   whole replay()        {1e6 * t_all:8.1f} us/message   (scan + read + convert)")
        t_ref_all = t_read + timed(reference, messages[:3000], root / "ref.rrd") / 3000
        print(f"   end to end            {t_ref_all / t_all:8.1f} x          "
              "(read + reference against whole replay())")  # fmt: skip
        real = os.environ.get("BENCH_REPLAY_LOG")
        if real:
            head = list(itertools.islice(read_messages(real), 20 * REFERENCE_MESSAGES))
            compare(head, root, f"{real}, its start", REFERENCE_MESSAGES)
            t0 = time.perf_counter()
            summary = replay_mod.replay(real, root / "real.rrd", mesh=False)
            t_all = time.perf_counter() - t0
            print(f"   whole replay() of it  {t_all:8.1f} s for {summary.messages} messages "
                  f"({1e6 * t_all / summary.messages:.1f} us/message)")  # fmt: skip


if __name__ == "__main__":
    main()
