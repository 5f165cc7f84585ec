"""The scenario sections that drive learning: the learners' hyperparameters per kind of
agent (``learner``) and the curriculum (``phases``: episodes, quick schedule, corrections)."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, field_validator, model_validator

from marl_attn.scenario.base import _Model

#: The seven LDE ids, as scenario fields name them (the gist, per_lde, fixed consultations).
LdeName = Literal["lde_mn", "lde_ln", "lde_rn", "lde_mf", "lde_lf", "lde_rf", "lde_ir"]


class _Hyper(_Model):
    """Hyperparameters that default to the agent's own when left out (null)."""

    def given(self) -> dict:
        """The fields that are set."""
        return {k: v for k, v in self.model_dump().items() if v is not None}


class LearnerHyper(_Hyper):
    """Hyperparameters of one kind of LDE (see marl_attn.agents.learner.LearnerParams for what
    each does); a field left out (null) keeps the agent kind's default."""

    k_max: int | None = Field(None, ge=1, le=5000, description="components at most")
    sigma0: float | None = Field(None, gt=0, le=1, description="initial std of a component")
    beta: float | None = Field(None, gt=0, lt=1, description="novelty: chi2 1 - beta quantile")
    var_floor: float | None = Field(None, gt=0, description="smallest component variance")
    gamma: float | None = Field(None, ge=0, le=1, description="critic discount")
    eta: float | None = Field(None, gt=0, description="association learning rate")
    eps_w: float | None = Field(None, gt=0, description="smallest association evidence")
    prior: Literal["tempered", "evidence", "uniform"] | None = Field(
        None, description="the prior P(a)"
    )
    prior_power: float | None = Field(None, ge=0, description="exponent of the tempered prior")
    kp0: float | None = Field(None, gt=0, description="critic: initial weight variance")
    kq: float | None = Field(None, ge=0, description="critic: process noise")
    kr: float | None = Field(None, gt=0, description="critic: observation noise")
    critic_mode: Literal["auto", "full", "diagonal"] | None = Field(
        None, description="critic covariance (auto: full up to 128 components)"
    )
    critic_backend: Literal["fast", "filterpy"] | None = Field(
        None, description="critic implementation"
    )
    prune: bool | None = Field(None, description="drop old, light components")
    prune_age: float | None = Field(None, ge=0, description="prune after this many updates")
    prune_mass: float | None = Field(None, ge=0, description="prune below this soft mass")
    prune_keep: int | None = Field(None, ge=1, description="never prune below this many")
    exploration: Literal["temperature", "epsilon"] | None = Field(
        None, description="how act explores"
    )
    tau: float | None = Field(None, gt=0, description="sampling temperature")
    epsilon: float | None = Field(None, ge=0, le=1, description="epsilon-greedy probability")
    expert_n0: float | None = Field(None, gt=0, description="expertness: visits for half")
    expert_r_scale: float | None = Field(None, gt=0, description="expertness: reward scale")
    split: bool | None = Field(None, description="split where a good action disagrees")
    split_scale: float | None = Field(None, gt=0, le=1, description="std of a split, x sigma0")
    demo_eta: float | None = Field(None, gt=0, description="rate of demonstrated actions")
    rl_eta: float | None = Field(None, gt=0, description="rate of TD-weighted actions")
    learn_in_phase3: bool | None = Field(None, description="LDEs keep learning in phase 3")
    ensemble_boost: float | None = Field(
        None, ge=0, le=1,
        description="the share of each lesson that is product-aware imitation (0: plain "
        "imitation, 1: fully product-aware)",
    )  # fmt: skip
    ensemble_contrast: float | None = Field(
        None, ge=0, le=1, description="how strongly actions the product wrongly preferred shrink"
    )


class ACLHyper(_Hyper):
    """Hyperparameters of the ACL agent (see marl_attn.agents.acl)."""

    mode: Literal["hindsight", "td"] | None = Field(
        None, description="hindsight targets (default) or TD from returns (the paper's)"
    )
    motor: Literal["product", "learned"] | None = Field(
        None, description="motor action: argmax of the consulted beliefs' product, or learned"
    )
    state: Literal["fused", "beliefs"] | None = Field(
        None,
        description="inside an attended set: the fused belief of the consulted LDEs (5 "
        "numbers) or their beliefs side by side (5 per consulted LDE)",
    )
    penalty: float | None = Field(None, ge=0, description="hindsight: a wrong stop's cost")
    stop_loss: Literal["miss", "gap", "either", "fixable"] | None = Field(
        None,
        description="hindsight: a wrong stop costs the penalty (miss), or the penalty x the "
        "seven beliefs' product's probability gap between its action and the stop's (gap), "
        "or the penalty only if its action is neither the product's nor the advisor's label "
        "(either), or only if it misses the product's action and that is the advisor's label "
        "(fixable: consulting all seven would have fixed it); either and fixable need "
        "phases.advisor_labels, else as miss",
    )
    gamma: float | None = Field(None, ge=0, le=1, description="discount across motor steps")
    gamma_mental: float | None = Field(None, ge=0, le=1, description="across consultations")
    k_max: int | None = Field(None, ge=1, le=5000, description="components per attended set")
    sigma0: float | None = Field(None, gt=0, le=1, description="initial std of a component")
    p0: float | None = Field(None, gt=0, description="option values: initial variance")
    q: float | None = Field(None, ge=0, description="option values: process noise")
    r_var: float | None = Field(None, gt=0, description="option values: observation noise")
    calibration_q: float | None = Field(
        None, ge=0, description="option values: process noise in phase 3's calibration episodes"
    )
    calibration_penalty: float | None = Field(
        None, ge=0, description="hindsight: a wrong stop's cost in the calibration episodes "
        "(default: penalty)"
    )
    calibration_failure_weight: float | None = Field(
        None,
        ge=1,
        description="hindsight, calibration episodes: a wrong stop in the last "
        "calibration_failure_horizon motor steps before leaving the road or colliding costs "
        "this many times the penalty (1: no different)",
    )
    calibration_failure_horizon: int | None = Field(
        None, ge=1, description="motor steps before a failure that calibration_failure_weight "
        "weighs"
    )
    epsilon_start: float | None = Field(None, ge=0, le=1, description="exploration at first")
    epsilon_end: float | None = Field(None, ge=0, le=1, description="exploration at the end")
    explore_decisions: int | None = Field(None, ge=1, description="decisions of the decay")
    stop_prior: float | None = Field(
        None, ge=0, le=1, description="a stop's value before evidence, x -penalty"
    )
    balance: bool | None = Field(
        None, description="hindsight: a wrong stop costs penalty / (5 x its teacher action's share)"
    )
    extra_sets: int | None = Field(
        None, ge=0, le=64, description="hindsight: random attended sets scored per decision"
    )
    relearn_passes: int | None = Field(
        None,
        ge=0,
        le=20,
        description="hindsight: when phase 3 ends, forget the ACL's values and learn them again "
        "from nothing, this many passes over the calibration episodes' recorded motor steps "
        "(0: off; needs phases.phase3_calibration_episodes)",
    )
    prior_power: float | None = Field(
        None,
        ge=0,
        le=7,
        description="the product of the consulted beliefs (and of all seven, the hindsight "
        "teacher) divided by the advisor's label frequencies to this power (0: off; each "
        "belief carries the label prior, the product counts it once per belief)",
    )
    prior_scaling: Literal["fixed", "count", "from_two"] | None = Field(
        None,
        description="prior_power for every product (fixed), prior_power x (k - 1) / 6 for "
        "a product of k beliefs (count: as naive Bayes, all seven prior_power, one belief 0), "
        "or prior_power for two beliefs or more and 0 for one (from_two: a one-LDE gist "
        "alone as it is)",
    )
    max_consultations: int | None = Field(
        None,
        ge=1,
        le=7,
        description="a budget: at most this many LDEs consulted a decision, the gist included "
        "(then only a stop is left; null: up to all seven)",
    )


class Learner(_Model):
    """The learners' hyperparameters per kind of agent."""

    vision: LearnerHyper = Field(default_factory=LearnerHyper, description="the 6 vision LDEs")
    ir: LearnerHyper = Field(default_factory=LearnerHyper, description="the IR LDE")
    per_lde: dict[LdeName, LearnerHyper] = Field(
        default_factory=dict,
        description="single LDEs' own hyperparameters by LDE id, the fields of learner.vision, "
        "given over their kind's section (vision or ir): {lde_mn: {k_max: 600}}",
    )
    full_observer: LearnerHyper = Field(default_factory=LearnerHyper)
    acl: ACLHyper = Field(default_factory=ACLHyper)

    def lde_hyper(self, agent: str) -> dict:
        """The hyperparameters given for LDE ``agent``: its kind's section, then its own
        ``per_lde`` fields over them."""
        own = self.per_lde.get(agent)
        kind = getattr(self, lde_kind(agent))
        return {**kind.given(), **(own.given() if own is not None else {})}


def lde_kind(agent: str) -> str:
    """The learner section of LDE ``agent``'s kind: "ir" for lde_ir, else "vision"."""
    return "ir" if agent == "lde_ir" else "vision"


class Quick(_Model):
    """The short schedule of ``--quick`` (tests and tutorials)."""

    phase1_episodes: int = Field(1, ge=0, description="phase-1 episodes")
    phase2_episodes: int = Field(1, ge=0, description="phase-2 episodes")
    phase3_episodes: int = Field(2, ge=0, description="phase-3 episodes")
    evaluation_episodes: int = Field(1, ge=1, description="greedy episodes per policy")
    max_motor_steps: int = Field(200, ge=1, description="motor steps an episode at most")


class Corrections(_Model):
    """The advisor's corrections in phases 2 and 3 (paper Fig. 1; marl_attn.advisors.correctors)."""

    phase2: bool = Field(False, description="the scripted corrector may step in in phase 2")
    phase3: bool = Field(False, description="the scripted corrector may step in in phase 3")
    start_probability: float = Field(
        1.0,
        ge=0.0,
        le=1.0,
        description="the chance it is asked at a motor step, falling linearly to 0 over the "
        "phase's episodes",
    )
    min_gap: float = Field(
        0.02, ge=0.0, description="[m] it steps in when a body gap would fall below this"
    )
    max_overhang: float = Field(
        0.0, ge=0.0, description="[m] or when the body would reach this far past the road's edge"
    )


class Excursions(_Model):
    """Phase 1's excursions: a wrong action held for several steps (advisors.excursions)."""

    probability: float = Field(
        0.0,
        ge=0.0,
        le=1.0,
        description="the chance that an excursion starts at a phase-1 motor step (0: none, "
        "but where near_robot_probability is set)",
    )
    min_steps: int = Field(3, ge=1, description="motor steps an excursion lasts at least")
    max_steps: int = Field(8, ge=1, description="motor steps an excursion lasts at most")
    near_robot_probability: float | None = Field(
        None,
        ge=0.0,
        le=1.0,
        description="the chance instead while another robot is within near_robot_gap to "
        "the left, ahead or to the right (null: probability)",
    )
    near_robot_gap: float = Field(
        0.5, gt=0.0, description="[m] body-to-body distance within which a robot is near"
    )
    stop_before: int | None = Field(
        None,
        ge=1,
        le=20,
        description="an excursion ends, and the advisor drives back, when holding its action "
        "this many more control periods would take the body past the road's edge or into "
        "another robot (null: it runs its drawn length, often off the road, which ends the "
        "episode)",
    )

    @model_validator(mode="after")
    def _steps(self) -> Excursions:
        if self.min_steps > self.max_steps:
            raise ValueError(f"min_steps {self.min_steps} exceeds max_steps {self.max_steps}")
        return self


class Phases(_Model):
    """The three-phase curriculum (paper section III) and the evaluation after it."""

    phase1_episodes: int = Field(8, ge=0, description="episodes in which the advisor drives")
    advisor_noise: float = Field(
        0.2,
        ge=0.0,
        le=1.0,
        description="phase 1: probability that a random motor action runs instead of the "
        "advisor's, so that the learners see how the advisor recovers",
    )
    advisor_excursions: Excursions = Field(
        default_factory=Excursions,
        description="phase 1: a motor action other than the advisor's held for several steps, "
        "so that the learners see the road's edge and robots close ahead and the advisor's "
        "way back (a departure from the paper)",
    )
    advisor_labels: list[Literal[2, 3]] = Field(
        [],
        description="phases in which the advisor labels every motor step without driving "
        "(infos' advisor_action; learning LDEs imitate it at the states the fusion or the "
        "ACL reach: DAgger, a departure from the paper)",
    )
    learn_after_episode: list[Literal[2, 3]] = Field(
        [],
        description="phases in which the learners learn from an episode's steps after it "
        "ends, not during it, so that its drive is made by the policies as they were when it "
        "began, as in evaluation (the paper's learn online)",
    )
    phase2_fusion: Literal["max_expertness", "product"] = Field(
        "max_expertness", description="the fusion rule of phase 2 (the paper's: max)"
    )
    phase2_min_episodes: int = Field(1, ge=0, description="phase-2 episodes at least")
    phase2_max_episodes: int = Field(4, ge=0, description="phase-2 episodes at most")
    phase2_tolerance: float = Field(
        0.05,
        ge=0.0,
        description="phase 2 has converged when the motor reward per step of an episode "
        "differs from the previous one's by less than this",
    )
    phase3_episodes: int = Field(20, ge=0, description="episodes in which the ACL drives")
    phase3_lde_episodes: int | None = Field(
        None,
        ge=0,
        description="the LDEs learn in the first this many phase-3 episodes only (null: in "
        "all), so that the ACL ends its training on the LDEs it is evaluated with",
    )
    phase3_calibration_episodes: int = Field(
        0,
        ge=0,
        description="episodes after phase3_episodes that calibrate the ACL on the LDEs it is "
        "evaluated with: the LDEs no longer learn, the ACL learns from each episode after it "
        "ends (its drive is the greedy-to-be policies', as in evaluation) and its values "
        "forget slower (learner.acl.calibration_q); --quick plays at most one",
    )
    evaluation_episodes: int = Field(20, ge=1, description="greedy episodes per policy")
    checkpoint_every: int = Field(5, ge=1, description="checkpoint every this many episodes")
    fixed_consultations: list[LdeName] = Field(
        ["lde_mn", "lde_mf", "lde_ir"],
        min_length=1,
        description="the fixed attention baseline's consultations every decision",
    )
    corrections: Corrections = Field(default_factory=Corrections)
    quick: Quick = Field(default_factory=Quick)

    @model_validator(mode="after")
    def _phase2(self) -> Phases:
        if self.phase2_min_episodes > self.phase2_max_episodes:
            raise ValueError(
                f"phase2_min_episodes {self.phase2_min_episodes} exceeds phase2_max_episodes "
                f"{self.phase2_max_episodes}"
            )
        return self


#: The sections a baseline's own recipe may change: how it learns, not the road it drives.
RECIPE_SECTIONS = ("learner.", "phases.")
#: Fields of ``phases`` that belong to the main job, not to a baseline's training.
_MAIN_JOB_ONLY = ("phases.evaluation_episodes", "phases.quick", "phases.checkpoint_every")


class BaselineRecipe(_Model):
    """A comparison policy's own training recipe (``baselines.full_observer``): the main job
    trains that policy in a run of its own (phases 1 and, when the recipe has one, 2) on the
    scenario with ``set`` applied, and evaluates it in place of the one trained with the
    scenario's recipe. The road, robot, obstacles and episodes stay the scenario's."""

    name: str = Field(
        ..., min_length=1, max_length=80,
        description="a short name of the recipe, for the report (e.g. the paper's)",
    )  # fmt: skip
    set: dict[str, Any] = Field(
        default_factory=dict,
        description="dotted fields of learner and phases and their values for this policy's "
        "own run, as --set takes them: {phases.advisor_excursions.probability: 0}",
    )

    @field_validator("set")
    @classmethod
    def _recipe_fields(cls, v: dict) -> dict:
        for key in v:
            if not key.startswith(RECIPE_SECTIONS):
                raise ValueError(
                    f"{key}: a baseline's recipe sets learner.* or phases.* fields only "
                    "(the road, robot and episodes stay the scenario's)"
                )
            if key.startswith(_MAIN_JOB_ONLY):
                raise ValueError(f"{key}: set by the main job for every policy, not per baseline")
        return v


def set_dotted(data: dict, key: str, value: Any) -> None:
    """Set ``data[a][b][c] = value`` for ``key`` "a.b.c" (sections created where missing;
    the model's validation rejects a name it does not know)."""
    *path, last = key.split(".")
    cur = data
    for part in path:
        nxt = cur.get(part)
        if not isinstance(nxt, dict):
            nxt = cur[part] = {}
        cur = nxt
    cur[last] = value
