"""# marl_attn road: concurrent learning of task and attention control

An E-puck drives on a two-lane road among other E-pucks (PyBullet). Seven Local Decision
Experts (LDEs) each see one part of its senses, a full observer sees all of them, and an
Attention Control Learner (ACL) consults LDEs one at a time, at a cost, before it picks a
motor action (Mirian, Firouzi, Nili Ahmadabadi, Araabi: "Concurrent Learning of Task and
Attention Control in the Decision Space").

## Import
```python
import marl_attn
from marl_attn import env as road
par = marl_attn.parallel_env(scenario="paper", phase=1)   # ParallelEnv (or road.parallel_env)
aec = road.env(scenario="paper", phase=3)                 # AEC, order enforced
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
| LDEs, `full_observer` | `Dict(belief=Box(0, 1, (5,), float32), expertness=Box(0, 1, (1,), float32))`: a belief over the motor actions fast, left, right, medium, slow (normalised by the env) and the agent's expertness in this state |
| `acl` | `Discrete(12)`: 0-6 consult `lde_mn` .. `lde_ir`, 7-11 the motor actions fast, left, right, medium, slow |

Every Box is finite. Expertness is in [0, 1]: the Bayesian agents' E(x) = sum_j h_j(x)
n_j / (n_j + n0) exp(rbar_j / r_scale) lies in [0, 1) by construction and is passed as it
is; a plugged agent with another scale maps it into [0, 1] monotonically (e.g. `1 - exp(-e)`
for e >= 0), since the max rule only compares. `marl_attn.wrappers.FlatView` shows every
agent with plain Box or Discrete spaces (for SuperSuit, SB3 and libraries that take no Dict).

## Invalid actions
`invalid_action="remap"` (the default) keeps a trainer that ignores the mask or the bounds
running; `invalid_action="raise"` makes each case below a ValueError naming the agent.

| action | `"remap"` |
|---|---|
| a belief value outside [0, 1], expertness outside [0, 1] | clipped into the Box (the belief then normalised) |
| a masked ACL action at a decision's start (the gist is due) | the gist's consultation (the only allowed action) |
| a masked ACL action later (an LDE consulted twice) | the motor action 7-11 preferred by the product of the beliefs consulted in this decision |

A masked ACL action is remapped, not penalised and ignored: an ignored step would leave the
world where it was, so a policy that keeps choosing it would never reach a motor step. The
step's reward is the executed action's; infos' `acl_action` is it, `invalid_actions` /
`invalid_agents` count and name the fixed agents (metrics add `invalid_actions` per episode).
Never fixed, an error in both modes: a malformed action (a missing key, a wrong shape, NaN
or infinity, a string or a bool where a number is due: a string is never read as a
number), an ACL action that is not an integer in 0..11 (`7.0` is 7; `inf`, `2.5`, `12`
are errors).

## Phases
1. The advisor drives (a scripted expert on ground truth by default; any callable
   `advisor(truth, sensing) -> 0..4`, given the world by `advisor.attach(world)` if it has
   that method, and `advisor.reset()` at every reset; `env.advisor = ...` swaps it, None
   for the scripted one). Every step is a motor step. With
   `phases.advisor_noise` = p, a random motor action runs instead with probability p
   (`chosen_by: noise`); with `phases.advisor_excursions`, a wrong action is sometimes held
   for several steps (`chosen_by: excursion`, `marl_attn.advisors.excursions`; with
   `stop_before` it ends before the robot would leave the road); infos' `advisor_action`
   always holds the advisor's choice.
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
Every agent's info is one dict a step, shared by all live agents, with the same keys and one
type per key in every step of every phase (never None; `marl_attn.env.infos.INFO_TYPES`):

| key | type | value |
|---|---|---|
| `phase` | int | 1, 2 or 3 |
| `motor_step` | bool | the world moved this step |
| `motor_action` | int | the executed motor action 0..4; -1 on a reset or a consultation |
| `motor_action_name` | str | its name; "" when none |
| `chosen_by` | str | `advisor`, `noise`, `excursion`, the winning agent, `product`, or `acl`; "" when none |
| `acl_action` | int | phase 3: the ACL's executed action 0..11 (after a remap); -1 otherwise |
| `consultations` | int | in the current decision; at a motor step, the decision just ended |
| `consulted` | list[str] | the LDEs consulted in it, in LDE order |
| `motor_reward` | float | the motor reward; 0.0 when `motor_step` is False |
| `reward_reason` | str | `collision`, `off_road`, `bad_view`, `speed`, `none`; "" when no motor step |
| `perceptual_cost` | float | this step's consultation cost (0.0 else) |
| `situation` | str | one of `marl_attn.env.SITUATIONS` |
| `lde_beliefs` | ndarray (7, 5) float32 | every LDE's normalised belief this step, consulted or not (zeros after a reset); for analysis and training signals such as the ACL's hindsight targets or the LDEs' joint training: a policy that reads it to decide cheats |
| `advisor_action` | int | the advisor's motor action (phase 1, labels, corrections) 0..4; -1 when none (`marl_attn.env.infos.advisor_label` reads it as an int or None) |
| `end` | str | why the episode ended this step (`collision`, `off_road`, `laps`, `max_motor_steps`); "" |
| `corrected` | bool | a corrector's action ran |
| `invalid_actions` | int | actions fixed by the invalid-action policy this step |
| `invalid_agents` | list[str] | whose |
| `truth` | dict | the ground truth (`marl_attn.world.records.GroundTruth`'s fields) |

## State
`state()` is the global state, `state_space` its `Box(0, 1, float32)`: all six regions'
fractions and the IR readings (32) in phases 1 and 2; in phase 3 also the ACL's decision, its
(7, 5) consulted beliefs row by row and its 7 attended flags (74).

## Seeding, reset and close
`reset(seed=s)`: s is None (the random streams go on) or a non-negative int, as in
Gymnasium; anything else is a ValueError. A reset in the middle of an episode is a full
reset. After `close()`, `step()` and `state()` raise until the next `reset()`, which opens
a new world.

## Arguments
`parallel_env(scenario="paper", phase=1, render_mode=None, advisor=None,
fusion="max_expertness", seed=None, overrides=None, corrector=None, invalid_action="remap",
**dotted)`: `scenario` is a bundled name, a YAML path or a `Scenario`; `overrides` a dict of
dotted scenario fields (`{"camera.renderer": "pybullet"}`), also given as keywords with `__`
for the dots (`camera__renderer="pybullet"`); `invalid_action` `"remap"` or `"raise"` (see
Invalid actions).

## Version History
- v0: initial release; finite expertness Box [0, 1], the invalid-action policy, `state_space`, typed infos.
"""

from __future__ import annotations

import numpy as np
from gymnasium.utils import EzPickle
from pettingzoo import ParallelEnv

import marl_attn.env.fusion as fz
from marl_attn.advisors.excursions import Excursions
from marl_attn.env.actions import check_actions, check_invalid_action, check_phase, check_seed
from marl_attn.env.infos import NO_ACTION, TruthCache
from marl_attn.env.motor import correct, drive
from marl_attn.env.spaces import (
    AGENTS,
    action_space,
    observe,
    sensing_vector,
    space_of,
    state_space,
)
from marl_attn.env.spaces import observation_space as _observation_space
from marl_attn.env.task import LDES, EpisodeEnd, Task
from marl_attn.scenario import Scenario, load_scenario
from marl_attn.world.epuck import MOTOR_ACTIONS

PHASE_AGENTS = {
    1: (*LDES, "full_observer"),
    2: (*LDES, "full_observer"),
    3: (*LDES, "acl"),
}
FUSION_RULES = ("max_expertness", "product")
_NO_BELIEFS = np.zeros((fz.N_LDES, fz.N_MOTOR), dtype=np.float32)
_NO_BELIEFS.flags.writeable = False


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
        invalid_action: str = "remap",
        **dotted,
    ):
        EzPickle.__init__(
            self, scenario, phase, render_mode, advisor, fusion, seed, overrides, corrector,
            invalid_action, **dotted,
        )  # fmt: skip
        ov = dict(overrides or {})
        ov.update({k.replace("__", "."): v for k, v in dotted.items()})
        self.scenario = load_scenario(scenario, **ov)
        self.phase = check_phase(phase)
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
        #: ``"remap"`` or ``"raise"``: what an action outside its space or mask gets
        self.invalid_action = check_invalid_action(invalid_action)
        self.possible_agents = list(PHASE_AGENTS[self.phase])
        self.agents: list[str] = []
        self.task = Task(self.scenario)
        self.ends = EpisodeEnd(self.scenario.episode)
        gist = self.scenario.perception.gist_ldes
        self.consultations = fz.Consultations([LDES.index(g) for g in gist])
        fo_ir = self.scenario.perception.full_observer_ir
        self._fo_ir = fo_ir
        self._obs_spaces = {a: _observation_space(a, fo_ir) for a in AGENTS}
        self._act_spaces = {a: action_space(a) for a in AGENTS}
        self._state_spaces = {p: state_space(p) for p in PHASE_AGENTS}
        self._advisor = advisor
        self._corrector = corrector
        self.correction_probability = 1.0  # the chance that the corrector is asked, a step
        self._seed = self.scenario.seed if seed is None else check_seed(seed)
        self._world = None
        self._closed = False
        self._renderer = None
        self._lde_beliefs = _NO_BELIEFS
        self._advice = NO_ACTION
        self._truth = TruthCache(self.task)
        self._sensing: tuple = (None, None)
        self.advisor_noise = self.scenario.phases.advisor_noise
        #: phase 1's held wrong actions (None: none; evaluation sets None)
        self.excursions = Excursions.from_settings(self.scenario.phases.advisor_excursions)
        #: phases (2, 3) in which the advisor labels every motor step without driving
        self.advisor_labels = frozenset(self.scenario.phases.advisor_labels)
        self._noise_rng = np.random.default_rng(self._seed)
        self.last_info: dict = {}

    # -- spaces ------------------------------------------------------------------------
    def observation_space(self, agent: str):
        return space_of(self._obs_spaces, agent)

    def action_space(self, agent: str):
        return space_of(self._act_spaces, agent)

    @property
    def state_space(self):
        """The space of :meth:`state` in the current phase (the same object every call)."""
        return self._state_spaces[self.phase]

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

    # -- episode -----------------------------------------------------------------------
    def reset(self, seed: int | None = None, options: dict | None = None):
        """Start an episode (a full reset, also in the middle of one): ``seed`` None or a
        non-negative int; ``options={"phase": p}`` switches the phase."""
        seed = check_seed(seed)
        phase = self.phase
        if options is not None and not isinstance(options, dict):
            raise ValueError(f"options must be a dict or None, got {type(options).__name__}")
        if options and "phase" in options:
            phase = check_phase(options["phase"])
        self.phase = phase
        self.possible_agents = list(PHASE_AGENTS[phase])
        self._closed = False
        sensing = self.world.reset(seed)
        if seed is not None:
            self._noise_rng = np.random.default_rng([seed, 1])
        self._advice = NO_ACTION
        if self.excursions is not None:
            self.excursions.reset()
        for helper in (self.advisor, self.corrector):
            if hasattr(helper, "reset"):
                helper.reset()
        self.ends.reset()
        self.consultations.new_decision()
        self.agents = list(PHASE_AGENTS[phase])
        self._live = frozenset(self.agents)
        self._deciders = [a for a in self.agents if a != "acl"]
        self._lde_beliefs = _NO_BELIEFS
        info = self._info(False, NO_ACTION, "", None, 0.0, NO_ACTION, [])
        return self._observe(sensing), dict.fromkeys(self.agents, info)

    def step(self, actions: dict):
        if self._closed:
            raise RuntimeError("step() after close(): call reset() first (it opens a new world)")
        if not self.agents:
            raise RuntimeError(
                "step() before reset() or after the episode ended: call reset() first"
            )
        checked = check_actions(self, actions)
        self._lde_beliefs = checked.beliefs[: fz.N_LDES].astype(np.float32)
        if self.phase == 3:
            return self._step_acl(checked)
        return self._step_motor(checked)

    def _step_motor(self, checked):
        w = self.world
        self._advice = NO_ACTION
        if self.phase == 1:
            motor, chosen_by = drive(self, w)
        elif self.fusion == "max_expertness":
            motor, chosen_by = fz.max_expertness(checked.decisions)
        elif self.fusion == "product":
            motor, chosen_by = fz.fuse_product(checked.decisions)
        else:
            motor, chosen_by = fz.single_agent(checked.decisions, self.fusion)
        return self._move(motor, chosen_by, checked)

    def _step_acl(self, checked):
        a = checked.acl
        c = self.consultations
        if a >= fz.N_LDES:
            return self._move(a - fz.N_LDES, "acl", checked)
        gist_free = c.forced and not self.scenario.perception.gist_charged
        cost = 0.0 if gist_free else self.task.perceptual_cost(a)
        c.consult(a, checked.beliefs[a])
        w = self.world
        sensing = w.sensing
        if self.scenario.perception.latency > 0:
            sensing = w.hold(self.scenario.perception.latency)
        info = self._info(False, NO_ACTION, "", None, cost, a, checked.fixed)
        rewards = dict.fromkeys(self.agents, 0.0)
        rewards["acl"] = cost
        return self._finish(sensing, rewards, False, False, info)

    def _move(self, motor: int, chosen_by: str, checked):
        motor, chosen_by, corrected = correct(self, motor, chosen_by)
        w = self.world
        sensing = w.step(motor)
        r = self.task.motor_reward(w.truth, sensing.regions)
        terminated, truncated, why = self.ends.update(w.truth)
        info = self._info(True, motor, chosen_by, r, 0.0, checked.acl, checked.fixed)
        info["end"] = why
        info["corrected"] = corrected
        if self.phase == 3:
            self.consultations.new_decision()
        rewards = dict.fromkeys(self.agents, r.value)
        return self._finish(sensing, rewards, terminated, truncated, info)

    def _finish(self, sensing, rewards, terminated, truncated, info):
        obs = self._observe(sensing)
        agents = self.agents
        terms = dict.fromkeys(agents, terminated)
        truncs = dict.fromkeys(agents, truncated)
        infos = dict.fromkeys(agents, info)
        if terminated or truncated:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terms, truncs, infos

    # -- observations, infos -------------------------------------------------------------
    def _observe(self, sensing) -> dict:
        """Every live agent's observation; the sensing is converted once per world step."""
        if self._sensing[0] is not sensing:  # the world makes a new record every period
            self._sensing = (sensing, sensing_vector(sensing))
        return observe(self.agents, self._sensing[1].copy(), self.consultations, self._fo_ir)

    def _info(self, motor_step, motor_action, chosen_by, reward, cost, acl, fixed) -> dict:
        c = self.consultations
        truth, situation = self._truth(self.world.truth)
        info = {
            "phase": self.phase,
            "motor_step": motor_step,
            "motor_action": motor_action,
            "motor_action_name": MOTOR_ACTIONS[motor_action] if motor_action >= 0 else "",
            "chosen_by": chosen_by,
            "acl_action": acl,
            "consultations": c.count if self.phase == 3 else 0,
            "consulted": list(c.consulted),
            "motor_reward": 0.0 if reward is None else float(reward.value),
            "reward_reason": "" if reward is None else reward.reason,
            "perceptual_cost": float(cost),
            "situation": situation,
            "lde_beliefs": self._lde_beliefs,
            "advisor_action": self._advice if motor_step else NO_ACTION,
            "end": "",
            "corrected": False,
            "invalid_actions": len(fixed),
            "invalid_agents": list(fixed),
            "truth": truth,
        }
        self.last_info = info
        return info

    # -- state, rendering, lifetime ------------------------------------------------------
    def state(self) -> np.ndarray:
        """The global state (see State in the module docstring): (32,) or, in phase 3, (74,)."""
        if self._closed:
            raise RuntimeError("state() after close(): call reset() first")
        s = self.world.sensing
        parts = [s.regions.reshape(-1), s.ir]
        if self.phase == 3:
            c = self.consultations
            parts += [c.beliefs.reshape(-1), c.attended]
        return np.concatenate(parts).astype(np.float32)

    def render(self):
        if self.render_mode is None:
            return None
        if self._closed:
            raise RuntimeError("render() after close(): call reset() first")
        from marl_attn.env.render import follow_in_gui, render_frame

        if self.render_mode == "human":
            follow_in_gui(self.world)
            return None
        return render_frame(self, self.world)

    def close(self):
        """Disconnect the world; ``step()`` raises until the next ``reset()``."""
        if self._world is not None:
            self._world.close()
            self._world = None
        self._closed = True
        self.agents = []
