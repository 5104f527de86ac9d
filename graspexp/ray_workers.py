"""The Ray backend: each run is a Ray task, each worker's chain of trials in it a Ray actor with
its own runner (scene).

A run task (`stream_run`, a streaming generator that holds no CPU) starts one `ChainActor` per
unfinished chain; each actor runs its whole chain, streaming every trial the moment it
finishes (no call per trial: the robot never waits for the driver), until its share of the
quota is met. The task passes each trial on as it arrives, and the driver (the process that
writes the log) hands it to `emit`, as the local backend does. The chains are those of
workers.py, so a seed and a worker count give the same trials on both backends. A trial
travels as the pickle the local backend's pipe carries (Ray would hand numpy arrays back
read-only, in its object store). The task runs on the driver's node where it can (trials come
to the driver anyway), and independent runs' tasks share the cluster (graspexp/run_graph.py).

Faults. An actor that dies (kill -9, out of memory, its node lost) loses the trial in flight:
its run task starts a fresh actor from the chain's state, which drops the object anew, as a
resumed chain does; no trial is lost or counted twice. After `MAX_RESTARTS` deaths of one chain
the run stops with a WorkerError, its log resumable. A run task that dies (its actors die with
it) is started again by the driver from the chains as the driver logged them, as often.

Ray is imported only here, when the backend first runs something (`pip install graspexp[ray]`).
"""

from __future__ import annotations

import os
import pickle
import tempfile
import time
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import replace
from pathlib import Path
from typing import NamedTuple

from graspexp.errors import GraspexpError, WorkerError
from graspexp.threads import SINGLE_THREADED
from graspexp.workers import Chain, ChainSpec, ChainState, Emit, chain_done

#: Deaths of one chain's actor (or of a run's task) after which the run stops, resumable.
MAX_RESTARTS = 3
#: The object store of a Ray instance the backend starts: trials are small (a few MB).
OBJECT_STORE_BYTES = 256 * 1024**2
#: Environment the actors need wherever they run (MuJoCo's GL backend is read at import).
ACTOR_ENV = ("MUJOCO_GL", "PYOPENGL_PLATFORM")
#: Every task and actor computes as the local backend does (threads.py).
RUNTIME_ENV = {"env_vars": dict(SINGLE_THREADED)}
#: The priority of the workers of a Ray instance the backend starts: Ray's default (nice 15)
#: gives the robots a fraction of a machine shared with other work, where the local backend's
#: processes run at the user's priority (0). A cluster started with `ray start` keeps its own
#: (`RAY_worker_niceness=0 ray start ...` sets it; README).
WORKER_NICENESS = "0"


def import_ray():
    """The ray module, or one line saying how to install it."""
    try:
        import ray
    except ImportError:
        raise GraspexpError("--backend ray needs Ray: pip install graspexp[ray]") from None
    return ray


class _Facts(NamedTuple):
    """What a run task reads of a trial to follow its chain (ChainState.add)."""

    outcome: str
    counted: bool


SHIPPED = ("density_path", "success_model_path")
"""The RunSpec's files that its chains read (the density; the discriminative row's success
model): they lie on the driver's disk, not on an actor's node, so each actor gets their bytes."""


def shipped_files(spec: ChainSpec) -> list[tuple[str, Path]]:
    """(RunSpec field, path) of the files of SHIPPED that the run has."""
    return [(name, getattr(spec, name)) for name in SHIPPED if getattr(spec, name) is not None]


class ChainActor:
    """One chain in a Ray actor (ray.remote wraps it when the backend runs). `names`: the
    RunSpec fields (of SHIPPED) whose files' bytes are `contents`, in order; the actor writes
    its own copies and reads those."""

    def __init__(self, spec: ChainSpec, w: int, st: ChainState, names: tuple[str, ...] = (),
                 *contents: bytes) -> None:  # fmt: skip
        self.copies = None
        if names:
            self.copies = tempfile.TemporaryDirectory(prefix="graspexp-actor-")
            moved = {}
            for name, data in zip(names, contents, strict=True):
                path = Path(self.copies.name) / name / getattr(spec, name).name
                path.parent.mkdir()
                path.write_bytes(data)
                moved[name] = path
            spec = replace(spec, **moved)
        self.chain = Chain(spec, w, st)

    def run(self) -> Iterator[tuple[_Facts, bytes]]:
        """The chain's trials until its share of the quota is met (a Ray streaming generator):
        each as its facts and its pickle, (TrialLog, TrialRecord), the moment it finishes."""
        try:
            while not self.chain.done:
                tlog, record = self.chain.next()
                blob = pickle.dumps((tlog, record), protocol=pickle.HIGHEST_PROTOCOL)
                yield _Facts(record.outcome, record.counted), blob
        finally:
            self.close()

    def close(self) -> None:
        self.chain.close()
        if self.copies is not None:
            self.copies.cleanup()
            self.copies = None


class RemoteError(RuntimeError):
    """A robot or task that failed on the cluster (not the user's doing): its first line says
    which and what, the rest is the remote traceback."""


def _task_error(ray, exc, w: int | None = None) -> Exception:
    """The exception a failed Ray call stands for. Of worker `w`'s actor: a GraspexpError
    stays one (one line, the worker named), anything else is a RemoteError. Of a task (w
    None): what the task raised when it was one of those, else a RemoteError."""
    cause = exc.cause if isinstance(exc, ray.exceptions.RayTaskError) else exc
    what = f"{type(cause).__name__}: {cause}"
    if w is not None:
        if isinstance(cause, GraspexpError):
            return GraspexpError(f"worker {w}: {what}")
        return RemoteError(f"worker {w}: {what}\n{exc}")
    if isinstance(cause, (GraspexpError, RemoteError)):
        return cause
    return RemoteError(f"{what}\n{exc}")


def stream_run(
    spec: ChainSpec, chains: list[ChainState], files: list, max_restarts: int
) -> Iterator[bytes]:
    """A run task (a Ray streaming generator): one ChainActor per unfinished chain, and each
    trial's pickle as it arrives from any of them, until every chain has met its share.
    `files`: [(RunSpec field, ObjectRef of its file's bytes)] (boxed, so that each actor, not
    this task, fetches them)."""
    ray = import_ray()
    remote = ray.remote(num_cpus=1, max_restarts=0, runtime_env=RUNTIME_ENV)(ChainActor)
    actors, streams, deaths = {}, {}, Counter()

    def start(w: int) -> None:
        names = tuple(name for name, _ in files)
        actors[w] = remote.remote(spec, w, replace(chains[w]), names, *(ref for _, ref in files))
        streams[w] = actors[w].run.remote()

    for w, st in enumerate(chains):
        if not chain_done(spec, w, st):
            start(w)
    try:
        while streams:
            [ready], _ = ray.wait(list(streams.values()), num_returns=1)
            w = next(k for k, s in streams.items() if s is ready)
            try:
                facts, blob = ray.get(next(ready))
            except StopIteration:  # the chain met its share; its actor has closed its robot
                del streams[w]
                ray.kill(actors.pop(w))
                continue
            except ray.exceptions.RayActorError as exc:
                deaths[w] += 1
                if deaths[w] > max_restarts:
                    raise WorkerError(
                        f"{spec.log_path}: worker {w}'s Ray actor died {deaths[w]} times "
                        f"({type(exc).__name__}); the log holds every trial it finished: "
                        "run again with --resume"
                    ) from None
                ray.kill(actors.pop(w))
                start(w)  # a fresh robot continues the chain, as a resume would
                continue
            except ray.exceptions.RayTaskError as exc:
                raise _task_error(ray, exc, w) from None
            chains[w].add(facts)
            yield blob
    finally:
        for actor in actors.values():
            ray.kill(actor)


class RayBackend:
    """Each run as a Ray task and its chains as Ray actors, one CPU each, on the cluster at
    `address` ("auto": the one running here, `ray start`; "ray://host:port" too), or, without
    an address, on a Ray instance started here with as many CPUs as the run has workers. A
    process already connected to Ray (ray.init) keeps its connection. The instance it starts
    lives until `close`, so the runs of one command share it."""

    name = "ray"

    def __init__(self, address: str | None = None) -> None:
        self.address = address
        self.started = False
        self.startup_s = 0.0  # wall time spent connecting to or starting Ray

    def connect(self, num_cpus: int):
        """Connect (once) and return the ray module."""
        ray = import_ray()
        if ray.is_initialized():
            return ray
        t0 = time.perf_counter()
        env = {k: os.environ[k] for k in ACTOR_ENV if k in os.environ}
        kw = {"runtime_env": {"env_vars": env}, "log_to_driver": False}
        if self.address:
            ray.init(address=self.address, **kw)
        else:
            old = os.environ.get("RAY_worker_niceness")
            os.environ["RAY_worker_niceness"] = old or WORKER_NICENESS  # read by the raylet
            try:
                ray.init(num_cpus=num_cpus, object_store_memory=OBJECT_STORE_BYTES,
                         include_dashboard=False, **kw)  # fmt: skip
            finally:
                if old is None:
                    del os.environ["RAY_worker_niceness"]
        self.started = True
        self.startup_s += time.perf_counter() - t0
        return ray

    def parallel_runs(self, workers: int) -> int:
        """How many runs of `workers` chains to keep in flight at once: as many as the
        cluster's CPUs hold, and one more to take the CPUs of a run's chains as they finish."""
        ray = self.connect(workers)
        cpus = int(ray.cluster_resources().get("CPU", 1))
        return max(1, cpus // max(1, workers)) + 1

    def call(self, fn: Callable, *args, name: str | None = None):
        """fn(*args) as a Ray task of one CPU (a module-level function; what it returns must
        not name files: the task may run on another node); its result."""
        ray = self.connect(1)
        task = ray.remote(num_cpus=1, max_retries=0, runtime_env=RUNTIME_ENV)(fn)
        try:
            return ray.get(task.options(name=name or fn.__name__).remote(*args))
        except ray.exceptions.RayTaskError as exc:
            raise _task_error(ray, exc) from None

    def run_chains(self, spec: ChainSpec, chains: list[ChainState], emit: Emit) -> None:
        """The run as one Ray task (`stream_run`) whose trials come back here to `emit`."""
        ray = self.connect(spec.workers)
        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

        here = NodeAffinitySchedulingStrategy(ray.get_runtime_context().get_node_id(), soft=True)
        task = ray.remote(num_cpus=0, max_retries=0, runtime_env=RUNTIME_ENV)(stream_run)
        task = task.options(name=f"graspexp run {spec.object} {spec.mode} seed {spec.seed}",
                            scheduling_strategy=here)  # fmt: skip
        files = [(name, ray.put(path.read_bytes())) for name, path in shipped_files(spec)]
        deaths = 0
        while True:
            stream = task.remote(spec, chains, files, MAX_RESTARTS)
            try:
                for ref in stream:
                    tlog, record = pickle.loads(ray.get(ref))
                    emit(tlog, record)
                    chains[record.worker].add(record)
                return
            except ray.exceptions.RayTaskError as exc:
                raise _task_error(ray, exc) from None
            except ray.exceptions.RayError as exc:  # the task's process or node died
                deaths += 1
                if deaths > MAX_RESTARTS:
                    raise WorkerError(
                        f"{spec.log_path}: the run's Ray task died {deaths} times "
                        f"({type(exc).__name__}); the log holds every trial that came: run "
                        "again with --resume"
                    ) from None
            finally:
                if not stream.is_finished():
                    ray.cancel(stream, force=True)  # its actors die with it

    def close(self) -> None:
        """Shut down the Ray instance this backend started or connected to."""
        if self.started:
            import_ray().shutdown()
            self.started = False
