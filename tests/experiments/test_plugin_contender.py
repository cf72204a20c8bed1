"""A contender is one registry entry: every list, the CLI and the report follow from it."""

import json

from agents.contenders import REGISTRY, Contender, lists
from baselines.dob import DOBGains, default_observer
from experiments.cli.main import main
from experiments.compensators import colour, is_learned, label, make_compensator, report_pairs


def _half_observer(scale):
    comp = default_observer(scale, DOBGains(gain_xy=0.5))
    comp.name = "half-dob"
    return comp


ENTRY = Contender("half-dob", _half_observer, "half observer", "navy", False, (("dob", -1),),
                  "the observer cancelling half of its horizontal estimate", default=True,
                  reference=True)


def test_plugin_a_contender_added_in_one_entry_joins_every_list(monkeypatch):
    before = lists()
    monkeypatch.setitem(REGISTRY, ENTRY.name, ENTRY)
    after = lists()
    assert after.default == (*before.default, "half-dob")
    assert after.references == (*before.references, "half-dob")
    assert after.hand_designed_defaults == (*before.hand_designed_defaults, "half-dob")
    assert after.report_order[0] == ("half-dob", "dob")  # rank -1: stated first
    assert after.report_order[1:] == before.report_order
    assert (label("half-dob"), colour("half-dob", 0), is_learned("half-dob")) == \
        ("half observer", "navy", False)
    assert make_compensator("half-dob").gains.gain_xy == 0.5


def test_plugin_a_contender_added_in_one_entry_flies_in_compare(monkeypatch, tmp_path):
    monkeypatch.setitem(REGISTRY, ENTRY.name, ENTRY)
    assert report_pairs()[0] == ("half-dob", "dob")
    out = tmp_path / "cmp"
    assert main(["compare", "--compensators", "zero", "dob", "half-dob", "--scenarios",
                 "hover", "--episodes", "2", "--no-map", "--out", str(out)]) == 0
    paired = json.loads((out / "paired.json").read_text())
    assert {(p["compensator"], p["against"]) for p in paired} == {
        ("dob", "zero"), ("half-dob", "zero"), ("half-dob", "dob")}
    report = (out / "report.md").read_text()
    assert "half observer vs dob" in report or "half observer better than dob" in report or \
        "half observer worse than dob" in report
