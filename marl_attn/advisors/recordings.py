"""Recorded corrections: record what a corrector offered, replay it as a corrector.

:class:`CorrectionRecorder` wraps any corrector (a person at the keyboard, the scripted one)
and notes every action it offers; ``save(path, seeds)`` writes them to one ``.npz`` file.
:class:`ReplayCorrector` offers them again at the same steps of the same episodes: with the
same scenario, seeds and policies the drive is the recorded one, step for step. It also
replays a demo file (:mod:`marl_attn.advisors.demos`) as corrections: the demo's executed action at
every step, so a phase-2 or phase-3 env drives the recorded drive while its agents learn.

File layout (``C`` corrections over ``E`` recorded episodes; an episode is what runs between
two env resets; ``step`` is the world step of the episode at which the offer was made,
``truth.steps``, which is the motor step in phases 1 and 2 and in phase 3 without
``perception.latency``):

| entry | dtype, shape | |
|---|---|---|
| ``meta`` | str | JSON: format ``marl_attn.corrections``, version, scenario, ... |
| ``episode`` | int32 (C,) | the recorded episode (0 .. E - 1) |
| ``step`` | int32 (C,) | the world step of that episode when the action was offered |
| ``proposed`` | int8 (C,) | the motor action it replaced (0 fast .. 4 slow) |
| ``action`` | int8 (C,) | the motor action offered |
| ``xy`` | float64 (C, 2) | [m] the robot's position then |

``meta`` holds the ``format``, ``version``, the ``scenario`` (its full ``model_dump``),
``scenario_hash``, ``scenario_name``, the ``corrector``'s name, the number of ``episodes``,
and ``seeds`` and ``phases``: each episode's reset seed and phase (null where the recording
did not know them).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from marl_attn.advisors.demos import (
    NOT_DRIVING,
    DemoError,
    check_recorded_scenario,
    load_demo,
    recording_meta,
)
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

FORMAT = "marl_attn.corrections"
VERSION = 1
_ARRAYS = {"episode": np.int32, "step": np.int32, "proposed": np.int8, "action": np.int8}
_META_TYPES = {"scenario": (dict,), "scenario_hash": (str,), "episodes": (int,), "seeds": (list,),
               "phases": (list,), "corrector": (str, type(None))}  # fmt: skip


class CorrectionsError(ValueError):
    """A corrections file that cannot be used (one line naming the file and what is wrong)."""


class CorrectionRecorder:
    """A corrector that asks ``corrector`` and notes every action it offers.

    It passes ``attach(world)`` and ``reset()`` on; every ``reset()`` starts a new recorded
    episode. ``save(path, seeds, phases)`` writes the first ``len(seeds)`` episodes (those
    that ran to their end, say) atomically.
    """

    def __init__(self, corrector):
        self.corrector = corrector
        self.name = getattr(corrector, "name", type(corrector).__name__)
        self.scenario = None
        self.episode = -1
        self.rows: list[tuple[int, int, int, int, float, float]] = []

    def attach(self, world) -> None:
        self.scenario = world.scenario
        if hasattr(self.corrector, "attach"):
            self.corrector.attach(world)

    def reset(self) -> None:
        self.episode += 1
        if hasattr(self.corrector, "reset"):
            self.corrector.reset()

    def __call__(self, truth, sensing, proposed):
        offer = self.corrector(truth, sensing, proposed)
        if offer is not None:
            episode = max(self.episode, 0)
            self.rows.append((episode, int(truth.steps), int(proposed), int(offer),
                              float(truth.x), float(truth.y)))  # fmt: skip
        return offer

    def corrections(self, episodes: int | None = None) -> int:
        """How many actions were offered (in the first ``episodes`` episodes)."""
        return sum(1 for r in self.rows if episodes is None or r[0] < episodes)

    def save(self, path, seeds: list, phases: list | None = None) -> Path:
        """Write the corrections of the first ``len(seeds)`` episodes to ``path``."""
        if self.scenario is None:
            raise CorrectionsError(f"{path}: the recorder was never attached to a world")
        n = len(seeds)
        rows = [r for r in self.rows if r[0] < n]
        meta = {
            **recording_meta(FORMAT, VERSION, self.scenario),
            "corrector": self.name,
            "episodes": n,
            "seeds": [None if s is None else int(s) for s in seeds],
            "phases": list(phases) if phases is not None else [None] * n,
        }
        arrays = {"meta": np.array(json.dumps(meta))}
        for i, (key, dtype) in enumerate(_ARRAYS.items()):
            arrays[key] = np.array([r[i] for r in rows], dtype=dtype)
        arrays["xy"] = np.array([r[4:] for r in rows], dtype=np.float64).reshape(-1, 2)
        return write_npz_atomic(path, arrays)


def load_corrections(path) -> tuple[dict, dict[str, np.ndarray]]:
    """(meta, arrays) of a corrections file; any problem is a :class:`CorrectionsError`."""
    path = Path(path)
    entries = read_npz(path, "corrections file", CorrectionsError)
    meta = meta_of(entries, path, "corrections file", CorrectionsError)
    check_format(meta, path, "corrections file", FORMAT, VERSION, CorrectionsError)
    missing = [k for k in (*_ARRAYS, "xy") if k not in entries]
    missing += [f"meta.{k}" for k in ("scenario", "scenario_hash", "episodes") if k not in meta]
    if missing:
        raise CorrectionsError(f"{path}: corrections file lacks {', '.join(missing)}")
    check_meta(meta, _META_TYPES, path, "corrections file", CorrectionsError)
    if meta["episodes"] < 0 or len(meta.get("seeds", [])) not in (0, meta["episodes"]):
        raise CorrectionsError(f"{path}: damaged corrections file: meta 'episodes' and 'seeds' "
                               "disagree")  # fmt: skip
    kinds = {**{k: (WHOLE, 1) for k in _ARRAYS}, "xy": (REAL, 2)}
    check_arrays(entries, kinds, path, "corrections file", CorrectionsError)
    arrays = {k: entries[k] for k in (*_ARRAYS, "xy")}
    if arrays["xy"].shape[1:] != (2,):
        raise CorrectionsError(f"{path}: damaged corrections file: 'xy' is not (x, y) rows")
    n = len(arrays["step"])
    if any(len(v) != n for v in arrays.values()):
        raise CorrectionsError(f"{path}: damaged corrections file: entries of unequal length")
    bad = np.any(~np.isin(arrays["action"], np.arange(5))) if n else False
    if bad or (n and not (0 <= arrays["episode"].min() <= arrays["episode"].max()
                          < meta["episodes"])):  # fmt: skip
        raise CorrectionsError(
            f"{path}: damaged corrections file: actions or episodes out of range"
        )
    return meta, arrays


class ReplayCorrector:
    """Offers recorded corrections again: a corrections file's, or a demo's every action.

    ``reset()`` (the env calls it) starts the next recorded episode; reset the env with the
    recorded seeds (``seeds``). At each motor step it offers the action recorded at that
    world step of the episode, if any (a demo: the executed action of every step). With
    ``tolerance`` [m] (None: no check) it checks the robot is where the recording had it.
    ``attach(world)`` checks the world runs the recorded scenario, but for the sections in
    ``ignore`` (by default those that do not move the robot in phases 2 and 3:
    ``episode``, ``learner``, ``phases``).
    """

    name = "replay-corrector"

    def __init__(self, path, tolerance: float | None = 1e-6, ignore=NOT_DRIVING):
        self.path = Path(path)
        self.tolerance = tolerance
        self.ignore = tuple(ignore)
        self.episode = -1
        try:
            self.meta, arrays = load_corrections(self.path)
        except CorrectionsError as err:
            if "format is not" not in str(err):
                raise
            try:
                demo = load_demo(self.path)
            except DemoError:
                raise err from None
            self.meta, arrays = demo.meta, _demo_as_corrections(demo)
        self.episodes = int(self.meta.get("episodes", len(self.meta.get("seeds", []))))
        self.table = {
            (int(e), int(s)): (int(a), (float(x), float(y)))
            for e, s, a, (x, y) in zip(
                arrays["episode"], arrays["step"], arrays["action"], arrays["xy"], strict=True
            )  # fmt: skip
        }

    @property
    def seeds(self) -> list:
        """The seed each recorded episode was reset with (None where not recorded)."""
        return list(self.meta.get("seeds", [None] * self.episodes))

    def attach(self, world) -> None:
        check_recorded_scenario(self.path, self.meta, world.scenario, self.ignore,
                                error=CorrectionsError)  # fmt: skip

    def reset(self) -> None:
        self.episode += 1

    def __call__(self, truth, sensing=None, proposed=None):
        if self.episode < 0:
            self.reset()
        if self.episode >= self.episodes:
            raise CorrectionsError(
                f"{self.path}: the recording has {self.episodes} episode(s); episode "
                f"{self.episode + 1} was started"
            )
        found = self.table.get((self.episode, int(truth.steps)))
        if found is None:
            return None
        action, (x, y) = found
        off = float(np.hypot(truth.x - x, truth.y - y)) if np.isfinite(x) else 0.0
        if self.tolerance is not None and off > self.tolerance:
            seed = self.seeds[self.episode] if self.episode < len(self.seeds) else None
            raise CorrectionsError(
                f"{self.path}: the replay left the recorded drive at step {truth.steps + 1} "
                f"of episode {self.episode + 1} ({off:.3g} m off); reset the env with the "
                f"recorded seed {seed} and drive the same policies"
            )
        return action


def _demo_as_corrections(demo) -> dict[str, np.ndarray]:
    """A demo's executed actions as corrections at every step (positions: before the step,
    unknown, NaN, at each episode's first step)."""
    episode, step, xy = [], [], []
    for e in range(demo.episodes):
        steps = demo.episode_steps(e)
        n = steps.stop - steps.start
        episode += [e] * n
        step += list(range(n))
        before = np.vstack([np.full((1, 2), np.nan), demo.xy[steps][:-1]]) if n else demo.xy[:0]
        xy.append(before)
    return {
        "episode": np.array(episode, dtype=np.int32),
        "step": np.array(step, dtype=np.int32),
        "proposed": np.full(len(step), -1, dtype=np.int8),
        "action": demo.actions.astype(np.int8),
        "xy": np.vstack(xy) if xy else np.zeros((0, 2)),
    }
