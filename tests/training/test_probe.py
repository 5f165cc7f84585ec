"""The probe: its fixed state set on every bundled road, and a trained quick run that agrees
with the advisor on more states than a random driver does."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from marl_attn.analysis.probe_tables import summary_line, table
from marl_attn.cli import main
from marl_attn.env.task import SITUATIONS
from marl_attn.scenario import bundled_scenarios, load_scenario
from marl_attn.training.probe import (
    EDGE,
    GAP,
    HEADING,
    KINDS,
    build_states,
    probe_run,
)
from marl_attn.world.epuck import BODY_RADIUS


@pytest.fixture(scope="module")
def paper_states():
    return build_states(load_scenario("paper"), n=60)


def test_the_state_set_is_fixed_and_covers_the_road_across_and_off_the_path(paper_states):
    st = paper_states
    again = build_states(load_scenario("paper"), n=60)
    assert np.array_equal(st.regions, again.regions) and np.array_equal(st.advisor, again.advisor)
    assert len(st) == 60 and [int((st.kind == k).sum()) for k in KINDS] == [20, 20, 20]
    assert set(st.situation) <= set(SITUATIONS) and set(st.advisor) <= set(range(5))
    hw = load_scenario("paper").track.lane_width  # half the two-lane road
    off = st.kind != "on_path"
    assert np.all(np.abs(st.lateral[off]) <= hw + EDGE + 1e-6)
    assert st.lateral[off].min() < -0.6 * hw and st.lateral[off].max() > 0.6 * hw, "both lanes"
    assert np.all(np.abs(st.heading[off]) <= HEADING + 1e-6)
    near = st.gap[st.kind == "near_robot"]
    assert np.all((near >= GAP[0] - 0.01) & (near <= GAP[1] + 0.01)), near
    # the advisor's own drive keeps right: on its path the robot is in lane 0 but when passing
    on = st.lateral[st.kind == "on_path"]
    assert np.mean(on < 0) > 0.7 and np.all(np.abs(on) < hw - BODY_RADIUS + 0.01)
    assert st.regions.shape == (60, 6, 4) and st.ir.shape == (60, 8)
    assert st.regions.min() >= 0 and st.regions.sum(axis=2).max() <= 1 + 1e-5, "fractions"
    assert st.ir.min() >= 0 and st.ir.max() <= 1


@pytest.mark.parametrize("name", [n for n in bundled_scenarios() if n != "paper-original"])
def test_every_bundled_road_has_a_state_set_with_robots_near(name):
    st = build_states(load_scenario(name), n=30)
    assert len(st) == 30
    assert any(s.startswith("obstacle_near") for s in st.situation), set(st.situation)
    assert len(set(st.advisor)) >= 3, "the advisor steers both ways and goes ahead"
    assert all(math.isfinite(g) for g in st.gap)


def test_a_trained_quick_run_agrees_with_the_advisor_more_than_a_random_driver(quick_run):
    out, summary = quick_run
    result = probe_run(out)
    ag = result["agreement"]
    assert result["states"] == 90 and sum(result["counts"][k] for k in KINDS) == 90
    assert sum(result["counts"].get(s, 0) for s in SITUATIONS) == 90
    for policy in ("all_ldes", "acl", "full_observer", "full_observer_shared"):
        assert ag[policy]["all"] > ag["random"]["all"] + 0.1, (policy, ag[policy], ag["random"])
    assert 0.1 < ag["random"]["all"] < 0.35, "a random one of five"
    cons = result["acl_consultations"]["all"]
    assert 1.0 <= cons <= 7.0
    assert result["seconds"] < 60
    for policy, t in result["turns"].items():  # turning mistakes are some of the misses
        bad = t["missed_turn"]["all"] + t["opposite_turn"]["all"]
        assert bad <= 1 - ag[policy]["all"] + 1e-9, policy
    on_disk = json.loads((out / "probe.json").read_text())
    assert on_disk["agreement"] == ag
    report = (out / "report.md").read_text()
    assert summary_line(result) in report and table(result)[2] in report
    assert summary["probe"]["states"] == 90, "the main job probed the run too"
    assert summary["probe"]["agreement"] == ag, "the same states, the same trained policies"


def test_the_probe_command_prints_its_table_and_summary(quick_run, capsys):
    out, _ = quick_run
    assert main(["probe", str(out), "--states", "30"]) == 0
    text = capsys.readouterr().out
    assert "| seven-LDE product |" in text and "| ACL consultations / decision |" in text
    assert "| policy | missed turn: all | missed turn: on_path |" in text
    assert "Probe (30 states labelled by the scripted advisor" in text
    assert f"wrote {out}/probe.json" in text
    assert main(["probe", str(out / "nosuch")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("marl-attn probe: ") and err.count("\n") == 1, err


def test_turning_mistakes_are_counted_against_the_advisors_turns():
    from marl_attn.training.probe import _misses

    label = np.array([1, 1, 2, 2, 0, 0])  # left, left, right, right, fast, fast
    chosen = np.array([1, 0, 1, 3, 2, 0])
    kind = np.array(["on_path", "on_path", "off_path", "off_path", "near_robot", "near_robot"])
    got = _misses(chosen, label, kind)
    # missed: state 1 (fast for left) and 3 (medium for right); opposite: state 2
    assert got["missed_turn"] == {"all": 2 / 6, "on_path": 0.5, "off_path": 0.5,
                                  "near_robot": 0.0}  # fmt: skip
    assert got["opposite_turn"]["all"] == 1 / 6 and got["opposite_turn"]["off_path"] == 0.5
