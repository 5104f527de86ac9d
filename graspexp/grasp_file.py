"""Grasp files: lists of object-relative grasps (a demonstration, a teacher's) and their density.

A grasp is the pose of the gripper's TCP frame in the object frame (DESIGN.md: +z approach,
+y closing line): a position in metres and a unit quaternion (w, x, y, z). Two formats, by the
file's suffix:

- CSV (`.csv`): a header row naming the columns `x,y,z,qw,qx,qy,qz` (metres; quaternion w, x,
  y, z), in any order, and optionally `weight` (>= 0, a teacher's confidence; default 1); then
  one grasp per row. Blank lines and lines starting with `#` are skipped; other columns are
  refused, so a typo (`q_w`) is not silently dropped.
- NumPy (`.npz`): the arrays `positions` (n, 3), `quaternions` (n, 4) and optionally
  `weights` (n,). A density file written by `GraspDensity.save` is such a file too.

Quaternions need not be unit (they are normalized) but must not be zero. Any problem raises
GraspFileError naming the file (and the line, for a CSV), which the CLI prints as one line.
"""

from __future__ import annotations

import csv
import io
import os
import tempfile
from pathlib import Path
from typing import NamedTuple

import numpy as np

from graspexp.density import GraspDensity
from graspexp.errors import DensityError, GraspFileError
from graspexp.symmetries import symmetric_images

__all__ = [
    "COLUMNS",
    "Grasps",
    "density_from_grasps",
    "grasp_file_kind",
    "read_grasps",
    "write_grasps",
]

COLUMNS = ("x", "y", "z", "qw", "qx", "qy", "qz")
WEIGHT = "weight"
SUFFIXES = (".csv", ".npz")


class Grasps(NamedTuple):
    """Grasps in the object frame: positions (n, 3) metres, quaternions (n, 4) unit (w, x, y,
    z), weights (n,) >= 0 or None (uniform)."""

    positions: np.ndarray
    quaternions: np.ndarray
    weights: np.ndarray | None


def grasp_file_kind(path: Path) -> str:
    """'.csv' or '.npz', by the suffix of `path`; GraspFileError for another."""
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise GraspFileError(f"{path}: a grasp file ends in .csv or .npz, not {path.suffix!r}")
    return suffix


def _checked(path: Path, p: np.ndarray, q: np.ndarray, w: np.ndarray | None, where) -> Grasps:
    """Shapes, finiteness, non-zero quaternions (normalized here), weights >= 0 not all 0.
    `where(i)`: how to name grasp i (a CSV line, an npz row)."""
    if p.ndim != 2 or p.shape[1] != 3:
        raise GraspFileError(f"{path}: positions must have shape (n, 3), got {p.shape}")
    if q.ndim != 2 or q.shape[1] != 4:
        raise GraspFileError(f"{path}: quaternions must have shape (n, 4), got {q.shape}")
    if len(p) != len(q):
        raise GraspFileError(f"{path}: {len(p)} positions but {len(q)} quaternions")
    if len(p) == 0:
        raise GraspFileError(f"{path}: no grasps")
    if w is not None and w.shape != (len(p),):
        raise GraspFileError(f"{path}: weights must have shape ({len(p)},), got {w.shape}")
    for name, arr in (("position", p), ("quaternion", q), ("weight", w)):
        if arr is not None and not np.all(np.isfinite(arr)):
            i = int(np.argwhere(~np.isfinite(arr.reshape(len(p), -1)))[0][0])
            raise GraspFileError(f"{path}: {where(i)}: the {name} is not finite")
    norm = np.linalg.norm(q, axis=1)
    if np.any(norm < 1e-9):
        raise GraspFileError(f"{path}: {where(int(np.argmax(norm < 1e-9)))}: zero quaternion")
    if w is not None:
        if np.any(w < 0.0):
            raise GraspFileError(f"{path}: {where(int(np.argmax(w < 0.0)))}: negative weight")
        if not w.sum() > 0.0:
            raise GraspFileError(f"{path}: every weight is 0")
    return Grasps(p, q / norm[:, None], w)


def _read_csv(path: Path, text: str) -> Grasps:
    rows = [
        (i, line)
        for i, line in enumerate(text.splitlines(), start=1)
        if line.strip() and not line.lstrip().startswith("#")
    ]
    if not rows:
        raise GraspFileError(f"{path}: empty grasp file (expected a header {','.join(COLUMNS)})")
    header_line, header = rows[0]
    names = [c.strip().lower() for c in next(csv.reader([header]))]
    unknown = [c for c in names if c not in (*COLUMNS, WEIGHT)]
    missing = [c for c in COLUMNS if c not in names]
    if unknown or missing or len(set(names)) != len(names):
        problem = (
            f"unknown column {unknown[0]!r}"
            if unknown
            else f"no column {missing[0]!r}"
            if missing
            else "a column named twice"
        )
        raise GraspFileError(
            f"{path}: line {header_line}: {problem}; the header must name "
            f"{','.join(COLUMNS)} (and optionally {WEIGHT})"
        )
    lines = [i for i, _ in rows[1:]]
    values = np.empty((len(lines), len(names)))
    for k, (i, line) in enumerate(rows[1:]):
        cells = next(csv.reader([line]))
        if len(cells) != len(names):
            raise GraspFileError(
                f"{path}: line {i}: {len(cells)} values, expected {len(names)} ({','.join(names)})"
            )
        try:
            values[k] = [float(c) for c in cells]
        except ValueError:
            raise GraspFileError(f"{path}: line {i}: not a number in {line.strip()!r}") from None
    col = {c: values[:, names.index(c)] for c in names}
    p = np.stack([col["x"], col["y"], col["z"]], axis=1)
    q = np.stack([col["qw"], col["qx"], col["qy"], col["qz"]], axis=1)
    w = col.get(WEIGHT)
    return _checked(path, p, q, w, lambda j: f"line {lines[j]}")


def _read_npz(path: Path) -> Grasps:
    try:
        data = np.load(path, allow_pickle=False)
    except Exception as exc:  # any unreadable content is the file's fault
        raise GraspFileError(f"{path}: damaged or not an .npz file ({exc})") from exc
    if not isinstance(data, np.lib.npyio.NpzFile):
        raise GraspFileError(f"{path}: a bare array, expected positions and quaternions")
    try:
        with data:
            missing = [k for k in ("positions", "quaternions") if k not in data.files]
            if missing:
                raise GraspFileError(f"{path}: no array {missing[0]!r} (has {data.files})")
            arrays = [
                np.asarray(data[k], dtype=float) if k in data.files else None
                for k in ("positions", "quaternions", "weights")
            ]
    except GraspFileError:
        raise
    except Exception as exc:  # truncated members, non-numeric dtypes
        raise GraspFileError(f"{path}: damaged grasp file ({exc})") from exc
    return _checked(path, *arrays, lambda j: f"grasp {j}")


def read_grasps(path) -> Grasps:
    """The grasps of a CSV or npz grasp file (module docstring); GraspFileError if unusable."""
    path = Path(path)
    suffix = grasp_file_kind(path)
    if not path.is_file():
        raise GraspFileError(f"{path}: no such grasp file")
    if suffix == ".npz":
        return _read_npz(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise GraspFileError(f"{path}: cannot read a CSV grasp file ({exc})") from exc
    return _read_csv(path, text)


def write_grasps(path, positions, quaternions, weights=None) -> Path:
    """Write grasps (positions (n, 3) m, quaternions (n, 4) w, x, y, z, optional weights (n,))
    to `path` (.csv or .npz, by its suffix), atomically; the path."""
    path = Path(path)
    suffix = grasp_file_kind(path)
    p = np.asarray(positions, float)
    q = np.asarray(quaternions, float)
    w = None if weights is None else np.asarray(weights, float)
    _checked(path, p, q, w, lambda j: f"grasp {j}")
    if suffix == ".npz":
        buf = io.BytesIO()
        arrays = {"positions": p, "quaternions": q} | ({} if w is None else {"weights": w})
        np.savez(buf, **arrays)
        data = buf.getvalue()
    else:
        names = [*COLUMNS, *([WEIGHT] if w is not None else [])]
        table = np.hstack([p, q, *([w[:, None]] if w is not None else [])])
        lines = [",".join(names)] + [",".join(f"{v:.9g}" for v in row) for row in table]
        data = ("\n".join(lines) + "\n").encode()
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    except OSError as exc:
        raise GraspFileError(f"cannot write grasp file {path}: {exc.strerror}") from exc
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def density_from_grasps(
    grasps: Grasps,
    symmetries,
    *,
    position_bandwidth: float,
    orientation_bandwidth: float,
) -> GraspDensity:
    """The kernel density (eqs. 1-3) with one particle per grasp and per image of it under the
    object's symmetries (unit quaternions (4,), identity first; symmetries.symmetric_images:
    a pose estimate holds only up to them), weighted by the file's weights (default uniform).
    Bandwidths: metres and radians (the paper's: experiment.yaml's `density` section)."""
    p, q = symmetric_images(grasps.positions, grasps.quaternions, symmetries)
    w = None if grasps.weights is None else np.tile(grasps.weights, len(symmetries))
    try:
        return GraspDensity(
            p,
            q,
            w,
            position_bandwidth=position_bandwidth,
            orientation_bandwidth=orientation_bandwidth,
        )
    except DensityError as exc:  # pragma: no cover - _checked refused what GraspDensity would
        raise GraspFileError(str(exc)) from exc
