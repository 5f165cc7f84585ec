"""Reading scenario files: YAML -> a validated :class:`Scenario`, or one line per problem.

``load(path_or_name, overrides)`` reads a file (or a bundled scenario by name), applies the
dotted-path overrides, validates the data with the pydantic models of
:mod:`marl_attn.scenario.models` and then runs the geometric checks of
:mod:`marl_attn.scenario.checks`. Anything wrong raises :class:`ScenarioError` whose
``problems`` hold every problem found, each on one line::

    FILE:LINE: field.path: message (got VALUE)
    scenarios/bad.yaml:14: track.lane_width: must be more than 0 m (got -0.1)
    override: camera.renderer: must be one of 'analytic' or 'pybullet' (got 'opengl')

A problem that comes from an override says ``override:`` where a file says ``FILE:LINE:``.
Problems of the file itself (missing, unreadable, too large, bad YAML, control characters,
too deep, an alias bomb, empty) say ``FILE:`` or ``FILE:LINE:`` and what to do: no file can
hang or crash the loader (the bounds are in :mod:`marl_attn.scenario.yaml_lines`).

Run ``python -m marl_attn.scenario FILE...`` to validate files, or
``python -m marl_attn.scenario --schema scenarios/schema.json`` to regenerate the JSON
Schema of the scenario files.
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path
from typing import Any, NamedTuple

from pydantic import ValidationError

from marl_attn.scenario import yaml_lines
from marl_attn.scenario.base import ScenarioError
from marl_attn.scenario.bundled import bundled_dir, bundled_scenarios
from marl_attn.scenario.checks import Problem, dotted, find_problems, format_problem, show
from marl_attn.scenario.messages import pydantic_problems as _pydantic_problems
from marl_attn.scenario.models import Scenario

Loc = tuple[str | int, ...]

_OVERRIDE_KEY = (True, 0)  # problem lines sort by (from an override, line in the file)
_NAME = re.compile(r"[A-Za-z0-9_-]+")


# -- public ------------------------------------------------------------------------------
def load(path_or_name: str | Path | Scenario, overrides: dict[str, Any] | None = None) -> Scenario:
    """Read, override, validate and check a scenario; raise :class:`ScenarioError` if not usable.

    ``path_or_name`` is an existing file, the name of a bundled scenario (``"paper"``), or a
    :class:`Scenario` (returned as it is without overrides, else re-validated with them).
    ``overrides`` maps dotted field paths (``"camera.renderer"``, ``"obstacles[0].speed"``
    or ``"obstacles.0.speed"``) to values, set in the file's data before validation; a dict
    value is merged into a section, any other value replaces the field. The geometric
    checks run once every field is valid.
    """
    if isinstance(path_or_name, Scenario):
        if not overrides:
            return path_or_name
        name = f"scenario {path_or_name.name!r}"
        data, source, entries = path_or_name.model_dump(mode="json"), _Source(name, {}), []
    else:
        name, text = _read(path_or_name)
        data, source, entries = _parse(name, text)
    override_locs, override_problems = _apply_overrides(data, overrides or {})
    source = source._replace(overrides=tuple(override_locs))
    entries += [(_OVERRIDE_KEY, line) for line in override_problems]
    try:
        scenario = Scenario.model_validate(data)
    except ValidationError as err:
        entries += source.entries(_pydantic_problems(err))
        scenario = None
    if scenario is not None and not entries:
        entries = source.entries(_geometric_problems(scenario))
    if entries:
        raise ScenarioError([line for _, line in sorted(entries, key=lambda e: e[0])])
    return scenario


def load_scenario(path_or_name: str | Path | Scenario = "paper", **overrides) -> Scenario:
    """Load a scenario from a YAML file or by bundled name, validated and frozen (a Scenario
    given with overrides is re-validated with them).

    ``overrides`` are dotted field paths, e.g. ``load_scenario("paper", **{"camera.renderer":
    "pybullet"})``, applied before validation so they are checked like the file.
    Raises :class:`ScenarioError` with one line per problem.
    """
    return load(path_or_name, overrides)


def validate_files(paths: list[str]) -> int:
    """Print ``ok: FILE`` for every valid scenario, else its problem lines; 0 if all are valid.

    Returns 2 if any file (or bundled name) has a problem, or if no file is given. Never
    raises for a file's sake.
    """
    if not paths:
        print("no scenario files given; name one or more .yaml files or bundled scenarios")
        return 2
    failed = 0
    for path in paths:
        try:
            load(path, {})
        except ScenarioError as err:
            failed += 1
            for line in err.problems:
                print(line)
        except Exception as err:  # a bug of ours, not the file's: still one line
            failed += 1
            print(f"{path}: could not be checked ({type(err).__name__}: {err}); please report")
        else:
            print(f"ok: {path}")
    return 2 if failed else 0


def schema_text() -> str:
    """The JSON Schema of a scenario file: indent 2, sorted keys, a trailing newline."""
    return json.dumps(Scenario.model_json_schema(), indent=2, sort_keys=True) + "\n"


def write_schema(path: str | Path) -> None:
    """Write :func:`schema_text` to ``path`` (the repository keeps it in scenarios/schema.json)."""
    Path(path).write_text(schema_text(), encoding="utf-8")


# -- reading -----------------------------------------------------------------------------
def _read(path_or_name: str | Path) -> tuple[str, str]:
    """(the name problem lines use for the file, its text)."""
    name, target = _locate(path_or_name)
    yaml_lines.check_size(name, target)
    try:
        return name, target.read_text(encoding="utf-8")
    except UnicodeDecodeError as err:
        raise ScenarioError(
            [f"{name}: not a UTF-8 text file ({err.reason} at byte {err.start}); save it as UTF-8"]
        ) from None
    except OSError as err:
        reason = err.strerror or str(err)
        raise ScenarioError([f"{name}: cannot read the file ({reason})"]) from None


def _locate(path_or_name: str | Path):
    text = str(path_or_name)
    path = Path(path_or_name)
    if path.is_file():
        return text, path
    names = ", ".join(bundled_scenarios())
    if isinstance(path_or_name, str) and _NAME.fullmatch(text):
        # a bare name is a bundled scenario, even where a folder of that name is at hand (a
        # sweep's or a run's directory called ``paper``)
        resource = bundled_dir() / f"{text}.yaml"
        if resource.is_file():
            return str(resource), resource
    if path.is_dir():
        raise ScenarioError([f"{text}: is a directory; give a scenario .yaml file"])
    if isinstance(path_or_name, str) and _NAME.fullmatch(text):
        raise ScenarioError(
            [f"{text}: no such file, and no bundled scenario of that name (bundled: {names})"]
        )
    raise ScenarioError([f"{text}: no such file (or give a bundled scenario by name: {names})"])


class _Source(NamedTuple):
    """Where problems are: the file's name, its lines by field path, the overridden paths."""

    name: str
    lines: dict[Loc, int]
    overrides: tuple[Loc, ...] = ()

    def line(self, loc: Loc) -> int:
        """The line of a field, else of the nearest section holding it, else 1."""
        for n in range(len(loc), -1, -1):
            for key in (loc[:n], (*loc[: n - 1], str(loc[n - 1])) if n else ()):
                if key in self.lines:  # a YAML key like ``1:`` is recorded as text
                    return self.lines[key]
        return 1

    def where(self, loc: Loc) -> str:
        if any(loc[: len(p)] == p for p in self.overrides):
            return "override"
        return f"{self.name}:{self.line(loc)}"

    def entries(self, problems: list[Problem]) -> list[tuple[tuple[bool, int], str]]:
        """(sort key, ``FILE:LINE: field.path: message (got VALUE)``) for each problem."""
        out = []
        for p in problems:
            where = self.where(p.loc)
            key = _OVERRIDE_KEY if where == "override" else (False, self.line(p.loc))
            out.append((key, f"{where}: {p.line()}"))
        return out


def _parse(name: str, text: str) -> tuple[dict, _Source, list[tuple[tuple[bool, int], str]]]:
    """The file's data (a mapping), where its fields are, and its duplicate-key problems."""
    loader = yaml_lines.load(name, text)
    data = loader.data
    if data is None:
        raise ScenarioError(
            [f"{name}:1: the file is empty; a scenario needs at least track.control_points"]
        )
    if not isinstance(data, dict):
        raise ScenarioError(
            [
                f"{name}:{loader.lines.get((), 1)}: the top level must be a mapping of sections "
                f"({', '.join(Scenario.model_fields)}), not a {_kind(data)} (got {show(data)})"
            ]
        )
    source = _Source(name, loader.lines)
    problems = [
        (
            (False, again),
            f"{name}:{again}: {dotted(loc)}: duplicate key (also on line {first}); keep only one",
        )
        for loc, first, again in loader.duplicates
    ]
    return data, source, problems


def _kind(value: object) -> str:
    return {list: "list", str: "text", int: "number", float: "number", bool: "boolean"}.get(
        type(value), type(value).__name__
    )


# -- overrides ---------------------------------------------------------------------------
_TOKEN = re.compile(r"([A-Za-z_]\w*|\d+)((?:\[\d+\])*)")


def parse_path(text: str) -> Loc | None:
    """``"obstacles[0].speed"`` or ``"obstacles.0.speed"`` -> ``("obstacles", 0, "speed")``."""
    loc: list[str | int] = []
    for token in text.split("."):
        m = _TOKEN.fullmatch(token)
        if m is None:
            return None
        head = m.group(1)
        loc.append(int(head) if head.isdigit() else head)
        loc += [int(i) for i in re.findall(r"\d+", m.group(2))]
    return tuple(loc)


def _apply_overrides(data: dict, overrides: dict[str, Any]) -> tuple[list[Loc], list[str]]:
    """Set each override in ``data``.

    Returns the paths whose values now come from an override (for a section the override
    created, the section's path) and a line for each override that cannot be set.
    """
    locs, problems = [], []
    for key, value in overrides.items():
        loc = parse_path(str(key))
        if loc is None:
            problems.append(
                f"override: {key}: not a dotted field path like camera.renderer or "
                f"obstacles[0].speed (got {show(value)})"
            )
            continue
        size = yaml_lines.count_values(value)
        if not 0 <= size <= yaml_lines.MAX_VALUES:
            problems.append(
                f"override: {key}: the value nests deeper than {yaml_lines.MAX_DEPTH} levels "
                f"or holds more than {yaml_lines.MAX_VALUES:,} values; a field needs a few"
            )
            continue
        error, created = _set(data, loc, value)
        if error is None:
            locs.append(loc if created is None else created)
        else:
            problems.append(f"override: {format_problem(loc, error, value)}")
    return locs, problems


def _set(data: Any, loc: Loc, value: Any) -> tuple[str | None, Loc | None]:
    """Set ``value`` at ``loc`` in the nested data.

    Returns (the reason it cannot be set or None, the path of the first section it created).
    """
    node, created = data, None
    for n, part in enumerate(loc):
        last = n == len(loc) - 1
        if isinstance(node, dict):
            key = str(part)
            if last:
                old = node.get(key)
                node[key] = _merged(old, value) if isinstance(old, dict) else value
                return None, created
            if node.get(key) is None:
                if isinstance(loc[n + 1], int):
                    return f"{dotted(loc[: n + 1])} is not in the file; add it there first", None
                node[key] = {}
                created = created or loc[: n + 1]
            node = node[key]
        elif isinstance(node, list):
            if not isinstance(part, int) or part >= len(node):
                return (
                    f"{dotted(loc[: n + 1])} does not exist ({dotted(loc[:n])} has "
                    f"{len(node)} items); add it to the file first"
                ), None
            if last:
                node[part] = value
                return None, created
            node = node[part]
        else:
            return f"{dotted(loc[:n])} is a value ({show(node)}), not a section", None
    return None, created


def _merged(old: dict, new: Any) -> Any:
    if not isinstance(new, dict):
        return new
    out = dict(old)
    for k, v in new.items():
        out[k] = _merged(out[k], v) if isinstance(out.get(k), dict) else v
    return out


# -- pydantic errors -> problems ---------------------------------------------------------
def _geometric_problems(scenario: Scenario) -> list[Problem]:
    try:
        return find_problems(scenario)
    except Exception as err:  # a road the geometry cannot even be built from
        return [
            Problem(
                ("track", "control_points"),
                f"cannot build the road from these points ({type(err).__name__}: {err}); "
                "check that they go round a closed loop",
            )
        ]


def main(argv: list[str] | None = None) -> int:
    """``python -m marl_attn.scenario [--schema PATH] [FILE ...]``."""
    parser = argparse.ArgumentParser(
        prog="python -m marl_attn.scenario", description="Validate scenario files."
    )
    parser.add_argument("files", nargs="*", help="scenario .yaml files or bundled names")
    parser.add_argument("--schema", metavar="PATH", help="write the JSON Schema to PATH")
    args = parser.parse_args(argv)
    if args.schema:
        write_schema(args.schema)
        print(f"wrote {args.schema}")
        if not args.files:
            return 0
    return validate_files(args.files)

