"""The advisor's corrections in phases 2 and 3 (paper Fig. 1), with numbers."""

from __future__ import annotations

import numpy as np
import pytest

import marl_attn
from marl_attn.correctors import ScriptedCorrector
from marl_attn.scenario import load_scenario
from marl_attn.training import Runner, read_metrics

FAST = {"belief": np.array([1, 0, 0, 0, 0], np.float32), "expertness": np.ones(1, np.float32)}
NOOP = {"belief": np.full(5, 0.2, np.float32), "expertness": np.zeros(1, np.float32)}
AHEAD = {"obstacles": [{"arc_length": 0.35, "lane": 0}]}


def _drive_fast(corrected: bool, steps: int = 120, phase: int = 2):
    env = marl_attn.parallel_env(
        "paper", phase=phase, fusion="full_observer", overrides=AHEAD,
        episode__terminate_on_collision=False, episode__laps=0, episode__max_motor_steps=steps,
        episode__max_off_road_steps=10**6,
    )  # fmt: skip
    env.reset(seed=0)
    if corrected:
        env.corrector = ScriptedCorrector.for_world(env.world)
    obs, _ = env.reset(seed=0)
    collisions = interventions = costs = 0
    by = set()
    while env.agents:
        acts = {a: (FAST if a == "full_observer" else NOOP) for a in env.agents}
        if phase == 3:
            mask = obs["acl"]["action_mask"]
            acts["acl"] = 0 if mask[0] and not mask[7:].any() else 7  # gist, then fast
        obs, rew, _, _, infos = env.step(acts)
        info = infos[env.possible_agents[0]]
        if info["motor_step"]:
            collisions += info["truth"]["collision"]
            interventions += info["corrected"]
            if info["corrected"]:
                by.add(info["chosen_by"])
        elif phase == 3:
            costs += rew["acl"]
    env.close()
    return collisions, interventions, by, costs


def test_scripted_corrections_prevent_collisions_of_a_reckless_driver():
    without = _drive_fast(False)
    with_ = _drive_fast(True)
    assert without[0] >= 50, f"always fast into a robot 0.5 m ahead: {without[0]} collisions"
    assert with_[0] == 0, f"with corrections: {with_[0]} collisions ({with_[1]} corrections)"
    assert with_[1] > 0 and with_[2] == {"advisor"}, with_


def test_phase3_corrections_override_the_acls_motor_choice_not_its_costs():
    collisions, interventions, by, costs = _drive_fast(True, phase=3)
    assert collisions == 0 and interventions > 0 and by == {"advisor"}
    assert costs == pytest.approx(-1.5 * 120), "every decision's gist is still charged"


def test_a_corrector_offering_anything_but_a_motor_action_is_an_error():
    class Bad:
        name = "bad-corrector"

        def __call__(self, truth, sensing, proposed):
            return 7

    env = marl_attn.parallel_env("paper", phase=2, corrector=Bad())
    env.reset(seed=0)
    with pytest.raises(ValueError, match="corrector bad-corrector offered 7"):
        env.step({a: NOOP for a in env.agents})
    env.close()


def test_no_correction_when_the_proposed_action_is_safe():
    env = marl_attn.parallel_env("paper", phase=2, fusion="full_observer")
    env.reset(seed=0)
    corrector = ScriptedCorrector.for_world(env.world)
    assert not corrector.danger(env.world.truth, 0), "fast on a free straight is safe"
    assert corrector(env.world.truth, env.world.sensing, 0) is None
    env.close()


def test_the_runner_schedules_decaying_corrections_and_counts_them(tmp_path):
    sc = load_scenario("paper", **{"phases.corrections.phase2": True,
                                   "phases.quick.phase2_episodes": 2,
                                   "phases.phase2_min_episodes": 2,
                                   "phases.phase2_max_episodes": 2})  # fmt: skip
    Runner(sc, tmp_path / "r", seed=0, quick=True).run()
    p2 = [m for m in read_metrics(tmp_path / "r") if m["phase"] == 2]
    assert len(p2) == 2
    assert p2[0]["interventions"] > 0, "the corrector stepped in in phase 2"
    assert p2[1]["interventions"] / max(1, p2[1]["motor_steps"]) <= 0.6, (
        "the second phase-2 episode asks the corrector with probability 0.5"
    )
    p1 = [m for m in read_metrics(tmp_path / "r") if m["phase"] != 2]
    assert all(m["interventions"] == 0 for m in p1), "no corrections outside phase 2"
