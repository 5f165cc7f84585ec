"""Phase 1 from a recorded drive: the runner replays a demo's episodes (seeds, lengths,
perturbations) in place of the scripted advisor, and says so when it cannot."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

import marl_attn
from marl_attn.advisors.demos import DemoError, record_demo
from marl_attn.training.runner import Runner, episode_seed, read_metrics

REPO = Path(__file__).resolve().parents[2]


def _record(path, scenario="paper", episodes=1, seed=None, max_steps=200, overrides=None):
    env = marl_attn.parallel_env(scenario, phase=1, overrides=overrides)
    seed = episode_seed(0, 1, 0) if seed is None else seed
    out = record_demo(env, path, episodes=episodes, seed=seed, max_steps=max_steps)
    env.close()
    return out


def test_a_demo_of_the_scripted_drive_trains_the_same_run_as_the_scripted_advisor(tmp_path):
    """The scripted advisor's own phase-1 episode, recorded on the plain paper scenario (its
    episode section differs from the --quick run's) and replayed: the same phase-1 and
    phase-2 metrics as the run the scripted advisor drove, so the same learners."""
    demo = _record(tmp_path / "scripted.npz")
    own = Runner(marl_attn.load_scenario("paper"), tmp_path / "own", seed=0, quick=True)
    own.run(pause_at=3)
    replayed = Runner(marl_attn.load_scenario("paper"), tmp_path / "demo", seed=0, quick=True,
                      demo=demo)  # fmt: skip
    replayed.run(pause_at=3)
    a, b = read_metrics(tmp_path / "own"), read_metrics(tmp_path / "demo")
    assert [m["phase"] for m in a] == [1, 2] and a == b, (a, b)
    assert a[0]["motor_steps"] == 200
    state = json.loads((tmp_path / "demo" / "checkpoint" / "state.json").read_text())
    assert state["demo"]["path"] == str(demo) and len(state["demo"]["sha256"]) == 64


def test_phase1_replays_every_demo_episode_with_its_seed_and_length(tmp_path):
    # single-step noise only (an excursion can end an episode before its 60 steps); the
    # run's scenario has excursions, the replay has the demo's (none)
    quiet = {"phases.advisor_excursions.probability": 0.0}
    demo = _record(tmp_path / "two.npz", episodes=2, seed=11, max_steps=60, overrides=quiet)
    sc = marl_attn.load_scenario("paper", **{"phases.phase1_episodes": 5})
    runner = Runner(sc, tmp_path / "run", seed=0, quick=False, demo=demo)
    assert runner.schedule.phase1 == 2, "the demo's episodes replace the phase-1 schedule"
    runner.run(pause_at=2)
    p1 = read_metrics(tmp_path / "run")
    assert [(m["phase"], m["episode"], m["motor_steps"], m["end"]) for m in p1] == [
        (1, 0, 60, "cut"), (1, 1, 60, "cut"),
    ]  # fmt: skip
    other = _record(tmp_path / "other.npz", episodes=2, seed=12, max_steps=60, overrides=quiet)
    # a run stopped in phase 1 resumes only with the demo it replays
    stopped = Runner(sc, tmp_path / "stopped", seed=0, demo=demo)
    stopped.run(episodes=1)
    with pytest.raises(ValueError, match="phase 1 of this run replays .*two.npz; resume with"):
        Runner(sc, tmp_path / "stopped", seed=0, demo=other).run(resume=True)


def test_a_demo_of_another_road_is_refused_naming_the_difference(tmp_path):
    demo = _record(tmp_path / "winding.npz", scenario="winding", max_steps=5)
    with pytest.raises(DemoError, match="recorded on scenario 'winding'.*'paper'.*differ in"):
        Runner(marl_attn.load_scenario("paper"), tmp_path / "run", demo=demo)
    done = subprocess.run(
        [sys.executable, "-m", "marl_attn.cli", "train", "paper", "--quick", "--out",
         str(tmp_path / "cli"), "--demo", str(tmp_path / "missing.npz")],
        cwd=tmp_path, capture_output=True, text=True, env={"PYTHONPATH": str(REPO)},
    )  # fmt: skip
    assert done.returncode == 2, done.stderr
    ours = [ln for ln in done.stderr.splitlines() if not ln.startswith("pybullet build time")]
    assert ours == [f"marl-attn train: {tmp_path / 'missing.npz'}: no such demo file"]
