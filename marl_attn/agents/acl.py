"""The Attention Control Learner agent: which LDE to consult next, and when to act.

State (the paper's eq. 6, a union of subspaces, one per attended set): the attended set is a
discrete context, and inside it the normalised product of the consulted LDEs' beliefs (5
numbers) is the continuous part (with ``state="beliefs"``, the consulted beliefs side by
side instead, 5 numbers each: eq. 6 without its null rows). Each context has its own
Gaussian soft partition (:class:`~marl_attn.agents.acl_context.Context`) and one Kalman
regression of the option value over its responsibilities per option. Options: consult
LDE i (0-6), or act: with ``motor="product"`` one ``stop`` option whose motor action is the
argmax of the product of the consulted beliefs; with ``motor="learned"`` the five motor
actions as options of their own.
Every max over options is taken over the allowed ones only (the env's action mask). With
``max_consultations`` = K the ACL consults at most K LDEs a decision (the gist included):
an attended set of K allows only the stop, in acting and in every target (a budget: the
decision must be taken within the control period).

Learning (``mode``):

- ``"hindsight"`` (reference/learner.md, round 3; a departure from the paper, stated in the
  report): at the end of each decision every attended set s visited in it gets a target for
  every option, using all LDEs' beliefs of that step (``info["lde_beliefs"]``; only consulting
  costs, every LDE gives a belief every step): stop (or motor m) -> ``-penalty`` x its stop
  loss (:mod:`marl_attn.agents.stop_loss`; ``stop_loss="miss"``: 1 if its action differs from
  the all-7 product's, else 0; ``"gap"``, ``"either"``, ``"fixable"`` weigh the mismatch by the
  seven beliefs' hesitation or the advisor's label of that step, infos' ``advisor_action``);
  consult i -> ``cost_i + max over allowed options of Q(s + i)``. With ``extra_sets`` = k, k random
  supersets of the decision's first attended set get the same targets too (off-policy: every
  LDE's belief is known afterwards, so any attended set can be scored).
- ``"td"`` (the paper's: from returns): Q-learning across mental transitions (a consultation:
  its cost + ``gamma_mental`` x max Q of the next mental state) and motor actions (the motor
  reward + ``gamma`` x max Q of the next decision's first state, 0 at a termination).

Before any evidence an option's value is 0, a stop's (or motor option's) ``-stop_prior x
penalty``: with ``stop_prior`` > 0 a new ACL consults much and learns where it may stop
early (the paper's Fig. 5 moves that way).

Exploration is epsilon-greedy over allowed options, epsilon falling linearly from
``epsilon_start`` to ``epsilon_end`` over ``explore_decisions`` decisions.

:meth:`calibrate` (the runner calls it in the calibration episodes at the end of phase 3)
turns the option values' process noise down from ``q`` to ``calibration_q``: with ``q`` a
value remembers the last ~sqrt(r_var / q) samples (about 70 at 1e-4), so after a long free
road a rare miss (a lane change begun while the gist said "fast") is forgotten and the
greedy ACL stops there again; with ``calibration_q`` it averages over ten times more. It
also sets the wrong stop's cost to ``calibration_penalty`` (if given), and with a
``calibration_failure_weight`` W above 1 the hindsight lessons of a calibration episode wait
for its end: if it ended off the road or in a collision, a wrong stop in its last
``calibration_failure_horizon`` motor steps costs W x the penalty. A miss is charged the same
everywhere otherwise, but only some misses compound into a failure (a curve taken late): in
calibration the ACL learns from the episode's outcome which misses those were.

With ``prior_power`` = c > 0 the ACL counts the advisor's labels (infos' ``advisor_action``
on motor steps, one pseudo-count each) and divides every product it makes, of the consulted
beliefs and of all seven (the hindsight teacher), by their frequencies to the power c
(:meth:`product`; ``prior_scaling="count"``: c x (k - 1) / 6 for k beliefs; ``"from_two"``:
c for two beliefs or more, a single belief (a one-LDE gist alone) as it is): each LDE's
belief carries the label prior, and a product counts it once per belief.

With ``relearn_passes`` = P > 0 the calibrating ACL keeps every motor step of the calibration
episodes, and :meth:`relearn` learns every value again from nothing on them
(:mod:`marl_attn.agents.acl_relearn`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from marl_attn.agents import acl_relearn
from marl_attn.agents.acl_context import Context
from marl_attn.agents.acl_products import PRIOR_SCALINGS, LessonProducts, acl_key, label_power
from marl_attn.agents.files import damaged, read_agent_file, save_agent_file
from marl_attn.agents.stop_loss import STOP_LOSSES, stop_loss
from marl_attn.env.fusion import N_LDES, N_MOTOR, product_of_beliefs
from marl_attn.env.infos import advisor_label
from marl_attn.env.task import FAILURE_ENDS

FORMAT = "marl_attn.acl"
VERSION = 2  # 2: the file records its agent, kind and input size
INPUT_SIZE = N_LDES * N_MOTOR  # the beliefs it reads
CALIBRATION_Q = 1e-6  # the option values' process noise once calibrate() is called
CALIBRATION_FAILURE_HORIZON = 40  # motor steps before a failure that a failure weight weighs
PAPER_COSTS = (-1.5, -2.0, -2.0, -1.5, -2.0, -2.0, -0.5)


class ACLAgent:
    """The ACL: attention (whom to consult) and the motor decision, learned in decision space."""

    def __init__(
        self,
        costs=PAPER_COSTS,
        mode: str = "hindsight",
        motor: str = "product",
        penalty: float = 100.0,
        gamma: float = 0.9,
        gamma_mental: float = 1.0,
        k_max: int = 48,
        sigma0: float = 0.08,
        p0: float = 10.0,
        q: float = 1e-4,
        r_var: float = 0.5,
        epsilon_start: float = 0.3,
        epsilon_end: float = 0.02,
        explore_decisions: int = 20000,
        extra_sets: int = 0,
        stop_prior: float = 0.0,
        balance: bool = False,
        state: str = "fused",
        stop_loss: str = "miss",
        calibration_q: float = CALIBRATION_Q,
        calibration_penalty: float | None = None,
        calibration_failure_weight: float = 1.0,
        calibration_failure_horizon: int = CALIBRATION_FAILURE_HORIZON,
        max_consultations: int | None = None,
        relearn_passes: int = 0,
        prior_power: float = 0.0,
        prior_scaling: str = "fixed",
        seed: int | None = 0,
    ):
        config = dict(locals())
        if (mode not in ("hindsight", "td") or motor not in ("product", "learned")
                or state not in ("fused", "beliefs")
                or stop_loss not in STOP_LOSSES):  # fmt: skip
            raise ValueError(
                f"ACL mode must be 'hindsight' or 'td', motor 'product' or 'learned', state "
                f"'fused' or 'beliefs' and stop_loss 'miss', 'gap', 'either' or 'fixable'; got "
                f"mode={mode!r}, motor={motor!r}, state={state!r}, stop_loss={stop_loss!r}"
            )
        if calibration_failure_weight < 1.0 or calibration_failure_horizon < 1:
            raise ValueError(
                f"calibration_failure_weight must be at least 1 and calibration_failure_horizon "
                f"at least 1 motor step; got {calibration_failure_weight} and "
                f"{calibration_failure_horizon}"
            )
        if not 0.0 <= prior_power <= 7.0:
            raise ValueError(f"prior_power must lie in [0, 7], got {prior_power}")
        if prior_scaling not in PRIOR_SCALINGS:
            names = ", ".join(map(repr, PRIOR_SCALINGS[:-1])) + f" or {PRIOR_SCALINGS[-1]!r}"
            raise ValueError(f"prior_scaling must be {names}, got {prior_scaling!r}")
        if relearn_passes < 0:
            raise ValueError(f"relearn_passes must be 0 (off) or more, got {relearn_passes}")
        if max_consultations is not None and not 1 <= max_consultations <= N_LDES:
            raise ValueError(
                f"max_consultations must be 1 to {N_LDES} LDEs a decision (or None: no budget), "
                f"got {max_consultations}"
            )
        if len(costs) != N_LDES:
            raise ValueError(f"costs must give {N_LDES} numbers (MN .. IR), got {len(costs)}")
        # every argument, as given (the agent file stores it; load() passes it back)
        self.config = {k: v for k, v in config.items() if k not in ("self", "__class__")}
        self.config["costs"] = [float(c) for c in costs]
        self.costs = np.asarray(costs, dtype=float)
        self.mode, self.motor, self.penalty = mode, motor, penalty
        self.n_options = N_LDES + (1 if motor == "product" else N_MOTOR)
        self.contexts: dict[int, Context] = {}
        self.rng = np.random.default_rng(seed)
        self.decisions = 0
        self.greedy = False
        self.calibrating = False  # calibrate(): the option values forget slower
        self._trace: list[np.ndarray] = []  # the attended sets of this decision's choices
        self.teacher_counts = np.ones(N_MOTOR)  # hindsight: the teacher's actions so far
        self.label_counts = np.ones(N_MOTOR)  # the advisor's labels seen so far (prior_power)
        self._held: list = []  # calibrating with a failure weight: this episode's lessons
        # calibrating with relearn_passes: every motor step's (first attended set, beliefs,
        # label or -1), for relearn()
        self._records: list[tuple[np.ndarray, np.ndarray, int]] = []

    @classmethod
    def for_scenario(cls, scenario, **kw) -> ACLAgent:
        c = scenario.perception.costs
        return cls(costs=(c.mn, c.ln, c.rn, c.mf, c.lf, c.rf, c.ir), **kw)

    def calibrate(self) -> None:
        """From now on the option values forget at ``calibration_q``, not ``q``, a wrong stop
        costs ``calibration_penalty`` (if given) in place of ``penalty``, and with a
        ``calibration_failure_weight`` above 1 the hindsight lessons wait for the episode's
        end (:meth:`_learn_hindsight`)."""
        self.calibrating = True
        if self.config["calibration_penalty"] is not None:
            self.penalty = float(self.config["calibration_penalty"])
        for ctx in self.contexts.values():
            for c in ctx.q:
                c.q = self.config["calibration_q"]

    # -- state ---------------------------------------------------------------------------
    @property
    def epsilon(self) -> float:
        return self.epsilon_at(self.decisions / max(1, self.config["explore_decisions"]))

    def epsilon_at(self, t: float) -> float:
        """Exploration at progress ``t`` (0 .. 1, clipped) of a linear decay from
        ``epsilon_start`` to ``epsilon_end``."""
        cfg = self.config
        t = min(1.0, t)
        return cfg["epsilon_start"] + t * (cfg["epsilon_end"] - cfg["epsilon_start"])

    def _prior(self) -> np.ndarray:
        """Every option's value before any evidence."""
        prior = np.zeros(self.n_options)
        prior[N_LDES:] = -self.config["stop_prior"] * self.config["penalty"]
        return prior

    def _context(self, key: int) -> Context:
        ctx = self.contexts.get(key)
        if ctx is None:
            cfg = self.config
            dim = N_MOTOR * (bin(key).count("1") if cfg["state"] == "beliefs" else 1)
            q = cfg["calibration_q"] if self.calibrating else cfg["q"]
            ctx = Context(
                max(dim, N_MOTOR), self._prior(), cfg["k_max"], cfg["sigma0"], cfg["p0"],
                q, cfg["r_var"],
            )  # fmt: skip
            self.contexts[key] = ctx
        return ctx

    def label_prior(self) -> np.ndarray | None:
        """The advisor's label frequencies seen so far (one pseudo-count each), or None with
        ``prior_power`` 0: the product of consulted beliefs is divided by this to the power
        ``prior_power`` (:func:`marl_attn.env.fusion.product_of_beliefs`)."""
        if not self.config["prior_power"]:
            return None
        return self.label_counts / self.label_counts.sum()

    def product(self, rows) -> np.ndarray:
        """The ACL's fusion of beliefs ``rows``: their normalised product, divided by the
        label prior to the power :func:`~marl_attn.agents.acl_products.label_power` gives
        for k rows (``prior_power``, scaled by ``prior_scaling``; uniform when no rows)."""
        power = label_power(self.config, len(rows))  # no rows: uniform, the power unused
        return product_of_beliefs(rows, prior=self.label_prior(), power=power)

    def _fused(self, beliefs: np.ndarray, attended) -> np.ndarray:
        return self.product(np.asarray(beliefs)[np.asarray(attended, dtype=bool)])

    def features(self, beliefs: np.ndarray, attended, fused=None) -> np.ndarray:
        """The continuous state inside an attended set's context: the normalised product of
        the consulted beliefs (``state="fused"``; ``fused`` if already computed), or those
        beliefs side by side, in LDE order (``state="beliefs"``: the paper's eq. 6 without
        the null rows)."""
        if self.config["state"] == "fused":
            return self._fused(beliefs, attended) if fused is None else fused
        rows = np.asarray(beliefs, dtype=float)[np.asarray(attended, dtype=bool)]
        return rows.reshape(-1) if len(rows) else np.full(N_MOTOR, 1.0 / N_MOTOR)

    def _spent(self, attended) -> bool:
        """The attended set has used the budget ``max_consultations``: only a stop is left."""
        cap = self.config["max_consultations"]
        return cap is not None and int(np.count_nonzero(attended)) >= cap

    def _allowed(self, env_mask: np.ndarray, attended=None) -> np.ndarray:
        """Allowed options from the env's 12-action mask (and, given the attended set, the
        budget: once it is spent no more consultations, where the env allows a stop)."""
        m = np.zeros(self.n_options, dtype=bool)
        m[:N_LDES] = env_mask[:N_LDES] > 0
        if self.motor == "product":
            m[N_LDES] = bool(env_mask[N_LDES:].any())
        else:
            m[N_LDES:] = env_mask[N_LDES:] > 0
        if attended is not None and m[N_LDES:].any() and self._spent(attended):
            m[:N_LDES] = False
        return m

    def _to_env(self, option: int, fused: np.ndarray) -> int:
        if option < N_LDES:
            return option
        if self.motor == "product":
            return N_LDES + int(np.argmax(fused))
        return option

    def _option_of(self, env_action: int) -> int:
        if env_action < N_LDES or self.motor == "learned":
            return env_action
        return N_LDES

    # -- acting --------------------------------------------------------------------------
    def act(self, observation, info=None) -> int:
        attended = observation["attended"]
        env_mask = np.asarray(observation["action_mask"])
        allowed = self._allowed(env_mask, attended)
        fused = self._fused(observation["observation"], attended)
        if np.count_nonzero(allowed) == 1:
            return self._to_env(int(np.flatnonzero(allowed)[0]), fused)
        x = self.features(observation["observation"], attended, fused)
        eps = None if self.greedy else self.epsilon
        return self._to_env(self.choose(attended, x, allowed, eps), fused)

    def choose(self, attended, x, allowed: np.ndarray, eps: float | None) -> int:
        """An option in attended set ``attended`` at state ``x``: with probability ``eps`` one
        of the ``allowed`` at random, else the allowed one of highest value (``eps`` None:
        greedy, no random draw)."""
        if eps is not None and self.rng.random() < eps:
            return int(self.rng.choice(np.flatnonzero(allowed)))
        return int(np.argmax(np.where(allowed, self.values(attended, x), -np.inf)))

    def values(self, attended, x) -> np.ndarray:
        """Q of every option in an attended set at its state ``x`` (:meth:`features`; with
        ``state="fused"`` the fused belief), the prior where unseen."""
        ctx = self.contexts.get(acl_key(attended))
        return ctx.values(np.asarray(x)) if ctx else self._prior()

    # -- learning ------------------------------------------------------------------------
    def learn(self, observation, action, reward, next_observation, terminated, truncated, info):
        label = advisor_label(info) if info.get("motor_step") else None
        if label is not None:
            self.label_counts[int(label)] += 1
        if self.mode == "hindsight":
            self._learn_hindsight(observation, int(action), info)
        else:
            self._learn_td(observation, int(action), reward, next_observation, terminated, info)

    def _learn_hindsight(self, obs, action: int, info) -> None:
        attended = np.asarray(obs["attended"])
        if np.asarray(obs["action_mask"])[N_LDES:].any():  # a choice, not the forced gist
            self._trace.append(attended.astype(bool))
        if not info.get("motor_step"):
            return
        beliefs = np.asarray(info["lde_beliefs"], dtype=float)
        label = advisor_label(info)
        sets = list(self._trace)
        self._trace.clear()
        if self.calibrating and self.config["relearn_passes"] > 0 and sets:
            self._records.append(
                (sets[0].copy(), beliefs.astype(np.float32), -1 if label is None else label)
            )
        if not (self.calibrating and self.config["calibration_failure_weight"] > 1.0):
            self._lesson(sets, beliefs, self.penalty, label)
            return
        self._held.append((sets, beliefs.copy(), label))
        end = info.get("end")
        if not end:
            return
        # The episode is over: a wrong stop in its last calibration_failure_horizon motor
        # steps before leaving the road or colliding weighs calibration_failure_weight times.
        cfg = self.config
        failed = end in FAILURE_ENDS
        first_weighed = len(self._held) - cfg["calibration_failure_horizon"]
        for k, (held_sets, held_beliefs, held_label) in enumerate(self._held):
            weigh = failed and k >= first_weighed
            pen = self.penalty * (cfg["calibration_failure_weight"] if weigh else 1.0)
            self._lesson(held_sets, held_beliefs, pen, held_label)
        self._held.clear()

    def _lesson(self, sets: list[np.ndarray], beliefs: np.ndarray, penalty: float,
                label: int | None = None) -> None:  # fmt: skip
        """One motor step's hindsight targets for the attended sets of its decision (``label``:
        the advisor's action that step, if given)."""
        products = LessonProducts(self, beliefs)
        all7 = products.of(np.ones(N_LDES, dtype=bool))
        teacher = int(np.argmax(all7))
        self.teacher_counts[teacher] += 1
        if sets and self.config["extra_sets"] > 0:
            sets += self._extra_sets(sets[0])
            sets.sort(key=lambda a: -int(a.sum()))  # successors' values first
        else:
            sets.reverse()
        for att in sets:
            self._hindsight_targets(att, beliefs, teacher, all7, penalty, label, products)
        self.decisions += 1

    def relearn(self) -> int:
        """Forget every value and learn again from the recorded calibration motor steps
        (:func:`marl_attn.agents.acl_relearn.relearn`); returns the decisions replayed."""
        return acl_relearn.relearn(self)

    def _extra_sets(self, first: np.ndarray) -> list[np.ndarray]:
        """``extra_sets`` random attended sets that extend ``first`` (the set at this
        decision's first choice: the gist), each other LDE in with probability 1/2; every
        LDE's belief is known in hindsight, so these get exact targets too (off-policy)."""
        out = []
        for _ in range(self.config["extra_sets"]):
            att = first | (self.rng.random(N_LDES) < 0.5)
            if not att.all():
                out.append(att)
        return out

    def options_at(self, att: np.ndarray) -> np.ndarray:
        """The options open in attended set ``att`` after the gist: every stop (or motor
        option) and every LDE not yet consulted, unless the budget is spent."""
        allowed = np.ones(self.n_options, dtype=bool)
        allowed[:N_LDES] = ~att & (not self._spent(att))
        return allowed

    def _max_allowed(self, att: np.ndarray, beliefs: np.ndarray, products=None) -> float:
        """max over the options allowed in attended set ``att`` of its current Q
        (``products``: the beliefs' :class:`LessonProducts`, if at hand)."""
        allowed = self.options_at(att)
        fused = None
        if products is not None and self.config["state"] == "fused":
            fused = products.of(att)
        x = self.features(beliefs, att, fused)
        return float(np.max(np.where(allowed, self.values(att, x), -np.inf)))

    def _penalty(self, teacher: int, penalty: float | None = None) -> float:
        """A wrong stop's cost ``penalty`` (default: the ACL's); with ``balance`` weighted by
        1 / (5 x the share of the teacher's action so far): missing a rare action (a lane
        change) costs more than missing the common one (fast on a free road), at the same
        mean."""
        penalty = self.penalty if penalty is None else penalty
        if not self.config["balance"]:
            return penalty
        share = self.teacher_counts[teacher] / self.teacher_counts.sum()
        return penalty / (N_MOTOR * share)

    def _hindsight_targets(self, att: np.ndarray, beliefs: np.ndarray, teacher: int,
                           all7: np.ndarray, penalty: float, label: int | None = None,
                           products=None) -> None:  # fmt: skip
        fused = self._fused(beliefs, att) if products is None else products.of(att)
        targets: dict[int, float] = {}
        pen = self._penalty(teacher, penalty)
        kind = self.config["stop_loss"]
        if self.motor == "product":
            targets[N_LDES] = -pen * stop_loss(kind, int(np.argmax(fused)), teacher, all7, label)
        else:
            for m in range(N_MOTOR):
                targets[N_LDES + m] = -pen * stop_loss(kind, m, teacher, all7, label)
        for i in np.flatnonzero(~att) if not self._spent(att) else ():
            nxt = att.copy()
            nxt[i] = True
            targets[int(i)] = self.costs[i] + self._max_allowed(nxt, beliefs, products)
        self._context(acl_key(att)).regress(self.features(beliefs, att, fused), targets)

    def _learn_td(self, obs, action: int, reward, next_obs, terminated, info) -> None:
        attended = np.asarray(obs["attended"])
        if not np.asarray(obs["action_mask"])[N_LDES:].any():
            return  # the forced gist: no choice was made
        x = self.features(obs["observation"], attended)
        option = self._option_of(action)
        motor = bool(info.get("motor_step"))
        if terminated:
            target = float(reward)
        else:
            n_att = np.asarray(next_obs["attended"])
            n_x = self.features(next_obs["observation"], n_att)
            n_allowed = self._allowed(np.asarray(next_obs["action_mask"]), n_att)
            if not n_allowed[N_LDES:].any():  # the next state is within the forced gist
                n_allowed = np.ones(self.n_options, dtype=bool)
                n_allowed[:N_LDES] = ~n_att.astype(bool)
            v = np.where(n_allowed, self.values(n_att, n_x), -np.inf).max()
            gamma = self.config["gamma"] if motor else self.config["gamma_mental"]
            target = float(reward) + gamma * float(v)
        self._context(acl_key(attended)).regress(x, {option: target})
        if motor:
            self.decisions += 1

    # -- persistence ---------------------------------------------------------------------
    def save(self, path) -> Path:
        path = Path(path)
        meta = {
            "format": FORMAT, "version": VERSION, "agent": "acl", "kind": "acl",
            "input_size": INPUT_SIZE, "config": self.config, "decisions": self.decisions,
            "rng": self.rng.bit_generator.state, "contexts": sorted(self.contexts),
            "teacher_counts": self.teacher_counts.tolist(),
            "label_counts": self.label_counts.tolist(), "calibrating": self.calibrating,
        }  # fmt: skip
        arrays = {}
        for key, ctx in self.contexts.items():
            for k, v in ctx.mix.state().items():
                arrays[f"c{key}_mix_{k}"] = v
            arrays[f"c{key}_w"] = ctx.w  # the options' weights, one row each
            arrays[f"c{key}_P"] = np.stack([c.P for c in ctx.q])
            arrays[f"c{key}_steps"] = np.array([c._steps for c in ctx.q])
        if self._records:
            arrays["records_first"] = np.stack([r[0] for r in self._records])
            arrays["records_beliefs"] = np.stack([r[1] for r in self._records])
            arrays["records_label"] = np.array([r[2] for r in self._records], dtype=np.int64)
        return save_agent_file(path, meta, arrays)

    @classmethod
    def load(cls, path) -> ACLAgent:
        """The ACL of an ACL file (agent ``acl``, its input size; damaged files and
        non-finite arrays are a :class:`~marl_attn.npz_files.RunFileError`)."""
        expect = {"agent": "acl", "kind": "acl", "input_size": INPUT_SIZE}
        z, meta = read_agent_file(path, FORMAT, VERSION, "an ACL", expect)
        try:
            agent = cls(**meta["config"])
            for key in meta["contexts"]:
                ctx = agent._context(int(key))
                ctx.mix.set_state(
                    {k: z[f"c{key}_mix_{k}"] for k in ("mu", "var", "sp", "age", "counts")}
                )
                for o, c in enumerate(ctx.q):
                    steps = z[f"c{key}_steps"][o : o + 1]
                    c.set_state({"w": z[f"c{key}_w"][o], "P": z[f"c{key}_P"][o], "steps": steps})
            if "records_first" in z:
                agent._records = [
                    (f.astype(bool), b.astype(np.float32), int(lab))
                    for f, b, lab in zip(z["records_first"], z["records_beliefs"],
                                         z["records_label"], strict=True)  # fmt: skip
                ]
            if meta.get("calibrating"):
                agent.calibrate()
            agent.decisions = int(meta["decisions"])
            agent.teacher_counts = np.asarray(meta.get("teacher_counts", np.ones(N_MOTOR)), float)
            agent.label_counts = np.asarray(meta.get("label_counts", np.ones(N_MOTOR)), float)
            agent.rng.bit_generator.state = meta["rng"]
        except (KeyError, ValueError, TypeError, IndexError, AttributeError) as err:
            raise damaged(path, "ACL", err) from None
        return agent
