"""A small engine for the grasp-trial state machine of configs/fsm.yaml (paper, section 5.1).

A table has three keys::

    initial: estimate_pose                  # where a fresh run starts
    states:                                 # non-terminal states, each with a handler
      estimate_pose:
        doc: optional text
        on: {ok: sample_grasp, failed: pose_estimation_failed}
      plan:
        on:
          ok: approach
          no_ik: {to: no_ik, restart: sample_grasp}   # per-transition restart override
    terminal:                               # where a trial ends
      pose_estimation_failed: {outcome: ignored, reason: pose_estimation_failed,
                               restart: estimate_pose, relocate: true}

`outcome` is one of OUTCOMES (the paper's s, e_r, e_p, or ignored); `reason` defaults to the
terminal's name; `restart` (default: `initial`) is the state the next trial starts at: the
paper starts over at "sample grasp" after an error, or at "estimate pose" if the object moved;
`relocate` (default false) says the supervisor moves the object to a new pose before the next
trial, which then has to restart at `initial`.

`StateMachine.run(handlers, ctx)` calls `handlers[state](ctx)`, which returns an event name,
follows the transition named by that event, and repeats until a terminal state; the returned
FSMResult names the terminal, its outcome, reason and restart, and the path taken. Every
malformed table or misuse raises FSMError with one line naming the table and the fault.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from graspexp.config import CONFIG_DIR, read_yaml
from graspexp.errors import ConfigError, FSMError

OUTCOMES = ("s", "e_r", "e_p", "ignored")
"""The paper's outcome classes: success, robot error (E_r), planner error (E_p), not counted."""

DEFAULT_TABLE = CONFIG_DIR / "fsm.yaml"

_STATE_KEYS = {"on", "doc"}
_TERMINAL_KEYS = {"outcome", "reason", "restart", "relocate", "doc"}
_TRANSITION_KEYS = {"to", "restart"}


@dataclass(frozen=True)
class Transition:
    """One step of a run: `state` returned `event`, which led to `next_state` at time `t`.

    `t` is whatever the run's clock returns (seconds; simulated time when the caller passes the
    simulation clock).
    """

    state: str
    event: str
    next_state: str
    t: float


@dataclass(frozen=True)
class Terminal:
    """A terminal state: the trial's outcome class, logged reason, and where the next starts."""

    name: str
    outcome: str
    reason: str
    restart: str
    relocate: bool


@dataclass(frozen=True)
class FSMResult:
    """The end of one run of the machine.

    terminal: name of the terminal state reached; outcome: its class (one of OUTCOMES);
    reason: its logged reason; restart: the state the next trial should start at (the
    transition's override, else the terminal's); relocate: whether the supervisor moves the
    object before the next trial; path: the states visited, start first, terminal last;
    transitions: each step with its time.
    """

    terminal: str
    outcome: str
    reason: str
    restart: str
    relocate: bool
    path: tuple[str, ...]
    transitions: tuple[Transition, ...]

    @property
    def events(self) -> tuple[str, ...]:
        """The events returned by the handlers, in order."""
        return tuple(tr.event for tr in self.transitions)


Handler = Callable[[Any], str]
OnTransition = Callable[[str, str, str, float], None]


class StateMachine:
    """A validated, immutable state table. Build with `from_yaml` or `from_dict`."""

    def __init__(
        self,
        initial: str,
        transitions: Mapping[str, Mapping[str, str]],
        restarts: Mapping[tuple[str, str], str],
        terminals: Mapping[str, Terminal],
        source: str,
        docs: Mapping[str, str] | None = None,
    ) -> None:
        self._initial = initial
        self._transitions = {s: dict(on) for s, on in transitions.items()}
        self._restarts = dict(restarts)
        self._terminals = dict(terminals)
        self._docs = dict(docs or {})
        self.source = source

    # ---------------------------------------------------------------- construction

    @classmethod
    def from_yaml(cls, path: str | Path = DEFAULT_TABLE) -> StateMachine:
        """Read and validate a table; FSMError for a missing, malformed or invalid file."""
        try:
            data = read_yaml(path)
        except ConfigError as exc:
            raise FSMError(str(exc)) from None
        return cls.from_dict(data, str(path))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = "<fsm table>") -> StateMachine:
        """Validate a table (the YAML's mapping) and build the machine; FSMError naming `source`.

        Rejected: unknown keys, a missing or unknown `initial`, no terminal state, a name that
        is both a state and a terminal, a transition to an unknown state, a non-terminal state
        without transitions, a state unreachable from `initial`, a state from which no terminal
        can be reached, an unknown outcome class, a restart that is not a non-terminal state,
        and `relocate` with a restart other than `initial`.
        """

        def fail(msg: str) -> FSMError:
            return FSMError(f"{source}: {msg}")

        if not isinstance(data, Mapping):
            raise fail(f"expected a mapping, got {type(data).__name__}")
        extra = set(data) - {"initial", "states", "terminal", "doc"}
        if extra:
            raise fail(f"unknown key(s) {sorted(extra)}; expected initial, states, terminal")
        states = data.get("states")
        terminals_raw = data.get("terminal")
        if not isinstance(states, Mapping) or not states:
            raise fail("'states' must be a non-empty mapping of state name to {on: {...}}")
        if not terminals_raw:
            raise fail("no terminal state: 'terminal' must name at least one end state")
        if not isinstance(terminals_raw, Mapping):
            raise fail("'terminal' must be a mapping of terminal name to {outcome: ...}")
        both = sorted(set(states) & set(terminals_raw))
        if both:
            raise fail(f"{both[0]!r} is both a state and a terminal")
        initial = data.get("initial")
        if initial is None:
            raise fail("missing 'initial' state")
        if initial not in states:
            where = "a terminal" if initial in terminals_raw else "not a state"
            raise fail(f"initial state {initial!r} is {where}")
        known = set(states) | set(terminals_raw)

        transitions: dict[str, dict[str, str]] = {}
        restarts: dict[tuple[str, str], str] = {}
        docs: dict[str, str] = {}
        for name, spec in states.items():
            if not isinstance(name, str) or not name:
                raise fail(f"state name {name!r} must be a non-empty string")
            if spec is None:
                spec = {}
            if not isinstance(spec, Mapping):
                raise fail(f"state {name!r}: expected a mapping with 'on'")
            if True in spec:  # YAML 1.1 (PyYAML) reads a bare `on:` key as the boolean true
                spec = {("on" if k is True else k): v for k, v in spec.items()}
            bad = set(spec) - _STATE_KEYS
            if bad:
                raise fail(f"state {name!r}: unknown key(s) {sorted(bad)}; expected on, doc")
            if "doc" in spec:
                docs[name] = str(spec["doc"])
            on = spec.get("on") or {}
            if not isinstance(on, Mapping):
                raise fail(f"state {name!r}: 'on' must map event names to states")
            if not on:
                raise fail(f"state {name!r} has no transitions and is not terminal")
            transitions[name] = {}
            for event, target in on.items():
                if not isinstance(event, str) or not event:
                    raise fail(
                        f"state {name!r}: event {event!r} must be a non-empty string "
                        "(YAML reads bare yes/no/on/off as booleans: quote them)"
                    )
                if isinstance(target, Mapping):
                    bad = set(target) - _TRANSITION_KEYS
                    if bad or "to" not in target:
                        raise fail(
                            f"state {name!r}, event {event!r}: expected a state name or "
                            "{to: STATE, restart: STATE}"
                        )
                    if "restart" in target:
                        restarts[(name, event)] = target["restart"]
                    target = target["to"]
                if not isinstance(target, str) or target not in known:
                    raise fail(f"state {name!r}, event {event!r}: unknown state {target!r}")
                transitions[name][event] = target

        terminals: dict[str, Terminal] = {}
        for name, spec in terminals_raw.items():
            if not isinstance(name, str) or not name:
                raise fail(f"terminal name {name!r} must be a non-empty string")
            if isinstance(spec, str):
                spec = {"outcome": spec}
            if not isinstance(spec, Mapping):
                raise fail(f"terminal {name!r}: expected {{outcome: ...}} or an outcome name")
            bad = set(spec) - _TERMINAL_KEYS
            if bad:
                raise fail(
                    f"terminal {name!r}: unknown key(s) {sorted(bad)}; "
                    "expected outcome, reason, restart, relocate, doc"
                )
            outcome = spec.get("outcome")
            if outcome not in OUTCOMES:
                raise fail(f"terminal {name!r}: outcome {outcome!r} is not one of {OUTCOMES}")
            relocate = spec.get("relocate", False)
            if not isinstance(relocate, bool):
                raise fail(f"terminal {name!r}: relocate must be true or false")
            restart = spec.get("restart", initial)
            if relocate and restart != initial:
                raise fail(
                    f"terminal {name!r}: relocate needs restart at the initial state {initial!r}"
                )
            terminals[name] = Terminal(
                name, outcome, str(spec.get("reason", name)), restart, relocate
            )

        for state, event in restarts:
            target = transitions[state][event]
            if target not in terminals:
                raise fail(
                    f"state {state!r}, event {event!r}: restart given on a transition to the "
                    f"non-terminal {target!r}"
                )
        for where, restart in [(f"terminal {t.name!r}", t.restart) for t in terminals.values()] + [
            (f"state {s!r}, event {e!r}", r) for (s, e), r in restarts.items()
        ]:
            if restart not in states:
                what = "a terminal" if restart in terminals else "not a state"
                raise fail(f"{where}: restart {restart!r} is {what}")

        reached = _reachable(initial, transitions)
        unreachable = [s for s in [*states, *terminals] if s not in reached]
        if unreachable:
            raise fail(f"state {unreachable[0]!r} is unreachable from {initial!r}")
        for name in states:
            if not set(_reachable(name, transitions)) & set(terminals):
                raise fail(f"state {name!r} cannot reach any terminal state")
        return cls(initial, transitions, restarts, terminals, source, docs)

    # ---------------------------------------------------------------- queries

    @property
    def initial(self) -> str:
        return self._initial

    @property
    def states(self) -> tuple[str, ...]:
        """The non-terminal states, in table order."""
        return tuple(self._transitions)

    @property
    def terminals(self) -> Mapping[str, Terminal]:
        return dict(self._terminals)

    def events(self, state: str) -> tuple[str, ...]:
        """The events `state`'s handler may return."""
        self._require_state(state)
        return tuple(self._transitions[state])

    def next_state(self, state: str, event: str) -> str:
        """The state that `event` leads to from `state`; FSMError for an undeclared event."""
        self._require_state(state)
        on = self._transitions[state]
        if event not in on:
            raise FSMError(
                f"{self.source}: state {state!r} returned event {event!r}, "
                f"which it does not declare (declared: {', '.join(on)})"
            )
        return on[event]

    def doc(self, state: str) -> str:
        return self._docs.get(state, "")

    def _require_state(self, state: str) -> None:
        if state not in self._transitions:
            what = "a terminal" if state in self._terminals else "not a state"
            raise FSMError(f"{self.source}: {state!r} is {what} of this table")

    def check_handlers(self, handlers: Mapping[str, Handler], start: str | None = None) -> None:
        """FSMError unless every state reachable from `start` has a callable handler and every
        handler names a non-terminal state."""
        start = self._initial if start is None else start
        self._require_state(start)
        for name in handlers:
            if name not in self._transitions:
                what = "a terminal" if name in self._terminals else "an unknown state"
                raise FSMError(f"{self.source}: handler given for {what} {name!r}")
        for name in _reachable(start, self._transitions):
            if name in self._transitions and not callable(handlers.get(name)):
                raise FSMError(f"{self.source}: no handler for state {name!r}")

    # ---------------------------------------------------------------- running

    def run(
        self,
        handlers: Mapping[str, Handler],
        ctx: Any = None,
        *,
        start: str | None = None,
        on_transition: OnTransition | None = None,
        clock: Callable[[], float] = time.perf_counter,
        max_steps: int = 1000,
    ) -> FSMResult:
        """Run one trial from `start` (default: `initial`) to a terminal state.

        handlers: state name -> callable(ctx) returning an event name (checked before the
        first call: all states reachable from `start` need one). on_transition(state, event,
        next_state, t) is called after each step, with t = clock() (seconds; pass the
        simulation's clock to log simulated time). Exceptions from handlers propagate
        unchanged. FSMError for an undeclared or non-string event, or after `max_steps` steps
        (a cycle that never ends).
        """
        start = self._initial if start is None else start
        self.check_handlers(handlers, start)
        state = start
        path = [state]
        steps: list[Transition] = []
        while state not in self._terminals:
            if len(steps) >= max_steps:
                raise FSMError(f"{self.source}: no terminal state after {max_steps} steps")
            event = handlers[state](ctx)
            if not isinstance(event, str):
                raise FSMError(
                    f"{self.source}: handler of {state!r} returned {event!r}, not an event name"
                )
            nxt = self.next_state(state, event)
            step = Transition(state, event, nxt, float(clock()))
            steps.append(step)
            if on_transition is not None:
                on_transition(step.state, step.event, step.next_state, step.t)
            state = nxt
            path.append(state)
        term = self._terminals[state]
        last = steps[-1] if steps else None
        restart = term.restart
        if last is not None:
            restart = self._restarts.get((last.state, last.event), restart)
        return FSMResult(
            terminal=term.name,
            outcome=term.outcome,
            reason=term.reason,
            restart=restart,
            relocate=term.relocate,
            path=tuple(path),
            transitions=tuple(steps),
        )

    def __repr__(self) -> str:
        return (
            f"StateMachine({self.source!r}: {len(self._transitions)} states, "
            f"{len(self._terminals)} terminals, initial={self._initial!r})"
        )


def _reachable(start: str, transitions: Mapping[str, Mapping[str, str]]) -> list[str]:
    """States reachable from `start` (itself included), in breadth-first order."""
    seen = [start]
    i = 0
    while i < len(seen):
        for target in transitions.get(seen[i], {}).values():
            if target not in seen:
                seen.append(target)
        i += 1
    return seen


def load_default() -> StateMachine:
    """The paper's table, configs/fsm.yaml."""
    return StateMachine.from_yaml(DEFAULT_TABLE)
