"""A learning run's initial density given as a file (`learn --initial FILE.npz`), not the
vision one: checked loadable, copied to the object's densities/initial.npz (so it is eq. 15's
h too) and recorded in the run header (`initial_density`: the file given and its sha256), by
which a resumed run is held to the density it started from."""

from __future__ import annotations

import hashlib
import shutil
from dataclasses import replace
from pathlib import Path

from graspexp.density import GraspDensity
from graspexp.errors import GraspexpError
from graspexp.log import read_header

__all__ = ["given_initial"]


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def given_initial(spec, initial: Path | None, initial_path: Path, resume: bool):
    """The learning run's spec (an experiment.RunSpec) with the density it explores from:
    `initial` (a density file given with --initial, checked loadable) copied to
    `initial_path`, or the vision one.

    A resumed run must go on from the density it started from: one started from the vision
    density is refused an --initial, one started from a given density (its header's
    `initial_density`: file and sha256) is refused a different one, and without --initial it
    continues from its copy in `initial_path`, refused if that changed since.
    """
    stored = None  # no log to resume; False: one of a run from the vision density
    if resume and spec.log_path.is_file():
        stored = (read_header(spec.log_path) or {}).get("initial_density", False)
    if initial is None:
        if not stored:
            return spec
        if not initial_path.is_file() or _sha256(initial_path) != stored["sha256"]:
            raise GraspexpError(
                f"{spec.log_path}: cannot resume: the run started from --initial "
                f"{stored['file']}, and {initial_path} is no longer that density; resume with "
                f"--initial {stored['file']}"
            )
        return replace(spec, initial_source=stored)
    initial = Path(initial)
    GraspDensity.load(initial)  # DensityError naming the file when it is not a density
    source = {"file": str(initial), "sha256": _sha256(initial)}
    if stored is False:
        raise GraspexpError(
            f"{spec.log_path}: cannot resume with --initial {initial}: the run started from "
            "the vision initial density; resume it without --initial"
        )
    if stored and stored["sha256"] != source["sha256"]:
        raise GraspexpError(
            f"{spec.log_path}: cannot resume with --initial {initial}: the run started from "
            f"{stored['file']} (sha256 {stored['sha256'][:12]}...), a different density"
        )
    if not initial_path.is_file() or _sha256(initial_path) != source["sha256"]:
        initial_path.parent.mkdir(parents=True, exist_ok=True)
        tmp = initial_path.with_suffix(".npz.tmp")
        shutil.copyfile(initial, tmp)
        tmp.replace(initial_path)
    return replace(spec, initial_source=source)
