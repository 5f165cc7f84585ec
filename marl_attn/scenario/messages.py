"""Pydantic's validation errors as one plain line per problem, with units and bounds.

Each error becomes a :class:`~marl_attn.scenario.checks.Problem` at its field path, worded for
a person who edits the YAML file: unknown keys with a suggestion, wrong types, bounds with the
field's unit (taken from the field's description), choices.
"""

from __future__ import annotations

import difflib
import re
from typing import Annotated, Any, get_args, get_origin

from pydantic import BaseModel, ValidationError
from pydantic.fields import FieldInfo

from marl_attn.scenario.checks import Problem
from marl_attn.scenario.models import Scenario

Loc = tuple[str | int, ...]
_ABSENT = object()  # a field the data does not have


def pydantic_problems(err: ValidationError) -> list[Problem]:
    return [_problem(e) for e in _one_union_member(err.errors(include_url=False))]


def _is_tag(part) -> bool:
    """A union member's tag in an error's location (``literal[...]``, ``list[...]``, ``str``)."""
    return isinstance(part, str) and ("[" in part or part in ("str", "int", "float", "bool"))


def _one_union_member(errors: list[dict]) -> list[dict]:
    """A value that fits no member of a union (``perception.gist``: one LDE or a list) fails
    once per member; keep the errors of the member that got furthest into the value (the first
    on a tie), with the member's tag taken out of the location."""
    plain, members = [], {}
    for e in errors:
        loc = tuple(e["loc"])
        i = next((k for k, part in enumerate(loc) if _is_tag(part)), None)
        if i is None:
            plain.append(e)
            continue
        rest = tuple(part for part in loc[i + 1 :] if not _is_tag(part))
        members.setdefault(loc[:i], {}).setdefault(loc[i], []).append(
            {**e, "loc": loc[:i] + rest}
        )
    for by_tag in members.values():
        depth = {tag: max(len(e["loc"]) for e in errs) for tag, errs in by_tag.items()}
        best = max(by_tag, key=lambda tag: depth[tag])  # max keeps the first of equals
        plain.extend(by_tag[best])
    return plain


def _problem(e: dict) -> Problem:
    loc: Loc = tuple(e["loc"])
    kind, given = e["type"], e.get("input", _ABSENT)
    if kind in ("value_error", "assertion_error"):
        message = re.sub(r"^(Value|Assertion) error, ", "", e["msg"])
        if isinstance(given, dict):
            return _attributed(loc, message, given)
        return Problem(loc, message, given)
    if kind == "extra_forbidden":
        return Problem(loc, _unknown_key(loc), given)
    if kind == "missing":
        return Problem(loc, "missing; this field is required")
    return Problem(loc, _message(kind, e.get("ctx") or {}, loc, e["msg"]), given)


def _attributed(loc: Loc, message: str, given: dict) -> Problem:
    """A model-level error: the validators of scenario.py start the message with the field."""
    head = message.split(" ", 1)[0]
    path = tuple(head.split("."))
    if all(p.isidentifier() for p in path) and _field(loc + path) is not None:
        value = _dig(given, path)
        if value is not _ABSENT:
            return Problem(loc + path, message, value)
        return Problem(loc + path, message)
    return Problem(loc, message)


def _dig(data: Any, path: tuple[str, ...]) -> Any:
    for part in path:
        if not isinstance(data, dict) or part not in data:
            return _ABSENT
        data = data[part]
    return data


_BOUNDS = {
    "greater_than": ("more than", "gt"),
    "greater_than_equal": ("at least", "ge"),
    "less_than": ("less than", "lt"),
    "less_than_equal": ("at most", "le"),
}
_TYPES = {
    "float_type": "must be a number",
    "float_parsing": "must be a number",
    "int_type": "must be a whole number",
    "int_parsing": "must be a whole number",
    "int_from_float": "must be a whole number, not a fraction",
    "bool_type": "must be true or false",
    "bool_parsing": "must be true or false",
    "string_type": "must be text (put it in quotes)",
    "list_type": "must be a list ([a, b, ...] or '- item' lines)",
    "tuple_type": "must be a list ([a, b, ...] or '- item' lines)",
    "model_type": "must be a section of 'key: value' fields",
    "model_attributes_type": "must be a section of 'key: value' fields",
    "dict_type": "must be a section of 'key: value' fields",
    "finite_number": "must be a finite number (not .inf or .nan)",
    "invalid_key": "keys must be names (text)",
}


def _message(kind: str, ctx: dict, loc: Loc, fallback: str) -> str:
    """A message a user can act on for one pydantic error type, with the bound and its unit."""
    unit = _unit(loc)
    if kind in _BOUNDS:
        word, key = _BOUNDS[kind]
        return f"must be {word} {ctx[key]:g}{' ' + unit if unit else ''}"
    if kind in _TYPES:
        text = _TYPES[kind]
        return f"{text} [{unit}]" if unit and text.startswith("must be a number") else text
    if kind == "literal_error":
        return f"must be one of {ctx['expected']}"
    if kind == "too_short":
        return f"needs at least {ctx['min_length']} items, not {ctx['actual_length']}"
    if kind == "too_long":
        return f"takes at most {ctx['max_length']} items, not {ctx['actual_length']}"
    return fallback


def _unknown_key(loc: Loc) -> str:
    known = _keys(loc[:-1])
    if not known:
        return "unknown key"
    close = difflib.get_close_matches(str(loc[-1]), known, n=1, cutoff=0.6)
    if close:
        return f"unknown key; did you mean {close[0]!r}?"
    return f"unknown key; the keys here are {', '.join(known)}"


# -- the models, walked by field path ----------------------------------------------------
def _strip(annotation: Any) -> Any:
    while get_origin(annotation) is Annotated:
        annotation = get_args(annotation)[0]
    return annotation


def _walk(loc: Loc) -> tuple[FieldInfo | None, Any] | None:
    """(the last model field on the path, the annotation at its end), None if no such path."""
    annotation: Any = Scenario
    info: FieldInfo | None = None
    for part in loc:
        annotation = _strip(annotation)
        if isinstance(annotation, type) and issubclass(annotation, BaseModel):
            if not isinstance(part, str) or part not in annotation.model_fields:
                return None
            info = annotation.model_fields[part]
            annotation = info.annotation
        elif get_origin(annotation) in (list, tuple) and isinstance(part, int):
            args = [a for a in get_args(annotation) if a is not Ellipsis]
            if not args:
                return None
            annotation = (
                args[0] if get_origin(annotation) is list else args[min(part, len(args) - 1)]
            )
        else:
            return None
    return info, _strip(annotation)


def _field(loc: Loc) -> FieldInfo | None:
    found = _walk(loc)
    return None if found is None else found[0]


def _keys(loc: Loc) -> list[str]:
    """The field names of the section at ``loc`` (empty if it is not a section)."""
    found = _walk(loc)
    if found is None:
        return []
    annotation = found[1]
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return list(annotation.model_fields)
    return []


def _unit(loc: Loc) -> str:
    """The unit of a field, from the ``[unit]`` its description starts with ("" if none)."""
    info = _field(loc)
    m = re.match(r"\[([^\]]+)\]", (info.description or "") if info else "")
    return m.group(1) if m else ""


# -- geometry ----------------------------------------------------------------------------
