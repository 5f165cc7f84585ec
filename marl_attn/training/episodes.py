"""One episode of any policies in the env, and what it measured.

:func:`run_episode` drives the env with a dict of agents that follow the agent protocol
(``act`` / ``learn``), calling ``learn`` after every step when asked, and returns an
:class:`EpisodeStats` with the numbers of the report: motor reward, perceptual cost, motor
steps, consultations per motor step and their histogram, laps, collisions, off-road steps,
and the situation-by-LDE consultation counts.
"""

from __future__ import annotations

import copy
from dataclasses import asdict, dataclass, field

import numpy as np

from marl_attn.analysis.tables import merge_tables
from marl_attn.env.fusion import HIST_BINS, normalise_belief
from marl_attn.env.task import LDES


@dataclass
class EpisodeStats:
    """What one episode measured (rewards summed over the episode)."""

    phase: int = 0
    motor_reward: float = 0.0
    perceptual_cost: float = 0.0
    motor_steps: int = 0
    decision_steps: int = 0
    consultations: int = 0
    laps: float = 0.0
    collisions: int = 0
    off_road_steps: int = 0
    interventions: int = 0  # motor steps the corrector took over
    #: actions the env's invalid-action policy fixed (remapped or clipped; infos'
    #: ``invalid_actions``); in ``to_json`` only when there were any
    invalid_actions: int = 0
    end: str = ""
    end_situation: str = ""  # the situation at the last motor step
    histogram: list[int] = field(default_factory=lambda: [0] * HIST_BINS)
    #: situation -> LDE -> consultations (every consultation, the gist included)
    attention: dict = field(default_factory=dict)
    #: situation -> LDE -> decisions whose first look after the gist was that LDE
    first_look: dict = field(default_factory=dict)
    #: situation -> decisions
    situations: dict = field(default_factory=dict)

    @property
    def total(self) -> float:
        return self.motor_reward + self.perceptual_cost

    def per_step(self) -> dict:
        n = max(1, self.motor_steps)
        return {
            "motor_reward_per_step": self.motor_reward / n,
            "perceptual_cost_per_step": self.perceptual_cost / n,
            "total_per_step": self.total / n,
            "consultations_per_motor_step": self.consultations / n,
        }

    def to_json(self) -> dict:
        d = asdict(self)
        if not self.invalid_actions:  # a run without any keeps its metrics lines as they were
            del d["invalid_actions"]
        d["total"] = self.total
        d.update(self.per_step())
        return d


def _count(table: dict, situation: str, lde: str) -> None:
    row = table.setdefault(situation, {})
    row[lde] = row.get(lde, 0) + 1


def run_episode(env, agents: dict, seed: int, learn=True, phase=None,
                max_motor_steps: int | None = None,
                after: bool = False) -> EpisodeStats:  # fmt: skip
    """Play one episode; ``agents`` maps every live agent id to a policy; ``learn``: True
    (every agent learns), False, or the ids of the agents that learn. ``max_motor_steps``
    cuts it after that many motor steps (``end`` is then ``"cut"``; None: the env ends it).

    ``after``: the learners learn from the episode's steps once it has ended (see
    :func:`learn_after`), not during it: every step of the drive is then made by the
    policies as they were when the episode began, as in evaluation."""
    options = {"phase": phase} if phase is not None else None
    obs, infos = env.reset(seed=seed, options=options)
    stats = EpisodeStats(phase=env.phase)
    prev = {a: None for a in env.agents}
    decision_situation = None
    first = len(env.scenario.perception.gist_ldes) + 1  # the first free look of a decision
    steps: list = []  # with after: every learner's learn arguments of every step
    while env.agents:
        if max_motor_steps is not None and stats.motor_steps >= max_motor_steps:
            stats.end = "cut"
            break
        live = list(env.agents)
        actions = {a: agents[a].act(obs[a], prev[a]) for a in live}
        nobs, rewards, terms, truncs, infos = env.step(actions)
        info = infos[live[0]]
        stats.invalid_actions += info.get("invalid_actions", 0)
        if learn:
            learners = live if learn is True else [a for a in live if a in learn]
            args = {a: (obs[a], actions[a], rewards[a], nobs[a], terms[a], truncs[a], infos[a])
                    for a in learners}  # fmt: skip
            if after and args:
                steps.append(_kept(args, obs, live))
            else:
                for a, call in args.items():
                    agents[a].learn(*call)
        stats.decision_steps += 1
        if env.phase == 3 and "acl" in actions:
            act = int(info.get("acl_action", actions["acl"]))  # executed (a masked one remapped)
            if decision_situation is None:
                decision_situation = info["situation"]
            if act < len(LDES):
                stats.perceptual_cost += info["perceptual_cost"]
                stats.consultations += 1
                _count(stats.attention, decision_situation, LDES[act])
                if info["consultations"] == first:
                    _count(stats.first_look, decision_situation, LDES[act])
        if info["motor_step"]:
            stats.motor_steps += 1
            stats.motor_reward += info["motor_reward"]
            truth = info["truth"]
            stats.collisions += bool(truth["collision"])
            stats.off_road_steps += truth["footprint_on_road"] < 1.0
            stats.laps = truth["laps"]
            stats.interventions += bool(info.get("corrected"))
            if env.phase == 3:
                k = min(info["consultations"], HIST_BINS - 1)
                stats.histogram[k] += 1
                sit = decision_situation or info["situation"]
                stats.situations[sit] = stats.situations.get(sit, 0) + 1
                decision_situation = None
            stats.end = info.get("end", "")
            stats.end_situation = info["situation"]
        obs, prev = nobs, infos
    if steps:
        learn_after(agents, steps)
    return stats


def _kept(args: dict, obs: dict, live: list) -> tuple[dict, dict]:
    """A step's learn arguments, safe to keep (copied), and the live LDEs' observations of
    the step (to ask them for their beliefs again afterwards)."""
    return copy.deepcopy(args), copy.deepcopy({a: obs[a] for a in LDES if a in live})


def learn_after(agents: dict, steps: list) -> None:
    """Replay an episode's learn calls in their order, as :func:`run_episode` would have
    made them during it. Before each motor step's calls the LDEs are asked again for their
    beliefs of that step's observations, and infos' ``lde_beliefs`` is those: the lessons
    that weigh the product of all beliefs (the LDEs' ensemble-aware imitation, the ACL's
    hindsight targets) see the learners as they are now, each earlier step learned."""
    for args, lde_obs in steps:
        info = next(iter(args.values()))[6]
        if info.get("motor_step") and len(lde_obs) == len(LDES):
            beliefs = np.array(
                [normalise_belief(a, agents[a].act(lde_obs[a])["belief"]) for a in LDES],
                dtype=np.float32,
            )
            args = {a: (*call[:6], {**call[6], "lde_beliefs": beliefs}) for a, call in args.items()}
        for a, call in args.items():
            agents[a].learn(*call)


def summarise(episodes: list[EpisodeStats]) -> dict:
    """Means over episodes, per motor step where it says so, as the report shows them."""
    if not episodes:
        return {}
    steps = sum(e.motor_steps for e in episodes) or 1
    hist = np.sum([e.histogram for e in episodes], axis=0)
    return {
        "episodes": len(episodes),
        "motor_steps": steps,
        "motor_reward_per_step": sum(e.motor_reward for e in episodes) / steps,
        "perceptual_cost_per_step": sum(e.perceptual_cost for e in episodes) / steps,
        "total_per_step": sum(e.total for e in episodes) / steps,
        "consultations_per_motor_step": sum(e.consultations for e in episodes) / steps,
        "laps_per_episode": float(np.mean([e.laps for e in episodes])),
        "collisions_per_episode": float(np.mean([e.collisions for e in episodes])),
        "off_road_steps_per_episode": float(np.mean([e.off_road_steps for e in episodes])),
        "interventions_per_episode": float(np.mean([e.interventions for e in episodes])),
        "histogram": hist.astype(int).tolist(),
        **_invalid(episodes),
        # how the episodes ended, and in which situation (end -> situation -> episodes)
        "ends": {end: sum(e.end == end for e in episodes) for end in
                 sorted({e.end for e in episodes})},  # fmt: skip
        "end_situations": merge_tables([{e.end: {e.end_situation: 1}} for e in episodes]),
        "attention": merge_tables([e.attention for e in episodes]),
        "first_look": merge_tables([e.first_look for e in episodes]),
        "situations": merge_tables([{"all": e.situations} for e in episodes]).get("all", {}),
    }


def _invalid(episodes: list[EpisodeStats]) -> dict:
    """``invalid_actions_per_episode`` when the env fixed any action, else nothing."""
    n = sum(e.invalid_actions for e in episodes)
    return {"invalid_actions_per_episode": n / len(episodes)} if n else {}
