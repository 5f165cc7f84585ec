"""Training: the three-phase runner over any policies, episodes, greedy evaluation beside the
baselines, the main job, a run directory's files, checkpoints and its lock.

- :mod:`~marl_attn.training.runner`: :class:`Runner` (phases, checkpoints, resume,
  ``metrics.jsonl``);
- :mod:`~marl_attn.training.episodes`: :func:`run_episode` and what an episode measured;
- :mod:`~marl_attn.training.evaluation` and :mod:`~marl_attn.training.baselines`: the greedy
  evaluation of the ACL beside the full observer and the attention baselines;
- :mod:`~marl_attn.training.main_job`: :func:`train`, what ``marl-attn train`` runs;
- :mod:`~marl_attn.training.run_files`: re-evaluate or redraw a finished run;
- :mod:`~marl_attn.training.run_lock`: one writer per run;
- :mod:`~marl_attn.training.teleop`: a person drives phase 1 or corrects phases 2 and 3.
"""

from marl_attn.training.baselines import FixedConsultations, RandomConsultations, RandomDriver
from marl_attn.training.checkpoints import run_scenario
from marl_attn.training.episodes import EpisodeStats, run_episode, summarise
from marl_attn.training.evaluation import evaluate
from marl_attn.training.main_job import train
from marl_attn.training.run_files import evaluate_run, plot_run
from marl_attn.training.run_lock import RunLock, RunLockedError
from marl_attn.training.runner import Runner, episode_seed, read_metrics

__all__ = [
    "EpisodeStats", "FixedConsultations", "RandomConsultations", "RandomDriver", "RunLock",
    "RunLockedError", "Runner", "episode_seed", "evaluate", "evaluate_run", "plot_run",
    "read_metrics", "run_episode", "run_scenario", "summarise", "train",
]  # fmt: skip
