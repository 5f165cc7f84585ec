"""``learner.per_lde``: one LDE's own hyperparameters over its kind's section."""

from __future__ import annotations

import pytest

from marl_attn.agents.factory import default_agents
from marl_attn.scenario.io import ScenarioError, bundled_dir, load
from marl_attn.training.main_job import departures


def test_an_ldes_own_fields_override_its_kinds_and_only_its_own():
    s = load(
        "paper",
        {"learner.per_lde.lde_mn.k_max": 600, "learner.per_lde.lde_mn.ensemble_boost": 0,
         "learner.per_lde.lde_ir.sigma0": 0.2},  # fmt: skip
    )
    agents = default_agents(s, agents=["lde_mn", "lde_ln", "lde_ir", "full_observer"])
    mn, ln, ir = agents["lde_mn"], agents["lde_ln"], agents["lde_ir"]
    # the paper scenario's learner.vision / learner.ir: k_max 300, ensemble_boost 0.5
    assert (mn.learner.p.k_max, mn.ensemble_boost) == (600, 0.0)
    assert (ln.learner.p.k_max, ln.ensemble_boost) == (300, 0.5)
    assert mn.learner.p.sigma0 == ln.learner.p.sigma0 == 0.04  # the vision default, untouched
    assert (ir.learner.p.k_max, ir.learner.p.sigma0, ir.ensemble_boost) == (300, 0.2, 0.5)
    assert agents["full_observer"].learner.p.k_max == 600  # its own default, not lde_mn's
    assert s.learner.lde_hyper("lde_rf") == {"k_max": 300, "ensemble_boost": 0.5}


def test_without_per_lde_the_agents_are_those_of_the_kind_sections():
    plain = default_agents(load("paper"), agents=["lde_mn"])["lde_mn"]
    assert (plain.learner.p.k_max, plain.ensemble_boost) == (300, 0.5)


def test_the_report_names_each_ldes_own_hyperparameters():
    lines = departures(load("paper", {"learner.per_lde.lde_mn.k_max": 600}))
    own = [line for line in lines if "learner.per_lde" in line]
    assert own == [
        "lde_mn learns with its own hyperparameters (k_max 600; learner.per_lde), the other "
        "vision LDEs with those of learner.vision; the paper's LDEs share one learner"
    ]
    assert not [line for line in departures(load("paper")) if "per_lde" in line]


def test_an_own_field_equal_to_the_kinds_is_no_departure():
    same = departures(load("paper", {"learner.per_lde.lde_mn.ensemble_boost": 0.5,
                                     "learner.per_lde.lde_mn.k_max": 600}))  # fmt: skip
    own = [line for line in same if "learner.per_lde" in line]
    assert own == [
        "lde_mn learns with its own hyperparameters (k_max 600; learner.per_lde), the other "
        "vision LDEs with those of learner.vision; the paper's LDEs share one learner"
    ]
    only_same = departures(load("paper", {"learner.per_lde.lde_ir.ensemble_boost": 0.5}))
    assert not [line for line in only_same if "per_lde" in line], only_same
    ir = [line for line in departures(load("paper", {"learner.per_lde.lde_ir.sigma0": 0.2}))
          if "learner.per_lde" in line]  # fmt: skip
    assert ir == ["lde_ir learns with its own hyperparameters (sigma0 0.2; learner.per_lde), "
                  "over those of learner.ir; the paper's LDEs share one learner"]  # fmt: skip


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        (
            "learner.per_lde.lde_xx.k_max",
            600,
            "override: learner.per_lde.lde_xx: must be one of 'lde_mn', 'lde_ln', 'lde_rn', "
            "'lde_mf', 'lde_lf', 'lde_rf' or 'lde_ir' (got 'lde_xx')",
        ),
        ("learner.per_lde.lde_mn.kmax", 600, "override: learner.per_lde.lde_mn.kmax: unknown key"),
        (
            "learner.per_lde.lde_mn.k_max",
            0,
            "override: learner.per_lde.lde_mn.k_max: must be at least 1 (got 0)",
        ),
    ],
)
def test_a_bad_per_lde_entry_is_one_line_naming_it(key, value, message):
    with pytest.raises(ScenarioError) as err:
        load("paper", {key: value})
    assert len(err.value.problems) == 1
    assert err.value.problems[0].startswith(message)


def test_per_lde_in_a_scenario_file(tmp_path):
    base = tmp_path / "s.yaml"
    paper = (bundled_dir() / "paper.yaml").read_text()
    base.write_text(paper.replace(
        "  ir: {k_max: 300, ensemble_boost: 0.5}\n",
        "  ir: {k_max: 300, ensemble_boost: 0.5}\n  per_lde:\n    lde_mf: {k_max: 50}\n",
    ))  # fmt: skip
    s = load(base)
    assert s.learner.lde_hyper("lde_mf") == {"k_max": 50, "ensemble_boost": 0.5}
    assert s.learner.lde_hyper("lde_mn") == {"k_max": 300, "ensemble_boost": 0.5}
