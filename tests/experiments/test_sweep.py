"""Ray sweeps: a 2 x 2 quick sweep's report against its runs, a failing run kept in the index,
a driver killed mid-way and started again, the plan and its one-line errors.

One local Ray cluster (2 CPUs) serves the module; the killed driver joins it by address.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

try:
    import ray
except ImportError:  # pragma: no cover - depends on the machine
    ray = None

if ray is None:  # pragma: no cover
    if os.environ.get("CI"):
        pytest.fail("Ray is not installed in CI: pip install '.[ray]'", pytrace=False)
    pytest.skip(
        "Ray is not installed (pip install 'marl-attn[ray]'); the sweep tests need it",
        allow_module_level=True,
    )

from marl_attn.cli import main
from marl_attn.experiments.sweep import (
    HEADLINE,
    parse_param,
    parse_seed_list,
    parse_seeds,
    plan,
    run_sweep,
)
from marl_attn.training.runner import read_metrics

ROOT = Path(__file__).resolve().parents[2]
PARAM = "learner.acl.penalty=30"
GOOD = [f"{sc}-{PARAM}-seed{k}" for sc in ("paper", "winding") for k in (0, 1)]
BROKEN = "name: broken\ntrack:\n  control_points: [[0.0, 0.0], [1.0, 0.0]]\n"
RUN_FILES = (
    "DONE",
    "report.md",
    "summary.json",
    "fig4_reward.png",
    "fig5_histogram.png",
    "acl_drive.gif",
    "metrics.jsonl",
    "scenario.json",
    "checkpoint/state.json",
)


@pytest.fixture(scope="module")
def cluster():
    """A local Ray cluster with 2 CPUs; yields its address."""
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray.get_runtime_context().gcs_address
    ray.shutdown()


@pytest.fixture(scope="module")
def broken(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("scenarios") / "broken.yaml"
    path.write_text(BROKEN)
    return path


def _scenarios(broken: Path) -> list[str]:
    return ["paper", "winding", str(broken)]


@pytest.fixture(scope="module")
def swept(cluster, broken, tmp_path_factory):
    """The uninterrupted sweep: paper and winding (and the broken file) x 2 seeds, --quick."""
    out = tmp_path_factory.mktemp("sweep") / "whole"
    index = run_sweep(
        _scenarios(broken), out, seeds=2, params=[PARAM], quick=True, retries=1, progress=False
    )
    return out, index


def _runs(index: dict) -> dict:
    return {r["name"]: r for r in index["runs"]}


def test_a_quick_sweep_reports_every_run_with_its_own_numbers(swept):
    out, index = swept
    runs = _runs(index)
    assert index["counts"] == {"runs": 6, "done": 4, "failed": 2, "pending": 0}
    on_disk = json.loads((out / "sweep.json").read_text())
    assert on_disk["runs"] == index["runs"]
    report = (out / "sweep.md").read_text()
    for name in GOOD:
        run_dir = out / name
        for f in RUN_FILES:
            assert (run_dir / f).exists(), f"{name}/{f} missing"
        summary = json.loads((run_dir / "summary.json").read_text())
        for key, (policy, field) in HEADLINE.items():
            assert runs[name]["metrics"][key] == summary[policy][field], (name, key)
        curve = [m["motor_reward_per_step"] for m in read_metrics(run_dir)]
        assert runs[name]["reward_per_motor_step"] == curve
        assert runs[name]["status"] == "done" and runs[name]["started"] == "new"
        scenario = json.loads((run_dir / "scenario.json").read_text())
        assert scenario["learner"]["acl"]["penalty"] == 30, "the parameter reached the run"
        assert f"| {name} | done |" in report
    for g in index["groups"][:2]:
        done = [r for r in index["runs"] if r["scenario"] == g["scenario"]]
        assert g["done"] == 2 and g["seeds"] == [0, 1]
        for key in HEADLINE:
            q25, med, q75 = np.percentile([r["metrics"][key] for r in done], [25, 50, 75])
            assert g["metrics"][key] == pytest.approx(
                {"median": med, "q25": q25, "q75": q75, "n": 2}
            ), key
        med = g["metrics"]["acl_motor_reward_per_step"]["median"]
        assert g["params"] == {"learner.acl.penalty": 30}
        assert f"| {g['scenario']} | {PARAM} | 2/2 |" in report and f"{med:.3f}" in report
        assert len(g["fig4"]["median"]) == max(len(r["reward_per_motor_step"]) for r in done)
    assert (out / "sweep_fig4.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_compare_draws_the_real_sweeps_variants_with_the_medians_of_its_report(
    swept, tmp_path, capsys
):  # fmt: skip
    out, index = swept
    assert main(["compare", str(out), "--out", str(tmp_path / "c.png")]) == 0
    text = capsys.readouterr().out
    for g in index["groups"][:2]:  # paper and winding; the broken file's runs all failed
        cells = [f"{g['metrics'][k]['median']:.2f}" for k in (
            "acl_consultations_per_motor_step", "acl_collisions_per_episode",
            "acl_laps_per_episode")]  # fmt: skip
        assert f"| {g['scenario']}: {PARAM} | 2 | " + " | ".join(cells) + " |" in text
    assert "broken" not in text
    assert (tmp_path / "c.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_failing_run_is_kept_with_its_error_while_the_others_finish(swept):
    out, index = swept
    runs = _runs(index)
    for name in (f"broken-{PARAM}-seed0", f"broken-{PARAM}-seed1"):
        run = runs[name]
        assert run["status"] == "failed" and run["metrics"] is None
        assert run["error"].startswith("ScenarioError: ")
        assert "broken.yaml" in run["error"] and "track.control_points" in run["error"]
        assert run["attempts"] == 2, "one retry (retries=1)"
        assert run["error"].splitlines()[0] in (out / "sweep.md").read_text()
    assert all(runs[name]["status"] == "done" for name in GOOD)
    broken_group = index["groups"][2]
    assert (broken_group["done"], broken_group["failed"]) == (0, 2)


def _sweep_cmd(broken: Path, out: Path, address: str) -> list[str]:
    flags = f"--seeds 2 --param {PARAM} --quick --retries 1 --no-progress --address {address}"
    cli = [sys.executable, "-m", "marl_attn.cli", "sweep"]
    return [*cli, *_scenarios(broken), *flags.split(), "--out", str(out)]


def _mtimes(run_dir: Path) -> dict:
    return {str(p): p.stat().st_mtime_ns for p in sorted(run_dir.rglob("*"))}


def _kill_when_one_finished(child, out: Path) -> None:
    """SIGKILL the driver once a run is finished and another has a checkpoint but no DONE."""
    deadline = time.monotonic() + 150
    while time.monotonic() < deadline and child.poll() is None:
        done = {n for n in GOOD if (out / n / "DONE").exists()}
        started = {n for n in GOOD if (out / n / "checkpoint").exists()} - done
        if done and (started or len(done) == len(GOOD)):
            break
        time.sleep(0.05)
    child.send_signal(signal.SIGKILL)
    child.wait(timeout=30)


def test_a_killed_sweep_started_again_skips_finished_runs_and_resumes_the_rest(
    cluster, broken, swept, tmp_path
):
    out = tmp_path / "killed"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = _sweep_cmd(broken, out, cluster)
    child = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _kill_when_one_finished(child, out)
    time.sleep(1.0)  # the job's workers end with their driver
    finished = [n for n in GOOD if (out / n / "DONE").exists()]
    cut = [n for n in GOOD if n not in finished and (out / n / "checkpoint").exists()]
    assert finished and cut, f"killed at the wrong time: finished {finished}, cut {cut}"
    before = {n: _mtimes(out / n) for n in finished}
    again = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=240)
    assert again.returncode == 1, again.stderr  # 1: the broken runs failed
    assert "4 of 6 runs done, 2 failed" in again.stdout
    runs = _runs(json.loads((out / "sweep.json").read_text()))
    for n in finished:
        assert runs[n]["started"] == "finished before"
        assert _mtimes(out / n) == before[n], f"{n} was recomputed"
    assert all(runs[n]["started"] == "resumed" for n in cut), {n: runs[n]["started"] for n in cut}
    whole = _runs(swept[1])
    for name, run in runs.items():
        for key in ("status", "metrics", "reward_per_motor_step", "phase", "error"):
            assert run[key] == whole[name][key], (name, key)
    groups = json.loads((out / "sweep.json").read_text())["groups"]
    assert [g["metrics"] for g in groups] == [g["metrics"] for g in swept[1]["groups"]]


def test_a_sweep_of_chosen_seeds_writes_the_iqm_table_and_the_per_seed_table(cluster, tmp_path):
    """--seed-list 3,7 on the quick schedule: per policy the IQM with its interval, the
    failures pooled over the seeds with their Wilson interval, a row per seed."""
    from marl_attn.analysis.stats import failure_rate, iqm_interval

    out = tmp_path / "chosen"
    argv = ["sweep", "paper", "--seed-list", "3,7", "--quick", "--retries", "0",
            "--no-progress", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    index = json.loads((out / "sweep.json").read_text())
    assert [r["seed"] for r in index["runs"]] == [3, 7]
    assert [r["name"] for r in index["runs"]] == ["paper-seed3", "paper-seed7"]
    (stats,) = index["policy_stats"]
    runs = index["runs"]
    for policy in ("acl", "full_observer", "full_observer_shared", "all_ldes", "advisor"):
        rewards = [r["policies"][policy]["motor_reward_per_step"] for r in runs]
        summary = json.loads((Path(runs[0]["run_dir"]) / "summary.json").read_text())
        assert rewards[0] == summary[policy]["motor_reward_per_step"]
        assert stats[policy]["motor_reward_per_step"] == iqm_interval(rewards)
        fails = [r["policies"][policy]["failures"] for r in runs]
        assert stats[policy]["failures"] == failure_rate(sum(fails), 2), "pooled over seeds"
    lo, hi = stats["acl"]["motor_reward_per_step"]["ci95"]
    rewards = sorted(r["policies"]["acl"]["motor_reward_per_step"] for r in runs)
    assert rewards[0] <= lo <= hi <= rewards[1]
    report = (out / "sweep.md").read_text()
    acl = stats["acl"]["motor_reward_per_step"]
    assert f"| ACL (learned attention) | 2 | {acl['iqm']:.3f} [{lo:.3f}, {hi:.3f}] |" in report
    assert "| seed | ACL (learned attention) |" in report
    for r in runs:
        acl = r["policies"]["acl"]
        cell = f"{acl['motor_reward_per_step']:.3f} ({acl['failures']}/{acl['episodes']})"
        assert f"| {r['seed']} | {cell} |" in report
    assert "IQM" in report and "Wilson" in report


# -- the plan and the user's errors (no cluster) --------------------------------------------
@pytest.mark.parametrize(
    "text, seeds",
    [("10", list(range(10))), ("0-9", list(range(10))), ("10-13", [10, 11, 12, 13]),
     ("4-4", [4])],
)  # fmt: skip
def test_seeds_are_a_count_or_a_range(text, seeds):
    assert parse_seeds(text) == seeds
    assert [s.seed for s in plan(["paper"], parse_seeds(text))] == seeds


def test_a_seed_list_is_planned_in_its_order():
    assert parse_seed_list("3,7,11") == [3, 7, 11]
    assert [s.name for s in plan(["paper"], [11, 3])] == ["paper-seed11", "paper-seed3"]
    assert [s.seed for s in plan(["paper"], 3)] == [0, 1, 2], "a count keeps its meaning"



def test_the_plan_is_a_grid_with_deterministic_names():
    specs = plan(
        ["paper", "winding"], 2, ["learner.acl.penalty=20,40.5", "track.markers.enabled=false"]
    )
    assert len(specs) == 2 * 2 * 2
    assert specs[0].name == "paper-learner.acl.penalty=20-track.markers.enabled=false-seed0"
    assert specs[0].overrides == {"learner.acl.penalty": 20, "track.markers.enabled": False}
    assert specs[3].overrides["learner.acl.penalty"] == 40.5 and specs[-1].label == "winding"
    assert parse_param("obstacles[0].speed=0.1") == ("obstacles[0].speed", [("0.1", 0.1)])


@pytest.mark.parametrize(
    "argv, message",
    [
        (["sweep", "nosuch"], "nosuch: no such scenario file or bundled scenario"),
        (["sweep", "paper", "--seeds", "0"], "--seeds must be at least 1"),
        (["sweep", "paper", "--seeds", "9-3"], "--seeds '9-3': expected A-B with 0 <= A <= B"),
        (["sweep", "paper", "--seeds", "x"], "--seeds 'x': expected N (seeds 0 .. N-1) or A-B"),
        (["sweep", "paper", "--seed-list", "3,3"], "--seed-list '3,3': a seed given twice"),
        (["sweep", "paper", "--seed-list", "3,a"], "--seed-list '3,a': expected seeds like"),
        (["sweep", "paper", "--seeds", "2", "--seed-list", "3"], "give --seeds or --seed-list"),
        (["sweep", "paper", "--param", "learner.acl.penalty"], "expected KEY=V1,V2"),
        (["sweep", "paper", "--param", "a=1,1"], "a value given twice"),
        (["sweep", "paper", "paper"], "two runs would share the directory paper-seed0"),
    ],
)
def test_a_users_mistake_is_one_line_and_exit_2(argv, message, capsys, tmp_path):
    assert main([*argv, "--out", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("marl-attn sweep: ") and message in err and err.count("\n") == 1, err


def _cli(code: str) -> subprocess.CompletedProcess:
    """``code`` then ``marl-attn ARGV`` in a fresh Python (no Ray started in it)."""
    code += "; from marl_attn.cli import main; sys.exit(main(ARGV))"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)


def test_without_ray_the_sweep_says_how_to_install_it():
    res = _cli("import sys; sys.modules['ray'] = None; ARGV = ['sweep', 'paper']")
    assert res.returncode == 2
    assert res.stderr == (
        "marl-attn sweep: Ray is not installed; install it with pip install 'marl-attn[sweep]'\n"
    )


def test_an_address_where_no_cluster_listens_is_one_line_and_exit_2(tmp_path):
    argv = ["sweep", "paper", "--address", "127.0.0.1:1", "--out", str(tmp_path / "s")]
    res = _cli(f"import sys; ARGV = {argv!r}")
    assert res.returncode == 2
    assert res.stderr.startswith("marl-attn sweep: no Ray cluster at 127.0.0.1:1: ")
    assert res.stderr.count("\n") == 1, res.stderr


def test_a_param_value_that_is_no_scalar_is_one_short_line():
    from marl_attn.experiments.sweep import parse_param

    assert parse_param("learner.acl.penalty=20,40.5") == (
        "learner.acl.penalty", [("20", 20), ("40.5", 40.5)])  # fmt: skip
    deep = "[" * 5000 + "]" * 5000  # past the bounds of a scenario file: no RecursionError
    for value, shown in ((deep, "'" + "[" * 57 + "...'"), ("{a: 1}", "'{a: 1}'")):
        with pytest.raises(ValueError) as err:
            parse_param(f"phases.phase1_episodes={value}")
        assert str(err.value) == f"--param phases.phase1_episodes: {shown} is not a YAML scalar"
