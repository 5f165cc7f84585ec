"""Phase 1's excursions (marl_attn.advisors.excursions): a wrong action held for several steps."""

from __future__ import annotations

import numpy as np
import pytest

import marl_attn
from marl_attn.advisors.excursions import Excursions
from marl_attn.env.task import LDES
from marl_attn.scenario import ScenarioError, load_scenario
from marl_attn.training.episodes import run_episode
from marl_attn.training.evaluation import evaluate


class Indifferent:
    """An agent protocol policy with a flat belief (phase 1's advisor ignores it)."""

    def act(self, observation, info=None):
        return {"belief": np.full(5, 0.2, np.float32), "expertness": np.ones(1, np.float32)}

    def learn(self, *args, **kwargs):
        raise AssertionError("evaluation does not learn")


def test_an_excursion_holds_one_wrong_action_for_its_length():
    ex = Excursions(probability=1.0, min_steps=4, max_steps=4)
    rng = np.random.default_rng(3)
    first = ex.step(advice=2, rng=rng)
    assert first is not None and first != 2, f"an excursion began with the advice: {first}"
    held = [ex.step(advice=a, rng=rng) for a in (0, 1, 3)]  # the advice changes meanwhile
    assert held == [first] * 3, f"held {held}, not {first} for the excursion's 4 steps"
    assert not ex.running
    ex.step(advice=0, rng=rng)
    assert ex.running and ex.left == 3, "the next step begins a new excursion (probability 1)"
    ex.reset()
    assert not ex.running and ex.action is None


def test_lengths_and_actions_are_uniform():
    ex = Excursions(probability=1.0, min_steps=2, max_steps=5)
    rng = np.random.default_rng(0)
    lengths, actions = [], []
    for _ in range(2000):
        a = ex.step(advice=0, rng=rng)
        actions.append(a)
        lengths.append(ex.left + 1)
        ex.reset()
    assert set(lengths) == {2, 3, 4, 5}
    assert set(actions) == {1, 2, 3, 4}, "every action but the advice (0) starts one"
    counts = np.bincount(actions, minlength=5)[1:]
    assert counts.min() > 400, f"actions 1..4 drawn {counts.tolist()} times of 2000"


def test_no_excursions_draw_nothing():
    ex = Excursions(probability=0.0, min_steps=3, max_steps=8)
    rng = np.random.default_rng(5)
    before = rng.bit_generator.state
    assert all(ex.step(advice=1, rng=rng) is None for _ in range(50))
    assert rng.bit_generator.state == before, "probability 0 drew from the noise generator"


@pytest.mark.parametrize(
    "bad, message",
    [
        ({"phases.advisor_excursions.probability": 1.5}, "must be at most 1 (got 1.5)"),
        ({"phases.advisor_excursions.min_steps": 0}, "min_steps: must be at least 1 (got 0)"),
        ({"phases.advisor_excursions.min_steps": 9}, "min_steps 9 exceeds max_steps 8"),
        ({"phases.advisor_excursions.near_robot_probability": 1.5}, "must be at most 1 (got 1.5)"),
        ({"phases.advisor_excursions.near_robot_probability": "often"}, "must be a number"),
        ({"phases.advisor_excursions.near_robot_gap": 0}, "must be more than 0 m (got 0)"),
    ],
)
def test_bad_settings_are_one_line_each(bad, message):
    with pytest.raises(ScenarioError) as info:
        load_scenario("paper", **bad)
    (line,) = info.value.problems
    assert line.startswith("override: phases.advisor_excursions") and message in line, line
    with pytest.raises(ValueError, match="1 <= min_steps <= max_steps"):
        Excursions(0.1, 5, 4)


def test_near_a_robot_the_start_probability_is_near_robot_probability():
    ex = Excursions(0.0, 3, 3, near_robot_probability=1.0, near_robot_gap=0.5)
    assert ex.active
    assert ex.start_probability(0.3, "ahead") == 1.0
    assert ex.start_probability(0.49, "left") == ex.start_probability(0.2, "right") == 1.0
    assert ex.start_probability(0.3, "behind") == 0.0, "a robot behind is not near"
    assert ex.start_probability(0.5, "ahead") == 0.0 and ex.start_probability() == 0.0
    rng = np.random.default_rng(1)
    before = rng.bit_generator.state
    assert ex.step(advice=0, rng=rng, gap=0.8, side="ahead") is None
    assert ex.step(advice=0, rng=rng, gap=0.1, side="behind") is None
    assert rng.bit_generator.state == before, "probability 0 far from robots drew"
    first = ex.step(advice=0, rng=rng, gap=0.3, side="ahead")
    assert first is not None and first != 0
    # once started it runs its length, near a robot or not
    assert [ex.step(advice=0, rng=rng, gap=2.0, side="none") for _ in range(2)] == [first] * 2
    assert not ex.running
    # without near_robot_probability the gap does not matter
    plain = Excursions(0.25, 3, 8)
    assert plain.active
    assert plain.start_probability(0.1, "ahead") == plain.start_probability(3.0, "none") == 0.25
    assert not Excursions(0.0, 3, 8).active and not Excursions(0.0, 3, 8, 0.0).active
    with pytest.raises(ValueError, match="near_robot_gap must be positive"):
        Excursions(0.1, 3, 8, 0.2, near_robot_gap=0.0)
    with pytest.raises(ValueError, match=r"probability must lie in \[0, 1\], got 2"):
        Excursions(0.1, 3, 8, 2.0)


def test_near_robot_excursions_start_only_near_a_robot():
    """Phase 1 with excursions only near robots (probability 0): every excursion starts at a
    step whose state has a robot within the gap beside or ahead, and there are some."""
    ov = {"phases.advisor_noise": 0.0, "phases.advisor_excursions.probability": 0.0,
          "phases.advisor_excursions.near_robot_probability": 0.5,
          "phases.advisor_excursions.near_robot_gap": 0.4}  # fmt: skip
    env = marl_attn.parallel_env("paper", phase=1, overrides=ov)
    _, infos = env.reset(seed=0)
    acts = {a: {"belief": np.full(5, 0.2, np.float32), "expertness": np.ones(1, np.float32)}
            for a in env.agents}  # fmt: skip
    starts, near_steps, steps = [], 0, 0
    truth = infos["lde_mn"]["truth"]
    running = False
    while steps < 600:
        near = truth["nearest_obstacle_gap"] < 0.4 and truth["nearest_obstacle_side"] != "behind"
        _, _, _, _, infos = env.step(acts)
        info = infos["lde_mn"]
        steps += 1
        near_steps += near
        if env.excursions.running or info["chosen_by"] == "excursion":
            if not running:
                starts.append(near)
            running = env.excursions.running
        else:
            running = False
        truth = info["truth"]
        if not env.agents:
            _, infos = env.reset()
            truth, running = infos["lde_mn"]["truth"], False
    env.close()
    assert near_steps >= 20, f"{near_steps} of {steps} steps near a robot"
    assert len(starts) >= 5, f"{len(starts)} excursions in {steps} steps ({near_steps} near)"
    assert all(starts), f"excursions started far from every robot: {starts}"


def _drive(overrides: dict, steps: int = 240):
    """(chosen_by per step, held runs, the largest lateral offset [m]) of a phase-1 drive."""
    env = marl_attn.parallel_env("paper", phase=1, **overrides)
    env.reset(seed=0)
    acts = {a: {"belief": np.full(5, 0.2, np.float32), "expertness": np.ones(1, np.float32)}
            for a in env.agents}  # fmt: skip
    by, runs, lateral, run = [], [], 0.0, []
    for _ in range(steps):
        _, _, _, _, infos = env.step(acts)
        info = infos["lde_mn"]
        by.append(info["chosen_by"])
        lateral = max(lateral, abs(info["truth"]["lateral"]))
        assert info["advisor_action"] is not None, "every phase-1 step carries the label"
        if env.excursions.running or info["chosen_by"] == "excursion":
            run.append(info["motor_action"])
        if not env.excursions.running and run:
            runs.append(run)
            run = []
        if not env.agents:
            env.reset()
    env.close()
    return by, runs, lateral


def test_excursions_take_the_robot_further_from_the_advisors_path():
    quiet = {"phases__advisor_noise": 0.0, "phases__advisor_excursions__probability": 0.0}
    by0, runs0, lat0 = _drive(quiet)
    assert set(by0) == {"advisor"} and runs0 == []
    ex = {**quiet, "phases__advisor_excursions__probability": 0.08,
          "phases__advisor_excursions__min_steps": 3,
          "phases__advisor_excursions__max_steps": 6}  # fmt: skip
    by, runs, lat = _drive(ex)
    assert len(runs) >= 5, f"{len(runs)} excursions in 240 steps at 0.08"
    for run in runs:
        assert len(set(run)) == 1, f"an excursion changed its action: {run}"
        assert len(run) <= 6
    assert sum(b == "excursion" for b in by) >= 15
    # the advisor alone keeps near its lane's centre; excursions reach the road's edge
    assert lat > lat0 + 0.03, f"largest lateral offset {lat:.3f} m, advisor alone {lat0:.3f} m"


def test_evaluation_turns_excursions_off_and_back_on():
    env = marl_attn.parallel_env("paper", phase=1, phases__advisor_excursions__probability=1.0,
                                 episode__max_motor_steps=30)  # fmt: skip
    agents = {a: Indifferent() for a in (*LDES, "full_observer", "acl")}
    out = evaluate(env, agents, seed=0, episodes=1, policies=("advisor",))["advisor"]
    assert out["motor_steps"] == 30 and out["off_road_steps_per_episode"] == 0.0, out["ends"]
    assert env.excursions is not None and env.excursions.probability == 1.0
    # the same episode in training: nothing but excursions, off the road
    bumpy = run_episode(env, agents, 0, learn=False, phase=1)
    assert bumpy.off_road_steps > 0 or bumpy.collisions > 0 or bumpy.motor_steps < 30, (
        f"excursions at every step drove {bumpy.motor_steps} steps without leaving the road")
    env.close()


def test_an_ldes_lesson_on_an_excursion_step_is_the_advisors_choice():
    from marl_attn.agents.lde import LDEAgent

    x = np.array([0.6, 0.1, 0.0, 0.3], np.float32)
    lde = LDEAgent.for_agent("lde_mn", 4, seed=0)
    before = lde.act(x)["belief"].copy()
    info = {"motor_step": True, "phase": 1, "motor_action": 0, "advisor_action": 2,
            "chosen_by": "excursion"}  # fmt: skip
    for _ in range(20):  # the robot ran "fast" (held), the advisor said "right"
        lde.learn(x, lde.act(x), -0.5, x, False, False, info)
    after = lde.act(x)["belief"]
    assert int(np.argmax(after)) == 2, f"belief {np.round(after, 3)} (before {before})"
    assert after[2] > before[2] + 0.2 and after[0] <= after[1] + 1e-6, (before, after)
    # the same steps as the advisor's own "fast" would teach "fast"
    demo = LDEAgent.for_agent("lde_mn", 4, seed=0)
    info = {**info, "advisor_action": 0, "chosen_by": "advisor"}
    for _ in range(20):
        demo.learn(x, demo.act(x), -0.5, x, False, False, info)
    assert int(np.argmax(demo.act(x)["belief"])) == 0


def test_an_excursion_with_stop_before_ends_when_its_action_would_fail():
    ex = Excursions(probability=1.0, min_steps=6, max_steps=6, stop_before=3)
    rng = np.random.default_rng(3)
    asked = []

    def danger(action, periods):
        asked.append((action, periods))
        return len(asked) >= 3  # safe twice, then a failure ahead

    first = ex.step(advice=2, rng=rng, danger=danger)
    assert first is not None and ex.step(advice=2, rng=rng, danger=danger) == first
    assert ex.step(advice=2, rng=rng, danger=danger) is None, "the advisor's step, not held"
    assert not ex.running, "the excursion ended before its drawn 6 steps"
    assert asked == [(first, 3)] * 3
    # without stop_before the check is never asked and the excursion runs its length
    plain = Excursions(probability=1.0, min_steps=6, max_steps=6)
    held = [plain.step(advice=2, rng=np.random.default_rng(3), danger=danger)]
    held += [plain.step(advice=2, rng=rng, danger=danger) for _ in range(5)]
    assert held == [first] * 6 and len(asked) == 3
    with pytest.raises(ValueError, match="stop_before must be at least 1"):
        Excursions(0.1, 3, 8, stop_before=0)


def _phase1_episode(stop_before, seed: int) -> tuple[int, str]:
    sc = load_scenario("paper", **{"phases.advisor_excursions.stop_before": stop_before})
    env = marl_attn.parallel_env(sc, phase=1)
    obs, infos = env.reset(seed=seed)
    me, steps = Indifferent(), 0
    while env.agents:
        obs, _, _, _, infos = env.step({a: me.act(obs[a]) for a in env.agents})
        steps += 1
    env.close()
    return steps, next(iter(infos.values()))["end"]


def test_stopped_excursions_keep_phase_1_on_the_road():
    # the paper's recipe: excursions at 3% of the motor steps, 3 to 8 steps long
    plain = [_phase1_episode(None, 1000 + k) for k in range(3)]
    stopped = [_phase1_episode(5, 1000 + k) for k in range(3)]
    assert all(end == "off_road" for _, end in plain), plain
    assert sum(n for n, _ in stopped) > 4 * sum(n for n, _ in plain), (plain, stopped)
    assert sum(end == "laps" for _, end in stopped) >= 2, stopped
