"""The env's infos: one dict a step, shared by every live agent, with the same keys and one
type per key in every step of every phase, never None (libraries that batch infos into
arrays need that; :data:`INFO_TYPES` lists them).

Where a step has nothing to say, a key holds its "none" value: ``-1`` for an action,
``""`` for a name, ``0.0`` for a reward (``motor_step`` says whether there was one),
zeros for beliefs not given yet. :func:`advisor_label` reads the advisor's label as an int
or None (it accepts None too, as infos written before these types held).
"""

from __future__ import annotations

import dataclasses
from operator import attrgetter

import numpy as np

from marl_attn.world.records import GroundTruth

#: the "none" value of an action key (``motor_action``, ``advisor_action``, ``acl_action``)
NO_ACTION = -1
_TRUTH_FIELDS = tuple(f.name for f in dataclasses.fields(GroundTruth))
_TRUTH_VALUES = attrgetter(*_TRUTH_FIELDS)

#: every info key and its type
INFO_TYPES = {
    "phase": int,
    "motor_step": bool,
    "motor_action": int,
    "motor_action_name": str,
    "chosen_by": str,
    "acl_action": int,
    "consultations": int,
    "consulted": list,
    "motor_reward": float,
    "reward_reason": str,
    "perceptual_cost": float,
    "situation": str,
    "lde_beliefs": np.ndarray,
    "advisor_action": int,
    "end": str,
    "corrected": bool,
    "invalid_actions": int,
    "invalid_agents": list,
    "truth": dict,
}


def advisor_label(info) -> int | None:
    """The advisor's label of a step (infos' ``advisor_action``): an int 0..4, or None."""
    label = info.get("advisor_action")
    if label is None or label < 0:
        return None
    return int(label)


class TruthCache:
    """The ground truth as a plain dict and its situation label, made once per world step
    (``dataclasses.asdict`` deep-copies and is slow; a consultation step does not move the
    world). Each call returns a new dict."""

    def __init__(self, task):
        self.task = task
        self._truth = None
        self._dict: dict = {}
        self._situation = ""

    def __call__(self, truth) -> tuple[dict, str]:
        if truth is not self._truth:  # the world makes a new record every period
            self._dict = dict(zip(_TRUTH_FIELDS, _TRUTH_VALUES(truth), strict=True))
            self._situation = self.task.situation(truth)
            self._truth = truth
        return dict(self._dict), self._situation
