"""The three-phase runner: the quick main job, checkpoints, a real kill and resume, plug-ins."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from marl_attn.scenario import load_scenario
from marl_attn.training.baselines import FixedConsultations
from marl_attn.training.runner import Runner, read_metrics

ROOT = Path(__file__).resolve().parents[2]


def test_quick_main_job_writes_report_summary_and_figures(quick_run):
    out, summary = quick_run
    for name in ("report.md", "summary.json", "fig4_reward.png", "fig5_histogram.png",
                 "acl_drive.gif",
                 "metrics.jsonl", "scenario.json", "checkpoint/state.json",
                 "checkpoint/acl.npz", "checkpoint/lde_ir.npz"):  # fmt: skip
        assert (out / name).exists(), f"{name} missing in {sorted(os.listdir(out))}"
    on_disk = json.loads((out / "summary.json").read_text())
    for policy in ("acl", "full_observer", "fusion", "advisor", "random", "fixed_attention",
                   "random_attention"):  # fmt: skip
        assert policy in on_disk, policy
        assert on_disk[policy]["motor_steps"] > 0
    assert on_disk["full_observer"]["consultations_per_motor_step"] == 7.0
    fo = on_disk["full_observer"]
    assert fo["adjusted_total_per_step"] == pytest.approx(fo["motor_reward_per_step"] - 14.0)
    assert 1.0 <= on_disk["acl"]["consultations_per_motor_step"] <= 7.0
    assert on_disk["fixed_attention"]["consultations_per_motor_step"] == pytest.approx(3.0)
    assert on_disk["advisor"]["collisions_per_episode"] == 0
    report = (out / "report.md").read_text()
    assert "Fig. 4" in report and "Departures from the paper" in report
    from marl_attn.analysis.report import episode_ends

    acl = on_disk["acl"]
    assert sum(acl["ends"].values()) == acl["episodes"]
    assert sum(sum(row.values()) for row in acl["end_situations"].values()) == acl["episodes"]
    assert f"| {acl['collisions_per_episode']:.2f} | {episode_ends(acl)} |" in report
    from marl_attn.analysis.movie import frame_count

    assert frame_count(out / "acl_drive.gif") >= 5, "the GIF shows the ACL driving"
    assert summary["acl"] == on_disk["acl"]


def test_quick_schedule_runs_every_phase_in_order(quick_run):
    out, _ = quick_run
    phases = [m["phase"] for m in read_metrics(out)]
    sc = load_scenario("paper").phases.quick
    cal = 1  # the bundled recipe's calibration episodes, at most one with --quick
    assert phases == [1] * sc.phase1_episodes + [2] * sc.phase2_episodes + [3] * (
        sc.phase3_episodes + cal
    )
    assert [m.get("calibration", False) for m in read_metrics(out)][-2:] == [False, True]
    p3 = [m for m in read_metrics(out) if m["phase"] == 3]
    assert all(sum(m["histogram"]) == m["motor_steps"] for m in p3), "a decision per motor step"
    assert all(m["consultations"] >= m["motor_steps"] for m in p3), "the gist every decision"


def test_an_existing_run_is_not_overwritten(quick_run):
    out, _ = quick_run
    with pytest.raises(FileExistsError, match="--resume"):
        Runner(load_scenario("paper"), out, quick=True).run()


def test_a_users_acl_plugs_into_the_runner(tmp_path):
    fixed = FixedConsultations(["lde_mn", "lde_ir"])
    runner = Runner(load_scenario("paper"), tmp_path / "r", seed=1, quick=True,
                    agents={"acl": fixed})  # fmt: skip
    runner.run()
    p3 = [m for m in read_metrics(tmp_path / "r") if m["phase"] == 3]
    assert p3 and all(m["consultations_per_motor_step"] == pytest.approx(2.0) for m in p3)


SCENARIO = """
name: resume-test
track:
  control_points: [[0.0, 0.0], [0.8, -0.05], [1.5, 0.1], [1.95, 0.5], [1.9, 1.05], [1.45, 1.25],
                   [1.05, 1.0], [0.65, 0.95], [0.35, 1.4], [-0.2, 1.5], [-0.6, 1.1],
                   [-0.55, 0.45]]
obstacles:
  - {arc_length: 1.6, lane: 0}
phases:
  checkpoint_every: 1
  quick: {phase1_episodes: 2, phase2_episodes: 1, phase3_episodes: 4, max_motor_steps: 120}
"""


def _train_cmd(scenario: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "marl_attn.cli", "train", str(scenario), "--quick",
            "--seed", "5", "--out", str(out), "--no-progress", *extra]  # fmt: skip


def test_a_run_killed_mid_phase_and_resumed_writes_the_same_metrics(tmp_path):
    scenario = tmp_path / "resume.yaml"
    scenario.write_text(SCENARIO)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    whole = tmp_path / "whole"
    subprocess.run(_train_cmd(scenario, whole), check=True, env=env, capture_output=True,
                   timeout=300)  # fmt: skip
    cut = tmp_path / "cut"
    child = subprocess.Popen(_train_cmd(scenario, cut), env=env, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)  # fmt: skip
    metrics = cut / "metrics.jsonl"
    deadline = time.monotonic() + 240
    # Kill it in phase 3, after at least one phase-3 checkpoint.
    while time.monotonic() < deadline:
        lines = metrics.read_text().splitlines() if metrics.exists() else []
        if sum('"phase": 3' in line for line in lines) >= 2:
            break
        time.sleep(0.05)
    child.send_signal(signal.SIGKILL)
    child.wait(timeout=30)
    killed_at = len(metrics.read_text().splitlines())
    assert killed_at < 7, f"the child finished ({killed_at} episodes) before it was killed"
    subprocess.run(_train_cmd(scenario, cut, "--resume"), check=True, env=env,
                   capture_output=True, timeout=300)  # fmt: skip
    a = (whole / "metrics.jsonl").read_text().splitlines()
    b = metrics.read_text().splitlines()
    assert len(a) == len(b) == 7, (len(a), len(b))
    assert a == b, f"killed after {killed_at} episodes; the resumed metrics differ"
    assert (
        json.loads((whole / "summary.json").read_text())["acl"]
        == json.loads((cut / "summary.json").read_text())["acl"]
    )


def test_resume_with_other_flags_is_refused(tmp_path, quick_run):
    out, _ = quick_run
    runner = Runner(load_scenario("paper"), out, seed=99, quick=True)
    with pytest.raises(ValueError, match="same flags"):
        runner.run(resume=True)


def test_the_report_lists_the_bundled_recipes_departures_and_not_the_papers_own():
    from marl_attn.scenario import load_scenario
    from marl_attn.training.main_job import departures

    ours = departures(load_scenario("paper"))
    assert any(d.startswith("there is no phase 2 (phases.phase2_max_episodes: 0") for d in ours)
    assert any(d.startswith("the advisor labels every motor step of phase 3 without") for d in ours)
    assert any(d.startswith("phase 3 ends with 20 calibration episodes") for d in ours), ours
    assert not any("gist" in d or "stop learning" in d for d in ours), ours
    assert not any("a wrong stop costs" in d for d in ours), "the recipe keeps the penalty"
    cheap = departures(load_scenario("paper", **{
        "learner.acl.calibration_penalty": 35.0, "learner.acl.calibration_failure_weight": 10.0,
    }))  # fmt: skip
    assert any(d.endswith("there a wrong stop costs 35, and 10 times as much in the 40 motor "
                          "steps before leaving the road or colliding") for d in cheap), cheap
    weighed = departures(load_scenario("paper", **{"learner.acl.calibration_failure_weight": 10}))
    assert any(d.endswith("there a wrong stop costs 10 times as much in the 40 motor steps "
                          "before leaving the road or colliding") for d in weighed), weighed
    paper = departures(load_scenario("paper", **{
        "phases.advisor_labels": [], "phases.phase2_min_episodes": 1,
        "phases.phase2_max_episodes": 4, "phases.phase3_calibration_episodes": 0,
        "learner.vision.ensemble_boost": 0.0, "learner.ir.ensemble_boost": 0.0,
        "phases.advisor_excursions.probability": 0.0,
    }))  # fmt: skip
    assert not any("phase 2" in d or "labels" in d or "calibration" in d or "product-aware" in d
                   or "excursions" in d for d in paper), paper  # fmt: skip
    assert any("(phases.advisor_excursions)" in d for d in ours), ours
    assert "a stop is wrong when its action differs from the product of all seven beliefs)" in (
        " ".join(ours))  # fmt: skip
    either = " ".join(departures(load_scenario("paper", **{"learner.acl.stop_loss": "either"})))
    assert ("a stop is wrong when its action differs from both the product of all seven "
            "beliefs and the advisor's label), not from returns alone") in either  # fmt: skip
    fixable = " ".join(departures(load_scenario("paper", **{"learner.acl.stop_loss": "fixable"})))
    assert ("a stop is wrong when its action differs from the product of all seven beliefs and "
            "the product's action is the advisor's label), not from returns alone") in fixable
    budget = departures(load_scenario("paper", **{"learner.acl.max_consultations": 4}))
    assert ("the ACL consults at most 4 LDEs a decision, the gist included "
            "(learner.acl.max_consultations; the paper's may consult all seven)") in budget
    assert not any("at most" in d and "LDEs a decision" in d for d in ours), ours
    gap = " ".join(departures(load_scenario("paper", **{"learner.acl.stop_loss": "gap"})))
    assert "costs the penalty times the product's probability gap between the two" in gap
    imitation = [d for d in ours if "product-aware imitation" in d]
    assert imitation == ["the LDEs imitate the advisor as factors of the product of all seven "
                         "beliefs (product-aware imitation, weight 0.5, the rest of each lesson "
                         "plain imitation: a lesson weighs by how wrong the product was), not "
                         "each on its own as the paper's learn"], ours  # fmt: skip
    plain = departures(load_scenario("paper", **{
        "learner.vision.ensemble_boost": 0.0, "learner.ir.ensemble_boost": 0.0,
    }))  # fmt: skip
    assert not any("product-aware" in d for d in plain), plain
    mixed = departures(load_scenario("paper", **{"learner.vision.ensemble_boost": 1.0}))
    assert any("(product-aware imitation, vision 1, IR 0.5, the rest" in d for d in mixed)
    ex = departures(load_scenario("paper", **{"phases.advisor_excursions.probability": 0.05}))
    assert ("in phase 1 the advisor is also taken off its path: at a motor step, with "
            "probability 0.05, a motor action other than its choice is held for 3 to 8 steps "
            "(phases.advisor_excursions), the learners imitating its choices there; the "
            "paper's advisor drives unperturbed") in ex, ex
    near = departures(load_scenario("paper", **{
        "phases.advisor_excursions.near_robot_probability": 0.1,
    }))  # fmt: skip
    assert any("with probability 0.03 (0.1 while another robot is within 0.5 m beside or "
               "ahead), a motor action" in d for d in near), near  # fmt: skip
    none = departures(load_scenario("paper", **{"phases.advisor_excursions.probability": 0}))
    assert not any("excursions" in d for d in none), none
    frozen = departures(load_scenario("paper", **{
        "perception.gist": ["lde_mn", "lde_ir"], "learner.vision.learn_in_phase3": False,
    }))  # fmt: skip
    gist = "the gist (default consultations) is lde_mn then lde_ir, not the paper's lde_mn"
    assert gist in frozen, frozen
    assert any(d.startswith("the vision LDEs stop learning in phase 3") for d in frozen), frozen


def test_the_ldes_stop_learning_after_phase3_lde_episodes_and_the_acl_goes_on(tmp_path):
    sc = load_scenario("paper", **{
        "phases.phase3_lde_episodes": 1, "phases.quick.phase3_episodes": 3,
        "phases.checkpoint_every": 1, "phases.phase3_calibration_episodes": 0,
    })  # fmt: skip
    run = tmp_path / "r"
    runner = Runner(sc, run, seed=0, quick=True)
    runner.run(pause_at=3)
    files = {}

    def snapshot(tag):
        files[tag] = {p.name: p.read_bytes() for p in (run / "checkpoint").glob("*.npz")}

    snapshot("phase 3 begins")
    Runner(sc, run, seed=0, quick=True).run(resume=True, episodes=1)
    snapshot("after 1")
    Runner(sc, run, seed=0, quick=True).run(resume=True)
    snapshot("after 3")
    ldes = [f"lde_{r}.npz" for r in ("mn", "ln", "rn", "mf", "lf", "rf", "ir")]
    learnt = [n for n in ldes if files["after 1"][n] != files["phase 3 begins"][n]]
    assert len(learnt) >= 5, f"in the first phase-3 episode only {learnt} learned"
    moved = [n for n in ldes if files["after 3"][n] != files["after 1"][n]]
    assert moved == [], f"{moved} learned after phases.phase3_lde_episodes"
    assert files["after 3"]["acl.npz"] != files["after 1"]["acl.npz"], "the ACL kept learning"
    p3 = [m for m in read_metrics(run) if m["phase"] == 3]
    assert len(p3) == 3 and all(m["motor_steps"] > 0 for m in p3), p3


def _phase3_episode(sc, run, **kw):
    """One quick phase-3 episode of the agents in ``run``'s checkpoint; (stats, agents)."""
    from marl_attn.training.episodes import run_episode
    from marl_attn.training.runner import episode_seed

    runner = Runner(sc, run, seed=0, quick=True)
    runner._restore()
    agents = runner._live(3)
    stats = run_episode(runner.env, agents, episode_seed(0, 3, 0), phase=3,
                        max_motor_steps=150, **kw)  # fmt: skip
    return stats.to_json(), agents


def test_learning_after_the_episode_drives_as_frozen_and_then_learns(tmp_path):
    # fully product-aware LDEs: the quick schedule's then drive the 150 steps without a failure
    # (with the recipe's half product-aware lessons this drive leaves the road at step 64)
    # (and the camera and phase 1 of the recipe before: near/far row 9, no excursions; with
    # the recipe's row 2 and excursions this drive leaves the road at step 77)
    sc = load_scenario("paper", **{
        "learner.vision.ensemble_boost": 1.0, "learner.ir.ensemble_boost": 1.0,
        "camera.near_far_row": 9, "phases.advisor_excursions.probability": 0.0,
    })  # fmt: skip
    run = tmp_path / "r"
    Runner(sc, run, seed=0, quick=True).run(pause_at=3)
    frozen, _ = _phase3_episode(sc, run, learn=False)
    after, learnt = _phase3_episode(sc, run, learn=True, after=True)
    online, _ = _phase3_episode(sc, run, learn=True)
    assert frozen["motor_steps"] == 150, frozen
    # the drive is the frozen policies' to the last number ...
    assert after == frozen, "with after=True the drive changed while the episode ran"
    # ... while learning during the episode changes it (so the equality above can fail)
    assert (online["histogram"], online["motor_reward"]) != (frozen["histogram"],
                                                             frozen["motor_reward"])  # fmt: skip
    # and afterwards every learner has learned from the episode's steps
    saved = tmp_path / "saved"
    saved.mkdir()
    before = {p.name: p.read_bytes() for p in (run / "checkpoint").glob("*.npz")}
    for agent, policy in learnt.items():
        policy.save(saved / f"{agent}.npz")
        assert (saved / f"{agent}.npz").read_bytes() != before[f"{agent}.npz"], agent
    assert learnt["acl"].decisions == 150, "the ACL learned from each of the 150 decisions"


def test_learn_after_asks_the_ldes_again_before_each_motor_steps_lessons():
    import numpy as np

    from marl_attn.env.task import LDES
    from marl_attn.training.episodes import learn_after

    class Counting:  # an LDE whose belief in fast grows with each lesson
        def __init__(self):
            self.lessons = 0

        def act(self, observation, info=None):
            b = np.array([1.0 + self.lessons, 1.0, 1.0, 1.0, 1.0])
            return {"belief": b / b.sum(), "expertness": np.zeros(1)}

        def learn(self, *args):
            self.lessons += 1

    class Watching:  # records the lde_beliefs its lessons were given
        seen: list = []

        def learn(self, observation, action, reward, nxt, term, trunc, info):
            self.seen.append(np.asarray(info["lde_beliefs"])[0, 0])

    agents = {a: Counting() for a in LDES}
    agents["acl"] = Watching()
    stale = np.full((7, 5), 0.2, dtype=np.float32)
    steps = []
    for _ in range(3):
        info = {"motor_step": True, "lde_beliefs": stale}
        args = {a: (np.zeros(2), 0, 0.0, np.zeros(2), False, False, info) for a in agents}
        steps.append((args, {a: np.zeros(2) for a in LDES}))
    learn_after(agents, steps)
    assert agents["acl"].seen == pytest.approx([1 / 5, 2 / 6, 3 / 7]), (
        "each motor step's lessons see the LDEs' beliefs after the earlier steps' lessons"
    )
    assert all(agents[a].lessons == 3 for a in LDES)


def test_calibration_episodes_freeze_the_ldes_and_drive_as_the_frozen_policies(tmp_path):
    from marl_attn.training.episodes import run_episode
    from marl_attn.training.runner import episode_seed

    sc = load_scenario("paper", **{
        "phases.phase3_calibration_episodes": 5, "phases.checkpoint_every": 1,
    })  # fmt: skip
    run = tmp_path / "r"
    Runner(sc, run, seed=0, quick=True).run(pause_at=3)
    Runner(sc, run, seed=0, quick=True).run(resume=True, episodes=2)  # the concurrent two
    before = {p.name: p.read_bytes() for p in (run / "checkpoint").glob("*.npz")}
    # what the checkpoint's policies drive in the calibration episode without learning
    frozen = Runner(sc, run, seed=0, quick=True)
    frozen._restore()
    expected = run_episode(frozen.env, frozen._live(3), episode_seed(0, 3, 2), learn=False,
                           phase=3).to_json()  # fmt: skip
    runner = Runner(sc, run, seed=0, quick=True)
    runner.run(resume=True)
    p3 = [m for m in read_metrics(run) if m["phase"] == 3]
    assert [m.get("calibration", False) for m in p3] == [False, False, True], (
        "--quick plays one calibration episode after its two phase-3 episodes"
    )
    got = {k: v for k, v in p3[-1].items() if k not in ("episode", "calibration")}
    assert got == expected, "the calibration episode's drive is the frozen policies' drive"
    after = {p.name: p.read_bytes() for p in (run / "checkpoint").glob("*.npz")}
    moved = [n for n in after if n.startswith("lde_") and after[n] != before[n]]
    assert moved == [], f"{moved} learned in a calibration episode"
    assert after["acl.npz"] != before["acl.npz"], "the ACL learned after the episode"
    acl = runner.agents["acl"]
    assert acl.calibrating and acl.decisions > 0
    qs = {c.q for ctx in acl.contexts.values() for c in ctx.q}
    assert qs == {1e-6}, f"the option values forget at calibration_q: {qs}"


def test_the_episode_ends_say_how_many_ended_how_and_where_the_failures_were():
    from marl_attn.analysis.report import episode_ends

    s = {"ends": {"laps": 3, "off_road": 2, "collision": 1},
         "end_situations": {"laps": {"free_road": 3}, "collision": {"obstacle_near_ahead": 1},
                            "off_road": {"obstacle_near_left": 1, "curve_right": 1}}}  # fmt: skip
    assert episode_ends(s) == ("3 laps, 2 off_road (curve_right 1, obstacle_near_left 1), "
                               "1 collision (obstacle_near_ahead 1)")  # fmt: skip
    assert episode_ends({}) == "-"
