"""How a motor action is chosen from the agents' decisions (paper Fig. 1).

- Phase 1, :func:`advise`: the advisor's action goes straight through.
- Phase 2, :func:`max_expertness`: the agent with the highest expertness in the current state
  wins and its preferred action (the argmax of its belief) runs.
- Phase 3, :class:`Consultations`: the ACL's mental state within one decision: the beliefs of
  the LDEs it has consulted, which LDEs those are, and the action mask.
- Baselines and options: :func:`single_agent` (one agent drives alone, e.g. the full observer)
  and :func:`product_of_beliefs` (the normalised product of several beliefs).

Beliefs are validated and normalised by :func:`normalise_belief`; an error names the agent.
"""

from __future__ import annotations

import numpy as np

from marl_attn.env.task import LDES
from marl_attn.world.epuck import MOTOR_ACTIONS

N_MOTOR = len(MOTOR_ACTIONS)
N_LDES = len(LDES)
N_ACL_ACTIONS = N_LDES + N_MOTOR  # consult lde 0..6, or motor action 7..11
HIST_BINS = N_LDES + 1  # consultations per decision: 0 .. 7


def normalise_belief(agent: str, belief, high: float = np.inf) -> np.ndarray:
    """A belief over the 5 motor actions as a float64 vector summing to 1.

    Rejects a wrong shape, NaN, infinity, negative values or values above ``high`` with a
    message naming the agent; an all-zero belief means no preference and becomes uniform.
    """
    try:
        b = np.asarray(belief)
    except (TypeError, ValueError):
        raise ValueError(f"{agent}: belief {belief!r} is not {N_MOTOR} numbers") from None
    if b.dtype.kind not in "fiu":  # a string or a bool is never read as a number
        raise ValueError(f"{agent}: belief {belief!r} holds {_kind(b)}, not numbers")
    b = b.astype(np.float64)
    if b.shape != (N_MOTOR,):
        b = b.reshape(-1)
        if b.shape != (N_MOTOR,):
            raise ValueError(
                f"{agent}: belief must have {N_MOTOR} values (fast, left, right, medium, slow), "
                f"got shape {np.shape(belief)}"
            )
    total = b.sum()  # NaN or infinity anywhere makes the sum so: one check for both
    lo, hi = b.min(), b.max()
    if not (np.isfinite(total) and lo >= 0.0 and hi <= high):
        if not np.isfinite(b).all():
            raise ValueError(f"{agent}: belief has NaN or infinite values: {b.tolist()}")
        if lo < 0.0:
            raise ValueError(f"{agent}: belief has negative values: {b.tolist()}")
        raise ValueError(f"{agent}: belief {b.tolist()} has values above {high}")
    if total <= 0.0:
        return np.full(N_MOTOR, 1.0 / N_MOTOR)
    return b / total


def check_expertness(agent: str, expertness) -> float:
    """Expertness as a finite float (an error names the agent; a string or a bool is not a
    number)."""
    try:
        raw = np.asarray(expertness)
    except (TypeError, ValueError):
        raw = None
    if raw is not None and raw.dtype.kind not in "fiu":
        raise ValueError(f"{agent}: expertness {expertness!r} holds {_kind(raw)}, not numbers")
    e = raw.astype(np.float64).reshape(-1).tolist() if raw is not None else []
    if len(e) != 1 or not np.isfinite(e[0]):
        raise ValueError(f"{agent}: expertness must be one finite number, got {expertness!r}")
    return e[0]


def _kind(a: np.ndarray) -> str:
    """What a non-numeric array holds, for a message."""
    kinds = {"b": "bools", "U": "strings", "S": "strings", "O": "objects"}
    return kinds.get(a.dtype.kind, f"{a.dtype.name} values")


def advise(advisor, truth, sensing) -> int:
    """The advisor's motor action (0..4); an advisor that offers anything else is an error."""
    act = advisor(truth, sensing)
    name = getattr(advisor, "name", type(advisor).__name__)
    if isinstance(act, bool | np.bool_ | str):
        raise ValueError(f"advisor {name} offered {act!r}, not a motor action 0..4")
    try:
        a = int(act)
    except (TypeError, ValueError):
        raise ValueError(f"advisor {name} offered {act!r}, not a motor action 0..4") from None
    if a != act or not 0 <= a < N_MOTOR:
        raise ValueError(f"advisor {name} offered {act!r}, not a motor action 0..4")
    return a


def max_expertness(decisions: dict[str, tuple[np.ndarray, float]]) -> tuple[int, str]:
    """(motor action, winning agent) by the max rule; ties go to the first agent given."""
    winner, best = None, -np.inf
    for agent, (_, e) in decisions.items():
        if e > best:
            winner, best = agent, e
    assert winner is not None, "max_expertness needs at least one decision"
    return int(np.argmax(decisions[winner][0])), winner


def single_agent(decisions: dict[str, tuple[np.ndarray, float]], agent: str) -> tuple[int, str]:
    """(motor action, agent): one agent drives alone."""
    return int(np.argmax(decisions[agent][0])), agent


FLOOR = 1e-6  # the smallest belief value a product takes the log of


def product_of_beliefs(
    beliefs, floor: float = FLOOR, prior=None, power: float = 0.0
) -> np.ndarray:
    """The normalised product of beliefs (rows of 5; in log space, each value floored at
    ``floor``), divided by ``prior`` (5 label frequencies) to the power ``power`` when both are
    given: every belief carries the label prior, and a product counts it once per belief.
    No beliefs: uniform (no evidence, and no prior counted to divide)."""
    rows = np.asarray(beliefs, dtype=np.float64).reshape(-1, N_MOTOR)
    if len(rows) == 0:
        return np.full(N_MOTOR, 1.0 / N_MOTOR)
    return product_of_logs(np.log(np.maximum(rows, floor)), prior_offset(prior, power, floor))


def prior_offset(prior, power: float, floor: float = FLOOR) -> np.ndarray | None:
    """What :func:`product_of_beliefs` subtracts from the summed logs for ``prior`` to the
    power ``power`` (None: nothing)."""
    if prior is None or not power:
        return None
    return power * np.log(np.maximum(np.asarray(prior, dtype=np.float64), floor))


def product_of_logs(logs: np.ndarray, offset: np.ndarray | None = None) -> np.ndarray:
    """:func:`product_of_beliefs` from its rows' logs ``log(max(belief, floor))`` (k, 5) and
    :func:`prior_offset`: the same numbers, for callers that take the logs once for many
    products of the same beliefs."""
    if len(logs) == 0:
        return np.full(N_MOTOR, 1.0 / N_MOTOR)
    total = logs.sum(axis=0)
    if offset is not None:
        total = total - offset
    total -= total.max()
    p = np.exp(total)
    return p / p.sum()


def fuse_product(decisions: dict[str, tuple[np.ndarray, float]]) -> tuple[int, str]:
    """(motor action, 'product'): the argmax of the product of all given beliefs."""
    return int(np.argmax(product_of_beliefs([b for b, _ in decisions.values()]))), "product"


class Consultations:
    """The ACL's state within one decision (paper eq. 6: the attended LDEs' beliefs, null else).

    ``beliefs``: (7, 5) float32, rows of unattended LDEs zero; ``attended``: (7,) int8 flags;
    ``mask()``: (12,) int8, consulting an attended LDE is masked; after all seven only motor
    actions remain. ``forced``: at the start of a decision with a gist (a sequence of LDE
    indices), only the gist's next consultation is allowed until all of it is consulted.
    ``consulted``: the attended LDEs' ids in LDE order.
    """

    def __init__(self, gist=None):
        if gist is None:
            gist = ()
        elif isinstance(gist, int | np.integer):
            gist = (int(gist),)
        self.gist = tuple(int(g) for g in gist)
        self.beliefs = np.zeros((N_LDES, N_MOTOR), dtype=np.float32)
        self.attended = np.zeros(N_LDES, dtype=np.int8)
        self.count = 0
        self.consulted: list[str] = []
        self._mask = np.zeros(N_ACL_ACTIONS, dtype=np.int8)
        self.new_decision()

    def new_decision(self) -> None:
        self.beliefs[:] = 0.0
        self.attended[:] = 0
        self.count = 0
        self.consulted = []
        self._update_mask()

    @property
    def forced(self) -> bool:
        return self.count < len(self.gist)

    def _update_mask(self) -> None:
        m = self._mask
        if self.forced:
            m[:] = 0
            m[self.gist[self.count]] = 1
            return
        m[:N_LDES] = 1 - self.attended
        m[N_LDES:] = 1

    def mask(self) -> np.ndarray:
        """The (12,) int8 action mask (a new array)."""
        return self._mask.copy()

    def allows(self, action: int) -> bool:
        """Whether ACL action ``action`` (0..11) is allowed now."""
        return bool(self._mask[action])

    def consult(self, lde: int, belief: np.ndarray) -> None:
        assert not self.attended[lde], "a masked consultation reached Consultations.consult"
        self.beliefs[lde] = belief
        self.attended[lde] = 1
        self.count += 1
        self.consulted = [LDES[i] for i in range(N_LDES) if self.attended[i]]
        self._update_mask()
