"""A run directory's files after training: re-evaluate its checkpoint, redraw its report."""

from __future__ import annotations

import json
from pathlib import Path


def run_scenario(run_dir):
    """The scenario a run was trained on (its ``scenario.json``)."""
    from marl_attn.scenario import Scenario

    run_dir = Path(run_dir)
    path = run_dir / "scenario.json"
    if not path.exists():
        raise FileNotFoundError(f"{run_dir} is not a marl_attn run (no scenario.json)")
    return Scenario.model_validate_json(path.read_text())


def evaluate_run(run_dir, episodes: int | None = None) -> Path:
    """Load the run's checkpoint, evaluate greedily again, rewrite summary.json and report.md."""
    from marl_attn.analysis.report import write_report
    from marl_attn.training.evaluation import evaluate
    from marl_attn.training.runner import Runner, read_metrics

    run_dir = Path(run_dir)
    state = json.loads((run_dir / "checkpoint" / "state.json").read_text())
    runner = Runner(run_scenario(run_dir), run_dir, seed=state["seed"], quick=state["quick"])
    runner._restore()
    n = episodes or runner.schedule.evaluation
    from marl_attn.training.baselines import load_baselines

    own = load_baselines(runner.scenario, run_dir, state["seed"])  # baselines' own runs
    evaluation = evaluate(runner.env, runner.agents, state["seed"], n, baselines=own)
    old = run_dir / "summary.json"
    meta = json.loads(old.read_text())["run"] if old.exists() else {}
    meta.update(evaluation_episodes=n, run_dir=str(run_dir))
    write_report(run_dir, read_metrics(run_dir), evaluation, meta)
    runner.env.close()
    return run_dir / "report.md"


def plot_run(run_dir) -> Path:
    """Redraw the figures and report.md from metrics.jsonl and summary.json."""
    from marl_attn.analysis.report import write_report
    from marl_attn.training.runner import read_metrics

    run_dir = Path(run_dir)
    path = run_dir / "summary.json"
    if not path.exists():
        raise FileNotFoundError(f"{run_dir} has no summary.json: run marl-attn evaluate first")
    summary = json.loads(path.read_text())
    from marl_attn.analysis.report import POLICY_NAMES

    keys = tuple(POLICY_NAMES)
    evaluation = {k: summary[k] for k in keys if k in summary}
    write_report(run_dir, read_metrics(run_dir), evaluation, summary.get("run", {}))
    return run_dir / "report.md"
