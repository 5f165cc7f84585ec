"""# marl_attn road: concurrent learning of task and attention control

An E-puck drives on a two-lane road among other E-pucks (PyBullet). Seven Local Decision
Experts (LDEs) each see one part of its senses, a full observer sees all of them, and an
Attention Control Learner (ACL) consults LDEs one at a time, at a cost, before it picks a
motor action (Mirian, Firouzi, Nili Ahmadabadi, Araabi: "Concurrent Learning of Task and
Attention Control in the Decision Space").

## Import
```python
import marl_attn
env = marl_attn.parallel_env(scenario="paper", phase=1)   # ParallelEnv
aec = marl_attn.env(scenario="paper", phase=3)            # AEC, order enforced
```

| | |
|---|---|
| Actions | Dict (LDEs, full observer), Discrete(12) (ACL) |
| Parallel API | yes |
| Agents | `lde_mn, lde_ln, lde_rn, lde_mf, lde_lf, lde_rf, lde_ir, full_observer, acl` |
| Live agents | phases 1, 2: the seven LDEs and `full_observer`; phase 3: the seven LDEs and `acl` (`possible_agents` is the phase's set; the spaces of all nine are always available) |

## Agents
| agent | sees | |
|---|---|---|
| `lde_mn, lde_ln, lde_rn` | the middle / left / right near camera region | vision LDE |
| `lde_mf, lde_lf, lde_rf` | the middle / left / right far camera region | vision LDE |
| `lde_ir` | the eight IR sensors ps0..ps7 | IR LDE |
| `full_observer` | all six regions and the IR (vision only with `perception.full_observer_ir: false`) | |
| `acl` | the beliefs of the LDEs it consulted in this decision | |

## Observation Space
| agent | space |
|---|---|
| vision LDE | `Box(0, 1, (4,), float32)`: fractions of road, line, obstacle, grass in its region |
| `lde_ir` | `Box(0, 1, (8,), float32)`: IR raw / 4095 |
| `full_observer` | `Box(0, 1, (32,), float32)`: MN, LN, RN, MF, LF, RF x 4, then IR (24 without IR) |
| `acl` | `Dict(observation=Box(0, 1, (7, 5), float32), attended=MultiBinary(7), action_mask=Box(0, 1, (12,), int8))` |

The ACL's `observation` row i is the belief of LDE i (order as above) if it was consulted in
the current decision, zeros otherwise (paper eq. 6).

## Action Space
| agent | space |
|---|---|
| LDEs, `full_observer` | `Dict(belief=Box(0, 1, (5,), float32), expertness=Box(0, inf, (1,), float32))`: a belief over the motor actions fast, left, right, medium, slow (normalised by the env) and the agent's expertness in this state |
| `acl` | `Discrete(12)`: 0-6 consult `lde_mn` .. `lde_ir`, 7-11 the motor actions fast, left, right, medium, slow |

## Phases
1. The advisor drives (a scripted expert on ground truth by default; any callable
   `advisor(truth, sensing) -> 0..4`, given the world by `advisor.attach(world)` if it has
   that method, and `advisor.reset()` at every reset; `env.advisor = ...` swaps it, None
   for the scripted one). Every step is a motor step. With
   `phases.advisor_noise` = p, a random motor action runs instead with probability p
   (`chosen_by: noise`); with `phases.advisor_excursions`, a wrong action is sometimes held
   for several steps (`chosen_by: excursion`, `marl_attn.advisors.excursions`); infos'
   `advisor_action` always holds the advisor's choice.
2. No advisor: the fusion rule picks the motor action from the live agents' decisions: the
   agent of maximum expertness runs its preferred action (`fusion="max_expertness"`), or the
   product of all beliefs (`"product"`), or one agent alone (an agent id, e.g.
   `"full_observer"`: the paper's no-attention baseline).
3. No full observer. Each step is one ACL decision step. With a gist (`perception.gist`,
   `lde_mn` by default, the paper's footnote 6; or a list such as `[lde_mn, lde_ir]`) a
   decision starts with the mask allowing only the gist's consultations, one at a time in
   the gist's order. A consultation puts that LDE's belief (its action this step) into
   the ACL's observation and costs its perceptual cost; the world does not move (unless
   `perception.latency` > 0). A motor action moves the world one control period; then the
   next decision begins. Consulting an LDE twice in a decision is masked; after all seven
   only motor actions remain.

## Corrections (phases 2 and 3)
`corrector=` (or `env.corrector = ...` later, attached to a built world at once) attaches an
advisor that may step in (paper Fig. 1: "his actions get directly through when present";
`marl_attn.advisors.correctors`: scripted, a person at the keyboard; `marl_attn.advisors.recordings`:
replayed): at each motor decision, with probability
`env.correction_probability`, it is called as `corrector(truth, sensing, proposed_action)` and
returns a motor action 0..4 or None. An offered action runs in place of the fused one
(phase 2) or the ACL's motor choice (phase 3; the consultations made still cost what they
cost); infos say `chosen_by: advisor` and `corrected: True`, and every agent learns from the
executed action.

## Labels (phases 2 and 3, `phases.advisor_labels`)
In the phases listed there, the advisor is asked at every motor step what it would do, and
its answer is infos' `advisor_action` (None otherwise; a correction's offer takes its
place): a label, not a drive. The LDEs that learn imitate it at the states the fusion or
the ACL reach, not only at the advisor's own (DAgger, Ross, Gordon and Bagnell 2011).
Evaluation turns the labels off.

## Rewards
Motor reward (all live agents, on motor steps): at most 0, by priority collision, off road,
bad view, speed (see `marl_attn.env.task`). The ACL's reward on a consultation step is that
LDE's perceptual cost (LDEs get 0 then). Magnitudes and costs are scenario fields.

## Episode End
All agents end together: terminated on a collision (`episode.terminate_on_collision`), off
the road too long, or `episode.laps` laps; truncated after `episode.max_motor_steps` motor
steps.

## Infos
Every agent's info (one shared dict a step): `phase`, `motor_step`, `motor_action` (executed
this step, else None), `chosen_by` (`advisor`, the winning agent, `product`, or `acl`),
`consultations` (in the current decision; at a motor step, the decision just ended),
`consulted`, `motor_reward`, `reward_reason`, `perceptual_cost`, `situation`, `truth`, and
`lde_beliefs` (7 x 5: every LDE's normalised belief this step, consulted or not; for
analysis and for training signals such as the ACL's hindsight targets or the LDEs' joint
training: a policy that reads it to decide cheats).

## Arguments
`parallel_env(scenario="paper", phase=1, render_mode=None, advisor=None,
fusion="max_expertness", seed=None, overrides=None, **dotted)`: `scenario` is a bundled name,
a YAML path or a `Scenario`; `overrides` a dict of dotted scenario fields
(`{"camera.renderer": "pybullet"}`), also given as keywords with `__` for the dots
(`camera__renderer="pybullet"`).

## Version History
- v0: initial release.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from gymnasium.utils import EzPickle
from pettingzoo import ParallelEnv

import marl_attn.env.fusion as fz
from marl_attn.advisors.excursions import Excursions
from marl_attn.env.actions import check_actions
from marl_attn.env.spaces import AGENTS, action_space, full_observation, lde_observation
from marl_attn.env.spaces import observation_space as _observation_space
from marl_attn.env.task import LDES, EpisodeEnd, Task
from marl_attn.scenario import Scenario, load_scenario
from marl_attn.world.epuck import MOTOR_ACTIONS
from marl_attn.world.records import GroundTruth

_TRUTH_FIELDS = tuple(f.name for f in dataclasses.fields(GroundTruth))
PHASE_AGENTS = {
    1: (*LDES, "full_observer"),
    2: (*LDES, "full_observer"),
    3: (*LDES, "acl"),
}
FUSION_RULES = ("max_expertness", "product")


class RoadParallelEnv(ParallelEnv, EzPickle):
    """The PettingZoo parallel environment of the paper (see the module docstring)."""

    metadata = {
        "name": "marl_attn_road_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 5,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        scenario: str | Scenario = "paper",
        phase: int = 1,
        render_mode: str | None = None,
        advisor=None,
        fusion: str = "max_expertness",
        seed: int | None = None,
        overrides: dict | None = None,
        corrector=None,
        **dotted,
    ):
        EzPickle.__init__(
            self, scenario, phase, render_mode, advisor, fusion, seed, overrides, corrector,
            **dotted,
        )  # fmt: skip
        ov = dict(overrides or {})
        ov.update({k.replace("__", "."): v for k, v in dotted.items()})
        self.scenario = load_scenario(scenario, **ov)
        self.phase = _check_phase(phase)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode {render_mode!r} is not one of {self.metadata['render_modes']}"
            )
        self.render_mode = render_mode
        if fusion not in FUSION_RULES and fusion not in (*LDES, "full_observer"):
            raise ValueError(
                f"fusion {fusion!r} is not one of {FUSION_RULES} or an agent id "
                f"({', '.join((*LDES, 'full_observer'))})"
            )
        self.fusion = fusion
        self.possible_agents = list(PHASE_AGENTS[self.phase])
        self.agents: list[str] = []
        self.task = Task(self.scenario)
        self.ends = EpisodeEnd(self.scenario.episode)
        gist = self.scenario.perception.gist_ldes
        self.consultations = fz.Consultations([LDES.index(g) for g in gist])
        fo_ir = self.scenario.perception.full_observer_ir
        self._obs_spaces = {a: _observation_space(a, fo_ir) for a in AGENTS}
        self._act_spaces = {a: action_space(a) for a in AGENTS}
        self._advisor = advisor
        self._corrector = corrector
        self.correction_probability = 1.0  # the chance that the corrector is asked, a step
        self._seed = self.scenario.seed if seed is None else seed
        self._world = None
        self._renderer = None
        self._lde_beliefs = None
        self._advice = None
        self.advisor_noise = self.scenario.phases.advisor_noise
        #: phase 1's held wrong actions (None: none; evaluation sets None)
        self.excursions = Excursions.from_settings(self.scenario.phases.advisor_excursions)
        #: phases (2, 3) in which the advisor labels every motor step without driving
        self.advisor_labels = frozenset(self.scenario.phases.advisor_labels)
        self._noise_rng = np.random.default_rng(self._seed)
        self.last_info: dict = {}

    # -- spaces ------------------------------------------------------------------------
    def observation_space(self, agent: str):
        try:
            return self._obs_spaces[agent]
        except KeyError:
            raise KeyError(f"unknown agent {agent!r}; agents are {', '.join(AGENTS)}") from None

    def action_space(self, agent: str):
        try:
            return self._act_spaces[agent]
        except KeyError:
            raise KeyError(f"unknown agent {agent!r}; agents are {', '.join(AGENTS)}") from None

    # -- the world, connected lazily (so the env pickles and copies) ---------------------
    @property
    def world(self):
        if self._world is None:
            from marl_attn.world.world import World

            self._world = World(self.scenario, seed=self._seed, gui=self.render_mode == "human")
            for helper in (self._advisor, self._corrector):
                self._attach(helper)  # e.g. the keyboard advisor needs the GUI
        return self._world

    @property
    def advisor(self):
        """The phase-1 driver (the scripted advisor unless one was given)."""
        if self._advisor is None:
            from marl_attn.advisors import ScriptedAdvisor

            self._advisor = ScriptedAdvisor.for_world(self.world)
        return self._advisor

    @advisor.setter
    def advisor(self, advisor) -> None:
        """Another phase-1 driver (None: the scripted one), attached at once to a built world."""
        self._advisor = advisor
        self._attach(advisor)

    @property
    def corrector(self):
        """The advisor that may step in in phases 2 and 3 (None: none)."""
        return self._corrector

    @corrector.setter
    def corrector(self, corrector) -> None:
        self._corrector = corrector
        self._attach(corrector)

    def _attach(self, helper) -> None:
        if self._world is not None and hasattr(helper, "attach"):
            helper.attach(self._world)

    def _excursion_danger(self, action: int, periods: int) -> bool:
        """Whether holding ``action`` for ``periods`` control periods leaves the road or hits
        a robot (the scripted corrector's kinematic check; ``stop_before`` of excursions)."""
        world, made, check = getattr(self, "_excursion_check", (None, None, None))
        if world is not self.world or made != periods:
            from marl_attn.advisors.correctors import ScriptedCorrector

            check = ScriptedCorrector.for_world(self.world, horizon=periods)
            self._excursion_check = (self.world, periods, check)
        return check.danger(self.world.truth, action)

    # -- episode -----------------------------------------------------------------------
    def reset(self, seed: int | None = None, options: dict | None = None):
        if options and "phase" in options:
            self.phase = _check_phase(options["phase"])
            self.possible_agents = list(PHASE_AGENTS[self.phase])
        sensing = self.world.reset(seed)
        if seed is not None:
            self._noise_rng = np.random.default_rng([seed, 1])
        self._advice = None
        if self.excursions is not None:
            self.excursions.reset()
        for helper in (self.advisor, self.corrector):
            if hasattr(helper, "reset"):
                helper.reset()
        self.ends.reset()
        self.consultations.new_decision()
        self.agents = list(PHASE_AGENTS[self.phase])
        self._deciders = [a for a in self.agents if a != "acl"]
        self._lde_beliefs = None
        info = self._info(
            motor_step=False, motor_action=None, chosen_by=None, reward=None, cost=0.0
        )
        return self._observations(sensing), {a: info for a in self.agents}

    def step(self, actions: dict):
        if not self.agents:
            raise RuntimeError("step() after the episode ended: call reset() first")
        decisions = check_actions(self, actions)
        self._lde_beliefs = np.stack([decisions[a][0] for a in LDES]).astype(np.float32)
        if self.phase == 3:
            return self._step_acl(int(actions["acl"]), decisions)
        return self._step_motor(decisions)

    def _step_motor(self, decisions):
        w = self.world
        self._advice = None
        if self.phase == 1:
            motor = self._advice = fz.advise(self.advisor, w.truth, w.sensing)
            chosen_by = "advisor"
            held = None
            if self.excursions is not None:
                t = w.truth
                held = self.excursions.step(
                    self._advice, self._noise_rng, t.nearest_obstacle_gap,
                    t.nearest_obstacle_side, self._excursion_danger,
                )  # fmt: skip
            if held is not None:
                motor = held
                chosen_by = "excursion" if motor != self._advice else "advisor"
            elif self.advisor_noise > 0 and self._noise_rng.random() < self.advisor_noise:
                # A perturbation: the robot leaves the advisor's path and the advisor's
                # labels show how to come back (the learners see infos' advisor_action).
                motor = int(self._noise_rng.integers(fz.N_MOTOR))
                chosen_by = "noise" if motor != self._advice else "advisor"
        elif self.fusion == "max_expertness":
            motor, chosen_by = fz.max_expertness(decisions)
        elif self.fusion == "product":
            motor, chosen_by = fz.fuse_product(decisions)
        else:
            motor, chosen_by = fz.single_agent(decisions, self.fusion)
        return self._move(motor, chosen_by, acl=False)

    def _step_acl(self, a: int, decisions):
        c = self.consultations
        if a >= fz.N_LDES:
            return self._move(a - fz.N_LDES, "acl", acl=True)
        gist_free = c.forced and not self.scenario.perception.gist_charged
        cost = 0.0 if gist_free else self.task.perceptual_cost(a)
        c.consult(a, decisions[LDES[a]][0])
        w = self.world
        sensing = w.sensing
        if self.scenario.perception.latency > 0:
            sensing = w.hold(self.scenario.perception.latency)
        info = self._info(
            motor_step=False, motor_action=None, chosen_by=None, reward=None, cost=cost
        )
        rewards = {agent: 0.0 for agent in self.agents}
        rewards["acl"] = cost
        return self._finish(sensing, rewards, False, False, info)

    def _correct(self, motor: int, chosen_by: str) -> tuple[int, str, bool]:
        """Phases 2 and 3: the corrector may offer an action in place of ``motor``."""
        if self.phase == 1:
            return motor, chosen_by, False
        self._advice = None
        w = self.world
        if self.phase in self.advisor_labels:  # DAgger: a label of the state, not a drive
            self._advice = fz.advise(self.advisor, w.truth, w.sensing)
        if self.corrector is None:
            return motor, chosen_by, False
        p = self.correction_probability
        if p <= 0.0 or (p < 1.0 and self._noise_rng.random() >= p):
            return motor, chosen_by, False
        offer = self.corrector(w.truth, w.sensing, motor)
        if offer is None:
            return motor, chosen_by, False
        name = getattr(self.corrector, "name", type(self.corrector).__name__)
        if isinstance(offer, bool) or not isinstance(offer, int | np.integer):
            raise ValueError(f"corrector {name} offered {offer!r}, not a motor action 0..4")
        if not 0 <= int(offer) < fz.N_MOTOR:
            raise ValueError(f"corrector {name} offered {offer!r}, not a motor action 0..4")
        self._advice = int(offer)
        return int(offer), "advisor", True

    def _move(self, motor: int, chosen_by: str, acl: bool):
        motor, chosen_by, corrected = self._correct(motor, chosen_by)
        w = self.world
        sensing = w.step(motor)
        r = self.task.motor_reward(w.truth, sensing.regions)
        terminated, truncated, why = self.ends.update(w.truth)
        info = self._info(
            motor_step=True, motor_action=motor, chosen_by=chosen_by, reward=r, cost=0.0
        )
        info["end"] = why
        info["corrected"] = corrected
        if acl:
            self.consultations.new_decision()
        rewards = {agent: r.value for agent in self.agents}
        return self._finish(sensing, rewards, terminated, truncated, info)

    def _finish(self, sensing, rewards, terminated, truncated, info):
        obs = self._observations(sensing)
        agents = self.agents
        terms = {a: terminated for a in agents}
        truncs = {a: truncated for a in agents}
        infos = {a: info for a in agents}
        if terminated or truncated:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terms, truncs, infos

    # -- observations, infos, checks -----------------------------------------------------
    def _observations(self, sensing) -> dict:
        regions, ir = sensing.regions, sensing.ir
        obs = {}
        for agent in self.agents:
            if agent == "acl":
                c = self.consultations
                obs[agent] = {
                    "observation": c.beliefs.copy(),
                    "attended": c.attended.copy(),
                    "action_mask": c.mask(),
                }
            elif agent == "full_observer":
                obs[agent] = full_observation(
                    regions, ir, self.scenario.perception.full_observer_ir
                )
            else:
                obs[agent] = lde_observation(LDES.index(agent), regions, ir)
        return obs

    def _info(self, motor_step, motor_action, chosen_by, reward, cost) -> dict:
        w = self.world
        c = self.consultations
        info = {
            "phase": self.phase,
            "motor_step": motor_step,
            "motor_action": motor_action,
            "motor_action_name": None if motor_action is None else MOTOR_ACTIONS[motor_action],
            "chosen_by": chosen_by,
            "consultations": c.count if self.phase == 3 else 0,
            "consulted": [LDES[i] for i in np.flatnonzero(c.attended)],
            "motor_reward": None if reward is None else reward.value,
            "reward_reason": None if reward is None else reward.reason,
            "perceptual_cost": cost,
            "situation": self.task.situation(w.truth),
            "lde_beliefs": self._lde_beliefs,
            "advisor_action": self._advice if motor_step else None,
            "truth": _truth_dict(w.truth),
        }
        self.last_info = info
        return info

    # -- state, rendering, lifetime ------------------------------------------------------
    def state(self) -> np.ndarray:
        """The global state: all six regions' fractions and the IR readings (32,)."""
        s = self.world.sensing
        return full_observation(s.regions, s.ir, True)

    def render(self):
        if self.render_mode is None:
            return None
        from marl_attn.env.render import follow_in_gui, render_frame

        if self.render_mode == "human":
            follow_in_gui(self.world)
            return None
        return render_frame(self, self.world)

    def close(self):
        if self._world is not None:
            self._world.close()
            self._world = None


def _truth_dict(truth) -> dict:
    """The ground truth as a plain dict (``dataclasses.asdict`` deep-copies and is slow)."""
    return {name: getattr(truth, name) for name in _TRUTH_FIELDS}


def _check_phase(phase) -> int:
    if phase not in (1, 2, 3) or isinstance(phase, bool):
        raise ValueError(f"phase must be 1, 2 or 3, got {phase!r}")
    return int(phase)
