"""graspexp compare: a run's rates against another's 95% intervals."""

from __future__ import annotations

import json
import math

import pytest
from typer.testing import CliRunner

from graspexp.cli import app
from graspexp.errors import ConfigError
from graspexp.rate_compare import (
    Rate,
    compare_runs,
    pooled,
    rates,
    read_summary,
    two_proportion_p,
)


def _summary(s, e_r, e_p, ignored, **reasons):
    return {
        "object": "pan", "mode": "initial", "seed": 0, "trials": s + e_r + e_p + ignored,
        "s": s, "e_r": e_r, "e_p": e_p, "ignored": ignored,
        "error_reasons": {k: v for k, v in reasons.items() if k != "no_ik"},
        "ignored_reasons": {"no_ik": ignored},
    }  # fmt: skip


def test_the_rates_are_figure_15s_and_each_reasons_share():
    r = rates(_summary(20, 80, 300, 600, ft_collision=50, void_grasp=30, planner_no_path=300))
    assert r["r_rp"].value == pytest.approx(20 / 400) and r["r_r"].value == pytest.approx(0.2)
    assert r["ignored"].value == pytest.approx(0.6) and r["no_ik"].k == 600
    assert r["ft_collision"].value == pytest.approx(0.05) and r["ft_collision"].n == 1000
    lo, hi = r["r_r"].interval
    assert lo < 0.2 < hi


def test_the_same_rates_are_inside_and_a_moved_one_is_not():
    a = _summary(20, 80, 300, 600, ft_collision=50, void_grasp=30)
    lines, outside = compare_runs(a, a)
    assert outside == 0 and lines[-1].startswith("9 of 9 rates of B inside")
    b = _summary(20, 160, 220, 600, ft_collision=130, void_grasp=30, slipped=5)
    lines, outside = compare_runs(a, b)
    row = {line.split()[0]: line for line in lines[2:-1]}
    assert row["ft_collision"].endswith("OUTSIDE") and row["void_grasp"].endswith("inside")
    # A reason only B gave is 0 in A: its interval [0, ~0.004] leaves B's 0.005 outside.
    assert row["slipped"].endswith("OUTSIDE")
    assert outside == sum(line.endswith("OUTSIDE") for line in lines)


def test_the_two_proportion_test():
    x, y = Rate("x", 238, 2000), Rate("x", 210, 2000)
    pooled = 448 / 4000
    z = (238 - 210) / 2000 / math.sqrt(pooled * (1 - pooled) * 2 / 2000)
    assert two_proportion_p(x, y) == pytest.approx(math.erfc(z / math.sqrt(2)))
    assert two_proportion_p(x, x) == pytest.approx(1.0)
    assert two_proportion_p(Rate("x", 0, 10), Rate("x", 0, 20)) == 1.0
    assert two_proportion_p(Rate("x", 10, 1000), Rate("x", 100, 1000)) < 1e-6


def test_the_command_exits_1_when_a_rate_moved_and_names_a_bad_folder(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for folder, summary in ((a, _summary(20, 80, 300, 600)), (b, _summary(60, 40, 300, 600))):
        folder.mkdir()
        (folder / "summary.json").write_text(json.dumps(summary))
    runner = CliRunner()
    same = runner.invoke(app, ["compare", str(a), str(a / "summary.json")])
    assert same.exit_code == 0 and "inside" in same.output
    moved = runner.invoke(app, ["compare", str(a), str(b)])
    assert moved.exit_code == 1 and "OUTSIDE" in moved.output
    with pytest.raises(ConfigError, match="no such file"):
        read_summary(tmp_path / "missing")
    (tmp_path / "bad.json").write_text(json.dumps({"s": 1}))
    with pytest.raises(ConfigError, match="not a run's summary"):
        read_summary(tmp_path / "bad.json")


def test_runs_pool_by_summing_their_counts(tmp_path):
    one = _summary(10, 40, 150, 300, ft_collision=30)
    two = _summary(10, 40, 150, 300, ft_collision=20, slipped=2)
    two["seed"] = 1
    both = pooled([one, two])
    assert both["trials"] == 1000 and both["s"] == 20 and both["seed"] == "0+1"
    assert both["error_reasons"] == {"ft_collision": 50, "slipped": 2}
    assert both["ignored_reasons"] == {"no_ik": 600} and both["object"] == "pan"
    folders = []
    for i, summary in enumerate((one, two)):
        folder = tmp_path / f"run{i}"
        folder.mkdir()
        (folder / "summary.json").write_text(json.dumps(summary))
        folders.append(str(folder))
    result = CliRunner().invoke(app, ["compare", ",".join(folders), folders[0]])
    assert "1000 trials, seed 0+1" in result.output and "500 trials, seed 0" in result.output
