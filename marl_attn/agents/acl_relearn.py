"""Relearning the ACL from its recorded calibration (``learner.acl.relearn_passes``).

With ``relearn_passes`` = P > 0 the calibrating :class:`~marl_attn.agents.acl.ACLAgent`
keeps every motor step of the calibration episodes (the attended set of its first choice,
all seven beliefs, the advisor's label), and :func:`relearn` (the runner calls it when phase
3 ends) forgets every value and learns them again from nothing on those records, P passes,
each decision replayed epsilon-greedily on the recorded beliefs (hindsight needs no drive:
every LDE's belief is known). The calibration's values otherwise still carry, in the
attended sets it rarely visits, what was learned on the LDEs of phase 3, which changed
meanwhile. Every wrong stop costs the ACL's current penalty (the calibration's, if set);
``calibration_failure_weight`` is not applied.
"""

from __future__ import annotations

import numpy as np

from marl_attn.env.fusion import N_LDES, N_MOTOR


def relearn(acl) -> int:
    """Forget every value of ``acl`` and learn again, ``relearn_passes`` passes over its
    recorded calibration motor steps; epsilon falls from ``epsilon_start`` to
    ``epsilon_end`` over the passes. Returns the decisions replayed (0: off, or nothing
    recorded)."""
    cfg = acl.config
    records, passes = acl._records, cfg["relearn_passes"]
    if passes <= 0 or not records:
        return 0
    acl.contexts = {}
    acl.teacher_counts = np.ones(N_MOTOR)
    acl.decisions = 0
    total = passes * len(records)
    for _ in range(passes):
        for first, beliefs, label in records:
            trace = replay(acl, first, beliefs, acl.epsilon_at(acl.decisions / total))
            acl._lesson(trace, beliefs, acl.penalty, None if label < 0 else int(label))
    acl._records = []
    return total


def replay(acl, first: np.ndarray, beliefs: np.ndarray, eps: float) -> list[np.ndarray]:
    """One decision of ``acl`` on recorded beliefs from the attended set ``first``: the
    attended set at each choice, chosen as ``ACLAgent.act`` chooses (``ACLAgent.choose``)."""
    att = np.asarray(first, dtype=bool).copy()
    trace = []
    while True:
        trace.append(att.copy())
        option = acl.choose(att, acl.features(beliefs, att), acl.options_at(att), eps)
        if option >= N_LDES:
            return trace
        att[option] = True
