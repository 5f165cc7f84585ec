"""Recorded corrections: a recorded session replays step for step; a demo replays as
corrections; a replay off its drive, its episodes or its scenario is one clear error."""

from __future__ import annotations

import numpy as np
import pytest
from pinned import START_KW

import marl_attn
from marl_attn.advisors.correctors import ScriptedCorrector
from marl_attn.advisors.demos import load_demo, record_demo
from marl_attn.advisors.recordings import (
    CorrectionRecorder,
    CorrectionsError,
    ReplayCorrector,
    load_corrections,
)

FAST = {"belief": np.array([1, 0, 0, 0, 0], np.float32), "expertness": np.ones(1, np.float32)}
MEDIUM = {"belief": np.array([0, 0, 0, 1, 0], np.float32), "expertness": np.ones(1, np.float32)}
NOOP = {"belief": np.full(5, 0.2, np.float32), "expertness": np.zeros(1, np.float32)}
AHEAD = {"obstacles": [{"arc_length": 0.35, "lane": 0}]}  # a robot 0.35 m ahead in lane 0


def _drive(corrector, seeds, steps=120, driver=FAST, scenario="paper", overrides=AHEAD):
    """Phase 2, the full observer's ``driver`` action fused; per episode, per motor step:
    (x, y, executed action, chosen_by, corrected)."""
    env = marl_attn.parallel_env(
        scenario, phase=2, fusion="full_observer", corrector=corrector, overrides=overrides,
        episode__terminate_on_collision=False, episode__laps=0,
        episode__max_motor_steps=steps, episode__max_off_road_steps=10**6, **START_KW,
    )  # fmt: skip
    out = []
    try:
        for seed in seeds:
            env.reset(seed=seed)
            rows = []
            while env.agents:
                acts = {a: (driver if a == "full_observer" else NOOP) for a in env.agents}
                *_, infos = env.step(acts)
                i = infos["lde_mn"]
                rows.append((i["truth"]["x"], i["truth"]["y"], i["motor_action"],
                             i["chosen_by"], i["corrected"]))  # fmt: skip
            out.append(rows)
    finally:
        env.close()
    return out


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """The scripted corrector's session with a reckless driver, two episodes, recorded."""
    recorder = CorrectionRecorder(ScriptedCorrector())
    drive = _drive(recorder, [3, 4])
    path = recorder.save(tmp_path_factory.mktemp("c") / "session.npz", seeds=[3, 4],
                         phases=[2, 2])  # fmt: skip
    return path, drive


def test_recorded_corrections_replay_the_session_step_for_step(recorded):
    path, drive = recorded
    meta, arrays = load_corrections(path)
    corrected = [sum(r[4] for r in episode) for episode in drive]
    assert min(corrected) > 0, f"the corrector stepped in in both episodes: {corrected}"
    assert meta["seeds"] == [3, 4] and meta["phases"] == [2, 2] and meta["episodes"] == 2
    assert meta["corrector"] == "scripted-corrector" and meta["scenario"]["name"] == "paper"
    assert np.bincount(arrays["episode"], minlength=2).tolist() == corrected
    assert set(arrays["proposed"].tolist()) == {0}, "it only ever replaced the driver's fast"
    replay = ReplayCorrector(path)
    assert replay.seeds == [3, 4]
    again = _drive(replay, replay.seeds)
    assert again == drive, "same positions, actions, chosen_by and corrected flags"


def test_a_replay_off_its_drive_episodes_or_scenario_is_one_clear_error(recorded, tmp_path):
    path, _ = recorded
    with pytest.raises(CorrectionsError, match="left the recorded drive at step .* of episode "
                       "1 .*recorded seed 3 and drive the same policies"):  # fmt: skip
        _drive(ReplayCorrector(path), [3], driver=MEDIUM)
    with pytest.raises(CorrectionsError, match=r"has 2 episode\(s\); episode 3 was started"):
        _drive(ReplayCorrector(path), [3, 4, 5])
    with pytest.raises(CorrectionsError, match="recorded on scenario 'paper'.*'winding'.*"
                       "differ in .*track.control_points"):  # fmt: skip
        _drive(ReplayCorrector(path), [3], scenario="winding", overrides=None)
    with pytest.raises(CorrectionsError, match="no such corrections file"):
        ReplayCorrector(tmp_path / "missing.npz")
    (tmp_path / "text.npz").write_text("not a recording\n")
    with pytest.raises(CorrectionsError, match="not a readable corrections file"):
        ReplayCorrector(tmp_path / "text.npz")
    np.savez(tmp_path / "plain.npz", actions=np.zeros(3))
    with pytest.raises(CorrectionsError, match="not a corrections file \\(format is not"):
        ReplayCorrector(tmp_path / "plain.npz")


def test_a_demo_replays_as_corrections_of_every_step(tmp_path):
    """The demo's executed actions (perturbations included) offered at every step drive a
    phase-2 env along the recorded drive exactly."""
    env = marl_attn.parallel_env("paper", phase=1, **START_KW)
    path = record_demo(env, tmp_path / "demo.npz", episodes=1, seed=5, max_steps=100)
    env.close()
    demo = load_demo(path)
    replay = ReplayCorrector(path)
    assert replay.seeds == [5] and replay.episodes == 1
    (drive,) = _drive(replay, replay.seeds, steps=100, overrides=None)
    xy = np.array([(r[0], r[1]) for r in drive])
    assert np.abs(xy - demo.xy).max() == 0.0, "the replay is the recorded drive"
    assert [r[2] for r in drive] == demo.actions.tolist()
    assert all(r[3] == "advisor" and r[4] for r in drive), "every step is a correction"
