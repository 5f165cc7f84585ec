"""The three-phase curriculum over any policies, with checkpoints, resumption and metrics.

Phase 1: the advisor drives and the LDEs and the full observer learn its demonstrated
actions; phase 2: the fusion rule drives (max expertness by default) until the motor reward
per step settles or an episode limit; phase 3: the ACL drives and the LDEs keep learning.
Every episode appends one JSON line to ``RUN_DIR/metrics.jsonl``. When a run starts, every
``phases.checkpoint_every`` episodes and at each phase boundary, ``RUN_DIR/checkpoint/``
gets every agent's file and the runner's state, replaced so that a kill at any instruction
leaves a whole checkpoint (:mod:`marl_attn.training.run_files`). Each episode is seeded from
the run's seed, its phase and its index, and every learner keeps its random stream in its
file, so a run stopped and resumed (``resume=True``) writes the same metrics as one never
stopped. A resume checks what it resumes: the same seed and schedule, the same scenario
(by content hash: a scenario file or ``--set`` that differs is refused, naming the fields),
each agent's own file, and ``metrics.jsonl`` holding the checkpoint's episodes whole; a
run whose metrics exist but whose checkpoint cannot be read is refused, never restarted.
While it runs, the runner holds the run directory's lock
(:mod:`marl_attn.training.run_lock`): a second writer is refused.

A recorded drive can replace the scripted advisor of phase 1 (``demo=``, a file of
:func:`marl_attn.advisors.demos.record_demo`): phase 1 then replays its episodes, with their
seeds and lengths. A corrector of one's own (``corrector=``, say a person at the keyboard)
replaces the scheduled scripted one in phases 2 and 3, asked at every motor step.
"""

from __future__ import annotations

import json
import os
import zlib
from pathlib import Path

from marl_attn.env.task import LDES
from marl_attn.npz_files import RunFileError
from marl_attn.scenario.base import differences, scenario_hash
from marl_attn.training.checkpoints import (
    FORMAT,
    METRICS,
    STATE,
    cut_metrics,
    read_metrics,
    read_state,
    recover_checkpoint,
    run_scenario,
    write_checkpoint,
)
from marl_attn.training.episodes import EpisodeStats, run_episode
from marl_attn.training.run_lock import RunLock

__all__ = ["FORMAT", "METRICS", "STATE", "Runner", "Schedule", "episode_seed", "read_metrics"]


def episode_seed(seed: int, phase: int, episode: int) -> int:
    """A seed for an episode, the same on every machine (crc32, not Python's hash)."""
    return zlib.crc32(f"{seed}:{phase}:{episode}".encode()) & 0x7FFFFFFF


class Schedule:
    """Episodes per phase, from the scenario's ``phases`` section (``quick`` for --quick)."""

    def __init__(self, phases, quick: bool):
        q = phases.quick
        self.phase1 = q.phase1_episodes if quick else phases.phase1_episodes
        self.phase2_min = (
            min(q.phase2_episodes, phases.phase2_min_episodes)
            if quick
            else (phases.phase2_min_episodes)
        )
        self.phase2_max = q.phase2_episodes if quick else phases.phase2_max_episodes
        self.phase3 = q.phase3_episodes if quick else phases.phase3_episodes
        n = phases.phase3_calibration_episodes
        self.calibration = min(n, 1) if quick else n  # after phase3, in phase 3
        self.evaluation = q.evaluation_episodes if quick else phases.evaluation_episodes
        self.tolerance = phases.phase2_tolerance
        self.checkpoint_every = phases.checkpoint_every


class Runner:
    """Trains ``agents`` (all nine ids; missing ones get the Bayesian defaults) on a scenario."""

    def __init__(self, scenario, run_dir, seed: int = 0, agents: dict | None = None,
                 quick: bool = False, progress=None, demo=None, corrector=None,
                 render_mode: str | None = None):  # fmt: skip
        """``demo``: a demo file phase 1 replays (None: the scripted advisor drives);
        ``corrector``: the corrector of phases 2 and 3 (None: the scenario's schedule);
        ``render_mode``: the env's (``"human"``: the PyBullet GUI)."""
        from marl_attn.agents.factory import default_agents
        from marl_attn.env.road_env import RoadParallelEnv

        self.quick = quick
        overrides = {}
        if quick:
            overrides["episode.max_motor_steps"] = scenario.phases.quick.max_motor_steps
        self.env = RoadParallelEnv(
            scenario, phase=1, render_mode=render_mode, fusion=scenario.phases.phase2_fusion,
            seed=seed, overrides=overrides,
        )  # fmt: skip
        self.scenario = self.env.scenario
        self.run_dir = Path(run_dir)
        self.seed = seed
        given = dict(agents or {})
        missing = [a for a in (*LDES, "full_observer", "acl") if a not in given]
        self.agents = {**default_agents(self.scenario, seed=seed, agents=missing), **given}
        self.schedule = Schedule(self.scenario.phases, quick)
        self.progress = progress  # callable(phase, episode, total, stats) or None
        self.state = {"format": FORMAT, "phase": 1, "episode": 0, "metrics_lines": 0,
                      "phase2_last": None, "done": False, "seed": seed, "quick": quick}  # fmt: skip
        self.corrector = corrector
        self.demo = None
        if demo is not None:
            from marl_attn.advisors.demos import NOT_DRIVING, DemoAdvisor

            # The demo's episodes replay with their own lengths and perturbation rate.
            self.demo = DemoAdvisor(demo, ignore=NOT_DRIVING)
            self.demo.check_scenario(self.scenario)
            self.schedule.phase1 = self.demo.demo.episodes
            self.state["demo"] = _demo_id(self.demo)

    # -- the curriculum ------------------------------------------------------------------
    def run(self, resume: bool = False, episodes: int | None = None,
            pause_at: int | None = None) -> dict:  # fmt: skip
        """Train to the end (``resume``: from the checkpoint in the run directory); or stop,
        with a checkpoint, after ``episodes`` episodes or when phase ``pause_at`` begins.
        Returns the runner's state."""
        with RunLock(self.run_dir):
            self._open(resume)
            played = 0
            while not self.state["done"]:
                if pause_at is not None and self.state["phase"] >= pause_at:
                    break
                if episodes is not None and played >= episodes:
                    break
                played += self._next_episode()
            if not self.state["done"]:
                self.checkpoint()
        return self.state

    def _open(self, resume: bool) -> None:
        self.run_dir.mkdir(parents=True, exist_ok=True)
        metrics = self.run_dir / METRICS
        ck = recover_checkpoint(self.run_dir) if resume else None
        if ck is not None:
            self._restore(ck)
        elif metrics.exists() and not resume:
            raise FileExistsError(
                f"{self.run_dir} already holds a run; use --resume to continue it or --out "
                f"to choose another directory"
            )
        elif metrics.exists() and metrics.stat().st_size > 0:
            raise RunFileError(
                f"{self.run_dir}: metrics.jsonl holds episodes but there is no checkpoint to "
                "resume from (checkpoint/ is missing); train again in another --out"
            )
        else:
            metrics.write_text("")
            (self.run_dir / "scenario.json").write_text(self.scenario.model_dump_json(indent=2))
            self.checkpoint()  # from the first episode on, a kill leaves a checkpoint

    def _next_episode(self) -> int:
        """Play the next episode (1), or end the phase (0)."""
        st, sch = self.state, self.schedule
        phase, k = st["phase"], st["episode"]
        limit = {1: sch.phase1, 2: sch.phase2_max, 3: sch.phase3 + sch.calibration}[phase]
        if k >= limit or (phase == 2 and self._phase2_converged()):
            self._end_phase()
            return 0
        self._schedule_corrections(phase, k, limit)
        if phase == 1 and self.demo is not None:
            stats = self._replay_demo(k)
        else:
            calibrating = self._calibrating(phase, k)
            if calibrating and hasattr(self.agents["acl"], "calibrate"):
                self.agents["acl"].calibrate()
            after = calibrating or phase in self.scenario.phases.learn_after_episode
            stats = run_episode(self.env, self._live(phase), episode_seed(self.seed, phase, k),
                                learn=self._learners(phase, k), phase=phase,
                                after=after)  # fmt: skip
        self._record(stats, k)
        st["episode"] = k + 1
        if phase == 2:
            st["phase2_prev"], st["phase2_last"] = (
                st.get("phase2_last"),
                stats.per_step()["motor_reward_per_step"],
            )
        if self.progress:
            self.progress(phase, k + 1, limit, stats)
        if (k + 1) % sch.checkpoint_every == 0:
            self.checkpoint()
        return 1

    def _replay_demo(self, k: int) -> EpisodeStats:
        """Phase-1 episode ``k``: the demo's episode ``k`` drives, with its seed, its length
        and the perturbations it was recorded with (noise and excursions)."""
        demo, env = self.demo, self.env
        demo.seek(k)
        saved = env.advisor_noise, env.excursions
        env.advisor, env.advisor_noise = demo, demo.demo.advisor_noise
        env.excursions = demo.demo.excursions()
        steps = demo.demo.episode_steps(k)
        try:
            return run_episode(env, self._live(1), demo.seeds[k], learn=True, phase=1,
                               max_motor_steps=steps.stop - steps.start)  # fmt: skip
        finally:
            env.advisor = None
            env.advisor_noise, env.excursions = saved

    def _schedule_corrections(self, phase: int, episode: int, limit: int) -> None:
        """The given corrector in phases 2 and 3, asked every motor step; else the scripted
        corrector in the phases that ask for it, less and less often."""
        if self.corrector is not None:
            self.env.corrector = self.corrector if phase > 1 else None
            self.env.correction_probability = 1.0
            return
        cfg = self.scenario.phases.corrections
        on = (phase == 2 and cfg.phase2) or (phase == 3 and cfg.phase3)
        if not on:
            self.env.corrector = None
            return
        from marl_attn.advisors.correctors import ScriptedCorrector

        if not isinstance(self.env.corrector, ScriptedCorrector):
            self.env.corrector = ScriptedCorrector.for_world(
                self.env.world, min_gap=cfg.min_gap, max_overhang=cfg.max_overhang
            )
        self.env.correction_probability = cfg.start_probability * (1 - episode / max(1, limit))

    def _phase2_converged(self) -> bool:
        st = self.state
        if st["episode"] < max(2, self.schedule.phase2_min):
            return False
        prev, last = st.get("phase2_prev"), st.get("phase2_last")
        return prev is not None and abs(last - prev) < self.schedule.tolerance

    def _end_phase(self) -> None:
        st = self.state
        if st["phase"] == 3:
            relearn = getattr(self.agents["acl"], "relearn", None)
            if relearn is not None:  # learner.acl.relearn_passes: from the calibration's steps
                relearn()
            st["done"] = True
        else:
            st["phase"] += 1
            st["episode"] = 0
        self.checkpoint()

    def _calibrating(self, phase: int, episode: int) -> bool:
        """A calibration episode (``phases.phase3_calibration_episodes``, after phase 3's)."""
        return phase == 3 and episode >= self.schedule.phase3

    def _learners(self, phase: int, episode: int):
        """Who learns in this episode: everyone (True), or only the ACL once phase 3 is
        past ``phases.phase3_lde_episodes`` or calibrating."""
        n = self.scenario.phases.phase3_lde_episodes
        if phase == 3 and ((n is not None and episode >= n) or self._calibrating(phase, episode)):
            return {"acl"}
        return True

    def _live(self, phase: int) -> dict:
        ids = (*LDES, "full_observer") if phase < 3 else (*LDES, "acl")
        return {a: self.agents[a] for a in ids}

    def _record(self, stats: EpisodeStats, episode: int) -> None:
        line = {"episode": episode, **stats.to_json()}
        if self._calibrating(stats.phase, episode):
            line["calibration"] = True
        with open(self.run_dir / METRICS, "a") as f:
            f.write(json.dumps(line) + "\n")
            f.flush()
            os.fsync(f.fileno())
        self.state["metrics_lines"] += 1

    # -- checkpoints ---------------------------------------------------------------------
    def checkpoint(self) -> Path:
        """Every agent and the runner's state into ``checkpoint/``, kill-safe
        (:func:`marl_attn.training.checkpoints.write_checkpoint`)."""
        return write_checkpoint(self.run_dir, self.agents, self.state)

    def _restore(self, ck: Path | None = None) -> None:
        """The run's state and every agent from checkpoint ``ck`` (default
        ``RUN_DIR/checkpoint``), after checking they are this run's; ``metrics.jsonl`` is cut
        to the checkpoint's episodes."""
        ck = self.run_dir / "checkpoint" if ck is None else ck
        state = read_state(ck / STATE)
        if state["seed"] != self.seed or state["quick"] != self.quick:
            raise ValueError(
                f"{ck} was made with seed {state['seed']} quick={state['quick']}; resume "
                f"with the same flags (got seed {self.seed} quick={self.quick})"
            )
        self._check_scenario()
        was, now = state.get("demo") or {}, self.state.get("demo") or {}
        if state["phase"] == 1 and was.get("sha256") != now.get("sha256"):
            was = was.get("path", "no demo")
            raise ValueError(f"{ck}: phase 1 of this run replays {was}; resume with the same demo")
        loaded = {}
        for agent, policy in self.agents.items():
            path = ck / f"{agent}.npz"
            if not path.is_file():
                raise RunFileError(f"{path}: missing; the checkpoint is incomplete")
            loaded[agent] = policy.load(path)
        cut_metrics(self.run_dir, state)  # last: a refused resume leaves the file as it was
        for agent, policy in loaded.items():
            if policy is not None and policy is not self.agents[agent]:
                self.agents[agent] = policy
        self.state = state

    def _check_scenario(self) -> None:
        """A :class:`RunFileError` unless this runner's scenario is the run's (same content
        hash as ``scenario.json``): a resume trains on the scenario the run began on."""
        theirs = run_scenario(self.run_dir)
        if scenario_hash(theirs) == scenario_hash(self.scenario):
            return
        differ = differences(theirs.model_dump(mode="json"), self.scenario.model_dump(mode="json"))
        raise RunFileError(
            f"{self.run_dir} was trained on another scenario ({theirs.name!r}; differs in "
            f"{', '.join(differ)}); resume with its own: marl-attn train "
            f"{self.run_dir / 'scenario.json'} --out {self.run_dir} --resume, without --set"
        )


def _demo_id(demo) -> dict:
    """The demo a run's phase 1 replays: its path and the SHA-256 of the file."""
    import hashlib

    return {"path": str(demo.path), "sha256": hashlib.sha256(demo.path.read_bytes()).hexdigest()}
