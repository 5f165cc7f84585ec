"""The Bayesian action-based soft partitioning learner (the paper's appendix, its ref. [5]).

The perceptual space is softly partitioned by an incremental Gaussian mixture
(:mod:`marl_attn.agents.mixture`); each component j carries association evidence W[j, i]
for each action i, so that P(M_j | a_i) = W[j, i] / sum_j W[j, i]. The belief is the paper's
eq. (9), computed in log space:

    P(a_i | X) = P(a_i) sum_j P(X | M_j) P(M_j | a_i) / sum_k P(a_k) sum_j P(X | M_j) P(M_j | a_k)

A Kalman TD critic (:mod:`marl_attn.agents.critic`) over the features phi(X) = P(M_j | X)
turns each transition into a TD error delta with variance S, and the update weight
u = tanh(delta / sqrt(S)) in (-1, 1) says how much better or worse than expected the action
went: u >= 0 adds eta * u * h to the action's column (success), u < 0 shrinks it and spreads
eta * |u| * h / (A - 1) over the other actions (a failure is evidence for the alternatives).
A demonstrated action (:meth:`imitate`, or ``update(..., demonstrated=True)``) counts with
u = 1: the on-policy TD errors of an advisor's actions average zero, so without this the
demonstration teaches nothing (reference/learner.md, round 1).

Expertness (the paper's footnote 3: visited enough, and rewarded in accordance with the
visits), from the components responsible for the state:

    E(X) = sum_j h_j(X) * n_j / (n_j + n0) * exp(rbar_j / r_scale)

with n_j the component's soft visit count, rbar_j <= 0 its soft mean reward (rewards here are
punishments) and h_j(X) = P(M_j | X). E lies in [0, 1).

The prior P(a) is ``prior="tempered"`` (default: proportional to (N_a + 1) ** prior_power, N_a
the action evidence; a square root keeps a frequent action from taking every belief),
``"evidence"`` (prior_power 1) or ``"uniform"``. Exploration: ``act`` samples from
belief ** (1 / tau) (``exploration="temperature"``) or is epsilon-greedy.

What the beliefs and the expertness read of the learner's state (the association's column
sums, the prior, each component's expertness factor, and the last input's belief and
expertness: an LDE is asked again with the same input at every consultation of a decision)
is kept until the state changes; the results are the same numbers, computed once (and the
last two inputs' checked float64 copies, which depend on no state, are kept). Change the
state only through the methods (``update``, ``imitate``, ``add_rewards``), or call
:meth:`changed` after writing to its arrays.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np

from marl_attn.agents import kernels
from marl_attn.agents.critic import KalmanCritic
from marl_attn.agents.files import check_finite, damaged, read_agent_file, save_agent_file
from marl_attn.agents.mixture import Mixture

FORMAT = "marl_attn.learner"
VERSION = 2  # 2: the file records its agent, kind and input size


@dataclass(frozen=True)
class LearnerParams:
    """Hyperparameters of :class:`BayesianPartitionLearner` (defaults after the prototype)."""

    k_max: int = 120  # components at most
    sigma0: float = 0.05  # initial standard deviation of a new component (inputs in [0, 1])
    beta: float = 0.05  # novelty: a point beyond the chi2(dim) 1 - beta quantile is novel
    var_floor: float = 1e-5  # smallest variance of a component
    gamma: float = 0.9  # discount of the critic
    eta: float = 0.5  # association learning rate
    eps_w: float = 1e-3  # smallest association evidence
    prior: str = "tempered"  # "tempered", "evidence" or "uniform"
    prior_power: float = 0.5  # exponent of the tempered prior
    kp0: float = 10.0  # critic: initial weight variance
    kq: float = 1e-4  # critic: process noise
    kr: float = 0.5  # critic: observation noise
    critic_mode: str = "auto"  # "full", "diagonal", or "auto" (full up to 128 components)
    critic_backend: str = "fast"  # "fast" or "filterpy"
    prune: bool = False  # drop old, light components
    prune_age: float = 0.0  # prune after this many updates (0: 2 * dim)
    prune_mass: float = 0.0  # prune below this soft mass (0: dim + 1)
    prune_keep: int = 8  # never prune below this many components
    exploration: str = "temperature"  # "temperature" or "epsilon"
    tau: float = 1.0  # sampling temperature
    epsilon: float = 0.1  # epsilon-greedy probability of a random action
    expert_n0: float = 5.0  # expertness: visits for half confidence
    expert_r_scale: float = 1.0  # expertness: reward scale of exp(rbar / r_scale)
    split: bool = True  # a well-rewarded action the belief disagrees with starts a component
    split_scale: float = 0.5  # such a component starts with sigma0 * split_scale

    def __post_init__(self):
        checks = {
            "k_max": self.k_max >= 1,
            "sigma0": self.sigma0 > 0,
            "beta": 0 < self.beta < 1,
            "gamma": 0 <= self.gamma <= 1,
            "eta": self.eta > 0,
            "eps_w": self.eps_w > 0,
            "prior": self.prior in ("tempered", "evidence", "uniform"),
            "prior_power": self.prior_power >= 0,
            "critic_mode": self.critic_mode in ("auto", "full", "diagonal"),
            "critic_backend": self.critic_backend in ("fast", "filterpy"),
            "exploration": self.exploration in ("temperature", "epsilon"),
            "tau": self.tau > 0,
            "epsilon": 0 <= self.epsilon <= 1,
            "expert_n0": self.expert_n0 > 0,
            "expert_r_scale": self.expert_r_scale > 0,
        }
        bad = [k for k, ok in checks.items() if not ok]
        if bad:
            raise ValueError(
                "bad learner hyperparameters: "
                + ", ".join(f"{k}={getattr(self, k)!r}" for k in bad)
            )

    @classmethod
    def names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))


class BayesianPartitionLearner:
    """Soft partitioning of [0, 1]^dim guided by reinforcement, beliefs by eq. (9)."""

    def __init__(self, dim: int, n_actions: int, seed: int | None = 0, **hyperparameters):
        unknown = set(hyperparameters) - set(LearnerParams.names())
        if unknown:
            raise TypeError(
                f"unknown learner hyperparameters {sorted(unknown)}; "
                f"known: {', '.join(LearnerParams.names())}"
            )
        self.p = LearnerParams(**hyperparameters)
        self.dim, self.n_actions, self.seed = dim, n_actions, seed
        p = self.p
        self.mix = Mixture(dim, p.k_max, p.sigma0, p.beta, p.var_floor)
        mode = p.critic_mode
        if mode == "auto":
            mode = "full" if p.k_max <= 128 else "diagonal"
        self.critic = KalmanCritic(
            p.k_max, p.gamma, p.kp0, p.kq, p.kr, mode=mode, backend=p.critic_backend
        )
        self.W = np.full((p.k_max, n_actions), p.eps_w)
        self.N = np.zeros(n_actions)  # action evidence
        self.rsum = np.zeros(p.k_max)  # soft reward sums per component (expertness)
        self.tau, self.epsilon, self.eta = p.tau, p.epsilon, p.eta  # schedulable
        self.rng = np.random.default_rng(seed)
        self.updates = 0
        self._prune_age = p.prune_age or 2.0 * dim
        self._prune_mass = p.prune_mass or dim + 1.0
        self._inputs: list = []  # [(key, x as float64)] of the last two inputs (see _x)
        self.changed()

    def changed(self) -> None:
        """Forget what was kept of the state (see the module docstring)."""
        self._colsum: np.ndarray | None = None  # sum_j W[j, i] over the used components
        self._lprior: np.ndarray | None = None  # the unnormalised log prior
        self._efactor: np.ndarray | None = None  # each component's expertness factor
        self._memo: tuple | None = None  # (input bytes, belief, expertness) of the last input

    # -- inference -----------------------------------------------------------------------
    def _x(self, x) -> np.ndarray:
        """x as a checked float64 vector (read-only). The last two inputs' are kept: a
        learner acts at an input, learns there and at the next one, then acts at that."""
        a = np.asarray(x)
        key = (a.dtype.str, a.shape, a.tobytes())
        kept = self._inputs
        for k, v in kept:
            if k == key:
                return v
        v = np.array(a, dtype=np.float64).reshape(-1)  # a copy: the caller may change a
        if v.shape != (self.dim,):
            raise ValueError(f"input must have {self.dim} values, got shape {v.shape}")
        # A finite sum means finite terms; only a non-finite one (a bad term, or an overflow)
        # needs the term-by-term test.
        if not math.isfinite(v.sum()) and not np.isfinite(v).all():
            raise ValueError(f"input has NaN or infinite values: {v.tolist()}")
        v.flags.writeable = False
        self._inputs = [(key, v), kept[0]] if kept else [(key, v)]
        return v

    def log_prior(self) -> np.ndarray:
        lp = self._log_prior_unnormalised()
        return lp - _logsumexp(lp)

    def _log_belief(self, logd: np.ndarray) -> np.ndarray:
        n = self.mix.n
        if n == 0:
            return self.log_prior()
        # log sum_j P(X|M_j) P(M_j|a_i) = top + log(sum_j exp(logd_j - top) W[j, i] / sum_j
        # W[j, i]): two sums over W instead of (n, A) logs and exps. ``top`` and the prior's
        # normaliser are the same for every action and cancel in the normalisation. The
        # largest term of each sum is at least eps_w / sum_j W[j, i]: no sum underflows.
        # Each column is summed in the same order (kernels.log_belief): actions with the
        # same evidence keep exactly the same belief (argmax ties).
        colsum = self._colsum
        if colsum is None:
            colsum = self._colsum = np.einsum("ji->i", self.W[:n])
        return kernels.log_belief(self.W, n, logd, colsum, self._log_prior_unnormalised())

    def _log_prior_unnormalised(self) -> np.ndarray:
        lp = self._lprior
        if lp is None:
            if self.p.prior == "uniform":
                lp = np.zeros(self.n_actions)
            else:
                power = 1.0 if self.p.prior == "evidence" else self.p.prior_power
                lp = power * np.log(self.N + 1.0)
            self._lprior = lp
        return lp

    def belief(self, x) -> np.ndarray:
        """P(a | x) over the actions (eq. 9), a distribution for any finite input."""
        x = self._x(x)
        logd = self.mix.log_density(x) if self.mix.n else np.zeros(0)
        return np.exp(self._log_belief(logd))

    def belief_expertness(self, x) -> tuple[np.ndarray, float]:
        """(belief(x), expertness(x)), sharing the densities of x."""
        _, belief, expertness = self.kept_belief_expertness(x)
        return belief.copy(), expertness

    def kept_belief_expertness(self, x) -> tuple[bytes, np.ndarray, float]:
        """(key, belief(x), expertness(x)) as kept until the state changes: the same tuple
        while the input and the state are the same (the belief is read-only)."""
        x = self._x(x)
        key = x.tobytes()
        memo = self._memo
        if memo is not None and memo[0] == key:
            return memo
        if not self.mix.n:
            belief, expertness = np.exp(self._log_belief(np.zeros(0))), 0.0
        else:
            logd = self.mix.log_density(x)
            belief = np.exp(self._log_belief(logd))
            expertness = self._expertness(self.mix.responsibilities(x, logd))
        belief.flags.writeable = False
        memo = self._memo = (key, belief, expertness)
        return memo

    def act(self, x, greedy: bool = False, mask=None) -> int:
        """An action: greedy argmax of the belief, or explored (temperature or epsilon)."""
        b = self.belief(x)
        if mask is not None:
            mask = np.asarray(mask, dtype=bool)
            if not mask.any():
                raise ValueError("act: the mask allows no action")
            b = np.where(mask, b, 0.0)
            if b.sum() <= 0:
                b = mask / mask.sum()
            else:
                b = b / b.sum()
        if greedy:
            return int(np.argmax(b))
        if self.p.exploration == "epsilon":
            if self.rng.random() < self.epsilon:
                allowed = np.flatnonzero(b > 0) if mask is None else np.flatnonzero(mask)
                return int(self.rng.choice(allowed))
            return int(np.argmax(b))
        logits = np.log(np.maximum(b, 1e-300)) / self.tau
        logits -= logits.max()
        pr = np.exp(logits) * (b > 0)
        return int(self.rng.choice(self.n_actions, p=pr / pr.sum()))

    def responsibilities(self, x) -> np.ndarray:
        x = self._x(x)
        return self.mix.responsibilities(x) if self.mix.n else np.zeros(0)

    def value(self, x) -> float:
        """The critic's V(x)."""
        h = self.responsibilities(x)
        return self.critic.value(h) if len(h) else 0.0

    def expertness(self, x) -> float:
        """E(x) = sum_j h_j(x) * n_j / (n_j + n0) * exp(rbar_j / r_scale), in [0, 1)."""
        h = self.responsibilities(x)
        return self._expertness(h) if len(h) else 0.0

    def _expertness(self, h: np.ndarray) -> float:
        e = self._efactor
        if e is None:
            n = self.mix.n
            visits = self.mix.sp[:n]
            rbar = np.minimum(self.rsum[:n] / np.maximum(visits, 1e-12), 0.0)
            e = visits / (visits + self.p.expert_n0) * np.exp(rbar / self.p.expert_r_scale)
            self._efactor = e
        return float(h @ e)

    # -- learning ------------------------------------------------------------------------
    def _absorb(self, x: np.ndarray, a: int | None = None) -> np.ndarray:
        """Novelty test, responsibilities and density update; returns h (n,).

        With ``a`` (an action that went well), a point where the current greedy choice is
        another action also starts a component (``split``): the partition grows finer where
        the action changes, which is what action-based partitioning is for.
        """
        mix = self.mix
        added, d2 = mix.maybe_add(x)
        logd = None
        if not added and a is not None and self.p.split and mix.n < mix.k_max:
            logd = mix.log_density(x, d2)
            if int(np.argmax(self._log_belief(logd))) != a:
                mix.add(x, self.p.sigma0 * self.p.split_scale)
                d2, logd = np.append(d2, 0.0), None
        if logd is None:
            logd = mix.log_density(x, d2)
        h = mix.responsibilities(x, logd)
        mix.update(x, h)
        self.changed()
        return h

    def _associate(self, h: np.ndarray, a: int, u: float, eta: float | None = None) -> None:
        n = len(h)
        p = self.p
        eta = self.eta if eta is None else eta
        if u >= 0.0:
            self.W[:n, a] += eta * u * h
            self.N[a] += eta * u
        else:
            kernels.weaken(self.W, h, int(a), eta * (-u), p.eps_w)
        self.changed()

    def imitate(self, x, a: int, eta: float | None = None, u: float = 1.0, against=None) -> None:
        """A demonstrated action counts as positive evidence (u = 1 by default) at x.

        ``against`` (optional, one weight in [0, 1] per action): evidence for those actions
        at x shrinks by the factor 1 - eta * against[b] * h (floored at ``eps_w``), with no
        spread to the others: a demonstration that says "not b here" (e.g. b was what a
        fused decision wrongly preferred; see :class:`marl_attn.agents.lde.LDEAgent`).
        """
        x = self._x(x)
        self._check_action(a)
        if against is not None:
            against = np.asarray(against, dtype=float)
            if against.shape != (self.n_actions,):
                raise ValueError(f"against must give one weight per action ({self.n_actions}), "
                                 f"got shape {against.shape}")  # fmt: skip
        h = self._absorb(x, a)
        self._associate(h, a, float(u), eta)
        if against is not None:
            self._shrink(h, against, eta)
        self._after_update()

    def _shrink(self, h: np.ndarray, against: np.ndarray, eta: float | None = None) -> None:
        eta = self.eta if eta is None else eta
        kernels.shrink(self.W, h, against, eta, self.p.eps_w)  # the factors clipped to [0, 1]
        self.changed()

    def update(
        self,
        x,
        a: int,
        r: float,
        x_next,
        done: bool,
        mask_next=None,
        demonstrated: bool = False,
        eta: float | None = None,
    ) -> float:
        """Learn from one transition; returns the TD error.

        ``mask_next`` is accepted for the agent protocol (a state-value critic needs no max
        over next actions). ``demonstrated``: the action was the advisor's, so it counts with
        u = 1 whatever the TD error. ``eta``: this update's association rate (default
        ``self.eta``).
        """
        x = self._x(x)
        self._check_action(a)
        r = float(r)
        if not math.isfinite(r):
            raise ValueError(f"reward must be finite, got {r}")
        h = self._absorb(x, a if demonstrated else None)
        h_next = None
        if not done:
            xn = self._x(x_next)
            h_next = self.mix.responsibilities(xn)
        delta, s = self.critic.td(h, r, h_next)
        u = 1.0 if demonstrated else math.tanh(delta / math.sqrt(max(s, 1e-12)))
        self._associate(h, a, u, eta)
        self.add_rewards(h, r)
        self._after_update()
        return delta

    def add_rewards(self, h: np.ndarray, r: float) -> None:
        """Add reward r to the soft reward sums (expertness) with responsibilities h."""
        self.rsum[: len(h)] += h * r
        self.changed()

    def _after_update(self) -> None:
        self.updates += 1
        p = self.p
        if p.prune and self.mix.n > p.prune_keep:
            old_n = self.mix.n
            order = self.mix.prune(self._prune_age, self._prune_mass, p.prune_keep)
            if order is not None:
                n = self.mix.n
                self.W[:old_n] = self.W[order]
                self.W[n:] = p.eps_w
                self.rsum[:old_n] = self.rsum[order]
                self.rsum[n:] = 0.0
                self.critic.permute(order, n)
                self.changed()

    def _check_action(self, a) -> None:
        if not (isinstance(a, int | np.integer) and 0 <= int(a) < self.n_actions):
            raise ValueError(f"action must be an integer in 0..{self.n_actions - 1}, got {a!r}")

    # -- persistence ---------------------------------------------------------------------
    def save(self, path, owner: dict | None = None) -> Path:
        """Write everything (parameters, mixture, association, critic, RNG) atomically;
        ``owner``: the ``agent`` id and ``kind`` of the agent it learns for (the file records
        them with its input size, :mod:`marl_attn.agents.files`)."""
        path = Path(path)
        owner = owner or {}
        meta = {
            "format": FORMAT,
            "version": VERSION,
            "agent": owner.get("agent"),
            "kind": owner.get("kind", "learner"),
            "input_size": self.dim,
            "dim": self.dim,
            "n_actions": self.n_actions,
            "seed": self.seed,
            "params": asdict(self.p),
            "tau": self.tau,
            "epsilon": self.epsilon,
            "eta": self.eta,
            "updates": self.updates,
            "rng": self.rng.bit_generator.state,
        }
        arrays = {f"mix_{k}": v for k, v in self.mix.state().items()}
        arrays.update({f"critic_{k}": v for k, v in self.critic.state().items()})
        arrays.update(W=self.W, N=self.N, rsum=self.rsum)
        return save_agent_file(path, meta, arrays)

    @classmethod
    def load(cls, path, expect: dict | None = None) -> BayesianPartitionLearner:
        """A learner that behaves exactly as the saved one (same beliefs, same RNG stream).
        ``expect``: the ``agent``, ``kind`` and ``input_size`` the file must record; a file
        that is damaged, of another agent or holding non-finite numbers is a
        :class:`~marl_attn.npz_files.RunFileError`."""
        z, meta = read_agent_file(path, FORMAT, VERSION, "a learner", expect)
        check_finite(path, meta, ("tau", "epsilon", "eta"))
        try:
            if meta["dim"] != meta["input_size"]:
                raise ValueError(f"dim {meta['dim']} but input_size {meta['input_size']}")
            lr = cls(meta["dim"], meta["n_actions"], seed=meta["seed"], **meta["params"])
            lr.mix.set_state({k[4:]: z[k] for k in z if k.startswith("mix_")})
            lr.critic.set_state({k[7:]: z[k] for k in z if k.startswith("critic_")})
            lr.W[:] = z["W"]
            lr.N[:] = z["N"]
            lr.rsum[:] = z["rsum"]
            lr.tau, lr.epsilon, lr.eta = meta["tau"], meta["epsilon"], meta["eta"]
            lr.updates = int(meta["updates"])
            lr.rng.bit_generator.state = meta["rng"]
        except (KeyError, ValueError, TypeError, IndexError, AttributeError) as err:
            raise damaged(path, "learner", err) from None
        lr.changed()
        return lr


def _logsumexp(v: np.ndarray) -> float:
    m = v.max()
    return float(m + np.log(np.exp(v - m).sum()))
