"""Experiments over many runs: Ray sweeps over scenarios, seeds and parameter values
(:mod:`~marl_attn.experiments.sweep`), several sweeps side by side
(:mod:`~marl_attn.experiments.compare`), and the benchmarks that print numbers
(:mod:`~marl_attn.experiments.bench`)."""

from marl_attn.experiments.compare import variants
from marl_attn.experiments.sweep import plan, run_sweep

__all__ = ["plan", "run_sweep", "variants"]
