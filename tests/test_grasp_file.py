"""Grasp files: CSV and npz read back equal, every malformed file is one GraspFileError naming
it, and the density of a file's grasps holds each grasp and its symmetric images."""

import math
import re
import subprocess
import sys

import numpy as np
import pytest

from graspexp import se3
from graspexp.errors import GraspexpError, GraspFileError
from graspexp.grasp_file import density_from_grasps, read_grasps, write_grasps


def _grasps(n=5, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(-0.1, 0.1, (n, 3)), se3.random_quaternions(n, rng), rng.uniform(0.5, 2, n)


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_written_grasps_read_back_equal(tmp_path, suffix):
    p, q, w = _grasps()
    got = read_grasps(write_grasps(tmp_path / f"g{suffix}", p, q, w))
    np.testing.assert_allclose(got.positions, p, atol=1e-9)
    np.testing.assert_allclose(got.quaternions, q, atol=1e-8)
    np.testing.assert_allclose(got.weights, w, rtol=1e-8)
    assert read_grasps(write_grasps(tmp_path / f"u{suffix}", p, q)).weights is None


def test_csv_columns_in_any_order_with_comments_and_unnormalized_quaternions(tmp_path):
    path = tmp_path / "demo.csv"
    path.write_text(
        "# a demonstration\nqw, qx, qy, qz, x, y, z, weight\n\n2,0,0,0, 0.1,0.2,0.3, 3\n"
    )
    g = read_grasps(path)
    np.testing.assert_allclose(g.positions, [[0.1, 0.2, 0.3]])
    np.testing.assert_allclose(g.quaternions, [[1, 0, 0, 0]])
    np.testing.assert_allclose(g.weights, [3])


BAD_CSV = {
    "x,y,z,qw,qx,qy\n0,0,0,1,0,0\n": "no column 'qz'",
    "x,y,z,qw,qx,qy,qz,q_w\n": "unknown column 'q_w'",
    "x,y,z,qw,qx,qy,qz\n0,0,0,1,0,0\n": "line 2: 6 values, expected 7",
    "x,y,z,qw,qx,qy,qz\n0,0,zero,1,0,0,0\n": "line 2: not a number",
    "x,y,z,qw,qx,qy,qz\n0,0,0,1,0,0,0\n0,0,0,0,0,0,0\n": "line 3: zero quaternion",
    "x,y,z,qw,qx,qy,qz\n0,0,nan,1,0,0,0\n": "line 2: the position is not finite",
    "x,y,z,qw,qx,qy,qz,weight\n0,0,0,1,0,0,0,-1\n": "line 2: negative weight",
    "x,y,z,qw,qx,qy,qz\n": "no grasps",
    "# nothing\n": "empty grasp file",
}


@pytest.mark.parametrize("text", BAD_CSV)
def test_bad_csv_files_are_one_line_errors_naming_file_and_problem(tmp_path, text):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(GraspFileError) as exc:
        read_grasps(path)
    msg = str(exc.value)
    assert msg.startswith(str(path)) and BAD_CSV[text] in msg and "\n" not in msg, msg


def test_bad_npz_and_paths(tmp_path):
    np.savez(tmp_path / "noq.npz", positions=np.zeros((2, 3)))
    np.savez(tmp_path / "shape.npz", positions=np.zeros((2, 3)), quaternions=np.ones((2, 3)))
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    cases = {
        "noq.npz": "no array 'quaternions'",
        "shape.npz": "shape (n, 4)",
        "junk.npz": "damaged",
        "missing.csv": "no such grasp file",
        "grasps.txt": "ends in .csv or .npz",
    }
    for name, needle in cases.items():
        with pytest.raises(GraspFileError, match=re.escape(needle)):
            read_grasps(tmp_path / name)
    assert issubclass(GraspFileError, GraspexpError)


def test_density_of_grasps_holds_each_grasp_and_its_symmetric_images():
    p, q, w = _grasps(3)
    from graspexp.grasp_file import Grasps

    half_turn = np.array([0.0, 0.0, 0.0, 1.0])  # pi about z
    d = density_from_grasps(
        Grasps(p, q, w), (np.array([1.0, 0, 0, 0]), half_turn),
        position_bandwidth=0.01, orientation_bandwidth=math.radians(5),
    )  # fmt: skip
    assert len(d) == 6 and d.position_bandwidth == 0.01
    np.testing.assert_allclose(d.weights, np.tile(w, 2) / (2 * w.sum()))
    img_p, img_q = se3.quat_rotate(half_turn, p), se3.quat_mul(half_turn, q)  # S^-1 = S
    far = d.evaluate(p + 0.05, q)
    assert np.all(d.evaluate(img_p, img_q) > 1e6 * far)
    assert np.all(d.evaluate(p, q) > 1e6 * far)


def test_cli_from_grasps_bad_file_is_one_line_exit_2(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("x,y,z\n0,0,0\n")
    r = subprocess.run(
        [sys.executable, "-m", "graspexp.cli", "density", "from-grasps", str(bad),
         "--object", "knife", "--out", str(tmp_path / "d.npz")],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 2 and "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {bad}: line 1: no column 'qw'")
    assert not (tmp_path / "d.npz").exists()
