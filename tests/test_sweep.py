"""`graspexp reproduce --seeds N`: one reproduction per seed, and each rate's mean, 95% interval
across seeds and pooled rate computed from their logs (the stand-in robot of test_reproduce)."""

import json

import numpy as np
import pytest
from scipy import stats

from graspexp import experiment, sweep
from graspexp.errors import GraspexpError
from graspexp.log import read_trials
from graspexp.records import MODES
from graspexp.report import PAPER_COUNTS, Counts
from tests.test_reproduce import _initial, _quick_config, make_fake

SEEDS = (3, 4, 5)


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sweep")
    out = tmp / "out"
    for s in SEEDS:
        _initial(experiment.density_path(out / f"seed_{s}" / "pan", "initial"), seed=s)
    path = sweep.sweep(out, SEEDS, config=_quick_config(tmp), quick=True, progress=False,
                       runner=make_fake, command="test")  # fmt: skip
    return out, path


def test_each_seed_is_a_reproduction_of_its_own(swept):
    out, path = swept
    assert path == out / "sweep.md"
    for s in SEEDS:
        manifest = json.loads((out / f"seed_{s}" / "reproduce.json").read_text())
        assert manifest["seed"] == s
        assert (out / f"seed_{s}" / "report.md").is_file()
    first = [r.seed for r in read_trials(out / "seed_3/pan/initial/trials.mcap")]
    other = [r.seed for r in read_trials(out / "seed_4/pan/initial/trials.mcap")]
    assert first[:5] != other[:5]  # the seeds' trials differ


def test_the_spread_is_the_seeds_rates_mean_and_t_interval(swept):
    out, _ = swept
    data = json.loads((out / "sweep.json").read_text())
    assert data["seeds"] == list(SEEDS)
    assert [(e["object"], e["row"]) for e in data["rows"]] == [("pan", m) for m in MODES]
    for e in data["rows"]:
        counts = [Counts.of(read_trials(out / f"seed_{s}" / "pan" / e["row"] / "trials.mcap"))
                  for s in SEEDS]  # fmt: skip
        rr = np.array([c.r_r for c in counts])
        got = e["r_r"]
        assert [got["per_seed"][str(s)] for s in SEEDS] == pytest.approx(list(rr))
        half = stats.t.ppf(0.975, 2) * rr.std(ddof=1) / np.sqrt(3)
        assert got["spread"]["mean"] == pytest.approx(rr.mean())
        lo, hi = got["spread"]["ci95"]
        assert lo == pytest.approx(max(0.0, rr.mean() - half))
        assert hi == pytest.approx(min(1.0, rr.mean() + half))
        s = sum(c.s for c in counts)
        assert got["pooled"] == pytest.approx(s / sum(c.s + c.e_r for c in counts))
        paper = PAPER_COUNTS["pan"].get(e["row"])  # none for graspexp's discriminative row
        if paper is None:
            assert e["row"] == "discriminative" and got["paper"] is None
        else:
            assert got["paper"] == pytest.approx(paper[0] / (paper[0] + paper[1]))
    text = (out / "sweep.md").read_text()
    assert "over 3 seeds" in text and "| pan | initial densities |" in text


def test_a_sweep_needs_two_seeds(tmp_path):
    with pytest.raises(GraspexpError, match="at least 2 seeds"):
        sweep.sweep(tmp_path, [1])
    assert sweep.spread([0.2, 0.4])["ci95"][0] == 0.0  # clipped: t(1) is wide
