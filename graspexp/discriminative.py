"""A discriminative grasp model from the logged trials (paper §4.5, eq. 16).

The paper learns grasp densities p(x | s) from successes only and leaves open whether a model
of success probabilities p(s | x), learned from the failures too, would do better. Eq. 16,

    p(s | x) p(x) = p(x | s) p(s),

gives p(s | x) from two kernel densities of the same family as the grasp densities: the
trials of the initial row were all drawn from the same density h, so among them

    p(s | x) = n_s d_s(x) / (n_s d_s(x) + n_f d_f(x)),

with d_s, d_f the kernel densities (GraspDensity, the paper's bandwidths) of the successful and
failed grasps (in the object frame of the estimate they were aligned with, with the object's
symmetric images) and n_s, n_f their numbers of kernels: a kernel classifier, with no
importance weights since both classes come from one proposal. Far from every trial the ratio
is 0 / 0; one pseudo-trial at the base rate r = n_s / (n_s + n_f), its kernel counted at its
peak value a, keeps it defined:

    p(s | x) = (n_s d_s(x) + a r) / (n_s d_s(x) + n_f d_f(x) + a),

so a pose that no trial is near gets r, and one beside a single success and no failure
(1 + r) / 2.

Which failures count is a choice §4.5 discusses ("failed grasps are not necessarily related to
object properties, as failures may be caused by obstacles, or by issues related to the robot
body (e.g., reaching constraints)"): `failures` names the classes, E_r only (the default:
grasps the robot executed and that failed) or E_r and E_p (the planner's rejections too).
The report measures both on the empirical row's trials (`validation`), which neither model
saw.

A file (`SuccessModel.save`) holds both kernel sets, the bandwidths and the failure classes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.stats import rankdata

from graspexp.density import GraspDensity
from graspexp.errors import DensityError, GraspexpError
from graspexp.log import scan
from graspexp.objects import load_object
from graspexp.records import TrialRecord
from graspexp.symmetries import symmetric_images

__all__ = [
    "FAILURE_CLASSES",
    "SuccessModel",
    "auc",
    "failures_key",
    "learn_success_model",
    "validation",
]

FORMAT = "graspexp.SuccessModel"
FORMAT_VERSION = 1
FAILURE_CLASSES = ("e_r", "e_p")
"""The outcomes that may count as failures (config discriminative.failures)."""


def failures_key(failures: Sequence[str]) -> str:
    """The failure classes as one name: 'e_r' or 'e_r_e_p' (file names, the report)."""
    return "_".join(c for c in FAILURE_CLASSES if c in failures)


def _check_failures(failures: Sequence[str]) -> tuple[str, ...]:
    got = tuple(c for c in FAILURE_CLASSES if c in failures)
    unknown = sorted(set(failures) - set(FAILURE_CLASSES))
    if unknown or not got:
        raise DensityError(
            f"failures {list(failures)}: expected one or both of {', '.join(FAILURE_CLASSES)}"
        )
    return got


def _grasps(records: Sequence[TrialRecord], outcomes: Sequence[str], symmetries):
    """Positions and quaternions of the grasps of records with these outcomes (worker by
    worker in each worker's order, so that a seed and a worker count fix them), with their
    symmetric images (the group's unit quaternions, identity included; none given: the
    identity alone); None when there is none."""
    chosen = [r.grasp_in_object for r in sorted(records, key=lambda r: (r.worker, r.worker_trial))
              if r.outcome in outcomes and r.grasp_in_object is not None]  # fmt: skip
    if not chosen:
        return None
    symmetries = list(symmetries) or [np.array([1.0, 0.0, 0.0, 0.0])]
    return symmetric_images(
        np.array([g.position for g in chosen]), np.array([g.quaternion for g in chosen]),
        symmetries,
    )  # fmt: skip


@dataclass(frozen=True)
class SuccessModel:
    """p(s | x) from kernel densities of successful and failed grasps (module docstring).
    `failed` is None when no trial failed in the counted classes (then p = 1 near successes
    and everywhere else alike: nothing tells poses apart)."""

    succeeded: GraspDensity
    failed: GraspDensity | None
    failures: tuple[str, ...]

    @classmethod
    def from_records(
        cls,
        records: Sequence[TrialRecord],
        *,
        failures: Sequence[str] = ("e_r",),
        symmetries: Sequence[np.ndarray] = (),
        position_bandwidth: float = 0.010,
        orientation_bandwidth: float = math.radians(5),
    ) -> SuccessModel:
        """The model of a run's trial records (the initial row's); DensityError when none
        succeeded."""
        failures = _check_failures(failures)
        bw = {"position_bandwidth": position_bandwidth,
              "orientation_bandwidth": orientation_bandwidth}  # fmt: skip
        s = _grasps(records, ("s",), symmetries)
        if s is None:
            raise DensityError("a success model needs at least one successful trial, got none")
        f = _grasps(records, failures, symmetries)
        return cls(GraspDensity(*s, **bw), None if f is None else GraspDensity(*f, **bw),
                   failures)  # fmt: skip

    @property
    def base_rate(self) -> float:
        """r = n_s / (n_s + n_f), in kernels (each grasp counts its symmetric images)."""
        n_f = 0 if self.failed is None else len(self.failed)
        return len(self.succeeded) / (len(self.succeeded) + n_f)

    def probability(self, positions, quaternions) -> np.ndarray:
        """p(s | x) at poses (positions (n, 3) m, quaternions (n, 4) w, x, y, z) -> (n,)."""
        positions = np.atleast_2d(np.asarray(positions, float))
        quaternions = np.atleast_2d(np.asarray(quaternions, float))
        a = self.succeeded.peak_kernel_value
        s = len(self.succeeded) * np.atleast_1d(self.succeeded.evaluate(positions, quaternions))
        f = 0.0
        if self.failed is not None:
            f = len(self.failed) * np.atleast_1d(self.failed.evaluate(positions, quaternions))
        return (s + a * self.base_rate) / (s + f + a)

    # -- files --------------------------------------------------------------------------------

    def save(self, path: str | Path) -> Path:
        """One .npz file at `path`: both kernel sets (as GraspDensity files' arrays), the
        bandwidths and the failure classes."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        f = self.failed
        tmp = path.with_name(f".{path.name}.tmp")
        with tmp.open("wb") as out:
            np.savez(
                out, format=np.array(FORMAT), version=np.array(FORMAT_VERSION),
                failures=np.array(self.failures),
                s_positions=self.succeeded.positions, s_quaternions=self.succeeded.quaternions,
                f_positions=np.zeros((0, 3)) if f is None else f.positions,
                f_quaternions=np.zeros((0, 4)) if f is None else f.quaternions,
                position_bandwidth=np.array(self.succeeded.position_bandwidth),
                orientation_bandwidth=np.array(self.succeeded.orientation_bandwidth),
            )  # fmt: skip
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path: str | Path) -> SuccessModel:
        """Read a file written by `save`; DensityError naming the file when it is not one."""
        path = Path(path)
        if not path.is_file():
            raise DensityError(f"{path}: no such success model file")
        try:
            with np.load(path, allow_pickle=False) as data:
                if "format" not in data.files or str(data["format"][()]) != FORMAT:
                    raise DensityError(f"{path}: not a graspexp success model file")
                if int(data["version"][()]) != FORMAT_VERSION:
                    raise DensityError(
                        f"{path}: success model format version "
                        f"{int(data['version'][()])}, expected {FORMAT_VERSION}"
                    )
                arrays = {k: data[k] for k in data.files}
        except DensityError:
            raise
        except Exception as exc:  # a damaged or foreign file
            raise DensityError(f"{path}: damaged or not a success model file ({exc})") from exc
        try:
            bw = {
                "position_bandwidth": float(arrays["position_bandwidth"][()]),
                "orientation_bandwidth": float(arrays["orientation_bandwidth"][()]),
            }
            s = GraspDensity(arrays["s_positions"], arrays["s_quaternions"], **bw)
            f = (GraspDensity(arrays["f_positions"], arrays["f_quaternions"], **bw)
                 if len(arrays["f_positions"]) else None)  # fmt: skip
            failures = _check_failures([str(c) for c in np.atleast_1d(arrays["failures"])])
        except (KeyError, DensityError) as exc:
            raise DensityError(f"{path}: invalid success model ({exc})") from exc
        return cls(s, f, failures)


def learn_success_model(obj: str, initial_log: Path, path: Path, config, failures) -> Path:
    """p(s | x) of the object named (or YAML) `obj` from the initial row's log at
    `initial_log`, with the `failures` classes, the paper's bandwidths of `config`
    (config.RunConfig) and the object's symmetries, saved at `path`; its path."""
    if not initial_log.is_file():
        raise GraspexpError(f"{initial_log}: no initial row to learn p(s | x) from; run "
                            f"`graspexp learn {obj}` first")  # fmt: skip
    density = config.experiment.density
    model = SuccessModel.from_records(
        scan(initial_log).trials, failures=failures, symmetries=load_object(obj).symmetries,
        position_bandwidth=density.position_bandwidth,
        orientation_bandwidth=density.orientation_bandwidth,
    )  # fmt: skip
    return model.save(path)


# --------------------------------------------------------------------------- its measurement


def auc(scores: Sequence[float], positive: Sequence[bool]) -> float | None:
    """The area under the ROC curve: the probability that a positive scores above a negative
    (ties count one half; the Mann-Whitney U over n_pos n_neg); None without both classes."""
    scores = np.asarray(scores, float)
    positive = np.asarray(positive, bool)
    n_pos, n_neg = int(positive.sum()), int((~positive).sum())
    if n_pos == 0 or n_neg == 0:
        return None
    u = rankdata(scores)[positive].sum() - n_pos * (n_pos + 1) / 2.0  # ties: average ranks
    return float(u / (n_pos * n_neg))


def auc_interval(value: float, n_pos: int, n_neg: int, z: float = 1.96) -> tuple[float, float]:
    """The AUC's 95% interval from Hanley and McNeil's (1982) standard error."""
    q1, q2 = value / (2.0 - value), 2.0 * value * value / (1.0 + value)
    var = (value * (1 - value) + (n_pos - 1) * (q1 - value**2)
           + (n_neg - 1) * (q2 - value**2)) / (n_pos * n_neg)  # fmt: skip
    half = z * math.sqrt(max(var, 0.0))
    return max(0.0, value - half), min(1.0, value + half)


@dataclass(frozen=True)
class Validation:
    """A success model's scores on trials it did not see: the AUC of p(s | x) separating the
    successes from the failures of `against` (e_r: executed grasps, r_r's trials; e_r and e_p:
    every counted trial, r_rp's), with its interval and the counts."""

    against: tuple[str, ...]
    auc: float | None
    interval: tuple[float, float] | None
    successes: int
    failures: int


def validation(model: SuccessModel, records: Sequence[TrialRecord],
               against: Sequence[str]) -> Validation:  # fmt: skip
    """`model` scored on `records` (another row's trials): successes against the outcomes in
    `against`."""
    against = _check_failures(against)
    kept = [r for r in records if r.grasp_in_object is not None
            and (r.outcome == "s" or r.outcome in against)]  # fmt: skip
    if not kept:
        return Validation(against, None, None, 0, 0)
    p = model.probability([r.grasp_in_object.position for r in kept],
                          [r.grasp_in_object.quaternion for r in kept])  # fmt: skip
    positive = [r.outcome == "s" for r in kept]
    n_pos = sum(positive)
    n_neg = len(kept) - n_pos
    value = auc(p, positive)
    interval = None if value is None else auc_interval(value, n_pos, n_neg)
    return Validation(against, value, interval, n_pos, n_neg)
