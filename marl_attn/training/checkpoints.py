"""A run directory's own files: the checkpoint, ``state.json`` and ``metrics.jsonl``, written
atomically and read checked (:mod:`~marl_attn.training.run_files` re-evaluates or redraws a
finished run from them).

``RUN_DIR/checkpoint/`` holds every agent's file and ``state.json``. It is replaced so that
a kill at any instruction leaves a checkpoint to resume from: the new one is written whole
in ``checkpoint.tmp/``, then ``checkpoint/`` is renamed ``checkpoint.old/``, then
``checkpoint.tmp/`` is renamed ``checkpoint/``, then ``checkpoint.old/`` is removed.
:func:`recover_checkpoint` finishes what a kill interrupted: a complete ``checkpoint.tmp/``
without ``checkpoint/`` is the newest checkpoint, else ``checkpoint.old/`` is. Every file is
read checked: anything wrong is one :class:`~marl_attn.npz_files.RunFileError` line naming
the file and what is wrong with it.

``MARL_ATTN_FAULT=checkpoint:POINT[@N]`` (for tests only) kills the process (SIGKILL) the
N-th time (default: the first) a checkpoint reaches ``POINT``, one of :data:`FAULT_POINTS`.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
from pathlib import Path

from pydantic import ValidationError

from marl_attn.npz_files import RunFileError
from marl_attn.scenario import Scenario

STATE = "state.json"
METRICS = "metrics.jsonl"
CHECKPOINT = "checkpoint"
FORMAT = "marl_attn.run/1"
FAULT = "MARL_ATTN_FAULT"
#: Where a checkpoint can be killed for a test: the new directory made, half of its agent
#: files written, all written, after each rename, at the end.
FAULT_POINTS = ("started", "agents-half", "written", "after-first-rename",
                "after-second-rename", "done")  # fmt: skip
_reached: dict[str, int] = {}


def fault_point(point: str) -> None:
    """SIGKILL this process if ``MARL_ATTN_FAULT`` names ``point`` (and this is its N-th time)."""
    spec = os.environ.get(FAULT)
    if not spec:
        return
    name, _, nth = spec.partition("@")
    _reached[point] = _reached.get(point, 0) + 1
    if name == point and _reached[point] == int(nth or 1):
        os.kill(os.getpid(), signal.SIGKILL)


# -- checkpoints -------------------------------------------------------------------------
def _complete(ck: Path) -> bool:
    """``ck`` holds a whole checkpoint: its state.json (written last) reads as one."""
    try:
        state = json.loads((ck / STATE).read_text())
    except (OSError, ValueError):
        return False
    return isinstance(state, dict) and state.get("format") == FORMAT


def find_checkpoint(run_dir) -> Path | None:
    """The checkpoint a resume would read (``checkpoint/``, else a complete
    ``checkpoint.tmp/``, else ``checkpoint.old/``), or None; changes nothing."""
    run_dir = Path(run_dir)
    final = run_dir / CHECKPOINT
    if final.is_dir():
        return final
    for ck in (run_dir / f"{CHECKPOINT}.tmp", run_dir / f"{CHECKPOINT}.old"):
        if ck.is_dir() and _complete(ck):
            return ck
    return None


def recover_checkpoint(run_dir) -> Path | None:
    """Finish a checkpoint a kill interrupted (call it holding the run's lock): the newest
    whole checkpoint becomes ``checkpoint/`` and the leftovers go. None: there is none."""
    run_dir = Path(run_dir)
    final = run_dir / CHECKPOINT
    ck = find_checkpoint(run_dir)
    if ck is not None and ck != final:
        ck.rename(final)
    for left in (run_dir / f"{CHECKPOINT}.tmp", run_dir / f"{CHECKPOINT}.old"):
        if left.exists():
            shutil.rmtree(left)
    return final if ck is not None else None


def write_checkpoint(run_dir, agents: dict, state: dict) -> Path:
    """Every agent's file (``agents[id].save(path)``) and ``state`` into ``checkpoint/``,
    replaced so that a kill at any instruction leaves a whole checkpoint (module docstring)."""
    run_dir = Path(run_dir)
    final, tmp = run_dir / CHECKPOINT, run_dir / f"{CHECKPOINT}.tmp"
    old = run_dir / f"{CHECKPOINT}.old"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    fault_point("started")
    for i, (agent, policy) in enumerate(agents.items()):
        policy.save(tmp / f"{agent}.npz")
        if i == len(agents) // 2:
            fault_point("agents-half")
    _write_text(tmp / STATE, json.dumps(state, indent=2))
    fault_point("written")
    if old.exists():
        shutil.rmtree(old)
    if final.exists():
        final.rename(old)
    fault_point("after-first-rename")
    tmp.rename(final)
    fault_point("after-second-rename")
    if old.exists():
        shutil.rmtree(old)
    fault_point("done")
    return final


def _write_text(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


# -- state.json --------------------------------------------------------------------------
def _damaged(path: Path, what: str) -> RunFileError:
    return RunFileError(f"{path}: {what}; the checkpoint is damaged (train the run again, or "
                        "put back the file)")  # fmt: skip


def read_state(path) -> dict:
    """A checkpoint's ``state.json``, checked: its format, a phase of 1 to 3, counts that are
    whole numbers of at least 0, the flags booleans."""
    path = Path(path)
    try:
        state = json.loads(path.read_text())
    except FileNotFoundError:
        raise RunFileError(f"{path}: missing; the checkpoint is incomplete") from None
    except UnicodeDecodeError:
        raise _damaged(path, "not a text file") from None
    except ValueError as err:
        raise _damaged(path, f"not JSON ({err.msg} at line {err.lineno})") from None
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        found = state.get("format") if isinstance(state, dict) else type(state).__name__
        raise _damaged(path, f"not a marl_attn run state (format {found!r}, not {FORMAT!r})")
    checks = {
        "phase": lambda v: _int(v) and 1 <= v <= 3,
        "episode": lambda v: _int(v) and v >= 0,
        "metrics_lines": lambda v: _int(v) and v >= 0,
        "seed": _int,
        "done": lambda v: isinstance(v, bool),
        "quick": lambda v: isinstance(v, bool),
    }
    for key, ok in checks.items():
        if key not in state:
            raise _damaged(path, f"no {key!r}")
        if not ok(state[key]):
            want = {"phase": "1, 2 or 3", "done": "true or false", "quick": "true or false",
                    "seed": "a whole number"}.get(key, "a whole number of at least 0")  # fmt: skip
            raise _damaged(path, f"{key} is {state[key]!r}, not {want}")
    for key in ("phase2_last", "phase2_prev"):
        v = state.get(key)
        if v is not None and not (isinstance(v, int | float) and not isinstance(v, bool)):
            raise _damaged(path, f"{key} is {v!r}, not a number or null")
    return state


def _int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


# -- metrics.jsonl -----------------------------------------------------------------------
def _episode_line(path: Path, number: int, raw: bytes) -> dict:
    try:
        line = json.loads(raw)
    except (UnicodeDecodeError, ValueError) as err:
        reason = getattr(err, "msg", "not UTF-8")
        raise RunFileError(f"{path}:{number}: not an episode's JSON line ({reason}); the file is "
                           "damaged") from None  # fmt: skip
    if not (isinstance(line, dict) and _int(line.get("phase")) and _int(line.get("episode"))):
        raise RunFileError(f"{path}:{number}: not an episode's line (no phase and episode); the "
                           "file is damaged")  # fmt: skip
    return line


def read_metrics(run_dir) -> list[dict]:
    """The episodes of a run, in order (a damaged line is a :class:`RunFileError`)."""
    path = Path(run_dir) / METRICS
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise RunFileError(f"{path}: missing; {Path(run_dir)} is not a marl_attn run") from None
    return [_episode_line(path, i + 1, raw) for i, raw in enumerate(data.splitlines())
            if raw.strip()]  # fmt: skip


def cut_metrics(run_dir, state: dict) -> None:
    """Keep the first ``state["metrics_lines"]`` lines of ``metrics.jsonl`` (those of the
    checkpoint's episodes; later ones are played again), after checking that they are all
    there, whole, and end where the checkpoint does."""
    path = Path(run_dir) / METRICS
    n = state["metrics_lines"]
    try:
        lines = path.read_bytes().splitlines(keepends=True)
    except FileNotFoundError:
        raise RunFileError(f"{path}: missing, but the checkpoint counts {n} episodes") from None
    whole = next((i for i, raw in enumerate(lines[:n]) if not raw.endswith(b"\n")), len(lines))
    if min(whole, len(lines)) < n:
        raise RunFileError(
            f"{path}: holds {min(whole, len(lines))} whole lines but the checkpoint counts {n} "
            "episodes; episodes were lost (train the run again)"
        )
    last = None
    for i, raw in enumerate(lines[:n]):
        line = _episode_line(path, i + 1, raw)
        now = (line["phase"], line["episode"])
        follows = now == (last[0], last[1] + 1) or (now[1] == 0 and now[0] > last[0]) if last \
            else now[1] == 0  # fmt: skip
        if not follows:
            raise RunFileError(f"{path}:{i + 1}: episode {now} after {last}: the lines are out "
                               "of order; the file is damaged")  # fmt: skip
        last = now
    phase, k = state["phase"], state["episode"]
    if (k > 0 and last != (phase, k - 1)) or (k == 0 and last is not None and last[0] >= phase):
        raise RunFileError(
            f"{path}:{n}: the episode there is {last}, but the checkpoint stands after "
            f"{k} episode(s) of phase {phase}; the file is not this checkpoint's"
        )
    if len(lines) > n:
        tmp = path.with_name(METRICS + ".tmp")
        tmp.write_bytes(b"".join(lines[:n]))
        os.replace(tmp, path)


# -- after training ----------------------------------------------------------------------


def run_scenario(run_dir):
    """The scenario a run was trained on (its ``scenario.json``)."""
    run_dir = Path(run_dir)
    path = run_dir / "scenario.json"
    if not path.exists():
        raise FileNotFoundError(f"{run_dir} is not a marl_attn run (no scenario.json)")
    try:
        return Scenario.model_validate_json(path.read_bytes())
    except ValidationError as err:
        first = err.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "(top level)"
        raise RunFileError(
            f"{path}: not the scenario of a run ({where}: {first['msg']}); the file is damaged"
        ) from None


def checkpoint_state(run_dir, missing: str, error=RunFileError) -> tuple[Path, dict]:
    """The run's newest checkpoint (recovered after a kill) and its checked ``state.json``;
    ``error(missing)`` when there is none. Callers hold the run's lock."""
    ck = recover_checkpoint(run_dir)
    if ck is None:
        raise error(missing)
    return ck, read_state(ck / STATE)
