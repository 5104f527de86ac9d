"""Replay: a synthetic log converted to .rrd that `rerun rrd verify` accepts; bad inputs."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from graspexp import replay as replay_mod
from graspexp.errors import LogError
from graspexp.log import RunLog, TrialLog, scan
from graspexp.se3 import Pose, axis_angle_to_quat

RERUN = Path(sys.executable).with_name("rerun")
HEADER = {"object": "no_such_object", "mode": "empirical", "seed": 1}


def rerun_cli() -> str:
    exe = str(RERUN) if RERUN.exists() else shutil.which("rerun")
    if exe is None:
        pytest.skip("rerun CLI not installed")
    return exe


def synthetic_log(path: Path, n: int = 3) -> None:
    """n trials with links, object (true, estimated), grasp, F/T, gap, joints, plan, image."""
    with RunLog(path, HEADER) as log:
        for i in range(n):
            tl = TrialLog(i)
            obj = Pose(np.array([0.45, 0.0, 0.01]), axis_angle_to_quat(np.array([0, 0, 1.0]), i))
            est = Pose(obj.position + np.array([0.004, -0.003, 0.0]), obj.quaternion)
            grasp = Pose(np.array([0.0, 0.0, 0.12]), np.array([0.0, 1.0, 0.0, 0.0]))
            tl.state(0.0, "estimate_pose", "ok", "sample_grasp")
            tl.pose(0.0, "object_true", obj)
            tl.pose(0.0, "object_estimated", est)
            tl.image(0.0, "stereo_left", np.full((8, 10, 3), 40 * i, np.uint8))
            tl.state(0.1, "sample_grasp", "ok", "plan")
            tl.plan(0.2, "ok", planning_s=0.05)
            for k in range(5):
                t = 0.3 + 0.1 * k
                links = {
                    f"link{j}": Pose(
                        np.array([0.05 * j, 0.0, 0.1 * j + k * 0.01]), np.array([1.0, 0, 0, 0])
                    )
                    for j in range(1, 7)
                }
                tl.frames(
                    t, {**links, "object": obj, "object_estimated": est, "grasp": est @ grasp}
                )
                tl.joints(t, np.full(6, 0.1 * k))
                tl.ft(t, [0.1, 0.0, -2.0 - k], [0.0, 0.01, 0.0], residual_force=[0, 0, 0.1 * k])
                tl.gripper(t, 0.08 - 0.015 * k)
            tl.state(0.8, "close", "void" if i == 1 else "ok", "void_grasp" if i == 1 else "lift")
            tl.text(0.8, "done")
            log.write_trial(
                tl,
                {
                    "trial": i,
                    "seed": i,
                    "mode": "empirical",
                    "outcome": "e_r" if i == 1 else "s",
                    "reason": "void_grasp" if i == 1 else "success",
                    "grasp_in_object": grasp,
                    "grasp_in_world": est @ grasp,
                    "object_to_world_true": obj,
                    "object_to_world_estimated": est,
                    "density_value": 0.5,
                    "wall_s": 0.1,
                },
            )


def entity_paths(rrd: Path) -> set[str]:
    out = subprocess.run(
        [rerun_cli(), "rrd", "print", str(rrd)], capture_output=True, text=True, check=True
    ).stdout
    return set(re.findall(r" - (/[^ ]+) - ", out))


def test_replay_writes_a_recording_rerun_verifies(tmp_path):
    log = tmp_path / "trials.mcap"
    synthetic_log(log)
    out = tmp_path / "replay.rrd"
    summary = replay_mod.replay(log, out)
    assert summary.trials == 3 and summary.messages > 3 * 20 and summary.damage is None
    assert out.is_file() and not (tmp_path / "replay.rrd.tmp").exists()
    res = subprocess.run([rerun_cli(), "rrd", "verify", str(out)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    paths = entity_paths(out)
    expected = {
        "/world/robot/link1",
        "/world/robot/link6",
        "/world/robot/skeleton",
        "/world/object/true",
        "/world/object/estimated",
        "/world/grasp",
        "/world/grasp/glyph",
        "/ft/force/z",
        "/ft/residual_force/z",
        "/gripper/gap",
        "/joints/joint3",
        "/fsm",
        "/plan",
        "/trials",
        "/counts/s",
        "/cameras/stereo_left",
        "/log",
    }
    assert expected <= paths, expected - paths
    assert "/world/object/true/mesh" not in paths  # unknown object: axes only
    assert any("no mesh for object 'no_such_object'" in line for line in summary.lines())


def test_replay_draws_the_object_mesh(tmp_path, monkeypatch):
    log = tmp_path / "trials.mcap"
    synthetic_log(log, n=1)
    tetra = SimpleNamespace(
        vertices=np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1]], float),
        faces=np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]),
    )
    seen = []
    monkeypatch.setattr(replay_mod, "_object_mesh", lambda header: seen.append(header) or tetra)
    out = tmp_path / "mesh.rrd"
    replay_mod.replay(log, out)
    assert seen and seen[0]["object"] == "no_such_object"
    paths = entity_paths(out)
    assert {"/world/object/true/mesh", "/world/object/estimated/mesh"} <= paths


def test_replay_of_a_damaged_log_keeps_what_precedes_the_damage(tmp_path):
    log = tmp_path / "trials.mcap"
    synthetic_log(log, n=3)
    data = log.read_bytes()
    cut = tmp_path / "cut.mcap"
    for frac in np.linspace(0.9, 0.1, 17):  # a cut inside the data, after the first trial
        cut.write_bytes(data[: int(len(data) * frac)])
        if 1 <= len(scan(cut).trials) < 3:
            break
    summary = replay_mod.replay(cut, tmp_path / "cut.rrd")
    assert 1 <= summary.trials < 3
    assert summary.damage and any("damaged" in line for line in summary.lines())
    res = subprocess.run([rerun_cli(), "rrd", "verify", str(tmp_path / "cut.rrd")])
    assert res.returncode == 0


def test_bad_inputs_raise_log_error(tmp_path):
    with pytest.raises(LogError, match="not found"):
        replay_mod.replay(tmp_path / "missing.mcap", tmp_path / "x.rrd")
    foreign = tmp_path / "foreign.mcap"
    foreign.write_bytes(b"PK\x03\x04 not an mcap at all")
    with pytest.raises(LogError, match="not an MCAP file"):
        replay_mod.replay(foreign, tmp_path / "x.rrd")
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(LogError, match="no run header"):
        replay_mod.replay(empty, tmp_path / "x.rrd")
    log = tmp_path / "trials.mcap"
    synthetic_log(log, n=1)
    with pytest.raises(LogError, match=r"must end in \.rrd"):
        replay_mod.replay(log, tmp_path / "x.txt")
    assert not (tmp_path / "x.rrd").exists() and not (tmp_path / "x.txt").exists()


def test_cli_replay(tmp_path):
    log = tmp_path / "trials.mcap"
    synthetic_log(log, n=1)
    graspexp = Path(sys.executable).with_name("graspexp")
    res = subprocess.run([str(graspexp), "replay", str(log)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert "replayed" in res.stdout and (tmp_path / "trials.rrd").is_file()
    bad = tmp_path / "bad.mcap"
    bad.write_text("hello")
    res = subprocess.run([str(graspexp), "replay", str(bad)], capture_output=True, text=True)
    assert res.returncode == 2
    assert res.stderr.strip() == f"error: {bad}: not an MCAP file"
