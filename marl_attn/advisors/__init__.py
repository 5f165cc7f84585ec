"""Drivers from privileged information, for phase 1 and for corrections in phases 2 and 3.

- :mod:`~marl_attn.advisors.scripted`: :class:`ScriptedAdvisor`, the default phase-1 driver
  (ground truth and the track's geometry; keeps right, overtakes on the left);
- :mod:`~marl_attn.advisors.excursions`: phase 1's held wrong actions, so the learners see
  the states the advisor never drives into;
- :mod:`~marl_attn.advisors.keyboard`: a person with the paper's keys in the PyBullet GUI;
- :mod:`~marl_attn.advisors.correctors`: advisors that step in only when they must;
- :mod:`~marl_attn.advisors.demos` and :mod:`~marl_attn.advisors.recordings`: recorded
  drives and corrections, replayed step for step.
"""

from marl_attn.advisors.correctors import KeyboardCorrector, ScriptedCorrector
from marl_attn.advisors.demos import DemoAdvisor, DemoError, load_demo, record_demo
from marl_attn.advisors.excursions import Excursions
from marl_attn.advisors.keyboard import KEYS, Keyboard, KeyboardAdvisor, KeyState
from marl_attn.advisors.recordings import (
    CorrectionRecorder,
    CorrectionsError,
    ReplayCorrector,
    load_corrections,
)
from marl_attn.advisors.scripted import DrivingParams, ScriptedAdvisor

__all__ = [
    "KEYS", "CorrectionRecorder", "CorrectionsError", "DemoAdvisor", "DemoError",
    "DrivingParams", "Excursions", "Keyboard", "KeyboardAdvisor", "KeyboardCorrector",
    "KeyState", "ReplayCorrector", "ScriptedAdvisor", "ScriptedCorrector", "load_corrections",
    "load_demo", "record_demo",
]  # fmt: skip
