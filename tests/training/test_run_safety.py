"""Nothing lost, never a traceback: the run lock under a race of processes, kills at each
point inside a checkpoint, and resumes that check what they resume (faults really injected:
SIGKILLs, processes released together by a barrier, files cut, swapped and edited)."""

from __future__ import annotations

import json
import multiprocessing
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from marl_attn.cli import main
from marl_attn.npz_files import RunFileError
from marl_attn.scenario import load_scenario
from marl_attn.training.checkpoints import (
    FAULT,
    FAULT_POINTS,
    METRICS,
    find_checkpoint,
    read_metrics,
    run_scenario,
)
from marl_attn.training.run_lock import LOCK, RunLock, RunLockedError, read_lock
from marl_attn.training.runner import Runner

ROOT = Path(__file__).resolve().parents[2]
SEED = 5
SCENARIO = """
name: safety-test
track:
  control_points: [[0.0, 0.0], [0.8, -0.05], [1.5, 0.1], [1.95, 0.5], [1.9, 1.05], [1.45, 1.25],
                   [1.05, 1.0], [0.65, 0.95], [0.35, 1.4], [-0.2, 1.5], [-0.6, 1.1],
                   [-0.55, 0.45]]
obstacles:
  - {arc_length: 1.6, lane: 0}
phases:
  checkpoint_every: 1
  quick: {phase1_episodes: 1, phase2_episodes: 1, phase3_episodes: 2, max_motor_steps: 40}
"""
# Checkpoints of a run of SCENARIO: at the start, after phase 1's episode and at its end,
# after phase 2's and at its end, after each of phase 3's two: the 6th is inside phase 3.
PHASE3_CHECKPOINT = 6
fork = multiprocessing.get_context("fork")


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("scenario") / "safety.yaml"
    path.write_text(SCENARIO)
    return path


def _runner(scenario_file: Path, run: Path, **kw) -> Runner:
    return Runner(load_scenario(scenario_file, **kw), run, seed=SEED, quick=True)


@pytest.fixture(scope="module")
def whole(scenario_file, tmp_path_factory) -> bytes:
    """metrics.jsonl of the run never stopped."""
    run = tmp_path_factory.mktemp("whole") / "run"
    _runner(scenario_file, run).run()
    return (run / METRICS).read_bytes()


@pytest.fixture(scope="module")
def paused(scenario_file, tmp_path_factory) -> Path:
    """The run stopped with a checkpoint where phase 3 begins."""
    run = tmp_path_factory.mktemp("paused") / "run"
    _runner(scenario_file, run).run(pause_at=3)
    return run


def _copy(run: Path, to: Path) -> Path:
    shutil.copytree(run, to)
    return to


def _train_cmd(scenario: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "marl_attn.cli", "train", str(scenario), "--quick",
            "--seed", str(SEED), "--out", str(out), "--no-progress", *extra]  # fmt: skip


def _checkpoints(run: Path) -> list[str]:
    return sorted(p.name for p in run.iterdir() if p.name.startswith("checkpoint"))


# -- the lock ----------------------------------------------------------------------------
def _racer(root: Path, trials: int, barrier, results) -> None:
    for t in range(trials):
        lock = RunLock(root / f"trial{t}", f"racer {os.getpid()}")
        barrier.wait()
        try:
            lock.acquire()
        except RunLockedError:
            results.put((t, False))
        else:
            results.put((t, True))
        barrier.wait()  # every racer has tried: the holder lets go
        lock.release()


def test_four_processes_racing_for_a_lock_leave_one_holder_in_each_of_100_trials(tmp_path):
    trials, n = 100, 4
    dead = subprocess.Popen(["true"])
    dead.wait()
    for t in range(0, trials, 2):  # every other trial over a dead writer's label
        (tmp_path / f"trial{t}").mkdir()
        label = {"pid": dead.pid, "host": os.uname().nodename, "command": "x", "since": "x"}
        (tmp_path / f"trial{t}" / LOCK).write_text(json.dumps(label))
    barrier, results = fork.Barrier(n), fork.Queue()
    t0 = time.monotonic()
    procs = [fork.Process(target=_racer, args=(tmp_path, trials, barrier, results))
             for _ in range(n)]  # fmt: skip
    for p in procs:
        p.start()
    got = [results.get(timeout=60) for _ in range(trials * n)]
    for p in procs:
        p.join(timeout=30)
    took = time.monotonic() - t0
    assert [p.exitcode for p in procs] == [0] * n
    holders = [sum(held for t, held in got if t == k) for k in range(trials)]
    assert holders == [1] * trials, f"trials with other than one holder: {holders}"
    assert took < 30, f"{took:.1f} s"


def _resume_in_a_child(scenario_file: Path, run: Path, barrier, results) -> None:
    runner = _runner(scenario_file, run)
    barrier.wait()
    try:
        runner.run(resume=True)
    except RunLockedError as err:
        results.put(("refused", os.getpid(), str(err)))
    else:
        results.put(("trained", os.getpid(), ""))


def test_two_resumes_of_one_paused_run_one_trains_and_the_other_is_refused(
    scenario_file, paused, whole, tmp_path
):
    run = _copy(paused, tmp_path / "run")
    barrier, results = fork.Barrier(2), fork.Queue()
    procs = [fork.Process(target=_resume_in_a_child, args=(scenario_file, run, barrier, results))
             for _ in range(2)]  # fmt: skip
    for p in procs:
        p.start()
    out = sorted(results.get(timeout=240) for _ in procs)
    for p in procs:
        p.join(timeout=30)
    assert [kind for kind, _, _ in out] == ["refused", "trained"]
    trainer = out[1][1]
    assert re.fullmatch(
        rf"{re.escape(str(run))}: another process writes this run \(pid {trainer}, `.+`, since "
        r"\d{4}-\d\d-\d\d \d\d:\d\d:\d\d\); wait for it or use another --out",
        out[0][2],
    ), out[0][2]
    assert (run / METRICS).read_bytes() == whole, "each episode once, in order"


def test_a_second_train_of_a_locked_run_is_one_line_and_exit_2(scenario_file, paused, tmp_path):
    run = _copy(paused, tmp_path / "run")
    code = ("import sys, time; from marl_attn.training.run_lock import RunLock; "
            "RunLock(sys.argv[1], 'marl-attn train x').acquire(); print('held', flush=True); "
            "time.sleep(120)")  # fmt: skip
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    holder = subprocess.Popen([sys.executable, "-c", code, str(run)], env=env, text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)  # fmt: skip
    try:
        assert holder.stdout.readline() == "held\n"
        assert read_lock(run)["pid"] == holder.pid
        for argv in (_train_cmd(scenario_file, run, "--resume")[1:],
                     ["-m", "marl_attn.cli", "evaluate", str(run)]):  # fmt: skip
            done = subprocess.run([sys.executable, *argv], env=env, capture_output=True,
                                  text=True, timeout=120)  # fmt: skip
            err = [line for line in done.stderr.splitlines() if "pybullet build" not in line]
            assert (done.returncode, len(err)) == (2, 1), done.stderr
            holds = f"another process writes this run (pid {holder.pid}, `marl-attn train x`"
            assert holds in err[0], err[0]
    finally:
        holder.kill()
        holder.wait()
    assert read_lock(run) is None, "the kernel released the killed holder's lock"
    assert (run / METRICS).read_bytes() == (paused / METRICS).read_bytes()


def test_a_lock_file_that_is_not_a_file_is_one_line(tmp_path):
    (tmp_path / "run" / LOCK).mkdir(parents=True)
    with pytest.raises(RunLockedError, match=r"lock.json: cannot open the run's lock file \(Is a "
                       "directory\\); it must be a file this user can write"):  # fmt: skip
        RunLock(tmp_path / "run").acquire()


# -- kills inside a checkpoint -----------------------------------------------------------
LEFT = {  # what a kill at each point of the 6th checkpoint leaves
    "started": ["checkpoint", "checkpoint.tmp"],
    "agents-half": ["checkpoint", "checkpoint.tmp"],
    "written": ["checkpoint", "checkpoint.tmp"],
    "after-first-rename": ["checkpoint.old", "checkpoint.tmp"],
    "after-second-rename": ["checkpoint", "checkpoint.old"],
    "done": ["checkpoint"],
}


@pytest.mark.parametrize(
    "point, nth",
    [(p, PHASE3_CHECKPOINT) for p in FAULT_POINTS] + [("after-first-rename", 1), ("written", 1)],
)
def test_a_kill_inside_a_checkpoint_resumes_to_the_metrics_of_a_run_never_stopped(
    point, nth, scenario_file, whole, tmp_path
):
    run = tmp_path / "run"
    env = {**os.environ, "PYTHONPATH": str(ROOT), FAULT: f"{point}@{nth}"}
    done = subprocess.run(_train_cmd(scenario_file, run), env=env, capture_output=True,
                          timeout=300)  # fmt: skip
    assert done.returncode == -signal.SIGKILL, done.stderr.decode()[-400:]
    if nth == 1:  # the run's first checkpoint: there was no checkpoint/ before it
        assert _checkpoints(run) == ["checkpoint.tmp"]
        assert (run / METRICS).read_bytes() == b""
    else:
        assert _checkpoints(run) == LEFT[point]
        assert 0 < len((run / METRICS).read_bytes()) < len(whole)
    ck = find_checkpoint(run)
    if point == "after-first-rename":
        assert ck == run / "checkpoint.tmp", "the new checkpoint, whole, is the one resumed"
    _runner(scenario_file, run).run(resume=True)
    assert (run / METRICS).read_bytes() == whole
    assert _checkpoints(run) == ["checkpoint"]


def test_a_kill_before_the_first_checkpoint_is_whole_starts_the_run_again(
    scenario_file, whole, tmp_path
):
    run = tmp_path / "run"
    env = {**os.environ, "PYTHONPATH": str(ROOT), FAULT: "agents-half@1"}
    done = subprocess.run(_train_cmd(scenario_file, run), env=env, capture_output=True,
                          timeout=300)  # fmt: skip
    assert done.returncode == -signal.SIGKILL
    assert find_checkpoint(run) is None and (run / METRICS).read_bytes() == b""
    _runner(scenario_file, run).run(resume=True)  # nothing was played: nothing is lost
    assert (run / METRICS).read_bytes() == whole


def test_metrics_without_a_checkpoint_are_never_trained_over(scenario_file, paused, tmp_path):
    run = _copy(paused, tmp_path / "run")
    shutil.rmtree(run / "checkpoint")
    before = (run / METRICS).read_bytes()
    with pytest.raises(RunFileError, match="metrics.jsonl holds episodes but there is no "
                       "checkpoint to resume from"):  # fmt: skip
        _runner(scenario_file, run).run(resume=True)
    assert (run / METRICS).read_bytes() == before


# -- resume checks what it resumes -------------------------------------------------------
def test_resume_on_another_scenario_or_with_another_set_is_refused(
    scenario_file, paused, whole, tmp_path
):
    run = _copy(paused, tmp_path / "run")
    before = (run / METRICS).read_bytes()
    with pytest.raises(RunFileError) as err:
        Runner(load_scenario("paper"), run, seed=SEED, quick=True).run(resume=True)
    assert str(err.value).startswith(f"{run} was trained on another scenario ('safety-test'; "
                                     "differs in baselines.full_observer, camera.near_far_row, "
                                     "description, ")  # fmt: skip
    assert str(err.value).endswith(
        f"resume with its own: marl-attn train {run}/scenario.json --out {run} --resume, "
        "without --set"
    )
    with pytest.raises(RunFileError, match=r"differs in learner\.acl\.penalty\)"):
        _runner(scenario_file, run, **{"learner.acl.penalty": 30}).run(resume=True)
    assert (run / METRICS).read_bytes() == before, "nothing trained"
    # its own scenario, from the file or from scenario.json, resumes
    Runner(run_scenario(run), run, seed=SEED, quick=True).run(resume=True)
    assert (run / METRICS).read_bytes() == whole


def _state(run: Path) -> Path:
    return run / "checkpoint" / "state.json"


def _edit_state(**fields):
    def edit(run: Path) -> None:
        state = json.loads(_state(run).read_text())
        _state(run).write_text(json.dumps({**state, **fields}))

    return edit


def _cut(path_of, keep):
    def edit(run: Path) -> None:
        path = path_of(run)
        data = path.read_bytes()
        path.write_bytes(data[: keep(len(data))])

    return edit


def _swap(a: str, b: str):
    def edit(run: Path) -> None:
        pa, pb = run / "checkpoint" / a, run / "checkpoint" / b
        tmp = pa.with_suffix(".swap")
        pa.rename(tmp)
        pb.rename(pa)
        tmp.rename(pb)

    return edit


def _metrics_lines(edit_lines):
    def edit(run: Path) -> None:
        lines = (run / METRICS).read_text().splitlines(keepends=True)
        (run / METRICS).write_text("".join(edit_lines(lines)))

    return edit


CORRUPTIONS = {
    "state.json phase 7": (_edit_state(phase=7), "state.json: phase is 7, not 1, 2 or 3; the "
                           "checkpoint is damaged"),  # fmt: skip
    "state.json cut short": (_cut(_state, lambda n: n // 2), "state.json: not JSON ("),
    "state.json episode -1": (_edit_state(episode=-1), "episode is -1, not a whole number"),
    "state.json not a run's": (_edit_state(format="x"), "not a marl_attn run state (format 'x'"),
    "lde files swapped": (_swap("lde_mn.npz", "lde_ln.npz"), "lde_mn.npz: the file of lde_ln "
                          "(kind vision, input size 4), not of lde_mn (kind vision, input size "
                          "4) (agent differs); put each agent's own file back"),  # fmt: skip
    "acl and full observer swapped": (_swap("acl.npz", "full_observer.npz"),
                                      "full_observer.npz: not a learner file (format "
                                      "'marl_attn.acl', not 'marl_attn.learner')"),  # fmt: skip
    "agent file cut short": (_cut(lambda r: r / "checkpoint" / "lde_ir.npz", lambda n: n // 2),
                             "lde_ir.npz: not a readable learner file (truncated or not an "
                             ".npz archive"),  # fmt: skip
    "agent file missing": (lambda r: (r / "checkpoint" / "acl.npz").unlink(),
                           "acl.npz: missing; the checkpoint is incomplete"),  # fmt: skip
    "metrics line cut": (_cut(lambda r: r / METRICS, lambda n: n - 10),
                         "metrics.jsonl: holds 1 whole lines but the checkpoint counts 2 "
                         "episodes; episodes were lost"),  # fmt: skip
    "metrics line lost": (_metrics_lines(lambda ls: ls[1:]),
                          "metrics.jsonl: holds 1 whole lines but the checkpoint counts 2"),
    "metrics out of order": (_metrics_lines(lambda ls: [ls[1], ls[0]]),
                             "metrics.jsonl:2: episode (1, 0) after (2, 0): the lines are out "
                             "of order"),  # fmt: skip
    "metrics line not JSON": (_metrics_lines(lambda ls: [ls[0], "{oops\n"]),
                              "metrics.jsonl:2: not an episode's JSON line ("),
}


@pytest.mark.parametrize("case", list(CORRUPTIONS))
def test_a_damaged_run_file_refuses_the_resume_in_one_line_and_exit_2(
    case, scenario_file, paused, tmp_path, capsys
):
    run = _copy(paused, tmp_path / "run")
    edit, message = CORRUPTIONS[case]
    edit(run)
    metrics = (run / METRICS).read_bytes()
    rc = main(["train", str(scenario_file), "--quick", "--seed", str(SEED), "--out", str(run),
               "--resume", "--no-progress"])  # fmt: skip
    err = capsys.readouterr().err.splitlines()
    assert (rc, len(err)) == (2, 1), err
    assert err[0].startswith("marl-attn train: ") and message in err[0], err[0]
    assert (run / METRICS).read_bytes() == metrics, "nothing written"


def test_a_line_cut_by_a_kill_after_the_checkpoint_is_played_again(
    scenario_file, paused, whole, tmp_path
):
    run = _copy(paused, tmp_path / "run")
    with open(run / METRICS, "a") as f:
        f.write('{"episode": 0, "phase": 3, "motor_rew')  # a kill in the middle of a write
    _runner(scenario_file, run).run(resume=True)
    assert (run / METRICS).read_bytes() == whole


def test_evaluate_and_plot_of_a_damaged_run_are_one_line(paused, tmp_path, capsys):
    run = _copy(paused, tmp_path / "run")
    _cut(lambda r: r / "checkpoint" / "acl.npz", lambda n: n - 10)(run)
    assert main(["evaluate", str(run)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "acl.npz: not a readable ACL file" in err[0], err
    (run / "summary.json").write_text('{"acl": ')
    assert main(["plot", str(run)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == [f"marl-attn plot: {run}/summary.json: not JSON (Expecting value); the file "
                   "is damaged (marl-attn evaluate writes it again)"]  # fmt: skip
    assert read_metrics(run) == read_metrics(paused)
