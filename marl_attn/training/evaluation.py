"""Greedy evaluation of the trained agents beside the baselines, on the same episode seeds.

Policies (each over ``episodes`` episodes, no learning):

- ``acl``: phase 3, the trained LDEs and the ACL acting greedily;
- ``full_observer``: the full observer driving alone (the paper's no-attention case; its
  adjusted total charges it all seven consultations at the average punishment unit,
  footnote 9); trained with its own recipe when the scenario gives one
  (``baselines.full_observer``, :func:`marl_attn.training.baselines.train_baselines`);
- ``full_observer_shared``: with such a recipe, also the full observer trained beside the
  ACL with the scenario's recipe;
- ``fusion``: the phase-2 max-expertness fusion of the LDEs and the full observer;
- ``advisor``: the scripted advisor;
- ``random``: a random driver;
- ``fixed_attention``: the trained LDEs consulted in a fixed a-priori set every decision
  (``phases.fixed_consultations``), acting on the product of their beliefs;
- ``random_attention``: random consultations with the ACL's own average count, acting on
  the product of their beliefs;
- ``all_ldes``: all seven LDEs consulted every decision, acting on the product of their
  beliefs (the hindsight teacher of the ACL, and its ceiling with product fusion).

The three attention baselines fuse the consulted beliefs as the bundled ACL does
(:meth:`~marl_attn.agents.acl.ACLAgent.product`: with ``learner.acl.prior_power`` divided by
the label prior), so that they differ from it only in whom they consult.

Every policy's summary holds ``failures``: the episodes that ended off the road or in a
collision (:data:`marl_attn.env.task.FAILURE_ENDS`), their rate and its 95% Wilson interval
(:func:`marl_attn.analysis.stats.failure_rate`).

The advisor's phase-1 perturbations (``phases.advisor_noise`` and ``advisor_excursions``),
its labels (``phases.advisor_labels``) and the corrector are off during evaluation.
"""

from __future__ import annotations

from marl_attn.agents.acl import ACLAgent
from marl_attn.analysis.stats import failure_rate
from marl_attn.env.task import FAILURE_ENDS, LDES
from marl_attn.training.baselines import (
    FixedConsultations,
    RandomConsultations,
    RandomDriver,
    plain_product,
)
from marl_attn.training.episodes import run_episode, summarise

EVAL_PHASE_TAG = 9  # episode seeds of evaluation differ from every training seed


def _episodes(env, agents, seeds, phase, fusion=None) -> dict:
    saved = env.fusion, env.advisor_noise, env.excursions, env.corrector, env.advisor_labels
    if fusion is not None:
        env.fusion = fusion
    env.advisor_noise, env.excursions = 0.0, None
    env.corrector, env.advisor_labels = None, frozenset()
    try:
        stats = [run_episode(env, agents, s, learn=False, phase=phase) for s in seeds]
    finally:
        (env.fusion, env.advisor_noise, env.excursions, env.corrector,
         env.advisor_labels) = saved  # fmt: skip
    out = summarise(stats)
    out["failures"] = failure_rate(sum(e.end in FAILURE_ENDS for e in stats), len(stats))
    return out


def fixed_start_note(scenario) -> str | None:
    """A line when every greedy episode of ``scenario`` is the same drive (no start jitter
    and no other random stream: the start pose is the same every episode), else None."""
    j = scenario.robot.start.jitter
    if j.arc_length or j.lateral or j.heading:
        return None
    return (
        "robot.start.jitter is 0, so every greedy evaluation episode starts at the same pose "
        "and drives the same way (give robot.start.jitter for different drives)"
    )


def evaluate(env, agents: dict, seed: int, episodes: int, policies=None,
             baselines: dict | None = None) -> dict:  # fmt: skip
    """{policy: summary} for the policies named (default: all of them). ``baselines``:
    policies trained with their own recipe (``{"full_observer": agent}``) that replace the
    ones in ``agents`` for their rows; the replaced full observer is then evaluated too, as
    ``full_observer_shared``."""
    from marl_attn.training.runner import episode_seed

    seeds = [episode_seed(seed, EVAL_PHASE_TAG, k) for k in range(episodes)]
    ldes = {a: agents[a] for a in LDES}
    acl = agents["acl"]
    # the attention baselines fuse as the ACL does (it may divide by the label prior)
    fuse = acl.product if isinstance(acl, ACLAgent) else plain_product
    greedy = getattr(acl, "greedy", None)
    if greedy is not None:
        acl.greedy = True
    wanted = policies or (
        "acl", "full_observer", "fusion", "advisor", "random", "fixed_attention",
        "random_attention", "all_ldes",
    )  # fmt: skip
    out: dict = {}
    try:
        if "acl" in wanted or "random_attention" in wanted:
            out["acl"] = _episodes(env, {**ldes, "acl": acl}, seeds, 3)
        p12 = {**ldes, "full_observer": agents["full_observer"]}
        own = (baselines or {}).get("full_observer")
        if "full_observer" in wanted:
            fo_agents = p12 if own is None else {**ldes, "full_observer": own}
            out["full_observer"] = _full_observer(env, fo_agents, seeds)
            if own is not None:
                out["full_observer_shared"] = _full_observer(env, p12, seeds)
        if "fusion" in wanted:
            out["fusion"] = _episodes(env, p12, seeds, 2, fusion="max_expertness")
        if "advisor" in wanted:
            out["advisor"] = _episodes(env, p12, seeds, 1)
        if "random" in wanted:
            rand = {**ldes, "full_observer": RandomDriver(seed)}
            out["random"] = _episodes(env, rand, seeds, 2, fusion="full_observer")
        if "fixed_attention" in wanted:
            fixed = FixedConsultations(env.scenario.phases.fixed_consultations, fuse)
            out["fixed_attention"] = _episodes(env, {**ldes, "acl": fixed}, seeds, 3)
        if "random_attention" in wanted:
            count = out["acl"]["consultations_per_motor_step"]
            rnd = RandomConsultations(count, seed, fuse)
            out["random_attention"] = _episodes(env, {**ldes, "acl": rnd}, seeds, 3)
        if "all_ldes" in wanted:
            every = FixedConsultations(LDES, fuse)
            out["all_ldes"] = _episodes(env, {**ldes, "acl": every}, seeds, 3)
        if "acl" not in wanted:
            out.pop("acl", None)
    finally:
        if greedy is not None:
            acl.greedy = greedy
    return out


def _full_observer(env, agents: dict, seeds) -> dict:
    """The full observer driving alone; charged seven consultations a motor step, and its
    adjusted total (footnote 9)."""
    fo = _episodes(env, agents, seeds, 2, fusion="full_observer")
    apu = env.scenario.perception.average_punishment_unit
    fo["consultations_per_motor_step"] = float(len(LDES))
    fo["adjusted_total_per_step"] = fo["motor_reward_per_step"] + len(LDES) * apu
    return fo
