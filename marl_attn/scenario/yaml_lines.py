"""YAML text -> data and the line of every field, bounded so that no file can hang or crash it.

:func:`parse` reads a scenario file's text with a safe loader that records the line of every
mapping key and list item by field path, and refuses, each with one
:class:`~marl_attn.scenario.base.ScenarioError` line naming the file and the line:

- a file larger than :data:`MAX_BYTES` (checked by :func:`check_size` before it is read);
- control characters YAML does not allow (a form feed, a NUL ...), even in a comment;
- nesting deeper than :data:`MAX_DEPTH` levels, in the text or through aliases (``*name``);
- more than :data:`MAX_VALUES` values once the aliases are expanded (an alias bomb: a few
  kilobytes of ``&a [x, x, ...]`` and ``[*a, *a, ...]`` that expand to billions);
- values YAML cannot build (``2024-13-45`` read as a date, an integer of 5,000 digits).

:func:`parse_value` reads one value (``--set KEY=VALUE``) within the same bounds.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from marl_attn.scenario.base import ScenarioError

Loc = tuple[str | int, ...]

MAX_BYTES = 1_000_000  # a scenario file is a few kilobytes
MAX_DEPTH = 64  # levels of nesting (a scenario has about 5)
MAX_VALUES = 50_000  # values with the aliases expanded (a scenario has a few hundred)


def check_size(name: str, path: Path) -> None:
    """A :class:`ScenarioError` if the file at ``path`` is larger than :data:`MAX_BYTES`."""
    try:
        size = path.stat().st_size
    except OSError:
        return  # reading it will say what is wrong
    if size > MAX_BYTES:
        raise ScenarioError(
            [f"{name}: {size:,} bytes, more than a scenario file may hold ({MAX_BYTES:,}); "
             "give a scenario .yaml file"]  # fmt: skip
        )


class LineLoader(yaml.SafeLoader):
    """A SafeLoader that records the line of every mapping key and list item by field path.

    The document is composed first (no deeper than :data:`MAX_DEPTH`); the lines (1-based)
    are taken from the start marks of the nodes, counting every value the aliases expand to
    (at most :data:`MAX_VALUES`); then the data is constructed as ``yaml.safe_load`` would.
    """

    def __init__(self, text: str, name: str = "<text>"):
        self.source = name  # (the reader keeps its own ``name``)
        self._depth = 0
        self._values = 0
        super().__init__(text)
        self.lines: dict[Loc, int] = {}
        self.duplicates: list[tuple[Loc, int, int]] = []  # (loc, first line, repeated line)

    def _refuse(self, line: int, what: str) -> ScenarioError:
        return ScenarioError([f"{self.source}:{line}: {what}"])

    def compose_node(self, parent, index):
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                line = self.peek_event().start_mark.line + 1
                raise self._refuse(line, f"nested deeper than {MAX_DEPTH} levels; a scenario "
                                   "needs a few")  # fmt: skip
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def load_with_lines(self) -> Any:
        node = self.get_single_node()
        if node is None:
            return None
        self.lines[()] = node.start_mark.line + 1
        self._record(node, (), 0, True)
        return self.construct_document(node)

    def _record(self, node: yaml.Node, loc: Loc, depth: int, record: bool) -> None:
        """Walk ``node`` as the data will be (aliases expanded), recording lines if
        ``record``; refuse walks deeper than MAX_DEPTH or longer than MAX_VALUES."""
        self._values += 1
        # an alias's node has the line of its anchor: name the section being expanded
        line = self.lines.get(loc[:1], node.start_mark.line + 1)
        section = f" in {loc[0]}" if loc else ""
        if self._values > MAX_VALUES:
            raise self._refuse(
                line,
                f"the aliases (*name){section} expand to more than {MAX_VALUES:,} values; a "
                "scenario needs a few hundred: write the repeated sections out, or fewer times",
            )
        if depth > MAX_DEPTH:
            raise self._refuse(
                line,
                f"the aliases (*name){section} nest deeper than {MAX_DEPTH} levels (an alias "
                "inside the section it names?); a scenario needs a few",
            )
        if isinstance(node, yaml.MappingNode):
            seen: dict[str, int] = {}
            for key_node, value_node in node.value:
                if not isinstance(key_node, yaml.ScalarNode) or key_node.value == "<<":
                    # merged keys keep the line of their section; still counted
                    self._record(key_node, loc, depth + 1, False)
                    self._record(value_node, loc, depth + 1, False)
                    continue
                key, line = key_node.value, key_node.start_mark.line + 1
                if record:
                    if key in seen:
                        self.duplicates.append(((*loc, key), seen[key], line))
                    seen[key] = line
                    self.lines[(*loc, key)] = line  # the last one is the one YAML keeps
                self._record(value_node, (*loc, key), depth + 1, record)
        elif isinstance(node, yaml.SequenceNode):
            for i, item in enumerate(node.value):
                if record:
                    self.lines[(*loc, i)] = item.start_mark.line + 1
                self._record(item, (*loc, i), depth + 1, record)


def load(name: str, text: str) -> LineLoader:
    """A :class:`LineLoader` that has read ``text`` (``loader.data``: the data, None for an
    empty document); any problem is a one-line :class:`ScenarioError` at its line."""
    try:
        loader = LineLoader(text, name)
    except yaml.reader.ReaderError as err:  # the reader checks every character first
        raise ScenarioError([_reader_problem(name, text, err)]) from None
    try:
        loader.data = loader.load_with_lines()
    except yaml.reader.ReaderError as err:
        raise ScenarioError([_reader_problem(name, text, err)]) from None
    except yaml.YAMLError as err:
        raise ScenarioError([yaml_problem(name, err)]) from None
    except (ValueError, TypeError, OverflowError, RecursionError) as err:
        if isinstance(err, ScenarioError):
            raise
        raise ScenarioError([f"{name}: a value YAML cannot build ({_one_line(err)}); quote it "
                             "to make it text, or fix it"]) from None  # fmt: skip
    finally:
        loader.dispose()
    return loader


def parse_value(text: str, name: str = "value") -> Any:
    """One YAML value (say of ``--set KEY=VALUE``), within the bounds of a file."""
    return load(name, text).data


def _one_line(err: Exception) -> str:
    return " ".join(str(err).split())


def _reader_problem(name: str, text: str, err: yaml.reader.ReaderError) -> str:
    """One line for a character the YAML reader refuses, at its line."""
    line = text.count("\n", 0, max(0, err.position)) + 1
    char = err.character  # a code point (an int) for text
    code = f"U+{char:04X}" if isinstance(char, int) else f"{char!r}"
    return (f"{name}:{line}: control character {code} is not allowed in YAML, even in a "
            "comment; delete it")  # fmt: skip


def yaml_problem(name: str, err: yaml.YAMLError) -> str:
    """One line for a file PyYAML cannot read, at the line it stopped."""
    mark = getattr(err, "problem_mark", None) or getattr(err, "context_mark", None)
    if not isinstance(err, yaml.MarkedYAMLError) or mark is None:
        return f"{name}: YAML error: {_one_line(err)}"
    problem, context = err.problem or "", err.context or ""
    if isinstance(err, yaml.constructor.ConstructorError):
        return (
            f"{name}:{mark.line + 1}: YAML tag not allowed: {problem}; "
            "scenario files are plain YAML, remove the tag"
        )
    if context.startswith("expected"):
        text = f"{context}, {problem}"
    elif context and err.context_mark is not None:
        text = f"{problem} ({context} from line {err.context_mark.line + 1})"
    else:
        text = problem or context
    return (
        f"{name}:{mark.line + 1}: YAML syntax error: {text}; "
        "check the indentation, colons, quotes and brackets there"
    )


def count_values(value: Any, limit: int = MAX_VALUES, depth: int = 0) -> int:
    """Values in nested Python data (shared parts counted each time they appear), up to
    ``limit + 1``; -1 if it nests deeper than :data:`MAX_DEPTH`."""
    if depth > MAX_DEPTH:
        return -1
    n = 1
    items = value.values() if isinstance(value, dict) else value
    if isinstance(value, dict | list | tuple):
        for item in items:
            k = count_values(item, limit - n, depth + 1)
            if k < 0:
                return -1
            n += k
            if n > limit:
                return n
    return n
