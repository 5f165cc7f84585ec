"""The advisors in numbers: the scripted driver's three laps of every bundled scenario, the
keyboard for real (Xvfb + xdotool), recorded demos and their replay, and the errors."""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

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

import marl_attn
from marl_attn.advisors import DrivingParams, KeyboardAdvisor, ScriptedAdvisor
from marl_attn.advisors.demos import DemoAdvisor, DemoError, load_demo, record_demo, scenario_hash
from marl_attn.scenario import bundled_scenarios
from marl_attn.world.epuck import BODY_RADIUS
from marl_attn.world.world import World

REPO = Path(__file__).resolve().parents[2]
NOOP = {"belief": np.full(5, 0.2, np.float32), "expertness": np.zeros(1, np.float32)}
FAST, LEFT, RIGHT, MEDIUM, SLOW = range(5)
# the advisor's own actions, no perturbations
QUIET = {"phases.advisor_noise": 0.0, "phases.advisor_excursions.probability": 0.0}


def _noop(env) -> dict:
    return {a: NOOP for a in env.agents}


# -- the scripted driver ---------------------------------------------------------------------
def _drive(scenario: str, **overrides) -> dict:
    """Three laps (or until the episode ends) with the default advisor; the numbers."""
    ov = {**QUIET, "episode.terminate_on_collision": False, "episode.max_motor_steps": 6000}
    env = marl_attn.parallel_env(scenario, phase=1, overrides={**ov, **overrides})
    env.reset(seed=0)
    length = env.world.track.length
    steps = on_road = collisions = wrong_side = in_right_lane = 0
    info = {}
    while env.agents:
        _, _, _, _, infos = env.step(_noop(env))
        info = infos[env.possible_agents[0]]
        t = info["truth"]
        steps += 1
        on_road += t["footprint_on_road"] >= 0.99
        collisions += t["collision"]
        in_right_lane += t["lane"] == 0
        for arc, lateral, _ in t["obstacles"]:  # beside another robot: on its other lane's side
            ds = (arc - t["arc_length"] + length / 2) % length - length / 2
            if abs(ds) < 2 * BODY_RADIUS and (t["lateral"] > lateral) != (lateral < 0):
                wrong_side += 1
    env.close()
    return {
        "steps": steps,
        "laps": info["truth"]["laps"],
        "collisions": collisions,
        "on_road": on_road / steps,
        "right_lane": in_right_lane / steps,
        "wrong_side": wrong_side,
        "end": info["end"],
    }


@pytest.mark.parametrize("scenario", bundled_scenarios())
def test_scripted_advisor_drives_three_laps_on_the_road_without_collisions(scenario):
    r = _drive(scenario)
    numbers = (
        f"{scenario}: {r['steps']} steps, {r['laps']:.3f} laps, {r['collisions']} collisions, "
        f"footprint on the road (>= 0.99) in {r['on_road']:.4f} of the steps, right lane "
        f"{r['right_lane']:.3f}, end {r['end']!r}"
    )
    assert r["end"] == "laps" and r["laps"] >= 3.0, numbers
    assert r["collisions"] == 0, numbers
    assert r["on_road"] >= 0.99, numbers
    # Camera-readable: mostly in the right lane, and beside another robot always on the side
    # of the other lane (it passes robots in the right lane on their left).
    assert r["right_lane"] >= 0.75, numbers
    assert r["wrong_side"] == 0, f"{numbers}; {r['wrong_side']} steps beside a robot in its lane"


def test_scripted_advisor_adopts_the_world_it_is_attached_to():
    # Built for the paper's road, given to an env on the winding road: attach() rebinds it.
    with World(marl_attn.load_scenario("paper")) as paper:
        advisor = ScriptedAdvisor.for_world(paper, follow_gap=0.2)
    env = marl_attn.parallel_env("winding", phase=1, advisor=advisor, overrides=QUIET)
    env.reset(seed=0)
    assert advisor.track is env.world.track
    off = sum(env.step(_noop(env))[4]["lde_mn"]["truth"]["footprint_on_road"] < 0.99
              for _ in range(300))  # fmt: skip
    env.close()
    assert off == 0, f"{off} of 300 steps partly off the winding road after attach()"


def test_scripted_advisor_parameters_are_checked_and_documented():
    with World(marl_attn.load_scenario("paper")) as w:
        with pytest.raises(TypeError, match="unknown parameter.*lookahed"):
            ScriptedAdvisor.for_world(w, lookahed=0.2)
        with pytest.raises(ValueError, match="horizon must be at least 1"):
            ScriptedAdvisor.for_world(w, horizon=0)
        a = ScriptedAdvisor.for_world(w, horizon=1)
        assert 0 <= a(w.truth, w.sensing) <= 4
    source = (REPO / "marl_attn" / "advisors" / "scripted.py").read_text()
    for name in DrivingParams.__dataclass_fields__:
        line = next(ln for ln in source.splitlines() if ln.strip().startswith(f"{name}:"))
        assert "# [" in line, f"DrivingParams.{name} has no unit: {line.strip()}"


def test_an_advisor_offering_anything_but_a_motor_action_is_an_error_naming_it():
    class Seven:
        name = "lucky-seven"

        def __call__(self, truth, sensing):
            return 7

    env = marl_attn.parallel_env("paper", phase=1, advisor=Seven())
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"advisor lucky-seven offered 7, not a motor action"):
        env.step(_noop(env))
    env.close()


# -- the keyboard ----------------------------------------------------------------------------
def test_keyboard_advisor_needs_the_gui():
    env = marl_attn.parallel_env("paper", phase=1, advisor=KeyboardAdvisor())
    with pytest.raises(ValueError, match='render_mode="human"'):
        env.reset(seed=0)
    with pytest.raises(RuntimeError, match="not attached"):
        KeyboardAdvisor()(None)


KEYBOARD_CHILD = """
import sys, time
import numpy as np
import marl_attn
from marl_attn.advisors import KeyboardAdvisor
env = marl_attn.parallel_env(
    "paper", phase=1, render_mode="human", advisor=KeyboardAdvisor(),
    overrides={"phases.advisor_noise": 0.0, "phases.advisor_excursions.probability": 0.0,
               "episode.laps": 0,
               "episode.max_off_road_steps": 10**6, "episode.max_motor_steps": 10**6,
               "episode.terminate_on_collision": False},
)
env.reset(seed=0)
act = {a: {"belief": np.full(5, 0.2, np.float32), "expertness": np.zeros(1, np.float32)}
       for a in env.agents}
t0 = time.time()
while time.time() - t0 < 90:
    _, _, _, _, infos = env.step(act)
    print("ACTION", infos["lde_mn"]["motor_action"], flush=True)
    time.sleep(0.01)
"""


def _press_until(key: str, want: int, wid: str, env: dict, q, deadline: float):
    """Send ``key`` to the window (again every 20 steps: the first may come before the
    window takes keys) until the executed action is ``want``."""
    seen: list[int] = []
    while not seen or seen[-1] != want:
        if len(seen) % 20 == 0:
            xdotool(env, "key", "--window", wid, key)
        seen += next_items(q, 1, deadline)
        assert len(seen) < 300, f"key {key}: executed {seen[-20:]}, never {want}"


def test_keyboard_advisor_follows_keys_sent_to_the_gui():
    need_x_tools()
    deadline = time.time() + GUI_SECONDS
    xvfb = child = None
    try:
        xvfb, display = start_xvfb(deadline)
        env, child = gui_child(display, ["-c", KEYBOARD_CHILD])
        q = lines_reader(child, "ACTION", lambda rest: int(rest[0]))
        first = next_items(q, 5, deadline)
        assert first == [MEDIUM] * 5, f"before any key the initial action (medium) holds: {first}"
        wid = window(display, deadline)
        for key, want in (("s", SLOW), ("Up", FAST), ("Left", LEFT), ("Right", RIGHT),
                          ("m", MEDIUM), ("s", SLOW)):  # fmt: skip
            _press_until(key, want, wid, env, q, deadline)
            held = next_items(q, 8, deadline)
            assert held == [want] * 8, f"after key {key} the action {want} is held: {held}"
    finally:
        stop(child)
        stop(xvfb)


# -- demos -----------------------------------------------------------------------------------
# the scenario's single-step perturbations, not its excursions (which end episodes early)
DEMO_OV = {"phases.advisor_excursions.probability": 0.0}


@pytest.fixture(scope="module")
def demo_file(tmp_path_factory) -> Path:
    """A scripted drive on the paper's road: two episodes of 150 steps, seeds 5 and 6."""
    env = marl_attn.parallel_env("paper", phase=1, overrides=DEMO_OV)  # advisor_noise 0.2
    path = record_demo(env, tmp_path_factory.mktemp("demo") / "paper.npz", episodes=2, seed=5,
                       max_steps=150)  # fmt: skip
    env.close()
    return path


def test_record_demo_writes_observations_actions_rewards_and_the_scenario(demo_file):
    demo = load_demo(demo_file)
    scenario = marl_attn.load_scenario("paper", **DEMO_OV)
    assert demo.episodes == 2 and demo.seeds == [5, 6]
    assert list(demo.step_starts) == [0, 150, 300] and list(demo.obs_starts) == [0, 151, 302]
    assert demo.meta["scenario"] == json.loads(json.dumps(scenario.model_dump(mode="json")))
    assert demo.meta["scenario_hash"] == scenario_hash(scenario)
    assert demo.meta["advisor"] == "scripted" and demo.meta["ends"] == ["max_steps"] * 2
    assert demo.obs["full_observer"].shape == (302, 32) and demo.obs["lde_ir"].shape == (302, 8)
    assert demo.actions.shape == demo.advice.shape == demo.rewards.shape == (300,)
    noisy = int(np.sum(demo.actions != demo.advice))
    assert 20 <= noisy <= 100, f"{noisy} of 300 steps perturbed (advisor_noise 0.2)"
    assert demo.meta["advisor_noise"] == 0.2 and demo.meta["advisor_excursions"] is None
    assert np.all(demo.rewards <= 0.0)
    assert not list(demo_file.parent.glob("*.tmp")), "the temporary file was left behind"


def test_demo_replay_reproduces_the_recorded_drive(demo_file):
    demo = load_demo(demo_file)
    advisor = DemoAdvisor(demo_file)
    env = marl_attn.parallel_env("paper", phase=1, advisor=advisor, overrides=DEMO_OV)
    for e in range(demo.episodes):
        obs, _ = env.reset(seed=advisor.seeds[e])
        o0 = demo.obs_starts[e]
        assert np.array_equal(obs["full_observer"], demo.obs["full_observer"][o0])
        xy, acts, rews, fo = [], [], [], []
        for _ in range(150):
            obs, rew, _, _, infos = env.step(_noop(env))
            info = infos["lde_mn"]
            xy.append((info["truth"]["x"], info["truth"]["y"]))
            acts.append(info["motor_action"])
            rews.append(rew["lde_mn"])
            fo.append(obs["full_observer"])
        steps = demo.episode_steps(e)
        off = float(np.abs(np.array(xy) - demo.xy[steps]).max())
        assert off == 0.0, f"episode {e + 1}: the replay is {off} m off the recording"
        assert acts == demo.actions[steps].tolist()
        assert np.allclose(rews, demo.rewards[steps])
        assert np.array_equal(np.stack(fo), demo.obs["full_observer"][o0 + 1 : o0 + 151])
    with pytest.raises(DemoError, match="episode 2 of the recording ends after 150 steps"):
        env.step(_noop(env))
    with pytest.raises(DemoError, match="2 episode.*episode 3 was started"):
        env.reset(seed=7)
        env.step(_noop(env))
    env.close()


def test_a_demo_notes_near_robot_excursions(tmp_path):
    ov = {"phases.advisor_excursions.probability": 0.0, "phases.advisor_noise": 0.0,
          "phases.advisor_excursions.near_robot_probability": 0.3,
          "phases.advisor_excursions.near_robot_gap": 0.4}  # fmt: skip
    env = marl_attn.parallel_env("paper", phase=1, overrides=ov)
    path = record_demo(env, tmp_path / "near.npz", episodes=1, seed=3, max_steps=5)
    env.close()
    demo = load_demo(path)
    assert demo.meta["advisor_excursions"] == {"probability": 0.0, "min_steps": 3,
                                               "max_steps": 8, "near_robot_probability": 0.3,
                                               "near_robot_gap": 0.4}  # fmt: skip
    ex = demo.excursions()
    assert (ex.probability, ex.near_robot_probability, ex.near_robot_gap) == (0.0, 0.3, 0.4)


def test_a_demo_with_excursions_replays_them(tmp_path):
    ov = {"phases.advisor_excursions.probability": 0.2, "phases.advisor_noise": 0.0}
    env = marl_attn.parallel_env("paper", phase=1, overrides=ov)
    path = record_demo(env, tmp_path / "ex.npz", episodes=1, seed=3, max_steps=60)
    env.close()
    demo = load_demo(path)
    assert demo.meta["advisor_excursions"] == {"probability": 0.2, "min_steps": 3,
                                               "max_steps": 8}  # fmt: skip
    assert demo.excursions().probability == 0.2
    assert demo.excursions().near_robot_probability is None
    held = int(np.sum(demo.actions != demo.advice))
    assert held >= 10, f"only {held} of {len(demo.actions)} steps off the advisor's choice"
    env = marl_attn.parallel_env("paper", phase=1, advisor=DemoAdvisor(path), overrides=ov)
    env.reset(seed=3)
    xy = []
    while env.agents and len(xy) < len(demo.actions):
        _, _, _, _, infos = env.step(_noop(env))
        xy.append((infos["lde_mn"]["truth"]["x"], infos["lde_mn"]["truth"]["y"]))
    env.close()
    assert len(xy) == len(demo.actions)
    assert float(np.abs(np.array(xy) - demo.xy).max()) == 0.0, "the replay left the recording"


def test_demo_replay_with_another_seed_is_caught(demo_file):
    env = marl_attn.parallel_env("paper", phase=1, advisor=DemoAdvisor(demo_file),
                                 overrides=DEMO_OV)  # fmt: skip
    env.reset(seed=99)  # other IR noise and other perturbations than seed 5's
    with pytest.raises(DemoError, match="left the recorded drive.*recorded seed 5"):
        for _ in range(150):
            env.step(_noop(env))
    env.close()


def test_demo_on_another_scenario_is_an_error_naming_both(demo_file):
    env = marl_attn.parallel_env("winding", phase=1, advisor=DemoAdvisor(demo_file))
    with pytest.raises(DemoError) as err:
        env.reset(seed=5)
    msg = str(err.value)
    assert "'paper'" in msg and "'winding'" in msg and "track.control_points" in msg, msg
    env = marl_attn.parallel_env("paper", phase=1, advisor=DemoAdvisor(demo_file),
                                 overrides={**DEMO_OV, "reward.collision": -20.0})  # fmt: skip
    with pytest.raises(DemoError, match="differ in reward.collision$"):
        env.reset(seed=5)


def test_record_demo_needs_phase_1_and_writes_atomically(demo_file, tmp_path, monkeypatch):
    with pytest.raises(ValueError, match="phase-1 env.*phase 2"):
        record_demo(marl_attn.parallel_env("paper", phase=2), tmp_path / "x.npz")
    target = tmp_path / "keep.npz"
    shutil.copy(demo_file, target)

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez_compressed", broken)
    env = marl_attn.parallel_env("paper", phase=1)
    with pytest.raises(OSError, match="disk full"):
        record_demo(env, target, max_steps=3)
    assert load_demo(target).episodes == 2, "a failed write must leave the old file intact"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.npz"]


def _rewrite(src: Path, dst: Path, drop=(), **changes) -> Path:
    with np.load(src) as z:
        entries = {k: z[k] for k in z.files if k not in drop}
    entries.update(changes)
    np.savez(dst, **entries)
    return dst


def _meta_with(src: Path, **fields) -> np.ndarray:
    with np.load(src) as z:
        meta = json.loads(str(z["meta"][()]))
    meta.update(fields)
    return np.array(json.dumps(meta))


@pytest.mark.parametrize(
    "kind, expected",
    [
        ("missing", "no such demo file"),
        ("truncated", "not a readable demo file"),
        ("text", "not a readable demo file"),
        ("pickle", "not a readable demo file"),
        ("plain_npz", "not a demo file \\(no 'meta' entry\\)"),
        ("meta_not_json", "'meta' is not JSON"),
        ("other_format", "format is not 'marl_attn.demo'"),
        ("version", "version 99, this marl_attn reads version 1"),
        ("missing_keys", "lacks the entries actions, obs.lde_ir"),
        ("short_rewards", "damaged demo: rewards has 299 steps, actions 300"),
        ("bad_advice", "advice holds values outside 0..4"),
    ],
)
def test_a_corrupt_demo_file_is_one_clear_error(demo_file, tmp_path, kind, expected):
    path = tmp_path / "bad.npz"
    data = demo_file.read_bytes()
    if kind == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif kind == "text":
        path.write_text("not a demo\n")
    elif kind == "pickle":
        np.savez(path, meta=np.array([{"format": "marl_attn.demo"}], dtype=object))
    elif kind == "plain_npz":
        np.savez(path, actions=np.zeros(3))
    elif kind == "meta_not_json":
        _rewrite(demo_file, path, meta=np.array("{oops"))
    elif kind == "other_format":
        _rewrite(demo_file, path, meta=_meta_with(demo_file, format="something else"))
    elif kind == "version":
        _rewrite(demo_file, path, meta=_meta_with(demo_file, version=99))
    elif kind == "missing_keys":
        _rewrite(demo_file, path, drop=("actions", "obs.lde_ir"))
    elif kind == "short_rewards":
        _rewrite(demo_file, path, rewards=np.zeros(299, np.float32))
    elif kind == "bad_advice":
        _rewrite(demo_file, path, advice=np.full(300, 9, np.int8))
    with pytest.raises(DemoError, match=expected) as err:
        DemoAdvisor(path)
    msg = str(err.value)
    assert msg.startswith(str(path)) and "\n" not in msg, msg
    assert isinstance(err.value, ValueError)
