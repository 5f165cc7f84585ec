"""Recorded drives: record a phase-1 drive to a file, replay it as the phase-1 advisor.

``record_demo(env, path)`` runs a phase-1 env with whatever advisor it has (the scripted
driver, a person at the keyboard ...) and writes one ``.npz`` file: every live agent's
observations, the executed motor actions, the advisor's own choices, the rewards, the
robot's positions, the episode boundaries and a JSON ``meta`` entry (format, version, the
scenario's full ``model_dump`` and its hash, the seeds). ``DemoAdvisor(path)`` replays the
advisor's choices: with the same scenario and seeds the drive is the same, step for step.

File layout (``S`` steps over ``E`` episodes; episode ``e`` has steps
``step_starts[e] .. step_starts[e + 1]`` and observations ``obs_starts[e] .. obs_starts[e + 1]``,
one more than its steps: the reset's, then one after every step; ``meta`` also notes the
``advisor``'s name, the env's ``advisor_noise`` and each episode's end):

| entry | dtype, shape | |
|---|---|---|
| ``meta`` | str | JSON: format, version, scenario, scenario_hash, seeds, agents, ... |
| ``obs.<agent>`` | float32 (S + E, dim) | what the agent observed |
| ``actions`` | int8 (S,) | the executed motor actions (0 fast .. 4 slow) |
| ``advice`` | int8 (S,) | the advisor's choices (differ under ``phases.advisor_noise``) |
| ``rewards`` | float32 (S,) | the motor reward (every live agent's in phase 1) |
| ``xy`` | float64 (S, 2) | [m] the robot's position after each step |
| ``step_starts``, ``obs_starts`` | int64 (E + 1,) | episode boundaries |
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from marl_attn.advisors.excursions import Excursions
from marl_attn.npz_files import (
    REAL,
    WHOLE,
    check_arrays,
    check_format,
    check_meta,
    meta_of,
    read_npz,
    write_npz_atomic,
)
from marl_attn.scenario.base import differences as _differences
from marl_attn.scenario.base import scenario_hash
from marl_attn.scenario.recipe import Excursions as Settings

FORMAT = "marl_attn.demo"
VERSION = 1
_ARRAYS = ("actions", "advice", "rewards", "xy", "step_starts", "obs_starts")
_META_KEYS = ("format", "version", "scenario", "scenario_hash", "seeds", "agents")
_META_TYPES = {"scenario": (dict,), "scenario_hash": (str,), "seeds": (list,), "agents": (list,),
               "advisor_noise": (int, float, type(None)),
               "advisor_excursions": (dict, type(None)), "advisor": (str, type(None))}  # fmt: skip
_ARRAY_KINDS = {"actions": (WHOLE, 1), "advice": (WHOLE, 1), "rewards": (REAL, 1),
                "xy": (REAL, 2), "step_starts": (WHOLE, 1), "obs_starts": (WHOLE, 1)}  # fmt: skip


#: Scenario sections that do not move the robot in phases 2 and 3 (when an episode ends, how
#: agents learn, the curriculum); in phase 1 ``phases.advisor_noise`` and
#: ``advisor_excursions`` do (see ``ignore``).
NOT_DRIVING = ("episode", "learner", "phases")


class DemoError(ValueError):
    """A demo file that cannot be used (one line naming the file and what is wrong)."""


def recording_meta(fmt: str, version: int, scenario) -> dict:
    """The head of a recording's ``meta`` (demos, corrections): its format and version, and
    the scenario it was recorded on (in full, its hash and its name)."""
    return {
        "format": fmt,
        "version": version,
        "scenario": scenario.model_dump(mode="json"),
        "scenario_hash": scenario_hash(scenario),
        "scenario_name": scenario.name,
    }


# -- recording -------------------------------------------------------------------------------
def record_demo(env, path, episodes: int = 1, seed: int = 0, max_steps: int | None = None):
    """Drive ``env`` (a phase-1 :class:`marl_attn.env.road_env.RoadParallelEnv`) for ``episodes``
    episodes, episode ``k`` reset with seed ``seed + k`` and cut after ``max_steps`` steps
    (None: until it ends), and write the demo to ``path`` atomically. Returns the path."""
    if getattr(env, "phase", None) != 1:
        raise ValueError(
            f"record_demo needs a phase-1 env (the advisor drives), got phase "
            f"{getattr(env, 'phase', None)!r}; create it with phase=1"
        )
    if episodes < 1:
        raise ValueError(f"record_demo: episodes must be at least 1, got {episodes}")
    if max_steps is not None and max_steps < 1:
        raise ValueError(f"record_demo: max_steps must be at least 1 or None, got {max_steps}")
    rec = _Recorder(list(env.possible_agents))
    for k in range(episodes):
        _record_episode(env, rec, seed + k, max_steps)
    meta = {
        **recording_meta(FORMAT, VERSION, env.scenario),
        "seed": seed,
        "seeds": [seed + k for k in range(episodes)],
        "agents": rec.agents,
        "advisor": getattr(env.advisor, "name", type(env.advisor).__name__),
        "advisor_noise": env.advisor_noise,
        # the held wrong actions (marl_attn.advisors.excursions; None when the env's are off)
        "advisor_excursions": _excursions_meta(env.excursions),
        "ends": rec.ends,
    }
    return write_npz_atomic(path, rec.arrays(meta))


def _excursions_meta(ex) -> dict | None:
    if ex is None or not ex.active:
        return None
    out = {"probability": ex.probability, "min_steps": ex.min_steps, "max_steps": ex.max_steps}
    if ex.near_robot_probability is not None:
        out["near_robot_probability"] = ex.near_robot_probability
        out["near_robot_gap"] = ex.near_robot_gap
    return out


def _neutral_actions(env) -> dict:
    """Every live agent's action in phase 1 (ignored: the advisor drives)."""
    act = {"belief": np.full(5, 0.2, dtype=np.float32), "expertness": np.zeros(1, np.float32)}
    return {a: act for a in env.agents}


def _record_episode(env, rec: _Recorder, seed: int, max_steps: int | None) -> None:
    obs, _ = env.reset(seed=seed)
    rec.start(obs)
    actions = _neutral_actions(env)
    n, info = 0, {}
    while env.agents and (max_steps is None or n < max_steps):
        obs, rewards, _, _, infos = env.step(actions)
        info = infos[rec.agents[0]]
        advice = info.get("advisor_action", info["motor_action"])
        truth = info["truth"]
        rec.step(obs, info["motor_action"], advice, rewards[rec.agents[0]], truth["x"], truth["y"])
        n += 1
    rec.ends.append(info.get("end", "") if not env.agents else "max_steps")


class _Recorder:
    """Lists that grow as a drive is recorded."""

    def __init__(self, agents: list[str]):
        self.agents = agents
        self.obs: dict[str, list] = {a: [] for a in agents}
        self.actions: list[int] = []
        self.advice: list[int] = []
        self.rewards: list[float] = []
        self.xy: list[tuple[float, float]] = []
        self.step_starts: list[int] = []
        self.obs_starts: list[int] = []
        self.ends: list[str] = []

    def start(self, obs: dict) -> None:
        self.step_starts.append(len(self.actions))
        self.obs_starts.append(len(self.obs[self.agents[0]]))
        self._add_obs(obs)

    def step(self, obs, action, advice, reward, x, y) -> None:
        self.actions.append(int(action))
        self.advice.append(int(advice))
        self.rewards.append(float(reward))
        self.xy.append((float(x), float(y)))
        self._add_obs(obs)

    def _add_obs(self, obs: dict) -> None:
        for a in self.agents:
            self.obs[a].append(np.asarray(obs[a], dtype=np.float32))

    def arrays(self, meta: dict) -> dict[str, np.ndarray]:
        out = {
            "meta": np.array(json.dumps(meta)),
            "actions": np.array(self.actions, dtype=np.int8),
            "advice": np.array(self.advice, dtype=np.int8),
            "rewards": np.array(self.rewards, dtype=np.float32),
            "xy": np.array(self.xy, dtype=np.float64).reshape(-1, 2),
            "step_starts": np.array([*self.step_starts, len(self.actions)], dtype=np.int64),
            "obs_starts": np.array(
                [*self.obs_starts, len(self.obs[self.agents[0]])], dtype=np.int64
            ),
        }
        for a in self.agents:
            out[f"obs.{a}"] = np.stack(self.obs[a])
        return out


# -- reading ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Demo:
    """A demo file's contents (see the module docstring for the entries)."""

    path: Path
    meta: dict
    obs: dict[str, np.ndarray]
    actions: np.ndarray
    advice: np.ndarray
    rewards: np.ndarray
    xy: np.ndarray
    step_starts: np.ndarray
    obs_starts: np.ndarray

    @property
    def episodes(self) -> int:
        return len(self.step_starts) - 1

    @property
    def seeds(self) -> list[int]:
        """The seed each episode was reset with."""
        return list(self.meta["seeds"])

    def excursions(self):
        """The env's excursions while recording (:class:`marl_attn.advisors.excursions.Excursions`,
        None if off; a demo that does not note them: its scenario's)."""
        try:
            if "advisor_excursions" in self.meta:
                ex = self.meta["advisor_excursions"]
            else:
                ex = self.meta["scenario"].get("phases", {}).get("advisor_excursions")
            excursions = Excursions.from_settings(Settings(**(ex or {})))
        except (AttributeError, TypeError, ValueError) as err:
            first = " ".join(str(err).split())[:120]
            raise DemoError(f"{self.path}: damaged demo: its excursions ({first})") from None
        return excursions if excursions.active else None

    @property
    def advisor_noise(self) -> float:
        """The env's perturbation rate while recording (the scenario's if not noted)."""
        noise = self.meta.get("advisor_noise")
        try:
            if noise is None:
                noise = self.meta["scenario"].get("phases", {}).get("advisor_noise", 0.0)
            return float(noise)
        except (AttributeError, TypeError, ValueError):
            raise DemoError(f"{self.path}: damaged demo: its advisor_noise {noise!r}") from None

    def episode_steps(self, e: int) -> slice:
        """The steps of episode ``e``."""
        return slice(int(self.step_starts[e]), int(self.step_starts[e + 1]))


def load_demo(path) -> Demo:
    """Read and check a demo file; any problem is a :class:`DemoError` naming the file."""
    path = Path(path)
    entries = read_npz(path, "demo file", DemoError)
    meta = _meta(path, entries)
    return _demo(path, meta, entries)


def _meta(path: Path, entries: dict) -> dict:
    if "meta" not in entries:
        raise DemoError(f"{path}: not a demo file (no 'meta' entry); record one with record_demo")
    meta = meta_of(entries, path, "demo file", DemoError)
    check_format(meta, path, "demo file", FORMAT, VERSION, DemoError, "; record it again")
    missing = [k for k in _META_KEYS if k not in meta]
    if missing:
        raise DemoError(f"{path}: demo 'meta' lacks {', '.join(missing)}")
    check_meta(meta, _META_TYPES, path, "demo", DemoError)
    if not all(isinstance(a, str) for a in meta["agents"]) or not all(
        isinstance(s, int) and not isinstance(s, bool) for s in meta["seeds"]
    ):
        raise DemoError(f"{path}: damaged demo: meta 'agents' must be names, 'seeds' integers")
    return meta


def _demo(path: Path, meta: dict, entries: dict) -> Demo:
    agents = list(meta["agents"])
    need = [*_ARRAYS, *(f"obs.{a}" for a in agents)]
    missing = [k for k in need if k not in entries]
    if missing:
        raise DemoError(f"{path}: demo lacks the entries {', '.join(missing)}")
    check_arrays(entries, {**_ARRAY_KINDS, **{f"obs.{a}": (REAL, 2) for a in agents}}, path,
                 "demo", DemoError)  # fmt: skip
    if entries["xy"].shape[1:] != (2,):
        raise DemoError(f"{path}: damaged demo: 'xy' is not (x, y) rows (shape "
                        f"{entries['xy'].shape})")  # fmt: skip
    arr = {k: entries[k] for k in _ARRAYS}
    steps = len(arr["actions"])
    starts, obs_starts = arr["step_starts"], arr["obs_starts"]
    episodes = len(starts) - 1
    problems = []
    for k in ("advice", "rewards", "xy"):
        if len(arr[k]) != steps:
            problems.append(f"{k} has {len(arr[k])} steps, actions {steps}")
    if episodes < 1 or len(obs_starts) != episodes + 1 or len(meta["seeds"]) != episodes:
        problems.append("the episode boundaries and seeds disagree")
    elif starts[0] != 0 or starts[-1] != steps or np.any(np.diff(starts) < 0):
        problems.append("step_starts do not cover the steps")
    elif np.any(np.diff(obs_starts) != np.diff(starts) + 1):
        problems.append("obs_starts do not match the steps")
    for a in agents:
        if len(entries[f"obs.{a}"]) != steps + episodes:
            problems.append(f"obs.{a} has {len(entries[f'obs.{a}'])} rows, not {steps + episodes}")
    if steps and not np.isin(arr["advice"], np.arange(5)).all():
        problems.append("advice holds values outside 0..4")
    if problems:
        raise DemoError(f"{path}: damaged demo: {'; '.join(problems)}")
    obs = {a: entries[f"obs.{a}"] for a in agents}
    return Demo(path=path, meta=meta, obs=obs, **arr)


# -- replaying -------------------------------------------------------------------------------
class DemoAdvisor:
    """Replays a recorded drive as the phase-1 advisor.

    It returns the recorded advisor choices in order; ``reset()`` (the env calls it at every
    reset) starts the next recorded episode. ``attach(world)`` (the env calls it) checks that
    the world runs the scenario the demo was recorded on. Reset the env with the recorded
    seeds (``demo_advisor.seeds``) and the drive is the recorded one; with ``tolerance``
    [m] (None: no check) every step checks the robot is where the recording says it was.
    ``ignore``: top-level scenario sections left out of the scenario check (say
    ``("episode", "learner")``: when an episode ends and how agents learn do not move the
    robot; the training runner replays a demo so).
    """

    name = "demo"

    def __init__(self, path, tolerance: float | None = 1e-6, ignore: tuple[str, ...] = ()):
        self.demo = load_demo(path)
        self.path = self.demo.path
        self.tolerance = tolerance
        self.ignore = tuple(ignore)
        self.episode = -1
        self.step = 0
        self.attached = False

    @property
    def seeds(self) -> list[int]:
        """The seed each recorded episode was reset with."""
        return self.demo.seeds

    def attach(self, world) -> None:
        """Check that ``world`` runs the demo's scenario (a clear error if not)."""
        self.check_scenario(world.scenario)
        self.attached = True

    def check_scenario(self, scenario) -> None:
        """A :class:`DemoError` naming both scenarios and what differs, unless ``scenario``
        is the one the demo was recorded on (same hash of the full model dump; the sections
        in ``ignore`` may differ)."""
        check_recorded_scenario(self.path, self.demo.meta, scenario, self.ignore)

    def reset(self) -> None:
        """Start the next recorded episode."""
        self.episode += 1
        self.step = 0

    def seek(self, episode: int) -> None:
        """The next ``reset()`` starts recorded episode ``episode`` (0-based)."""
        if not 0 <= episode < self.demo.episodes:
            raise DemoError(
                f"{self.path}: the recording has {self.demo.episodes} episode(s), not an "
                f"episode {episode + 1}"
            )
        self.episode = episode - 1
        self.step = 0

    def __call__(self, truth, sensing=None) -> int:
        if self.episode < 0:
            self.reset()
        demo = self.demo
        if self.episode >= demo.episodes:
            raise DemoError(
                f"{self.path}: the recording has {demo.episodes} episode(s); episode "
                f"{self.episode + 1} was started"
            )
        steps = demo.episode_steps(self.episode)
        i = steps.start + self.step
        if i >= steps.stop:
            raise DemoError(
                f"{self.path}: episode {self.episode + 1} of the recording ends after "
                f"{steps.stop - steps.start} steps; step {self.step + 1} was asked for"
            )
        self._check_place(truth, i, steps.start)
        self.step += 1
        return int(demo.advice[i])

    def _check_place(self, truth, i: int, start: int) -> None:
        """The robot must be where the recording had it before step ``i``."""
        if self.tolerance is None or truth is None or i == start:
            return
        x, y = self.demo.xy[i - 1]
        off = float(np.hypot(truth.x - x, truth.y - y))
        if off > self.tolerance:
            raise DemoError(
                f"{self.path}: the replay left the recorded drive at step {self.step + 1} of "
                f"episode {self.episode + 1} ({off:.3g} m off); reset the env with the "
                f"recorded seed {self.seeds[self.episode]}"
            )


def check_recorded_scenario(path, meta: dict, scenario, ignore=(), error=DemoError) -> None:
    """An ``error`` naming both scenarios and what differs, unless ``scenario`` is the one a
    recording's ``meta`` was made on (same hash; the top-level sections in ``ignore`` may
    differ)."""
    if scenario_hash(scenario) == meta["scenario_hash"]:
        return
    recorded = meta["scenario"]
    current = json.loads(json.dumps(scenario.model_dump(mode="json")))
    if ignore:
        recorded = {k: v for k, v in recorded.items() if k not in ignore}
        current = {k: v for k, v in current.items() if k not in ignore}
        if recorded == current:
            return
    differ = _differences(recorded, current)
    raise error(
        f"{path}: recorded on scenario {recorded.get('name')!r} "
        f"(hash {meta['scenario_hash'][:12]}), but the env runs {scenario.name!r} "
        f"(hash {scenario_hash(scenario)[:12]}); they differ in {', '.join(differ)}"
    )
