"""A finished (or paused) run from its files: its scenario, its checkpoint evaluated greedily
again, its figures and report redrawn (``marl-attn evaluate`` and ``plot``)."""

from __future__ import annotations

import json
from pathlib import Path

from marl_attn.analysis.report import POLICY_NAMES, write_report
from marl_attn.npz_files import RunFileError
from marl_attn.training.baselines import load_baselines
from marl_attn.training.checkpoints import checkpoint_state, read_metrics, run_scenario
from marl_attn.training.evaluation import evaluate
from marl_attn.training.run_lock import RunLock
from marl_attn.training.runner import Runner


def evaluate_run(run_dir, episodes: int | None = None) -> Path:
    """Load the run's checkpoint, evaluate greedily again, rewrite summary.json and report.md
    (holding the run's lock: it writes the run directory)."""
    run_dir = Path(run_dir)
    if not (run_dir / "scenario.json").is_file():  # (the lock would make the directory)
        raise FileNotFoundError(f"{run_dir} is not a marl_attn run (no scenario.json)")
    with RunLock(run_dir):
        ck, state = checkpoint_state(
            run_dir, f"{run_dir}: no checkpoint to evaluate (not a marl-attn run?)"
        )
        runner = Runner(run_scenario(run_dir), run_dir, seed=state["seed"], quick=state["quick"])
        try:
            runner._restore(ck)
            n = episodes or runner.schedule.evaluation
            own = load_baselines(runner.scenario, run_dir, state["seed"])  # their own runs
            evaluation = evaluate(runner.env, runner.agents, state["seed"], n, baselines=own)
            old = run_dir / "summary.json"
            meta = _summary(old).get("run", {}) if old.exists() else {}
            meta.update(evaluation_episodes=n, run_dir=str(run_dir))
            write_report(run_dir, read_metrics(run_dir), evaluation, meta)
        finally:
            runner.env.close()
    return run_dir / "report.md"


def _summary(path: Path) -> dict:
    try:
        summary = json.loads(path.read_text())
    except ValueError as err:
        raise RunFileError(f"{path}: not JSON ({getattr(err, 'msg', err)}); the file is "
                           "damaged (marl-attn evaluate writes it again)") from None  # fmt: skip
    if not isinstance(summary, dict):
        raise RunFileError(f"{path}: not a run's summary (not a JSON object)")
    return summary


def plot_run(run_dir) -> Path:
    """Redraw the figures and report.md from metrics.jsonl and summary.json (holding the
    run's lock: it writes the run directory)."""
    run_dir = Path(run_dir)
    path = run_dir / "summary.json"
    if not path.exists():
        raise FileNotFoundError(f"{run_dir} has no summary.json: run marl-attn evaluate first")
    with RunLock(run_dir):
        summary = _summary(path)
        evaluation = {k: summary[k] for k in POLICY_NAMES if k in summary}
        write_report(run_dir, read_metrics(run_dir), evaluation, summary.get("run", {}))
    return run_dir / "report.md"
