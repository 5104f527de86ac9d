"""Typed errors. Anything a user can cause derives from GraspexpError; the CLI prints its
message as one line on stderr and exits with status 2."""


class GraspexpError(Exception):
    """Bad input or an impossible request from the user: one clear line, no traceback."""


class ConfigError(GraspexpError):
    """A configuration file or override is malformed or names an unknown key."""


class MeshError(GraspexpError):
    """An object's mesh cannot be used (missing, empty, not a mesh, absurd size)."""


class DensityError(GraspexpError):
    """A grasp density's inputs or file are invalid."""


class GraspFileError(DensityError):
    """A file of grasps (CSV or npz, graspexp/grasp_file.py) is missing or malformed."""


class LogError(GraspexpError):
    """An MCAP log is missing, foreign or damaged beyond recovery."""


class FSMError(GraspexpError):
    """A state-machine table is malformed."""


class PlanningError(GraspexpError):
    """The planner was misused (not: no path found, which is an outcome)."""


class WorkerError(GraspexpError):
    """A worker process died without a word (killed, out of memory): the run stops, and its log
    holds every trial that finished, so `--resume` continues it."""
