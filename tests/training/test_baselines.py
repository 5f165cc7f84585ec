"""Every baseline at its own best: the scenario's baselines section, the full observer's own
run in the main job, the report's rows and the recipe of each."""

from __future__ import annotations

import json

import pytest

from marl_attn.scenario import ScenarioError, load_scenario
from marl_attn.training.baselines import baseline_dir, load_baselines
from marl_attn.training.main_job import departures, recipes
from marl_attn.training.runner import read_metrics

OWN = {"name": "test", "set": {"phases.phase2_min_episodes": 1, "phases.phase2_max_episodes": 2}}


def test_a_baselines_recipe_changes_only_its_own_scenario():
    sc = load_scenario("paper")
    fo = sc.baseline_scenario("full_observer")
    assert fo.phases.advisor_excursions.probability == 0 and fo.baselines == {}
    assert fo.phases.phase2_max_episodes == 0 and fo.phases.advisor_labels == [3]
    assert sc.phases.phase2_max_episodes == 0, "the scenario's own recipe is left as it is"
    assert fo.track == sc.track and fo.obstacles == sc.obstacles and fo.episode == sc.episode
    assert load_scenario("winding").baseline_scenario("acl") is None


@pytest.mark.parametrize(
    "recipe, message",
    [
        ({"name": "x", "set": {"robot.ir_noise": False}},
         "robot.ir_noise: a baseline's recipe sets learner.* or phases.* fields only"),
        ({"name": "x", "set": {"phases.evaluation_episodes": 3}},
         "phases.evaluation_episodes: set by the main job for every policy, not per baseline"),
        ({"name": "x", "set": {"phases.phase2_min_episodes": 9}},
         "baselines.full_observer.set makes an invalid scenario: phases: phase2_min_episodes 9 "
         "exceeds phase2_max_episodes 0"),
        ({"name": "x", "set": {"learner.vision.nosuch": 1}},
         "baselines.full_observer.set makes an invalid scenario: learner.vision.nosuch: Extra"),
        ({"set": {}}, "baselines.full_observer.name"),
    ],
)  # fmt: skip
def test_a_wrong_recipe_is_one_line(recipe, message):
    with pytest.raises(ScenarioError) as info:
        load_scenario("crowded", **{"baselines": {"full_observer": recipe}})
    assert len(info.value.problems) == 1 and message in info.value.problems[0], info.value


def test_the_quick_run_trains_the_full_observer_with_its_own_recipe(quick_run):
    out, summary = quick_run
    own = baseline_dir(out, "full_observer")
    phases = [m["phase"] for m in read_metrics(own)]
    quick = load_scenario("paper").phases.quick
    assert phases == [1] * quick.phase1_episodes, "the recipe has no phase 2, --quick neither"
    fo_scenario = json.loads((own / "scenario.json").read_text())
    assert fo_scenario["phases"]["advisor_excursions"]["probability"] == 0
    assert json.loads((own / "checkpoint" / "lde_mn.npz").read_text()) == {"baseline": "Inert"}
    assert [m["phase"] for m in read_metrics(out)].count(2) == quick.phase2_episodes
    # two full observers, each evaluated on the same episodes: the own recipe's and the other
    fo, shared = summary["full_observer"], summary["full_observer_shared"]
    assert fo["episodes"] == shared["episodes"] == quick.evaluation_episodes
    assert fo["consultations_per_motor_step"] == shared["consultations_per_motor_step"] == 7.0
    run = summary["run"]
    assert run["recipes"]["full_observer"] == "its own: phase 1 without excursions " \
        "(baselines.full_observer)"
    assert run["recipes"]["full_observer_shared"] == "the scenario's (paper), phases 1-2"
    assert run["baseline_seconds"]["full_observer"] > 0
    report = (out / "report.md").read_text()
    assert "| full observer, the scenario's recipe |" in report
    assert "| its own: phase 1 without excursions (baselines.full_observer) |" in report
    loaded = load_baselines(load_scenario("paper"), out, 0)
    assert set(loaded) == {"full_observer"}
    for key, value in summary["bar"].items():
        assert key in ("policy", "motor_reward_per_step", "acl_gap") and value is not None
    best = max(("full_observer", "full_observer_shared", "all_ldes"),
               key=lambda p: summary[p]["motor_reward_per_step"])  # fmt: skip
    assert summary["bar"]["policy"] == best


def test_every_policy_reports_its_failures_with_a_wilson_interval(quick_run):
    _, summary = quick_run
    for policy in ("acl", "full_observer", "advisor", "all_ldes", "fixed_attention"):
        f = summary[policy]["failures"]
        fails = sum(n for end, n in summary[policy]["ends"].items()
                    if end in ("collision", "off_road"))  # fmt: skip
        assert f["failures"] == fails and f["episodes"] == summary[policy]["episodes"]
        lo, hi = f["ci95"]
        assert 0.0 <= lo <= f["rate"] <= hi <= 1.0


def test_recipes_name_each_rows_recipe():
    plain = recipes(load_scenario("paper-original"))
    assert plain["full_observer"] == "the scenario's (paper-original), phases 1-2"
    assert "full_observer_shared" not in plain
    assert plain["advisor"].startswith("none")


def test_the_papers_own_variant_lists_none_of_the_recipes_departures():
    paper = departures(load_scenario("paper-original"))
    assert not any("phase 2" in d or "labels" in d or "calibration" in d or "product-aware" in d
                   or "excursions" in d for d in paper), paper  # fmt: skip
    assert load_scenario("paper-original").track == load_scenario("paper").track
    assert load_scenario("paper-original").obstacles == load_scenario("paper").obstacles
    assert load_scenario("paper-original").robot == load_scenario("paper").robot
    assert load_scenario("paper-original").episode == load_scenario("paper").episode


def test_the_bundled_evaluation_has_twenty_episodes_and_the_quick_one_fewer():
    for name in ("paper", "winding", "crowded"):
        ph = load_scenario(name).phases
        assert ph.evaluation_episodes == 20 and ph.quick.evaluation_episodes < 20


def test_without_a_phase_2_the_own_run_learns_as_beside_seven_ldes(tmp_path):
    """Phase 1 only: the LDEs of the own run are inert, and the full observer's lessons (and
    so its learner, bit for bit) are those it gets beside seven learning LDEs."""
    import numpy as np

    from marl_attn.training.baselines import Inert, train_baselines
    from marl_attn.training.runner import Runner

    sc = load_scenario("paper", **{
        "episode.max_motor_steps": 40, "phases.phase1_episodes": 2,
        "baselines": {"full_observer": {"name": "no excursions", "set": {
            "phases.advisor_excursions.probability": 0, "phases.phase2_min_episodes": 0,
            "phases.phase2_max_episodes": 0}}},
    })  # fmt: skip
    trained = train_baselines(sc, tmp_path / "run", seed=3, quick=False)
    ck = baseline_dir(tmp_path / "run", "full_observer") / "checkpoint"
    assert json.loads((ck / "lde_mn.npz").read_text()) == {"baseline": "Inert"}
    own = trained["full_observer"]["agent"]
    beside = Runner(sc.baseline_scenario("full_observer"), tmp_path / "beside", seed=3)
    assert not any(isinstance(beside.agents[a], Inert) for a in beside.agents)
    beside.run(pause_at=3)
    beside.env.close()
    a, b = own.save(tmp_path / "own.npz"), beside.agents["full_observer"].save(tmp_path / "b.npz")
    with np.load(a) as x, np.load(b) as y:
        assert sorted(x.files) == sorted(y.files)
        for k in x.files:
            assert np.array_equal(x[k], y[k]), k
    again = train_baselines(sc, tmp_path / "run", seed=3, quick=False)  # finished: loaded
    assert len(read_metrics(baseline_dir(tmp_path / "run", "full_observer"))) == 2
    assert again["full_observer"]["agent"].learner.updates == own.learner.updates > 0


def test_evaluate_again_reads_the_full_observers_own_run(quick_run, capsys):
    from marl_attn.cli import main

    out, summary = quick_run
    before = json.loads((out / "summary.json").read_text())
    assert main(["evaluate", str(out)]) == 0
    assert capsys.readouterr().out.endswith(f"wrote {out / 'report.md'}\n"), "no fixed-start note"
    after = json.loads((out / "summary.json").read_text())
    for policy in ("full_observer", "full_observer_shared"):
        assert after[policy]["motor_reward_per_step"] == before[policy]["motor_reward_per_step"]
    assert after["probe"] == before["probe"], "the report keeps the probe"
    assert "## Probe" in (out / "report.md").read_text()
