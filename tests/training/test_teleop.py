"""``marl-attn teleop``: the errors a person can cause, pacing, joining a run's phase 2 or 3
(a scripted stand-in for the person, and the run lock), and both modes for real under Xvfb
(a virtual display, keys sent with xdotool)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from gui_helpers import GUI_SECONDS, gui_child, need_x_tools, start_xvfb, stop, window

from marl_attn.advisors.correctors import ScriptedCorrector
from marl_attn.advisors.demos import load_demo
from marl_attn.advisors.recordings import ReplayCorrector, load_corrections
from marl_attn.cli import main
from marl_attn.training.checkpoints import run_scenario
from marl_attn.training.run_lock import LOCK, RunLock, RunLockedError, read_lock
from marl_attn.training.runner import Runner, episode_seed, read_metrics
from marl_attn.training.teleop import Paced, TeleopError, check_display, join

REPO = Path(__file__).resolve().parents[2]
NO_DISPLAY = (
    "marl-attn teleop: no display for the PyBullet GUI: DISPLAY is not set (run it on a "
    "desktop, with ssh -X, or under xvfb-run)\n"
)


def _cli(*argv, env=None, timeout=120) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(REPO), **(env or {})}
    env = {k: v for k, v in env.items() if v is not None}
    return subprocess.run([sys.executable, "-m", "marl_attn.cli", *argv], env=env,
                          capture_output=True, text=True, timeout=timeout)  # fmt: skip


# -- errors a person can cause ---------------------------------------------------------------
def test_teleop_without_a_display_is_one_line_and_exit_2(tmp_path):
    done = _cli("teleop", "paper", "--record", str(tmp_path / "d.npz"), env={"DISPLAY": None})
    assert (done.returncode, done.stderr) == (2, NO_DISPLAY), done.stderr
    assert not list(tmp_path.iterdir()), "nothing written"


def test_check_display_names_what_is_missing():
    with pytest.raises(TeleopError, match="DISPLAY is not set"):
        check_display({}, "linux")
    with pytest.raises(TeleopError) as err:
        check_display({"DISPLAY": ":987.0"}, "linux")
    assert str(err.value) == (
        "no X server at DISPLAY=:987.0 (no /tmp/.X11-unix/X987); start one or fix DISPLAY"
    )
    check_display({}, "darwin")  # macOS and Windows open their own windows
    check_display({"DISPLAY": "remote-host:10.0"}, "linux")  # cannot be checked from here


@pytest.mark.parametrize(
    "argv, message",
    [
        ([], "give --record FILE (drive phase 1 and record it) or --join RUN_DIR"),
        (["paper", "--join", "x"], "SCENARIO: only with --record (--join continues the run's"),
        (["--join", "x", "--max-steps", "5"], "--max-steps: only with --record"),
        (["--join", "nowhere"], "nowhere: no checkpoint to join (not a marl-attn train run?)"),
        (["--record", "d.npz", "--noise", "2"], "noise must lie in [0, 1], got 2.0"),
        (["--record", "d.npz", "--speed", "0"], "speed must be above 0, got 0.0"),
    ],
)
def test_a_persons_mistake_is_one_line_and_exit_2(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("DISPLAY", ":0")
    monkeypatch.setattr("marl_attn.training.teleop.check_display", lambda *a: None)
    assert main(["teleop", *argv]) == 2
    err = capsys.readouterr().err
    assert err == f"marl-attn teleop: {message}" + err[len("marl-attn teleop: ") + len(message):]
    assert err.count("\n") == 1, err


def test_paced_waits_one_control_period_a_call_at_the_given_speed():
    t = [100.0]
    slept = []

    def sleep(dt):
        slept.append(round(dt, 6))
        t[0] += dt

    class World:
        dt = 0.2

    paced = Paced(lambda *a: 3, speed=2.0, clock=lambda: t[0], sleep=sleep)
    paced.attach(World())
    assert [paced(None, None) for _ in range(3)] == [3, 3, 3]
    assert slept == [0.1, 0.1], "the first call runs at once, then one period / speed apart"
    t[0] += 5.0
    paced(None, None)
    assert slept == [0.1, 0.1], "no wait when the caller was slower than the period"


# -- joining a run ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def paused_run(tmp_path_factory) -> Path:
    """A --quick run stopped where phase 2 begins (``marl-attn train ... --pause-at 2``)."""
    run = tmp_path_factory.mktemp("paused") / "run"
    done = _cli("train", "paper", "--quick", "--out", str(run), "--pause-at", "2",
                "--no-progress")  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[-1] == (
        f"paused at phase 2 episode 0: checkpoint in {run}; join it with marl-attn teleop "
        f"--join {run}, or continue with --resume"
    )
    return run


def _copy(run: Path, to: Path) -> Path:
    shutil.copytree(run, to)
    return to


def test_joining_a_run_continues_it_and_counts_the_corrections(paused_run, tmp_path):
    """A scripted stand-in for the person joins for two episodes (phase 2's one, phase 3's
    first); replaying the corrections it made on a copy of the paused run gives the same
    metrics, line for line."""
    run = _copy(paused_run, tmp_path / "run")
    dead = subprocess.Popen(["true"])
    dead.wait()
    (run / LOCK).write_text(json.dumps({"pid": dead.pid, "host": os.uname().nodename}))
    s = join(run, episodes=2, corrector=ScriptedCorrector(), speed=None, gui=False)
    assert (run / LOCK).read_text() == "", "a dead writer's label is replaced, then emptied"
    assert read_lock(run) is None
    metrics = read_metrics(run)
    assert [(m["phase"], m["episode"]) for m in metrics] == [(1, 0), (2, 0), (3, 0)]
    new = metrics[1:]
    assert s["episodes"] == 2 and s["played"] == [(2, 0), (3, 0)]
    assert s["interventions"] == sum(m["interventions"] for m in new) > 0
    assert s["motor_steps"] == sum(m["motor_steps"] for m in new)
    state = json.loads((run / "checkpoint" / "state.json").read_text())
    assert (state["phase"], state["episode"], state["metrics_lines"]) == (3, 1, 3)
    meta, arrays = load_corrections(s["corrections"])
    assert Path(s["corrections"]) == run / "corrections-phase2-episode0.npz"
    assert meta["seeds"] == [episode_seed(0, 2, 0), episode_seed(0, 3, 0)]
    assert meta["phases"] == [2, 3] and meta["corrector"] == "scripted-corrector"
    assert np.bincount(arrays["episode"], minlength=2).tolist() == [
        m["interventions"] for m in new
    ]
    again = _copy(paused_run, tmp_path / "again")
    runner = Runner(run_scenario(again), again, seed=0, quick=True,
                    corrector=ReplayCorrector(s["corrections"]))  # fmt: skip
    runner.run(resume=True, episodes=2)
    assert read_metrics(again) == metrics


def _holder(run: Path) -> subprocess.Popen:
    """Another process holding ``run``'s lock (until it is killed)."""
    code = ("import sys, time; from marl_attn.training.run_lock import RunLock; "
            "RunLock(sys.argv[1], 'marl-attn train').acquire(); print('held', flush=True); "
            "time.sleep(120)")  # fmt: skip
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    writer = subprocess.Popen([sys.executable, "-c", code, str(run)], env=env, text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)  # fmt: skip
    assert writer.stdout.readline() == "held\n"
    return writer


def test_joining_a_run_another_process_writes_is_refused(paused_run, tmp_path):
    run = _copy(paused_run, tmp_path / "run")
    writer = _holder(run)
    try:
        since = json.loads((run / LOCK).read_text())["since"]
        expected = (
            f"{run}: another process writes this run (pid {writer.pid}, `marl-attn train`, "
            f"since {since}); wait for it or use another --out"
        )
        with pytest.raises(RunLockedError) as err:
            join(run, episodes=1, corrector=ScriptedCorrector(), speed=None, gui=False)
        assert str(err.value) == expected
        done = _cli("teleop", "--join", str(run), env={"DISPLAY": None})
        assert done.returncode == 2
        assert done.stderr.splitlines()[-1] == f"marl-attn teleop: {expected}"
    finally:
        writer.kill()
        writer.wait()
    assert len(read_metrics(run)) == 1, "nothing was written to the locked run"
    # Killed, the writer's lock is gone with it (its label stays, naming a dead process).
    assert read_lock(run) is None
    s = join(run, episodes=1, corrector=ScriptedCorrector(), speed=None, gui=False)
    assert s["episodes"] == 1 and len(read_metrics(run)) == 2


def test_a_run_in_phase_1_or_finished_cannot_be_joined(paused_run, tmp_path):
    run = _copy(paused_run, tmp_path / "run")
    path = run / "checkpoint" / "state.json"
    state = json.loads(path.read_text())
    path.write_text(json.dumps({**state, "phase": 1}))
    with pytest.raises(TeleopError, match="is in phase 1, where the advisor drives; join a run "
                       r"in phase 2 or 3 \(marl-attn train ... --pause-at 2 stops one there\)"):
        join(run, gui=False)
    path.write_text(json.dumps({**state, "done": True}))
    with pytest.raises(TeleopError, match="the run has finished training; there is nothing"):
        join(run, gui=False)


def _try_lock_in_a_child(run: Path) -> str:
    """What a forked child gets from ``RunLock(run).acquire()``: "held" or the refusal."""
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: a process of its own, whatever its parent holds
        os.close(read)
        try:
            RunLock(run).acquire()
            out = "held"
        except RunLockedError as err:
            out = str(err)
        os.write(write, out.encode())
        os._exit(0)
    os.close(write)
    with os.fdopen(read) as f:
        out = f.read()
    os.waitpid(pid, 0)
    return out


def test_the_runner_holds_the_run_lock_while_it_trains(paused_run, tmp_path):
    run = _copy(paused_run, tmp_path / "run")
    seen = []

    def progress(phase, episode, total, stats):
        seen.append(json.loads((run / LOCK).read_text())["pid"])
        out = _try_lock_in_a_child(run)
        assert out.startswith(f"{run}: another process writes this run (pid {os.getpid()}, `")
        with RunLock(run):  # within the process that holds it, the lock is re-entrant
            pass
        assert _try_lock_in_a_child(run) != "held", "still held after the inner release"

    Runner(run_scenario(run), run, seed=0, quick=True, progress=progress).run(resume=True,
                                                                              episodes=1)
    assert seen == [os.getpid()] and (run / LOCK).read_text() == ""
    assert _try_lock_in_a_child(run) == "held"


# -- for real, under Xvfb --------------------------------------------------------------------
def _keys_while_running(argv, key: str, deadline: float, cwd: Path):
    """Run ``marl-attn ARGV`` on a virtual display; once its window shows, hold ``key`` down
    for 0.5 s, then up for 0.5 s, again and again until it ends (the drive starts a few
    seconds after the window shows, and keys before that are not the drive's)."""
    need_x_tools()
    xvfb = child = None
    try:
        xvfb, display = start_xvfb(deadline)
        env, child = gui_child(display, ["-m", "marl_attn.cli", *argv], cwd=cwd,
                               stderr=subprocess.PIPE)  # fmt: skip
        wid = window(display, deadline)
        while child.poll() is None and time.time() < deadline:
            for how in ("keydown", "keyup"):  # no check: the window may have just gone
                subprocess.run(["xdotool", how, "--window", wid, key], env=env,
                               stderr=subprocess.DEVNULL)  # fmt: skip
                time.sleep(0.5)
        out, err = child.communicate(timeout=max(1.0, deadline - time.time()))
        return child.returncode, out, err
    finally:
        stop(child)
        stop(xvfb)


def test_teleop_record_drives_phase_1_with_the_keys_and_writes_the_demo(tmp_path):
    path = tmp_path / "drive.npz"
    rc, out, err = _keys_while_running(
        ["teleop", "paper", "--record", str(path), "--max-steps", "60", "--speed", "4"],
        "s", deadline=time.time() + GUI_SECONDS, cwd=tmp_path,
    )  # fmt: skip
    assert rc == 0, err[-2000:]
    demo = load_demo(path)
    assert out.splitlines()[-1] == (
        f"recorded 1 episode(s), {len(demo.actions)} motor steps by the keyboard advisor, "
        f"to {path}"
    )
    advice = demo.advice.tolist()
    slow = advice.index(4)
    assert set(advice[:slow]) <= {3} and set(advice[slow:]) == {4}, (
        f"medium (the initial action) until s, then slow held: {advice}"
    )
    assert demo.actions.tolist() == advice, "no perturbations (--noise 0)"
    assert demo.meta["advisor"] == "keyboard" and demo.meta["advisor_noise"] == 0.0
    assert demo.meta["advisor_excursions"] is None, "the scenario's excursions are off"


def test_teleop_join_takes_the_held_key_as_the_correction(paused_run, tmp_path):
    run = _copy(paused_run, tmp_path / "run")
    rc, out, err = _keys_while_running(
        ["teleop", "--join", str(run), "--episodes", "1", "--speed", "4"],
        "s", deadline=time.time() + GUI_SECONDS + 30, cwd=tmp_path,
    )  # fmt: skip
    assert rc == 0, err[-2000:]
    (line,) = [m for m in read_metrics(run) if m["phase"] == 2]
    meta, arrays = load_corrections(run / "corrections-phase2-episode0.npz")
    n = len(arrays["action"])
    assert 0 < n == line["interventions"] < line["motor_steps"], (n, line)
    assert set(arrays["action"].tolist()) == {4}, "only the held key's action, slow"
    assert meta["corrector"] == "keyboard-corrector"
    assert out.splitlines()[-1] == (
        f"joined {run}: 1 episode(s), {n} interventions in {line['motor_steps']} motor steps; "
        f"corrections in {run / 'corrections-phase2-episode0.npz'}; continue with: marl-attn "
        f"train {run}/scenario.json --out {run} --seed 0 --quick --resume"
    )
