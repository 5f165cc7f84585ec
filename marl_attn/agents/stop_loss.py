"""The ACL's hindsight stop losses: how wrong a stop (or motor option) on ``action`` was, 0 to
1, against the product of all seven LDEs' beliefs and the advisor's label of that step.

- ``"miss"``: 1 if ``action`` differs from the all-7 product's action (the teacher), else 0.
- ``"gap"``: the all-7 product's probability of its own action less that of ``action``, so a
  mismatch where the seven beliefs themselves hesitate costs little.
- ``"either"``: a stop is wrong only if its action differs from both the all-7 product's and
  the advisor's label (infos' ``advisor_action``), where one is given: the product is the
  teacher the consulted beliefs can match, the label says when the product itself is wrong,
  and a stop that does what the advisor would is not charged then.
- ``"fixable"``: a stop is wrong only if its action differs from the all-7 product's and the
  product's is the advisor's label: only a miss that consulting all seven would have fixed is
  charged, so where the product itself is a coin flip against the advisor, more consultations
  buy little.

Without a label (None) ``"either"`` and ``"fixable"`` are ``"miss"``.
"""

from __future__ import annotations

import numpy as np

STOP_LOSSES = ("miss", "gap", "either", "fixable")


def stop_loss(kind: str, action: int, teacher: int, all7: np.ndarray, label: int | None) -> float:
    """The loss ``kind`` of a stop on ``action`` against the all-7 product ``all7`` (argmax
    ``teacher``) and the advisor's ``label`` (None: none given)."""
    if kind == "gap":
        return float(all7[teacher] - all7[action])
    if kind == "either" and action == label:
        return 0.0
    if kind == "fixable" and label is not None and teacher != label:
        return 0.0
    return float(action != teacher)
