"""The ACL's products of consulted beliefs: an attended set's key, the label prior's power in
a product of k beliefs (``prior_scaling``), and the products one motor step's lesson asks
for (the ACL's fusion, :meth:`marl_attn.agents.acl.ACLAgent.product`, of any attended set,
the same numbers computed from the seven beliefs' logs taken once)."""

from __future__ import annotations

import numpy as np

from marl_attn.env.fusion import FLOOR, N_LDES, N_MOTOR, prior_offset, product_of_logs

_BITS = 1 << np.arange(N_LDES)


def acl_key(attended) -> int:
    """An attended set's key: the sum of its LDEs' bits."""
    return int(np.dot(np.asarray(attended, dtype=np.int64), _BITS))


PRIOR_SCALINGS = ("fixed", "count", "from_two")


def label_power(config: dict, k: int) -> float:
    """The label prior's power in the ACL's product of k beliefs: ``prior_power`` ("fixed"),
    ``prior_power`` x (k - 1) / 6 ("count"), or ``prior_power`` from two beliefs on and 0
    for one ("from_two": a single belief, e.g. a one-LDE gist alone, is used as it is)."""
    power = config["prior_power"]
    scaling = config["prior_scaling"]
    if scaling == "count":
        power *= (k - 1) / (N_LDES - 1)
    elif scaling == "from_two" and k < 2:
        power = 0.0
    return power


class LessonProducts:
    """``ACLAgent.product`` of one motor step's beliefs for any attended set, the same
    numbers from the seven beliefs' logs taken once (and the label prior's offset once per
    number of rows); each set's product is computed once (a lesson asks for a set as it
    learns it and again as its predecessor's successor). For one lesson: the label prior
    must not change while it lives."""

    def __init__(self, acl, beliefs):
        self.acl = acl
        rows = np.asarray(beliefs, dtype=np.float64).reshape(N_LDES, N_MOTOR)
        self.logs = np.log(np.maximum(rows, FLOOR))
        self.kept: dict[int, np.ndarray] = {}
        self.offsets: dict[int, np.ndarray | None] = {}

    def of(self, att: np.ndarray) -> np.ndarray:
        key = acl_key(att)
        p = self.kept.get(key)
        if p is None:
            att = np.asarray(att, dtype=bool)
            k = int(np.count_nonzero(att))
            if k not in self.offsets:
                power = label_power(self.acl.config, k)
                self.offsets[k] = prior_offset(self.acl.label_prior(), power)
            p = self.kept[key] = product_of_logs(self.logs[att], self.offsets[k])
            p.flags.writeable = False
        return p
