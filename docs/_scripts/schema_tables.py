"""The scenario reference page, generated from the pydantic models of :mod:`marl_attn.scenario`
(the models ``scenarios/schema.json`` is generated from).

:func:`sections` walks the models: one :class:`Section` per model (the top level, ``track``,
``track.markers``, ``obstacles[]`` ...), one :class:`FieldDoc` per field with its type, unit
(the ``[m]`` that starts a description), range (the ``ge`` / ``gt`` / ``le`` / ``lt`` and
length constraints), default and an example value (picked by
:mod:`schema_examples`). ``tests/test_docs.py`` loads every example into the scenario
it names (``example_source``) with ``load_scenario``,
so none of them is invalid.

:func:`markdown` is the page; the docs build calls it (``docs/hooks.py``), so the page never
drifts from the models. ``python -m schema_tables`` prints it.
"""

from __future__ import annotations

import inspect
import math
import types
from dataclasses import dataclass, field
from typing import Literal, Union, get_args, get_origin

import annotated_types as at
from pydantic import BaseModel
from pydantic_core import PydanticUndefined
from schema_examples import (
    REQUIRED,
    FieldDoc,
    _agent_default,
    _bundled_raw,
    _example,
    _set_in,
    _strip,
)

from marl_attn.scenario import Scenario


@dataclass
class Section:
    """One model: its path, docstring and fields."""

    path: str
    title: str
    doc: str
    fields: list[FieldDoc] = field(default_factory=list)

    @property
    def anchor(self) -> str:
        return anchor(self.path)


def anchor(path: str) -> str:
    """The HTML id of a section's heading (``obstacles[]`` -> ``obstacles``)."""
    return "sc-" + (path.replace("[]", "").replace(".", "-").replace("_", "-") or "top")


# -- walking the models ------------------------------------------------------------------
def sections(model: type[BaseModel] = Scenario) -> list[Section]:
    """Every section of a scenario, top level first, then depth first in field order."""
    raw = _bundled_raw()
    out: list[Section] = []
    _walk(model, "", out, raw)
    return out


def fields_by_path(model: type[BaseModel] = Scenario) -> dict[str, FieldDoc]:
    return {f.path: f for s in sections(model) for f in s.fields}


def _walk(model, path: str, out: list[Section], raw: dict) -> None:
    sec = Section(path, path or "top level", inspect.cleandoc(model.__doc__ or ""))
    out.append(sec)
    subs = []
    for name, info in model.model_fields.items():
        fpath = f"{path}.{name}" if path else name
        ann = info.annotation
        sub = _model_of(ann)
        unit, desc = _split_unit(info.description or "")
        if sub is not None and not desc:
            desc = inspect.cleandoc(sub.__doc__ or "").split("\n\n")[0].replace("\n", " ")
        fd = FieldDoc(
            path=fpath,
            name=name,
            type=_type(ann),
            unit=unit,
            range=_range(info.metadata, ann),
            default=_default(info),
            description=desc,
        )
        if sub is not None:
            item = get_origin(ann) is list
            fd.section = fpath + ("[]" if item else "")
            subs.append((sub, fd.section))
        else:
            fd.agent_default = _agent_default(path, name)
            fd.example, fd.example_source = _example(fd, info, ann, raw)
            fd.example_in_file = fd.example_source in raw and _set_in(raw, fd)
        sec.fields.append(fd)
    for sub, spath in subs:
        _walk(sub, spath, out, raw)


def _model_of(ann) -> type[BaseModel] | None:
    """The model of a field that is a section, or a list of sections."""
    if isinstance(ann, type) and issubclass(ann, BaseModel):
        return ann
    if get_origin(ann) is list:
        (item,) = get_args(ann)
        if isinstance(item, type) and issubclass(item, BaseModel):
            return item
    return None


def _split_unit(desc: str) -> tuple[str, str]:
    desc = desc.strip()
    if desc.startswith("["):
        end = desc.find("]")
        if 0 < end < 16:
            return desc[1:end], desc[end + 1 :].strip()
    return "", desc


# -- types, ranges, defaults ---------------------------------------------------------------
_SCALARS = {float: "number", int: "integer", bool: "boolean", str: "string"}


def _type(ann) -> str:
    ann, _ = _strip(ann)
    origin = get_origin(ann)
    if origin is Literal:
        return "one of " + ", ".join(f"`{_yaml(v)}`" for v in get_args(ann))
    if origin in (Union, types.UnionType):
        args = get_args(ann)
        parts = [_type(a) for a in args if a is not type(None)]
        text = " or ".join(parts)
        return text + (" or `null`" if type(None) in args else "")
    if origin is tuple:
        return "[" + ", ".join(_type(a) for a in get_args(ann)) + "]"
    if origin is list:
        (item,) = get_args(ann)
        sub = _model_of(item)
        if sub is not None:
            return "list of sections"
        return "list of " + _type(item)
    if isinstance(ann, type) and issubclass(ann, BaseModel):
        return "section"
    return _SCALARS.get(ann, getattr(ann, "__name__", str(ann)))


def _num(v) -> str:
    if isinstance(v, float):
        if v == math.pi:
            return "π"
        if v == -math.pi:
            return "-π"
        text = f"{v:.6g}"
        return text
    return str(v)


def _bounds(meta) -> str:
    lo = hi = ""
    extra = []
    for m in meta:
        if isinstance(m, at.Ge):
            lo = f"{_num(m.ge)} ≤ "
        elif isinstance(m, at.Gt):
            lo = f"{_num(m.gt)} < "
        elif isinstance(m, at.Le):
            hi = f" ≤ {_num(m.le)}"
        elif isinstance(m, at.Lt):
            hi = f" < {_num(m.lt)}"
        elif isinstance(m, at.MinLen):
            n = m.min_length
            extra.append(f"at least {n} item{'s' if n != 1 else ''}")
        elif isinstance(m, at.MaxLen):
            n = m.max_length
            extra.append(f"at most {n} item{'s' if n != 1 else ''}")
    text = f"{lo}x{hi}" if (lo or hi) else ""
    return ", ".join([t for t in (text, *extra) if t])


def _range(meta, ann) -> str:
    own = _bounds(meta)
    ann, inner = _strip(ann)
    own = ", ".join(t for t in (own, _bounds(inner)) if t)
    if get_origin(ann) is tuple:
        items = {_bounds(_strip(a)[1]) for a in get_args(ann)}
        items.discard("")
        if len(items) == 1:
            own = ", ".join(t for t in (own, "each " + items.pop()) if t)
    return own


def _default(info):
    if info.default_factory is not None:
        value = info.default_factory()
        return value.model_dump(mode="json") if isinstance(value, BaseModel) else value
    if info.default is PydanticUndefined:
        return REQUIRED
    return info.default


def _yaml(v) -> str:
    """A value as it is written in a scenario file."""
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return _num(v)
    if isinstance(v, str):
        plain = v and v.strip() == v and not any(c in v for c in ":#{}[],&*!|>'\"%@`")
        return v if plain and v not in ("null", "true", "false") else repr(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_yaml(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k}: {_yaml(x)}" for k, x in v.items()) + "}"
    return str(v)


# -- the page ------------------------------------------------------------------------------
def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _default_cell(fd: FieldDoc) -> str:
    if fd.section is not None:
        return f"[section](#{anchor(fd.section)})"
    if fd.default is REQUIRED:
        return "**required**"
    text = f"`{_yaml(fd.default)}`"
    if fd.default is None and fd.agent_default is not None:
        text += f" (the agent's: `{_yaml(fd.agent_default)}`)"
    return text


def _example_cell(fd: FieldDoc) -> str:
    if fd.section is not None or fd.example is None:
        return ""
    v = fd.example
    if isinstance(v, list) and len(v) > 3 and fd.name != "fixed_consultations":
        text = "[" + ", ".join(_yaml(x) for x in v[:2]) + ", ...]"
    else:
        text = _yaml(v)
    if len(text) > 60:
        text = text[:57] + "..."
    src = f" ({fd.example_source}.yaml)" if fd.example_in_file else ""
    return f"`{_cell(text)}`{src}"


def markdown(heading_level: int = 2) -> str:
    """The reference of every field, one table per section."""
    secs = sections()
    h = "#" * heading_level
    lines = []
    for s in secs:
        title = "Top level" if not s.path else f"`{s.path}`"
        lines += [f"{h} {title} {{#{s.anchor}}}", ""]
        if s.doc:
            lines += [s.doc.replace("\n", " "), ""]
        lines += [
            "| field | type | unit | range | default | example | description |",
            "| --- | --- | --- | --- | --- | --- | --- |",
        ]
        for f in s.fields:
            name = f"[`{f.name}`](#{anchor(f.section)})" if f.section else f"`{f.name}`"
            lines.append(
                "| "
                + " | ".join(
                    [
                        name,
                        _cell(f.type),
                        _cell(f.unit),
                        _cell(f.range),
                        _cell(_default_cell(f)),
                        _example_cell(f),
                        _cell(f.description),
                    ]
                )
                + " |"
            )
        lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover
    print(markdown())
