"""run_graph: steps start only after what they need has succeeded, at most `slots` at once, and
a failure blocks only the steps that need it (threads, no backend)."""

import threading
import time

import pytest

from graspexp.run_graph import Step, first_line, run_steps


class Probe:
    """Steps that note when they start and end and how many run at once."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.events: list[tuple[str, str]] = []
        self.running = self.most = 0

    def step(self, label: str, after=(), fail: bool = False, s: float = 0.05) -> Step:
        def run() -> None:
            with self.lock:
                self.events.append(("start", label))
                self.running += 1
                self.most = max(self.most, self.running)
            time.sleep(s)
            with self.lock:
                self.running -= 1
                self.events.append(("end", label))
            if fail:
                raise RuntimeError(f"{label} broke\nsecond line")

        return Step(label, run, tuple(after))


def test_steps_wait_for_what_they_need_and_fill_the_slots():
    p = Probe()
    # two protocols: a -> b -> (c, d) and e -> f -> (g, h)
    steps = [p.step("a"), p.step("e"), p.step("b", [0]), p.step("f", [1]),
             p.step("c", [2]), p.step("d", [2]), p.step("g", [3]), p.step("h", [3])]  # fmt: skip
    lines = []
    assert run_steps(steps, 3, lines.append) == []
    order = list(p.events)
    for step in steps:
        for j in step.after:
            assert order.index(("end", steps[j].label)) < order.index(("start", step.label))
    assert p.most == 3  # c, d, g or h together: the slots are filled, never more
    assert lines[-1] == "  [8 of 8 steps ended, 0 running, 0 waiting]"


def test_a_failure_blocks_what_needs_it_and_nothing_else():
    p = Probe()
    steps = [p.step("a"), p.step("b", [0], fail=True), p.step("c", [1]), p.step("d", [2]),
             p.step("e", [0]), p.step("x")]  # fmt: skip
    lines = []
    assert run_steps(steps, 2, lines.append) == ["b"]
    ran = {label for kind, label in p.events if kind == "start"}
    assert ran == {"a", "b", "e", "x"}
    assert [line for line in lines if "FAILED" in line] == [
        next(line for line in lines if line.startswith("b: FAILED after "))
    ]
    assert any(line.endswith("RuntimeError: b broke") for line in lines)
    assert "c: not run: it needs b" in lines and "d: not run: it needs b" in lines


def test_a_step_may_need_only_steps_before_it():
    with pytest.raises(ValueError, match="needs a step not before it"):
        run_steps([Step("a", lambda: None, (0,))], 1, print)
    assert first_line(ValueError("one\ntwo")) == "ValueError: one"
