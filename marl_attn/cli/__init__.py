"""``marl-attn ...``: train, evaluate, plot, validate, snapshot, teleop, bench, sweep, compare
(:mod:`~marl_attn.cli.main`); ``python -m marl_attn.cli`` is the same."""

from marl_attn.cli.main import main

__all__ = ["main"]
