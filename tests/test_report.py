"""Counts and rates from trial records; the Figure 15 table in its three formats."""

import csv
import io
import json

import pytest

from graspexp import report
from graspexp.records import TrialRecord
from graspexp.report import Counts

# The rates printed in the paper's Figure 15, to check eqs. 17 and 18 against its own counts.
PAPER_RATES = {
    ("pan", "initial"): (0.091, 0.351),
    ("pan", "empirical"): (0.333, 0.538),
    ("pan", "best_achievable"): (0.543, 0.658),
    ("knife", "initial"): (0.102, 0.433),
    ("knife", "empirical"): (0.244, 0.395),
    ("knife", "best_achievable"): (0.283, 0.470),
    ("basket", "initial"): (0.104, 0.466),
    ("basket", "empirical"): (0.418, 0.617),
    ("basket", "best_achievable"): (0.571, 0.711),
}


@pytest.mark.parametrize(("key", "rates"), PAPER_RATES.items())
def test_rates_reproduce_the_papers_from_its_counts(key, rates):
    c = report.paper_counts(*key)
    assert c.r_rp == pytest.approx(rates[0], abs=5e-4)
    assert c.r_r == pytest.approx(rates[1], abs=5e-4)


def records(**n):
    out = []
    for outcome, k in n.items():
        out += [TrialRecord(outcome, f"{outcome}_why")] * k
    return out


def test_counts_and_reasons():
    recs = records(s=3, e_r=2, e_p=5, ignored=4)
    recs.append(TrialRecord("e_p", "planner_collision_floor"))
    summary = report.summarize(recs)
    assert (summary["s"], summary["e_r"], summary["e_p"], summary["ignored"]) == (3, 2, 6, 4)
    assert summary["r_rp"] == pytest.approx(3 / 11)
    assert summary["r_r"] == pytest.approx(3 / 5)
    assert summary["trials"] == 15
    assert summary["ignored_reasons"] == {"ignored_why": 4}
    assert summary["error_reasons"] == {"e_p_why": 5, "e_r_why": 2, "planner_collision_floor": 1}


def test_empty_rates_are_none_and_bad_outcomes_fail():
    assert Counts().r_rp is None and Counts().r_r is None
    with pytest.raises(ValueError, match="outcome 'success' is not one of"):
        Counts.of([TrialRecord("success", "why")])


def test_table_formats_agree():
    runs = [
        ("knife", "empirical", records(s=2, e_r=1)),
        ("pan", "initial", records(s=1, e_p=3)),
        ("pan", "initial", records(s=1)),  # a second run of the same row adds up
        ("mug", "initial", records(e_r=1)),  # an object the paper did not try
    ]
    rows = report.table_rows(runs)
    assert [(r.object, r.row) for r in rows] == [
        ("pan", "initial"),
        ("knife", "empirical"),
        ("mug", "initial"),
    ]
    assert rows[0].counts == Counts(s=2, e_p=3)
    as_json = json.loads(report.format_table(rows, "json"))
    assert as_json[0]["s"] == 2 and as_json[0]["paper"]["e_p"] == 1631
    assert as_json[2]["paper"] is None
    parsed = list(csv.DictReader(io.StringIO(report.format_table(rows, "csv"))))
    assert parsed[1]["r_r"] == str(2 / 3) and parsed[1]["paper_s"] == "100"
    md = report.format_table(rows, "markdown").splitlines()
    assert len(md) == 2 + len(rows)
    assert "| pan | initial densities | 2 | 0 | 3 | 0.400 | 1.000 | 200 | 370 | 1631 |" in md[2]
    with pytest.raises(ValueError, match="unknown table format"):
        report.format_table(rows, "xml")
