"""Sweeps: one training per (scenario, parameter combination, seed) as a Ray task, one report.

``marl-attn sweep paper winding --seeds 4 --param learner.acl.penalty=20,40`` plans 16 runs
and runs each as a Ray task calling :func:`marl_attn.training.main_job.train` (``progress=False``,
the parameters as scenario overrides parsed as YAML scalars) on a local Ray cluster
(``ray.init(num_cpus=K)``) or on an existing one (``--address``). Each run writes its own
run directory ``OUT/NAME`` (``NAME`` from the scenario, the parameter values and the seed,
e.g. ``paper-learner.acl.penalty=20-seed0``) with the files of ``marl-attn train``.

- A task that raises is retried (Ray's ``max_retries`` with ``retry_exceptions``), resuming
  from the run's checkpoint; if it still fails, its error goes into the index and the other
  runs go on. Each attempt appends a line to ``OUT/NAME/sweep_attempts.jsonl`` and holds a
  lock on it while it trains, so that two processes never train the same run directory.
- A sweep started again with the same arguments skips the finished runs (``DONE`` present)
  and resumes the others from their checkpoints (``resume=True``).
- ``OUT/sweep.json`` (the index, rewritten atomically as runs finish) holds every run's status,
  error, headline numbers and learning curve, and per scenario and parameter values the
  median and interquartile range over seeds of the headline numbers and of the curve;
  ``OUT/sweep.md`` is their table and ``OUT/sweep_fig4.png`` is Fig. 4 with a band across
  seeds.

On a cluster of several machines, ``OUT`` must be a directory every node sees at the same path
(a shared filesystem), and marl_attn must be installed on every node.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import logging
import os
import re
import socket
import time
from dataclasses import dataclass
from pathlib import Path

from marl_attn.analysis.over_seeds import policy_numbers
from marl_attn.analysis.sweep_report import (
    HEADLINE,
    counts,
    write_index,
    write_sweep_report,
)

FORMAT = "marl_attn.sweep/1"
ATTEMPTS = "sweep_attempts.jsonl"
INSTALL_HINT = "pip install 'marl-attn[sweep]'"

_UNSAFE = re.compile(r"[^A-Za-z0-9._+=-]+")


class RayMissing(ValueError):
    """Ray is not installed (it is the ``ray`` extra)."""


class RunError(RuntimeError):
    """A run's exception as ``Type: message`` (one that survives pickling between Ray's
    processes; a :class:`~marl_attn.scenario.ScenarioError` does not keep its lines)."""


def require_ray():
    """The ``ray`` module, or :class:`RayMissing` saying how to install it."""
    try:
        import ray
    except ImportError:
        raise RayMissing(f"Ray is not installed; install it with {INSTALL_HINT}") from None
    return ray


# -- the plan ------------------------------------------------------------------------------
@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep.

    ``scenario`` is what :func:`~marl_attn.training.main_job.train` loads (a bundled name or an
    absolute path), ``label`` its name in run names and the report, ``params`` the overrides as
    ``(dotted key, value as written, value)``."""

    scenario: str
    label: str
    params: tuple[tuple[str, str, object], ...]
    seed: int

    @property
    def name(self) -> str:
        return run_name(self.label, [(k, text) for k, text, _ in self.params], self.seed)

    @property
    def overrides(self) -> dict:
        return {k: v for k, _, v in self.params}


def run_name(label: str, params, seed: int) -> str:
    """The run directory's name: ``paper-seed0``, ``paper-learner.acl.penalty=20-seed0``."""
    parts = [label, *(f"{k}={text}" for k, text in params), f"seed{seed}"]
    return "-".join(_UNSAFE.sub("_", p) for p in parts)


def parse_param(text: str) -> tuple[str, list[tuple[str, object]]]:
    """``"learner.acl.penalty=20,40"`` -> ``("learner.acl.penalty", [("20", 20), ("40", 40)])``:
    each value as written (for run names) and parsed as a YAML scalar (for the override),
    within the bounds of a scenario file."""
    from marl_attn.scenario import ScenarioError
    from marl_attn.scenario.yaml_lines import parse_value

    key, sep, values = text.partition("=")
    key = key.strip()
    if not sep or not key or not values.strip():
        raise ValueError(f"--param {text!r}: expected KEY=V1,V2,... like learner.acl.penalty=20,40")
    tokens = [v.strip() for v in values.split(",")]
    if "" in tokens:
        raise ValueError(f"--param {text!r}: an empty value")
    if len(set(tokens)) != len(tokens):
        raise ValueError(f"--param {text!r}: a value given twice")
    parsed = []
    for token in tokens:
        try:
            value = parse_value(token, name=f"--param {key}")
        except ScenarioError:
            value = {}  # not YAML, or past the bounds: not a scalar either way
        if value is not None and not isinstance(value, (bool, int, float, str)):
            shown = token if len(token) <= 60 else token[:57] + "..."
            raise ValueError(f"--param {key}: {shown!r} is not a YAML scalar")
        parsed.append((token, value))
    return key, parsed


def scenario_source(text: str) -> tuple[str, str]:
    """``(what train() loads, label)`` for a scenario argument: a YAML file or a bundled name."""
    from marl_attn.scenario import bundled_scenarios

    path = Path(text)
    if path.is_file():
        return str(path.resolve()), path.stem
    names = bundled_scenarios()
    if text in names:
        return text, text
    raise ValueError(f"{text}: no such scenario file or bundled scenario ({', '.join(names)})")


def parse_seeds(text: str) -> list[int]:
    """``--seeds``: ``"10"`` -> seeds 0 .. 9, ``"10-13"`` -> 10, 11, 12, 13."""
    first, dash, last = text.strip().partition("-")
    try:
        a, b = int(first), int(last) if dash else None
    except ValueError:
        raise ValueError(f"--seeds {text!r}: expected N (seeds 0 .. N-1) or A-B like 0-9") from None
    if b is None:
        if a < 1:
            raise ValueError(f"--seeds must be at least 1, got {a}")
        return list(range(a))
    if a < 0 or b < a:
        raise ValueError(f"--seeds {text!r}: expected A-B with 0 <= A <= B, like 0-9")
    return list(range(a, b + 1))


def parse_seed_list(text: str) -> list[int]:
    """``--seed-list``: ``"3,7,11"`` -> [3, 7, 11] (each seed at least 0, none twice)."""
    try:
        seeds = [int(t) for t in text.split(",")]
    except ValueError:
        raise ValueError(f"--seed-list {text!r}: expected seeds like 3,7,11") from None
    if any(s < 0 for s in seeds):
        raise ValueError(f"--seed-list {text!r}: a seed is at least 0")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"--seed-list {text!r}: a seed given twice")
    return seeds


def plan(scenarios, seeds, params=()) -> list[RunSpec]:
    """Every (scenario, parameter combination, seed), in that order; ``seeds``: a count N
    (seeds 0 .. N-1) or the seeds themselves."""
    if isinstance(seeds, int):
        if seeds < 1:
            raise ValueError(f"--seeds must be at least 1, got {seeds}")
        seeds = range(seeds)
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("no seeds to run; give --seeds N, --seeds A-B or --seed-list")
    grid_axes = []
    for key, values in (parse_param(p) for p in params):
        if any(axis[0][0] == key for axis in grid_axes):
            raise ValueError(f"--param {key} given twice; list its values in one --param")
        grid_axes.append([(key, text, value) for text, value in values])
    sources = [scenario_source(s) for s in scenarios]
    specs = [
        RunSpec(src, label, combo, seed)
        for src, label in sources
        for combo in itertools.product(*grid_axes)
        for seed in seeds
    ]
    names = [s.name for s in specs]
    for name in names:
        if names.count(name) > 1:
            raise ValueError(
                f"two runs would share the directory {name}: a scenario given "
                f"twice, or two scenario files with the same name"
            )
    return specs


# -- one run (the Ray task) ----------------------------------------------------------------
@contextlib.contextmanager
def _attempt(run_dir: Path):
    """Append this attempt to ``sweep_attempts.jsonl`` and hold a lock on it; yields the
    attempt's number (counting the attempts of earlier sweeps)."""
    with open(run_dir / ATTEMPTS, "a+") as f:
        try:
            import fcntl

            fcntl.flock(f.fileno(), fcntl.LOCK_EX)  # waits for a straggler of a stopped sweep
        except ImportError:  # pragma: no cover - not on POSIX
            pass
        f.seek(0)
        number = sum(1 for line in f if line.strip()) + 1
        line = {
            "attempt": number,
            "host": socket.gethostname(),
            "pid": os.getpid(),
            "time": time.strftime("%Y-%m-%dT%H:%M:%S"),
        }
        f.write(json.dumps(line) + "\n")
        f.flush()
        yield number


def _start(run_dir: Path) -> str:
    """``"resumed"`` when the run has a checkpoint, else ``"new"`` (a run stopped before its
    first checkpoint loses its metrics and starts again)."""
    from marl_attn.training.checkpoints import METRICS, find_checkpoint

    if find_checkpoint(run_dir) is not None:  # also one a kill left between its renames
        return "resumed"
    (run_dir / METRICS).unlink(missing_ok=True)
    return "new"


def run_result(run_dir) -> dict:
    """A finished run's headline numbers (from summary.json) and its learning curve (from
    metrics.jsonl: the motor reward per motor step and the phase of each episode)."""
    from marl_attn.training.runner import read_metrics

    run_dir = Path(run_dir)
    summary = json.loads((run_dir / "summary.json").read_text())
    metrics = read_metrics(run_dir)
    return {
        "metrics": {k: summary.get(p, {}).get(f) for k, (p, f) in HEADLINE.items()},
        "policies": policy_numbers(summary),
        "quick": summary.get("run", {}).get("quick"),
        "reward_per_motor_step": [m["motor_reward_per_step"] for m in metrics],
        "phase": [m["phase"] for m in metrics],
    }


def run_task(spec: RunSpec, out: str, quick: bool, command: str) -> dict:
    """Train one run in ``out/NAME`` unless it is finished (the body of the Ray task)."""
    run_dir = Path(out) / spec.name
    run_dir.mkdir(parents=True, exist_ok=True)
    with _attempt(run_dir) as number:
        if (run_dir / "DONE").exists():
            return {**run_result(run_dir), "started": "finished before", "attempts": number}
        started = _start(run_dir)
        try:
            _train(spec, run_dir, quick, started, command)
        except Exception as e:
            raise RunError(f"{type(e).__name__}: {str(e).strip()}") from e
        return {**run_result(run_dir), "started": started, "attempts": number}


def _train(spec: RunSpec, run_dir: Path, quick: bool, started: str, command: str) -> None:
    from marl_attn.training.main_job import train

    train(
        spec.scenario,
        out=run_dir,
        seed=spec.seed,
        quick=quick,
        resume=started == "resumed",
        progress=False,
        command=f"{command} (run {spec.name})",
        overrides=spec.overrides,
    )


def _attempts(run_dir: Path) -> int | None:
    path = run_dir / ATTEMPTS
    if not path.exists():
        return None
    return sum(1 for line in path.read_text().splitlines() if line.strip())


def _error(exc: BaseException) -> str:
    """The task's own exception (not Ray's wrapper) as ``Type: message``."""
    cause = getattr(exc, "cause", None) or exc
    if isinstance(cause, RunError):
        return str(cause)
    return f"{type(cause).__name__}: {str(cause).strip()}"


# -- the index -----------------------------------------------------------------------------
def _new_index(specs, out: Path, quick: bool, command: str, retries: int) -> dict:
    runs = [
        {
            "name": s.name,
            "scenario": s.label,
            "source": s.scenario,
            "seed": s.seed,
            "params": s.overrides,
            "run_dir": str(out / s.name),
            "status": "pending",
            "started": None,
            "attempts": None,
            "error": None,
            "metrics": None,
            "policies": None,
            "reward_per_motor_step": None,
            "phase": None,
        }
        for s in specs
    ]
    return {
        "format": FORMAT,
        "command": command,
        "quick": quick,
        "retries": retries,
        "runs": runs,
        "counts": {},
        "groups": [],
        "figures": {},
    }


def _record(index: dict, name: str, outcome: dict) -> None:
    run = next(r for r in index["runs"] if r["name"] == name)
    outcome.pop("quick", None)
    run.update(outcome)


def _finished_before(index: dict, quick: bool) -> None:
    """Fill in the runs whose directory holds DONE; refuse a run trained with other flags."""
    for run in index["runs"]:
        run_dir = Path(run["run_dir"])
        if not (run_dir / "DONE").exists():
            continue
        result = run_result(run_dir)
        if result["quick"] != quick:
            raise ValueError(
                f"{run_dir} was trained {'with' if result['quick'] else 'without'} "
                f"--quick; give this sweep another --out"
            )
        _record(
            index,
            run["name"],
            {
                **result,
                "status": "done",
                "started": "finished before",
                "attempts": _attempts(run_dir),
            },
        )


def _check_reachable(address: str, timeout: float = 5.0) -> None:
    """A one-line ConnectionError when nothing listens at ``HOST:PORT`` (Ray itself retries
    for minutes); other forms (``auto``, ``ray://...``) are left to Ray. ``timeout`` in s."""
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit() or "://" in address:
        return
    try:
        with socket.create_connection((host, int(port)), timeout=timeout):
            pass
    except OSError as e:
        reason = e.strerror or str(e) or type(e).__name__
        raise ConnectionError(f"no Ray cluster at {address}: {reason}") from None


def _connect(ray, address: str | None, num_cpus: int | None) -> bool:
    """Start a local Ray cluster, or join ``address``; False when Ray was already started."""
    if ray.is_initialized():
        return False
    quiet = {"log_to_driver": False, "logging_level": logging.WARNING}
    if address:
        _check_reachable(address)
        ray.init(address=address, **quiet)
    else:
        cpus = num_cpus or os.cpu_count() or 1
        ray.init(address="local", num_cpus=cpus, include_dashboard=False, **quiet)
    return True


@contextlib.contextmanager
def _progress_bar(index: dict, enabled: bool):
    """A rich progress bar of finished runs; yields ``update(index)``."""
    if not enabled:
        yield lambda index: None
        return
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(
        TextColumn("sweep"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total} runs finished{task.fields[info]}"),
        TimeElapsedColumn(),
    ) as prog:
        task = prog.add_task("sweep", total=len(index["runs"]), info="")

        def update(index):
            c = counts(index["runs"])
            info = f", {c['failed']} failed" if c["failed"] else ""
            prog.update(task, completed=c["done"] + c["failed"], info=info)

        update(index)
        yield update


def _run_tasks(ray, specs, index, out: Path, opts: dict, progress: bool) -> None:
    """Submit a task per run and record each as it finishes (done or failed)."""
    task = ray.remote(num_cpus=1, max_retries=opts["retries"], retry_exceptions=True)(run_task)
    pending = {
        task.options(name=s.name).remote(s, str(out), opts["quick"], opts["command"]): s
        for s in specs
    }
    with _progress_bar(index, progress) as update:
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                spec = pending.pop(ref)
                try:
                    outcome = {"status": "done", **ray.get(ref)}
                except ray.exceptions.RayError as e:
                    outcome = {
                        "status": "failed",
                        "error": _error(e),
                        "attempts": _attempts(out / spec.name),
                    }
                _record(index, spec.name, outcome)
                write_index(out, index)
                update(index)


def run_sweep(
    scenarios,
    out="runs/sweep",
    seeds: int = 3,
    params=(),
    quick: bool = False,
    address: str | None = None,
    num_cpus: int | None = None,
    retries: int = 2,
    progress: bool = True,
    command: str = "",
) -> dict:
    """Run the sweep (see the module docstring) and write its report; returns the index.

    ``scenarios``: bundled names or YAML paths; ``seeds``: a count N (seeds 0 .. N-1) or the
    seeds themselves; ``params``:
    ``"KEY=V1,V2"`` strings (a grid over them); ``address``: a Ray cluster to join (else a
    local one with ``num_cpus`` CPUs, default all; a Ray already started in this process is
    used as it is); ``retries``: further attempts of a failing run."""
    ray = require_ray()
    if num_cpus is not None and num_cpus < 1:
        raise ValueError(f"--num-cpus must be at least 1, got {num_cpus}")
    if retries < 0:
        raise ValueError(f"--retries must be at least 0, got {retries}")
    specs = plan(scenarios, seeds, params)
    from marl_attn.analysis.stats import require_rliable

    require_rliable()  # the report's statistics: say so before any training
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    command = command or f"marl-attn sweep {' '.join(map(str, scenarios))}"
    index = _new_index(specs, out, quick, command, retries)
    _finished_before(index, quick)
    todo = [s for s, r in zip(specs, index["runs"], strict=True) if r["status"] == "pending"]
    write_index(out, index)
    if todo:
        owned = _connect(ray, address, num_cpus)
        try:
            opts = {"quick": quick, "command": command, "retries": retries}
            _run_tasks(ray, todo, index, out, opts, progress)
        finally:
            if owned:
                ray.shutdown()
    return write_sweep_report(out, index)
