"""The state-machine engine on tables of its own, malformed tables, and the default table."""

from __future__ import annotations

import ast
import copy
import itertools
from pathlib import Path

import pytest

import graspexp.planner
import graspexp.trial
from graspexp.errors import FSMError
from graspexp.fsm import StateMachine, load_default
from graspexp.records import OUTCOMES

# A small table with a retry loop, an error path, a per-transition restart override.
TABLE = {
    "initial": "a",
    "states": {
        "a": {"on": {"ok": "b", "bad": "end_ignored"}},
        "b": {"on": {"ok": "c", "retry": "a", "crash": {"to": "end_err", "restart": "b"}}},
        "c": {"on": {"ok": "end_ok", "crash": "end_err"}},
    },
    "terminal": {
        "end_ok": {"outcome": "s"},
        "end_err": {"outcome": "e_r", "restart": "b", "reason": "crashed"},
        "end_ignored": {"outcome": "ignored", "relocate": True},
    },
}


def scripted(events: dict[str, list[str]]):
    """Handlers that return the scripted events in order and record every call on ctx."""
    queues = {k: iter(v) for k, v in events.items()}

    def make(state):
        def handler(ctx):
            ctx.append(state)
            return next(queues[state])

        return handler

    return {state: make(state) for state in events}


def test_happy_path_calls_handlers_in_order():
    fsm = StateMachine.from_dict(TABLE, "t")
    calls: list[str] = []
    seen = []
    ticks = itertools.count(10.0)
    res = fsm.run(
        scripted({"a": ["ok"], "b": ["ok"], "c": ["ok"]}),
        calls,
        on_transition=lambda *args: seen.append(args),
        clock=lambda: next(ticks),
    )
    assert calls == ["a", "b", "c"]
    assert res.path == ("a", "b", "c", "end_ok")
    assert (res.terminal, res.outcome, res.reason) == ("end_ok", "s", "end_ok")
    assert res.restart == "a"  # terminal restart defaults to the initial state
    assert res.relocate is False
    assert res.events == ("ok", "ok", "ok")
    assert seen == [("a", "ok", "b", 10.0), ("b", "ok", "c", 11.0), ("c", "ok", "end_ok", 12.0)]
    assert [t.t for t in res.transitions] == [10.0, 11.0, 12.0]


def test_error_transitions_and_restarts():
    fsm = StateMachine.from_dict(TABLE, "t")
    res = fsm.run(scripted({"a": ["ok"], "b": ["ok"], "c": ["crash"]}), [])
    got = (res.terminal, res.outcome, res.reason, res.restart)
    assert got == ("end_err", "e_r", "crashed", "b")

    res = fsm.run(scripted({"a": ["bad"], "b": [], "c": []}), [])
    assert (res.outcome, res.restart, res.relocate) == ("ignored", "a", True)
    assert res.path == ("a", "end_ignored")


def test_transition_restart_override():
    table = copy.deepcopy(TABLE)
    table["states"]["b"]["on"]["crash"] = {"to": "end_err", "restart": "a"}
    fsm = StateMachine.from_dict(table, "t")
    res = fsm.run(scripted({"a": ["ok"], "b": ["crash"], "c": []}), [])
    assert res.restart == "a"  # the transition's override beats the terminal's "b"
    res = fsm.run(scripted({"a": ["ok"], "b": ["ok"], "c": ["crash"]}), [])
    assert res.restart == "b"  # the terminal's own restart on the other path


def test_loops_and_start_state():
    fsm = StateMachine.from_dict(TABLE, "t")
    calls: list[str] = []
    res = fsm.run(scripted({"a": ["ok", "ok"], "b": ["retry", "ok"], "c": ["ok"]}), calls)
    assert calls == ["a", "b", "a", "b", "c"]
    assert res.outcome == "s"

    calls = []
    res = fsm.run(scripted({"a": [], "b": ["ok"], "c": ["ok"]}), calls, start="b")
    assert calls == ["b", "c"] and res.path[0] == "b"


def test_undeclared_event_is_rejected():
    fsm = StateMachine.from_dict(TABLE, "t")
    with pytest.raises(FSMError, match=r"'b' returned event 'oops'.*declared: ok, retry, crash"):
        fsm.run(scripted({"a": ["ok"], "b": ["oops"], "c": []}), [])
    with pytest.raises(FSMError, match="not an event name"):
        fsm.run({"a": lambda ctx: None, "b": lambda ctx: "ok", "c": lambda ctx: "ok"})


def test_handlers_checked_before_running():
    fsm = StateMachine.from_dict(TABLE, "t")
    calls: list[str] = []
    with pytest.raises(FSMError, match="no handler for state 'c'"):
        fsm.run(scripted({"a": ["ok"], "b": ["ok"]}), calls)
    assert calls == []  # nothing ran
    with pytest.raises(FSMError, match="handler given for an unknown state 'x'"):
        fsm.run({**scripted({"a": [], "b": [], "c": []}), "x": lambda c: "ok"}, calls)
    with pytest.raises(FSMError, match="handler given for a terminal 'end_ok'"):
        fsm.run({**scripted({"a": [], "b": [], "c": []}), "end_ok": lambda c: "ok"}, calls)
    with pytest.raises(FSMError, match="'end_ok' is a terminal"):
        fsm.run(scripted({"a": [], "b": [], "c": []}), calls, start="end_ok")
    # Starting at b does not need a's handler... but b can retry into a, so it does.
    with pytest.raises(FSMError, match="no handler for state 'a'"):
        fsm.run(scripted({"b": ["ok"], "c": ["ok"]}), calls, start="b")


def test_endless_cycle_is_stopped():
    fsm = StateMachine.from_dict(TABLE, "t")
    handlers = {"a": lambda c: "ok", "b": lambda c: "retry", "c": lambda c: "ok"}
    with pytest.raises(FSMError, match="no terminal state after 50 steps"):
        fsm.run(handlers, max_steps=50)


def test_handler_exceptions_propagate():
    fsm = StateMachine.from_dict(TABLE, "t")

    def boom(ctx):
        raise RuntimeError("sim exploded")

    with pytest.raises(RuntimeError, match="sim exploded"):
        fsm.run({"a": boom, "b": boom, "c": boom})


def _mutate(edit):
    table = copy.deepcopy(TABLE)
    edit(table)
    return table


MALFORMED = {
    "unknown state in a transition": (
        lambda t: t["states"]["c"]["on"].update(ok="end_okk"),
        r"state 'c', event 'ok': unknown state 'end_okk'",
    ),
    "unreachable state": (
        lambda t: t["states"].update(d={"on": {"ok": "end_ok"}}),
        r"state 'd' is unreachable from 'a'",
    ),
    "unreachable terminal": (
        lambda t: t["terminal"].update(end_never={"outcome": "e_p"}),
        r"state 'end_never' is unreachable",
    ),
    "dead-end state": (
        lambda t: t["states"]["c"].update(on={}),
        r"state 'c' has no transitions and is not terminal",
    ),
    "dead-end state (null)": (
        lambda t: t["states"].update(c=None),
        r"state 'c' has no transitions and is not terminal",
    ),
    "no terminal state": (lambda t: t.update(terminal={}), r"no terminal state"),
    "missing initial": (lambda t: t.pop("initial"), r"missing 'initial' state"),
    "unknown initial": (lambda t: t.update(initial="zz"), r"initial state 'zz' is not a state"),
    "terminal initial": (
        lambda t: t.update(initial="end_ok"),
        r"initial state 'end_ok' is a terminal",
    ),
    "trap cycle": (
        lambda t: (
            t["states"].update(
                b={"on": {"ok": "c", "retry": "a"}},
                c={"on": {"ok": "d"}},
                d={"on": {"ok": "c"}},
            )
            or t["states"]["a"]["on"].update(x="end_ok", y="end_err")
        ),
        r"state 'c' cannot reach any terminal",
    ),
    "unknown outcome": (
        lambda t: t["terminal"]["end_ok"].update(outcome="win"),
        r"terminal 'end_ok': outcome 'win' is not one of",
    ),
    "restart at a terminal": (
        lambda t: t["terminal"]["end_err"].update(restart="end_ok"),
        r"terminal 'end_err': restart 'end_ok' is a terminal",
    ),
    "relocate without re-estimation": (
        lambda t: t["terminal"]["end_ignored"].update(restart="b"),
        r"relocate needs restart at the initial state 'a'",
    ),
    "state and terminal": (
        lambda t: t["terminal"].update(c={"outcome": "s"}),
        r"'c' is both a state and a terminal",
    ),
    "unknown table key": (lambda t: t.update(stats={}), r"unknown key\(s\) \['stats'\]"),
    "unknown state key": (
        lambda t: t["states"]["a"].update(onn={}),
        r"state 'a': unknown key\(s\) \['onn'\]",
    ),
    "bad transition mapping": (
        lambda t: t["states"]["a"]["on"].update(ok={"target": "b"}),
        r"state 'a', event 'ok': expected a state name or",
    ),
    "restart on a non-terminal transition": (
        lambda t: t["states"]["a"]["on"].update(ok={"to": "b", "restart": "a"}),
        r"restart given on a transition to the non-terminal 'b'",
    ),
}


@pytest.mark.parametrize("kind", list(MALFORMED))
def test_malformed_tables_are_rejected(kind):
    edit, message = MALFORMED[kind]
    with pytest.raises(FSMError, match=message) as info:
        StateMachine.from_dict(_mutate(edit), "my.yaml")
    text = str(info.value)
    assert text.startswith("my.yaml: ") and "\n" not in text


def test_malformed_yaml_file(tmp_path):
    bad = tmp_path / "fsm.yaml"
    bad.write_text("initial: a\nstates: [unclosed\n")
    with pytest.raises(FSMError, match="malformed YAML"):
        StateMachine.from_yaml(bad)
    with pytest.raises(FSMError, match="not found"):
        StateMachine.from_yaml(tmp_path / "missing.yaml")


def test_default_table_is_the_papers():
    fsm = load_default()
    assert fsm.initial == "estimate_pose"
    # Paper, section 5.1, steps i to vii, on the all-ok path.
    order = ["estimate_pose", "sample_grasp", "plan", "approach", "close", "lift", "drop"]
    calls: list[str] = []

    def recorder(state):
        return lambda ctx: ctx.append(state) or "ok"

    handlers = {s: recorder(s) for s in fsm.states}
    res = fsm.run(handlers, calls)
    assert calls == order
    assert res.outcome == "s" and res.restart == "estimate_pose"
    terms = fsm.terminals
    assert {t.outcome for t in terms.values()} == set(OUTCOMES)
    # Errors restart at sample_grasp unless the object (may have) moved.
    assert terms["planner_collision_floor"].outcome == "e_p"
    assert terms["planner_collision_floor"].restart == "sample_grasp"
    assert terms["no_ik"].outcome == "ignored" and terms["no_ik"].restart == "sample_grasp"
    assert terms["pose_estimation_failed"].relocate is True
    for name in ("ft_collision", "supervisor_collision", "void_grasp", "slipped"):
        assert terms[name].outcome == "e_r" and terms[name].restart == "estimate_pose"
    assert fsm.next_state("drop", "failed") == "success_not_dropped"
    assert terms["success_not_dropped"].outcome == "s"  # a failed drop is no error
    assert fsm.doc("plan")


def test_default_table_error_path():
    fsm = load_default()
    script = {
        "estimate_pose": ["ok", "ok"],
        "sample_grasp": ["ok", "ok"],
        "plan": ["collision_object", "ok"],
        "approach": ["ok"],
        "close": ["void"],
        "lift": [],
        "drop": [],
    }
    handlers = scripted(script)
    first = fsm.run(handlers, [])
    assert (first.outcome, first.reason, first.restart) == (
        "e_p",
        "planner_collision_object",
        "sample_grasp",
    )
    second = fsm.run(handlers, [], start=first.restart)
    assert second.path == ("sample_grasp", "plan", "approach", "close", "void_grasp")
    assert (second.outcome, second.restart) == ("e_r", "estimate_pose")


def test_yaml_boolean_event_names_are_explained(tmp_path):
    path = tmp_path / "fsm.yaml"
    path.write_text(
        "initial: a\nstates:\n  a: {on: {ok: end, no: end}}\nterminal:\n  end: {outcome: s}\n"
    )
    with pytest.raises(FSMError, match=r"event False must be a non-empty string.*quote"):
        StateMachine.from_yaml(path)
    path.write_text(
        "initial: a\nstates:\n  a: {on: {ok: end, 'no': end}}\nterminal:\n  end: {outcome: s}\n"
    )
    assert StateMachine.from_yaml(path).events("a") == ("ok", "no")


def _returned_events(function: ast.FunctionDef, tables: dict[str, dict]) -> set[str]:
    """The event names a handler can return: string constants in its return statements (both
    arms of a conditional), and the values of a module-level table it returns an item of."""
    found: set[str] = set()

    def values(node) -> set[str]:
        if isinstance(node, ast.Constant) and isinstance(node.value, str):
            return {node.value}
        if isinstance(node, ast.IfExp):
            return values(node.body) | values(node.orelse)
        if isinstance(node, ast.Subscript) and isinstance(node.value, ast.Name):
            return set(tables[node.value.id].values())
        raise AssertionError(f"{function.name} returns {ast.unparse(node)}: not an event name")

    for node in ast.walk(function):
        if isinstance(node, ast.Return) and node.value is not None:
            found |= values(node.value)
    return found


def test_every_event_the_table_declares_is_returned_by_its_handler():
    """configs/fsm.yaml against graspexp/trial.py's handlers, read from the source: each state's
    declared events are exactly those its handler can return (no dead transition, no event
    the table would reject)."""
    tree = ast.parse(Path(graspexp.trial.__file__).read_text())
    tables = {
        t.id: ast.literal_eval(node.value)
        for node in tree.body
        if isinstance(node, ast.Assign) and isinstance(node.value, ast.Dict)
        for t in node.targets
    }
    assert set(tables["PLAN_EVENTS"]) == set(graspexp.planner.PLAN_STATUSES)
    (cls,) = [n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == "GraspTrials"]
    methods = {f.name: f for f in cls.body if isinstance(f, ast.FunctionDef)}
    (handlers,) = [
        n.value for n in ast.walk(methods["__init__"])
        if isinstance(n, ast.Assign) and ast.unparse(n.targets[0]) == "self.handlers"
    ]  # fmt: skip
    by_state = {k.value: v.attr for k, v in zip(handlers.keys, handlers.values, strict=True)}
    fsm = load_default()
    assert set(by_state) == set(fsm.states)
    for state, method in by_state.items():
        assert _returned_events(methods[method], tables) == set(fsm.events(state)), state
