"""Steps of work that wait for one another, run concurrently: the protocol's runs on a backend
that takes several at once (Ray: each run a task of its own on the cluster).

Each step runs in a thread of this process (the driver), which is where a run's trials come
back to be logged; a step starts once every step it needs has succeeded, at most `slots` at
once, in the order given among those ready. A step that fails is reported in one line as it
fails, the steps that need it are not run (one line each), and the others go on: every run
that finished stays finished, so the same command with --resume continues what is left.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

__all__ = ["Step", "first_line", "run_steps"]


@dataclass(frozen=True)
class Step:
    """One unit of work: `run()` does it (raising when it fails); `after`: the indices, in
    the list handed to run_steps, of the steps it needs."""

    label: str
    run: Callable[[], None]
    after: tuple[int, ...] = ()


def first_line(exc: BaseException) -> str:
    """An exception as one line: its type and its message's first line."""
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}".rstrip(": ")


def run_steps(steps: Sequence[Step], slots: int, say: Callable[[str], None]) -> list[str]:
    """Run `steps` (module docstring); the labels of those that failed, in the order they
    failed. `say` hears one line per failure, per step not run, and after each step that
    ends how many have ended, are running and wait."""
    for i, step in enumerate(steps):
        if any(not 0 <= j < i for j in step.after):
            raise ValueError(f"step {step.label!r} needs a step not before it: {step.after}")
    state = ["waiting"] * len(steps)  # -> running -> ok | failed | blocked
    ended: queue.Queue[tuple[int, BaseException | None, float]] = queue.Queue()
    failed: list[str] = []

    def work(i: int) -> None:
        t0 = time.perf_counter()
        try:
            steps[i].run()
        except BaseException as exc:  # reported by the loop; the other steps go on
            ended.put((i, exc, time.perf_counter() - t0))
        else:
            ended.put((i, None, time.perf_counter() - t0))

    def start_ready() -> None:
        for i, step in enumerate(steps):
            if state.count("running") >= slots:
                return
            if state[i] == "waiting" and all(state[j] == "ok" for j in step.after):
                state[i] = "running"
                threading.Thread(target=work, args=(i,), name=step.label, daemon=True).start()

    start_ready()
    while "running" in state:
        i, exc, wall = ended.get()
        if exc is None:
            state[i] = "ok"
        else:
            state[i] = "failed"
            failed.append(steps[i].label)
            say(f"{steps[i].label}: FAILED after {wall:.1f} s: {first_line(exc)}")
            for k in range(i + 1, len(steps)):
                if state[k] == "waiting" and any(state[j] in ("failed", "blocked")
                                                 for j in steps[k].after):  # fmt: skip
                    state[k] = "blocked"
                    say(f"{steps[k].label}: not run: it needs {steps[i].label}")
        start_ready()
        n = len(steps)
        say(f"  [{n - state.count('waiting') - state.count('running')} of {n} steps ended, "
            f"{state.count('running')} running, {state.count('waiting')} waiting]")  # fmt: skip
    return failed
