"""Teleoperation: a person drives phase 1 at the keyboard, or joins a run's phase 2 or 3 as
the corrector (``marl-attn teleop``).

- :func:`record`: the PyBullet GUI opens, the person drives with the paper's keys
  (:class:`marl_attn.advisors.KeyboardAdvisor`: up arrow fast, left and right arrows, ``m``
  medium, ``s`` slow; the last key holds), and the drive is recorded with
  :func:`marl_attn.advisors.demos.record_demo` (written atomically at the end: an interrupted drive
  leaves no file). Train phase 1 from it with ``marl-attn train --demo FILE``.
- :func:`join`: continues a stopped run (``marl-attn train ... --pause-at 2``, or any run
  whose checkpoint is in phase 2 or 3) from its checkpoint in the GUI, the person as the
  corrector (:class:`marl_attn.advisors.correctors.KeyboardCorrector`: hold a key to step in, let go
  to let the learners drive). Metrics go on in the run's ``metrics.jsonl`` (interventions
  counted per episode), a checkpoint follows every episode, and the corrections offered in
  the episodes that ended are written to a corrections file
  (:mod:`marl_attn.advisors.recordings`) after each. A run that another live process is
  writing is refused (:mod:`marl_attn.training.run_lock`).

Closing the PyBullet window ends the process at once (PyBullet exits on the X error, there is
no Python exception to catch): a recording is lost, a joined run keeps its episodes that
ended. Ctrl-C in the terminal is the clean stop.

Both pace the simulation at ``speed`` times real time (one control period of wall time per
motor step; None: as fast as it runs), so that a person can react.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path


class TeleopError(ValueError):
    """Something a person at the keyboard can fix (one line)."""


def check_display(environ=None, platform: str | None = None) -> None:
    """A :class:`TeleopError` unless the PyBullet GUI can open a window here (Linux: an X
    display in ``DISPLAY``, and for a local one, its server's socket)."""
    environ = os.environ if environ is None else environ
    platform = sys.platform if platform is None else platform
    if not platform.startswith("linux"):
        return
    display = environ.get("DISPLAY", "")
    if not display:
        raise TeleopError(
            "no display for the PyBullet GUI: DISPLAY is not set (run it on a desktop, "
            "with ssh -X, or under xvfb-run)"
        )
    host, _, number = display.rpartition(":")
    number = number.split(".")[0]
    if host in ("", "unix") and number.isdigit():
        if not Path(f"/tmp/.X11-unix/X{number}").exists():
            raise TeleopError(
                f"no X server at DISPLAY={display} (no /tmp/.X11-unix/X{number}); start one "
                "or fix DISPLAY"
            )


class Paced:
    """An advisor or corrector that runs at ``speed`` times real time: each call returns no
    sooner than one control period (of the world it is attached to) / ``speed`` after the
    previous one. ``name``, ``attach`` and ``reset`` are those of the one it wraps."""

    def __init__(self, inner, speed: float = 1.0, clock=time.monotonic, sleep=time.sleep):
        if speed is None or not speed > 0:
            raise TeleopError(f"speed must be above 0, got {speed}")
        self.inner, self.speed = inner, float(speed)
        self.name = getattr(inner, "name", type(inner).__name__)
        self.period = 0.0
        self._clock, self._sleep = clock, sleep
        self._last = None

    def attach(self, world) -> None:
        self.period = world.dt / self.speed
        if hasattr(self.inner, "attach"):
            self.inner.attach(world)

    def reset(self) -> None:
        self._last = None
        if hasattr(self.inner, "reset"):
            self.inner.reset()

    def __call__(self, *args):
        now = self._clock()
        if self._last is not None and now < self._last + self.period:
            self._sleep(self._last + self.period - now)
            now = self._clock()
        self._last = now
        return self.inner(*args)


def _paced(driver, speed):
    """``driver`` at ``speed`` times real time (None: unpaced)."""
    return driver if speed is None else Paced(driver, speed)


def _gui_closed() -> TeleopError:
    return TeleopError("the PyBullet window was closed or lost")


def record(scenario="paper", path="demo.npz", episodes: int = 1, seed: int = 0,
           max_steps: int | None = None, speed: float | None = 1.0, noise: float = 0.0,
           advisor=None, gui: bool = True, on_ready=None) -> dict:  # fmt: skip
    """A person drives phase 1 (``advisor``: the keyboard by default) and the drive is
    recorded to ``path``: ``episodes`` episodes, episode k reset with seed ``seed + k``, cut
    after ``max_steps`` steps (None: the scenario ends it). ``noise``: the probability that
    a random action runs instead of the person's (0: none; the scenario's
    ``phases.advisor_noise`` and ``advisor_excursions`` are for the scripted advisor, and
    are off here). ``on_ready()`` is called once all is checked, before the window opens.
    Returns a summary."""
    if not 0.0 <= noise <= 1.0:
        raise TeleopError(f"noise must lie in [0, 1], got {noise}")
    if gui:
        check_display()  # before pybullet is imported: its banner would precede the error
    from marl_attn.advisors.demos import load_demo, record_demo
    from marl_attn.advisors.keyboard import KeyboardAdvisor
    from marl_attn.env.road_env import RoadParallelEnv
    from marl_attn.world.bullet import pybullet as p

    driver = _paced(advisor or KeyboardAdvisor(), speed)
    env = RoadParallelEnv(scenario, phase=1, render_mode="human" if gui else None, advisor=driver)
    env.advisor_noise, env.excursions = noise, None  # a person makes their own mistakes
    if on_ready is not None:
        on_ready()
    try:
        out = record_demo(env, path, episodes=episodes, seed=seed, max_steps=max_steps)
    except p.error:
        raise _gui_closed() from None
    finally:
        env.close()
    demo = load_demo(out)
    return {"path": str(out), "episodes": demo.episodes, "steps": len(demo.actions),
            "advisor": demo.meta["advisor"], "ends": demo.meta["ends"]}  # fmt: skip


def join(run_dir, episodes: int | None = None, corrector=None, record=None,
         speed: float | None = 1.0, gui: bool = True, on_ready=None) -> dict:  # fmt: skip
    """Continue the run in ``run_dir`` from its checkpoint (phase 2 or 3) with ``corrector``
    (None: :class:`~marl_attn.advisors.correctors.KeyboardCorrector` in the GUI) asked at every
    motor step, for ``episodes`` episodes (None: to the end of training; the report is not written:
    ``marl-attn train --resume`` finishes the run). The corrections go to ``record`` (default
    ``RUN_DIR/corrections-phaseP-episodeK.npz``, where the session began). ``on_ready()`` is
    called once all is checked, before the window opens. Returns a summary.
    """
    from marl_attn.training.checkpoints import checkpoint_state
    from marl_attn.training.run_lock import RunLock

    run_dir = Path(run_dir)
    if episodes is not None and episodes < 1:
        raise TeleopError(f"episodes must be at least 1, got {episodes}")
    if not (run_dir / "scenario.json").is_file():  # (the lock would make the directory)
        raise TeleopError(f"{run_dir}: no checkpoint to join (not a marl-attn train run?)")
    # Held from before the window opens to the last corrections file: one writer a run.
    with RunLock(run_dir):
        _, state = checkpoint_state(
            run_dir, f"{run_dir}: no checkpoint to join (not a marl-attn train run?)", TeleopError
        )
        if state["done"]:
            raise TeleopError(f"{run_dir}: the run has finished training; there is nothing to "
                              "join")  # fmt: skip
        if state["phase"] == 1:
            raise TeleopError(
                f"{run_dir} is in phase 1, where the advisor drives; join a run in phase 2 or 3 "
                "(marl-attn train ... --pause-at 2 stops one there)"
            )
        if gui:
            check_display()
        return _join(run_dir, state, episodes, corrector, record, speed, gui, on_ready)


def _join(run_dir: Path, state: dict, episodes, corrector, record, speed, gui,
          on_ready) -> dict:  # fmt: skip
    """:func:`join` once the run is checked and locked."""
    from marl_attn.advisors.correctors import KeyboardCorrector
    from marl_attn.advisors.recordings import CorrectionRecorder
    from marl_attn.training.checkpoints import run_scenario
    from marl_attn.training.runner import Runner, episode_seed, read_metrics
    from marl_attn.world.bullet import pybullet as p

    name = f"corrections-phase{state['phase']}-episode{state['episode']}.npz"
    record = Path(record) if record else run_dir / name
    recorder = CorrectionRecorder(_paced(corrector or KeyboardCorrector(), speed))
    played: list[tuple[int, int]] = []

    def save() -> None:
        recorder.save(record, seeds=[episode_seed(state["seed"], ph, k) for ph, k in played],
                      phases=[ph for ph, _ in played])  # fmt: skip

    def progress(phase, episode, total, stats):
        # After every episode, beside its checkpoint: PyBullet ends the process at once when
        # its window is closed.
        played.append((phase, episode - 1))
        save()

    runner = Runner(run_scenario(run_dir), run_dir, seed=state["seed"], quick=state["quick"],
                    progress=progress, corrector=recorder,
                    render_mode="human" if gui else None)  # fmt: skip
    runner.schedule.checkpoint_every = 1  # a person's episodes are kept as they end
    lines = state["metrics_lines"]
    if on_ready is not None:
        on_ready()
    try:
        runner.run(resume=True, episodes=episodes)
    except p.error:
        raise _gui_closed() from None
    finally:
        runner.env.close()
    new = read_metrics(run_dir)[lines:]
    return {
        "run_dir": str(run_dir),
        "episodes": len(new),
        "played": played,
        "interventions": sum(m["interventions"] for m in new),
        "motor_steps": sum(m["motor_steps"] for m in new),
        "corrections": str(record) if played else None,
        "state": runner.state,
    }
