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

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from graspexp.config import CONFIG_DIR, read_yaml
from graspexp.errors import ConfigError, FSMError
from graspexp.records import OUTCOMES, Outcome

DEFAULT_TABLE = CONFIG_DIR / "fsm.yaml"


class _Table(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", strict=True)


class TransitionSpec(_Table):
    """`event: {to: STATE, restart: STATE}`: a transition whose restart overrides the
    terminal's."""

    to: str
    restart: str | None = None


class StateSpec(_Table):
    """A non-terminal state: its handler's events and the state each leads to."""

    on: dict[str, str | TransitionSpec] = Field(default_factory=dict)
    doc: str = ""

    @field_validator("on", mode="before")
    @classmethod
    def _event_names(cls, on: Any) -> Any:
        for event in on if isinstance(on, Mapping) else ():
            if not isinstance(event, str) or not event:
                raise ValueError(
                    f"event {event!r} must be a non-empty string "
                    "(YAML reads bare yes/no/on/off as booleans: quote them)"
                )
        return on


class TerminalSpec(_Table):
    """A terminal: the paper's class, the logged reason (default: its name), the state the
    next trial starts at (default: `initial`), and whether the supervisor moves the object."""

    outcome: Outcome
    reason: str | None = None
    restart: str | None = None
    relocate: bool = False
    doc: str = ""


class TableSpec(_Table):
    """A whole table (configs/fsm.yaml): its structure; `StateMachine.from_dict` checks the
    graph (names, reachability, restarts)."""

    initial: str | None = None
    states: dict[str, StateSpec] = Field(min_length=1)
    terminal: dict[str, TerminalSpec | Outcome] = Field(default_factory=dict)
    doc: str = ""

    @field_validator("states", mode="before")
    @classmethod
    def _yaml_states(cls, states: Any) -> Any:
        """A state given as null has no transitions; YAML 1.1 (PyYAML) reads a bare `on:` key
        as the boolean true."""
        if not isinstance(states, Mapping):
            return states
        out = {}
        for name, spec in states.items():
            spec = {} if spec is None else spec
            if isinstance(spec, Mapping) and True in spec:
                spec = {("on" if k is True else k): v for k, v in spec.items()}
            out[name] = spec
        return out


def _where(loc: tuple) -> str:
    """A pydantic error location in the table's words: "state 'a', event 'ok'"."""
    names = {"states": "state", "terminal": "terminal", "on": "event"}
    parts, i = [], 0
    while i < len(loc):
        if loc[i] in names and i + 1 < len(loc):
            parts.append(f"{names[loc[i]]} {loc[i + 1]!r}")
            i += 2
        else:
            parts.append(str(loc[i]))
            i += 1
    return ", ".join(parts)


def _spec_at(loc: tuple) -> type[_Table]:
    """The model that validates the mapping at `loc` (a path of keys into the table)."""
    if not loc:
        return TableSpec
    if loc[0] == "terminal":
        return TerminalSpec
    return TransitionSpec if "on" in loc else StateSpec


def _table_error(exc: ValidationError, source: str) -> FSMError:
    """The first of pydantic's errors as one line naming the table, the place and the fault."""
    branches = {"str", "TerminalSpec", "TransitionSpec", "[key]"}
    errors = exc.errors()
    literal = [e for e in errors if e["type"] == "literal_error"]  # a wrong outcome says most
    first = literal[0] if literal else errors[0]
    loc = tuple(p for p in first["loc"] if p not in branches and not str(p).startswith("literal["))
    if first["type"] == "extra_forbidden":
        parent = loc[:-1]
        extra = sorted(
            str(e["loc"][-1])
            for e in errors
            if e["type"] == "extra_forbidden"
            and tuple(p for p in e["loc"][:-1] if p not in branches) == parent
        )
        fields = ", ".join(k for k in _spec_at(parent).model_fields if k != "doc")
        where, what = _where(parent), f"unknown key(s) {extra}; expected {fields}"
    elif "on" in loc[:-1] and len(loc) == 4:  # an event's target: neither a name nor a mapping
        where, what = _where(loc), "expected a state name or {to: STATE, restart: STATE}"
    elif first["type"] == "literal_error":
        where = _where(loc[:-1] if loc[-1:] == ("outcome",) else loc)
        what = f"outcome {first['input']!r} is not one of {OUTCOMES}"
    elif first["type"] in ("dict_type", "model_type"):
        where, what = _where(loc), f"expected a mapping, got {type(first['input']).__name__}"
    else:
        where, what = _where(loc), first["msg"].removeprefix("Value error, ")
    return FSMError(f"{source}: {where + ': ' if where else ''}{what}")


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
    doc: str = ""  # what the terminal means (the table's text)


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

        Rejected (TableSpec): unknown keys, wrong types, an unknown outcome class, non-string
        event names. Rejected here: a missing or unknown `initial`, no terminal state, a name
        that is both a state and a terminal, a transition to an unknown state, a non-terminal
        state without transitions, a state unreachable from `initial`, a state from which no
        terminal can be reached, a restart that is not a non-terminal state, a restart on a
        transition to a non-terminal, and `relocate` with a restart other than `initial`.
        """

        def fail(msg: str) -> FSMError:
            return FSMError(f"{source}: {msg}")

        if not isinstance(data, Mapping):
            raise fail(f"expected a mapping, got {type(data).__name__}")
        try:
            table = TableSpec.model_validate(data)
        except ValidationError as exc:
            raise _table_error(exc, source) from None
        states, specs = table.states, table.terminal
        if not specs:
            raise fail("no terminal state: 'terminal' must name at least one end state")
        both = sorted(set(states) & set(specs))
        if both:
            raise fail(f"{both[0]!r} is both a state and a terminal")
        initial = table.initial
        if initial is None:
            raise fail("missing 'initial' state")
        if initial not in states:
            where = "a terminal" if initial in specs else "not a state"
            raise fail(f"initial state {initial!r} is {where}")
        known = set(states) | set(specs)

        transitions, restarts = _transitions(states, known, fail)
        terminals = _terminals(specs, initial, fail)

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
        docs = {name: state.doc for name, state in states.items() if state.doc}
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


def _transitions(states: Mapping[str, StateSpec], known: set[str], fail):
    """Each state's {event: next state}, and the per-transition restarts {(state, event): s}."""
    transitions: dict[str, dict[str, str]] = {}
    restarts: dict[tuple[str, str], str] = {}
    for name, state in states.items():
        if not state.on:
            raise fail(f"state {name!r} has no transitions and is not terminal")
        transitions[name] = {}
        for event, target in state.on.items():
            if isinstance(target, TransitionSpec):
                if target.restart is not None:
                    restarts[(name, event)] = target.restart
                target = target.to
            if target not in known:
                raise fail(f"state {name!r}, event {event!r}: unknown state {target!r}")
            transitions[name][event] = target
    return transitions, restarts


def _terminals(specs: Mapping[str, TerminalSpec | str], initial: str, fail) -> dict:
    """The terminals, their defaults filled in (reason: the name, restart: `initial`)."""
    terminals: dict[str, Terminal] = {}
    for name, spec in specs.items():
        spec = TerminalSpec(outcome=spec) if isinstance(spec, str) else spec
        restart = initial if spec.restart is None else spec.restart
        if spec.relocate and restart != initial:
            raise fail(
                f"terminal {name!r}: relocate needs restart at the initial state {initial!r}"
            )
        reason = name if spec.reason is None else spec.reason
        terminals[name] = Terminal(name, spec.outcome, reason, restart, spec.relocate, spec.doc)
    return terminals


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
