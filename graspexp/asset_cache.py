"""Cache files of derived object assets: npz files written atomically.

The generated meshes (`graspexp.meshes`) and the convex hulls (`graspexp.hulls`) are cached as
assets/objects/<kind>/<name>-<key>.npz, the key a hash of everything the content depends on.
A write goes to a temporary file in the same folder and is renamed into place, so a reader
never sees half a file; a cache that cannot be written (read-only install) only costs a warning.
"""

from __future__ import annotations

import os
import tempfile
import warnings
from pathlib import Path

import numpy as np

__all__ = ["atomic_savez"]


def atomic_savez(path: Path, **arrays: np.ndarray) -> None:
    """np.savez_compressed to `path` via a temporary file and a rename; a warning on OSError."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".npz")
        try:
            with os.fdopen(fd, "wb") as f:
                np.savez_compressed(f, **arrays)
            os.chmod(tmp, 0o644)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    except OSError as exc:
        warnings.warn(f"{path}: cannot write cache ({exc}); continuing without", stacklevel=3)
