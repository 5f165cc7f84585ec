"""The advisor's corrections in phases 2 and 3 (paper Fig. 1), with numbers: the scripted
corrector against a reckless driver and in the training runner's phase 2, and the keyboard
corrector for real (Xvfb + xdotool)."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from gui_helpers import (
    GUI_SECONDS,
    gui_child,
    lines_reader,
    need_x_tools,
    next_items,
    start_xvfb,
    stop,
    window,
    xdotool,
)
from pinned import FIXED_START, GIST_KW, START_KW

import marl_attn
from marl_attn.advisors.correctors import KeyboardCorrector, ScriptedCorrector
from marl_attn.scenario import load_scenario
from marl_attn.training.runner import Runner, read_metrics
from marl_attn.world.track import Track, TrackSpec

FAST = {"belief": np.array([1, 0, 0, 0, 0], np.float32), "expertness": np.ones(1, np.float32)}
NOOP = {"belief": np.full(5, 0.2, np.float32), "expertness": np.zeros(1, np.float32)}
AHEAD = {"obstacles": [{"arc_length": 0.35, "lane": 0}]}


def _drive_fast(corrected: bool, steps: int = 120, phase: int = 2):
    env = marl_attn.parallel_env(
        "paper", phase=phase, fusion="full_observer", overrides=AHEAD,
        episode__terminate_on_collision=False, episode__laps=0, episode__max_motor_steps=steps,
        episode__max_off_road_steps=10**6, **START_KW, **GIST_KW,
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

    env = marl_attn.parallel_env("paper", phase=2, corrector=Bad(), **START_KW)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="corrector bad-corrector offered 7"):
        env.step({a: NOOP for a in env.agents})
    env.close()


def test_no_correction_when_the_proposed_action_is_safe():
    env = marl_attn.parallel_env("paper", phase=2, fusion="full_observer", **START_KW)
    env.reset(seed=0)
    corrector = ScriptedCorrector.for_world(env.world)
    assert not corrector.danger(env.world.truth, 0), "fast on a free straight is safe"
    assert corrector(env.world.truth, env.world.sensing, 0) is None
    env.close()


def test_the_runner_schedules_decaying_corrections_and_counts_them(tmp_path):
    sc = load_scenario("paper", **FIXED_START, **{"phases.corrections.phase2": True,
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


# -- phase 2 of the runner, with and without corrections --------------------------------------
def _phase2(tmp_path, corrections: bool, quick: bool, episodes: int) -> dict:
    """Phase 1 (one episode), then ``episodes`` phase-2 episodes of max-expertness fusion,
    the scripted corrector on or off (the runner's schedule: asked with a probability falling
    from 1 by 1 / episodes an episode). Sums over phase 2, and the robots met: the other
    robots' places (each lap) the drive reached to within 0.1 m, passing or hitting them."""
    sc = load_scenario("paper", **FIXED_START, **{
        "phases.corrections.phase2": corrections, "phases.phase1_episodes": 1,
        "phases.phase2_min_episodes": episodes, "phases.phase2_max_episodes": episodes,
        "phases.quick.phase2_episodes": episodes, "phases.phase2_tolerance": 0.0,
        # the LDEs these numbers were measured with (the bundled recipe now uses 300
        # components and half product-aware lessons, with which this one-episode phase 1
        # leaves the road before any robot)
        "learner.vision.k_max": 120, "learner.ir.k_max": 120,
        "learner.vision.ensemble_boost": 1.0, "learner.ir.ensemble_boost": 1.0,
        # and the camera and phase 1 they were measured with (the recipe's near/far row is 2,
        # with excursions in phase 1)
        "camera.near_far_row": 9, "phases.advisor_excursions.probability": 0.0,
    })  # fmt: skip
    run = tmp_path / f"corrections-{corrections}"
    Runner(sc, run, seed=0, quick=quick).run(pause_at=3)
    p2 = [m for m in read_metrics(run) if m["phase"] == 2]
    assert len(p2) == episodes
    length = Track(TrackSpec.from_model(sc.track)).length
    arcs = [o.arc_length for o in sc.obstacles]
    met = sum(
        1
        for m in p2
        for lap in range(math.ceil(m["laps"]) + 1)
        for arc in arcs
        if lap * length + arc - 0.1 <= m["laps"] * length
    )
    return {
        "collisions": sum(m["collisions"] for m in p2),
        "motor_steps": sum(m["motor_steps"] for m in p2),
        "laps": round(sum(m["laps"] for m in p2), 2),
        "met": met,
        "interventions": sum(m["interventions"] for m in p2),
    }


@pytest.mark.parametrize("quick, episodes", [(True, 4), (False, 3)], ids=["quick", "full"])
def test_phase2_corrections_mean_fewer_collisions_on_the_paper_road(tmp_path, quick, episodes):
    """With the scripted corrector on, phase 2 collides less, robot for robot met.

    Measured (seed 0): ``quick`` (episodes of at most 200 motor steps, 4 of them): without
    corrections 3 collisions, 3 robots met, in 322 motor steps (0.76 laps: 3 episodes reach
    the first robot and hit it, the 4th leaves the road before it); with corrections 0
    collisions, 5 robots met, in 725 motor steps (1.90 laps, 75 interventions). ``full``
    (episodes of up to 1500 motor steps, 3 of them): without 3 collisions, 3 robots met, in
    200 motor steps (0.63 laps, each episode ends at the first robot); with 1 collision, 13
    robots met, in 2113 motor steps (6.21 laps, 183 interventions; the collision came in the
    last episode, where the corrector is asked at one motor step in three).

    Before the corrector also stepped in for a robot in the way (``warn_distance``, the
    robot's heading included) and always offered the advisor's action, the same runs with
    corrections measured: ``quick`` 1 collision, 3 robots met; ``full`` 2 collisions, 9
    robots met, one of them the second robot (in the left lane) with the corrector asked at
    two steps in three: a 1-s look at the proposed action came too late to move a lane over.
    """
    without = _phase2(tmp_path, False, quick, episodes)
    with_ = _phase2(tmp_path, True, quick, episodes)
    numbers = f"without corrections {without}, with {with_}"
    assert without["met"] >= 3 and with_["met"] >= 3, f"both drives meet robots: {numbers}"
    assert with_["collisions"] < without["collisions"], numbers
    assert with_["collisions"] / with_["met"] < without["collisions"] / without["met"], numbers
    assert with_["interventions"] > 0 and without["interventions"] == 0, numbers


# -- the keyboard corrector ------------------------------------------------------------------
def test_keyboard_corrector_needs_the_gui():
    env = marl_attn.parallel_env("paper", phase=2, corrector=KeyboardCorrector())
    with pytest.raises(ValueError, match='KeyboardCorrector needs the PyBullet GUI.*"human"'):
        env.reset(seed=0)
    with pytest.raises(RuntimeError, match="KeyboardCorrector is not attached"):
        KeyboardCorrector()(None, None, 0)


KEYBOARD_CORRECTOR_CHILD = """
import time
import numpy as np
import marl_attn
from marl_attn.advisors.correctors import KeyboardCorrector
env = marl_attn.parallel_env(
    "paper", phase=2, fusion="full_observer", render_mode="human",
    corrector=KeyboardCorrector(),
    overrides={"episode.laps": 0, "episode.max_off_road_steps": 10**6,
               "episode.max_motor_steps": 10**6, "episode.terminate_on_collision": False,
               "robot.start.jitter": {"arc_length": 0, "lateral": 0, "heading": 0}},
)
env.reset(seed=0)
fast = {"belief": np.array([1, 0, 0, 0, 0], np.float32), "expertness": np.ones(1, np.float32)}
act = {a: fast for a in env.agents}
t0 = time.time()
while time.time() - t0 < 90:
    _, _, _, _, infos = env.step(act)
    i = infos["lde_mn"]
    print("STEP", i["motor_action"], i["chosen_by"], int(i["corrected"]), flush=True)
    time.sleep(0.01)
"""


def _until(q, want: tuple, deadline: float) -> list:
    seen = []
    while not seen or seen[-1] != want:
        seen += next_items(q, 1, deadline)
        assert len(seen) < 400, f"never {want}: the last steps were {seen[-10:]}"
    return seen


def test_keyboard_corrector_offers_the_key_held_down_and_nothing_else():
    """xdotool keydown / keyup on the GUI: a held key's action runs (``chosen_by`` advisor,
    ``corrected``); released, the fused action (fast, the full observer's) runs again."""
    need_x_tools()
    deadline = time.time() + GUI_SECONDS
    xvfb = child = None
    fused = (0, "full_observer", 0)
    try:
        xvfb, display = start_xvfb(deadline)
        env, child = gui_child(display, ["-c", KEYBOARD_CORRECTOR_CHILD])
        q = lines_reader(child, "STEP", lambda r: (int(r[0]), r[1], int(r[2])))
        first = next_items(q, 5, deadline)
        assert first == [fused] * 5, f"no key held: the fused action runs: {first}"
        wid = window(display, deadline)
        for key, action in (("Left", 1), ("s", 4), ("Right", 2)):
            xdotool(env, "keydown", "--window", wid, key)
            _until(q, (action, "advisor", 1), deadline)
            held = next_items(q, 10, deadline)
            assert held == [(action, "advisor", 1)] * 10, f"{key} held: {held}"
            xdotool(env, "keyup", "--window", wid, key)
            _until(q, fused, deadline)
            free = next_items(q, 10, deadline)
            assert free == [fused] * 10, f"{key} released: the corrector offers nothing: {free}"
    finally:
        stop(child)
        stop(xvfb)
