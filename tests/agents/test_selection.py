"""The one selection rule: guard first, then the lowest score, then the earlier candidate."""

import math
import subprocess
from pathlib import Path

import pytest

from agents.selection import RULE, select

ROOT = Path(__file__).resolve().parents[2]


def _pick(rows, ref):
    return select(rows, ref, score=lambda r: r[0], success=lambda r: r[1])


def test_the_guard_comes_first_then_the_lowest_score():
    rows = [(0.70, 1.0), (0.60, 0.99), (0.65, 1.0)]
    assert _pick(rows, 1.0) == (0.65, 1.0)       # 0.60 is less successful than bare IBS
    assert _pick(rows, 0.99) == (0.60, 0.99)
    assert _pick(rows, 1.01) == (0.60, 0.99)     # none passes: the lowest of all


def test_ties_go_to_the_earlier_candidate():
    first, second = [0.5, 1.0], [0.5, 1.0]     # equal, but not the same object
    assert _pick([first, second], 1.0) is first
    assert _pick([[0.7, 1.0], first, second], 1.0) is first


def test_nan_scores_are_never_chosen_and_a_nan_reference_turns_the_guard_off():
    rows = [(math.nan, 1.0), (0.8, 0.5), (0.9, 1.0)]
    assert _pick(rows, 1.0) == (0.9, 1.0)
    assert _pick(rows, math.nan) == (0.8, 0.5)
    with pytest.raises(ValueError, match="every one is NaN"):
        _pick([(math.nan, 1.0)], 1.0)
    with pytest.raises(ValueError, match="no candidate"):
        _pick([], 1.0)
    with pytest.raises(ValueError, match="a score must be a number"):
        _pick([("x", 1.0)], 1.0)


def test_every_chooser_of_the_tree_uses_it():
    from experiments.study import sweep_scores, tune

    trials = [{"number": 0, "value": 0.5, "success_rate": 1.0},
              {"number": 1, "value": 0.5, "success_rate": 1.0}]
    assert tune.guarded_best(trials, 1.0)["number"] == 0
    assert RULE in sweep_scores.SHIPPING_RULE or "agents.selection.RULE" in \
        sweep_scores.SHIPPING_RULE


def test_the_rule_is_written_once():
    """Its words appear in agents/selection.py alone (docs link to it)."""
    hits = subprocess.run(["git", "grep", "-l", "-F", "ties: the earlier checkpoint or trial",
                           "--", "*.py", "*.md", ":(exclude)tests"], cwd=ROOT,
                          capture_output=True, text=True)
    assert hits.stdout.split() == ["agents/selection.py"], hits.stdout
