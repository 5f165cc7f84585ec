"""Progress of a training run: rich bars on a terminal, plain lines anywhere else.

A terminal gets one live bar a phase (episodes done, the motor reward per step so far, the
consultations per motor step in phase 3, the time spent). When the output is a file or a pipe
(a log, ``| tee``), a bar cannot redraw in place, so each phase prints a line after its
first episode, after every tenth of its episodes and after its last, nothing cut short::

    phase 1 (advisor drives): 6/60 episodes, motor reward/step -0.228, 0:00:14
"""

from __future__ import annotations

import sys
import time
from contextlib import nullcontext

STEPS = 10  # lines a phase prints when the output is not a terminal


def phase_progress(names: dict[int, str], stream=None):
    """``(context, update)``: enter the context around training and pass ``update`` to the
    runner (``update(phase, episode, total, stats)``); ``names`` maps phases to titles."""
    stream = stream or sys.stdout
    if _is_terminal(stream):
        return _bars(names)
    return nullcontext(), _Lines(names, stream).update


def _is_terminal(stream) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False


def _info(phase: int, stats) -> str:
    ps = stats.per_step()
    info = f"motor reward/step {ps['motor_reward_per_step']:.3f}"
    if phase == 3:
        info += f", consultations/step {ps['consultations_per_motor_step']:.2f}"
    return info


class _Lines:
    def __init__(self, names: dict[int, str], stream):
        self.names, self.stream = names, stream
        self.started: dict[int, float] = {}
        self.printed: dict[int, int] = {}
        self.mark = time.perf_counter()  # a phase's clock starts when the one before it ended

    def update(self, phase: int, episode: int, total: int, stats) -> None:
        now = time.perf_counter()
        t0 = self.started.setdefault(phase, self.mark)
        self.mark = now
        step = max(1, -(-total // STEPS))  # a line every tenth of the phase, rounded up
        last = self.printed.get(phase)
        if last is not None and episode != total and episode - last < step:
            return
        self.printed[phase] = episode
        elapsed = int(now - t0)
        clock = f"{elapsed // 3600}:{elapsed // 60 % 60:02d}:{elapsed % 60:02d}"
        print(f"{self.names[phase]}: {episode}/{total} episodes, {_info(phase, stats)}, {clock}",
              file=self.stream, flush=True)  # fmt: skip


def _bars(names: dict[int, str]):
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    prog = Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total} episodes"),
        TextColumn("{task.fields[info]}"),
        TimeElapsedColumn(),
    )
    tasks: dict[int, int] = {}

    def update(phase, episode, total, stats):
        if phase not in tasks:
            tasks[phase] = prog.add_task(names[phase], total=total, info="")
        prog.update(tasks[phase], completed=episode, total=total, info=_info(phase, stats))

    return prog, update
