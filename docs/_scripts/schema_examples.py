"""Example values for the scenario reference page (:mod:`schema_tables`).

An example is, in this order: a value a bundled scenario sets (and differs from the default),
the agent's own default for a learner hyperparameter left null, a hand-picked value of
:data:`EXAMPLES`, the other choice of a boolean or a literal, or a number near the default
inside the range.
"""

from __future__ import annotations

import inspect
import math
import types
from dataclasses import dataclass
from typing import Annotated, Any, Literal, Union, get_args, get_origin

import annotated_types as at

REQUIRED = object()  # the default of a field that has none


@dataclass
class FieldDoc:
    """One field of a scenario file."""

    path: str  # dotted, list items as ``[]``: ``obstacles[].speed``
    name: str
    type: str
    unit: str
    range: str
    default: Any  # the value, ``REQUIRED`` or a Section for a sub-model
    description: str
    example: Any = None
    example_source: str = "paper"  # the bundled scenario the example is valid in
    example_in_file: bool = False  # the example is what that scenario's file says
    section: str | None = None  # the path of the sub-model's section, if it is one
    agent_default: Any = None  # for a null learner hyperparameter: what the agent uses

    @property
    def override_path(self) -> str:
        """The dotted override path that sets this field (list items: the first one)."""
        return self.path.replace("[]", "[0]")


#: Hand-picked examples where the generic rule would give a value that does not fit a road
#: (a 1 m offset leaves the road) or says little.
EXAMPLES: dict[str, Any] = {
    "learner.acl.calibration_penalty": 35.0,
    "learner.acl.max_consultations": 4,
    "learner.acl.relearn_passes": 3,
    "robot.start.heading": 0.1,
    "robot.start.arc_length": 2.0,
    "robot.start.lane": 1,
    "obstacles[].offset": 0.01,
    "obstacles[].arc_length": 3.0,
    "obstacles[].lane": 1,
    "obstacles[].speed": 0.03,
    "obstacles[].box_half_size": 0.06,
    "track.lane_width": 0.12,
    "track.resolution": 0.002,
    "track.margin": 0.5,
    "camera.mount": [0.037, 0.0, 0.03],
    "robot.motor_actions.fast": [6.0, 6.0],
    "robot.motor_actions.left": [3.0, 5.5],
    "robot.motor_actions.right": [5.5, 3.0],
    "robot.motor_actions.medium": [4.0, 4.0],
    "robot.motor_actions.slow": [2.0, 2.0],
    "camera.near_far_row": 12,
    "camera.width": 80,
    "camera.height": 60,
    "physics.time_step": 0.002,
    "physics.control_period": 0.1,
    "perception.latency": 0.05,
    "reward.max_speed": 0.1,
    "reward.bad_view_min_road": 0.4,
    "episode.laps": 1.0,
    "episode.max_motor_steps": 3000,
    "seed": 7,
    "phases.fixed_consultations": ["lde_mn", "lde_ir"],
    "phases.phase3_lde_episodes": 30,
    "phases.advisor_excursions.near_robot_probability": 0.1,
    "phases.advisor_excursions.stop_before": 2,
}

#: Learner sections and how their null fields are filled in (marl_attn.agents).
LEARNER_KINDS = {
    "learner.vision": "vision",
    "learner.ir": "ir",
    "learner.full_observer": "full_observer",
}


def _strip(ann):
    """(the type under Annotated, the constraints Annotated carries)."""
    meta: list = []
    while get_origin(ann) is Annotated:
        ann, *extra = get_args(ann)
        for e in extra:
            meta.extend(getattr(e, "metadata", [e]))
    return ann, meta


# -- picking an example ----------------------------------------------------------------------
def _bundled_raw() -> dict:
    """{name: the YAML data of a bundled scenario} (the text as written, not validated)."""
    import yaml

    from marl_attn.scenario import bundled_dir, bundled_scenarios

    out = {}
    for name in bundled_scenarios():
        try:
            out[name] = yaml.safe_load((bundled_dir() / f"{name}.yaml").read_text()) or {}
        except (OSError, yaml.YAMLError):
            continue
    order = ["paper", *sorted(n for n in out if n != "paper")]
    return {n: out[n] for n in order if n in out}


def _lookup(data, path: str):
    """The value at a dotted path (``[]``: the first list item that has it), or KeyError."""
    cur = data
    for part in path.split("."):
        item = part.endswith("[]")
        key = part[:-2] if item else part
        if not isinstance(cur, dict) or key not in cur:
            raise KeyError(path)
        cur = cur[key]
        if item:
            if not isinstance(cur, list) or not cur:
                raise KeyError(path)
            cur = cur[0]
    return cur


def _same(a, b) -> bool:
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return math.isclose(a, b)
    return a == b


def _example(fd: FieldDoc, info, ann, raw: dict):
    default = fd.default
    for name, data in raw.items():
        if fd.path == "obstacles[]" or "[]" not in fd.path:
            try:
                value = _lookup(data, fd.path)
            except KeyError:
                continue
        else:  # a list item's field: any item of that list that sets it
            head, tail = fd.path.split("[].", 1)
            try:
                items = _lookup(data, head)
            except KeyError:
                continue
            value = next(
                (
                    it[tail]
                    for it in items
                    if isinstance(it, dict) and tail in it and not _same(it[tail], default)
                ),
                None,
            )
            if value is None:
                continue
        if not _same(value, default):
            return value, name
    if fd.path in EXAMPLES:
        return EXAMPLES[fd.path], "paper"
    if default is None and fd.agent_default is not None:
        return fd.agent_default, "paper"
    base, meta = _strip(ann)
    meta = list(info.metadata) + meta
    if isinstance(default, bool):
        return (not default), "paper"
    choices = _choices(base)
    if choices:
        other = [c for c in choices if c is not None and not _same(c, default)]
        return (other[0] if other else default), "paper"
    if isinstance(default, (int, float)) and default is not REQUIRED:
        return _near(default, meta, isinstance(default, int), fd.unit), "paper"
    return (None if default is REQUIRED else default), "paper"


def _set_in(raw: dict, fd: FieldDoc) -> bool:
    """Whether the example's scenario file writes this value itself."""
    data = raw[fd.example_source]
    if "[]" in fd.path and fd.path != "obstacles[]":
        head, tail = fd.path.split("[].", 1)
        try:
            items = _lookup(data, head)
        except KeyError:
            return False
        return any(isinstance(i, dict) and _same(i.get(tail), fd.example) for i in items)
    try:
        return _same(_lookup(data, fd.path), fd.example)
    except KeyError:
        return False


def _choices(ann) -> list:
    origin = get_origin(ann)
    if origin is Literal:
        return list(get_args(ann))
    if origin in (Union, types.UnionType):
        out = []
        for a in get_args(ann):
            out += _choices(a)
        return out
    return []


def _fits(v, meta) -> bool:
    for m in meta:
        if (
            (isinstance(m, at.Ge) and not v >= m.ge)
            or (isinstance(m, at.Gt) and not v > m.gt)
            or (isinstance(m, at.Le) and not v <= m.le)
            or (isinstance(m, at.Lt) and not v < m.lt)
        ):
            return False
    return True


def _near(default, meta, integer: bool, unit: str = ""):
    """A round value near the default that fits the range (the default if none does)."""
    if default == 0:
        candidates = [0.01, -0.01] if unit == "m" and not integer else [1, 0.5, 0.1, -1, -0.5]
    else:
        candidates = [default * 2, default / 2, default * 1.5, default * 0.75]
    for c in candidates:
        c = int(round(c)) if integer else float(f"{c:.3g}")
        if not _same(c, default) and _fits(c, meta):
            return c
    return default


def _agent_default(section: str, name: str):
    """What the agent uses for a learner hyperparameter left null, or None if unknown."""
    try:
        if section in LEARNER_KINDS:
            from dataclasses import fields as dc_fields

            from marl_attn.agents.lde import DEFAULTS, LDEAgent
            from marl_attn.agents.learner import LearnerParams

            values = {f.name: f.default for f in dc_fields(LearnerParams)}
            values.update(_init_defaults(LDEAgent))
            values.update(DEFAULTS.get(LEARNER_KINDS[section], {}))
            return values.get(name)
        if section == "learner.acl":
            from marl_attn.agents.acl import ACLAgent

            return _init_defaults(ACLAgent).get(name)
    except (ImportError, AttributeError, TypeError):
        return None
    return None


def _init_defaults(cls) -> dict:
    sig = inspect.signature(cls.__init__)
    return {
        k: p.default
        for k, p in sig.parameters.items()
        if p.default is not inspect.Parameter.empty and not isinstance(p.default, tuple)
    }
