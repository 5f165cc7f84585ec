"""Geometric checks of a validated scenario: what no single field can know on its own.

:func:`check` builds the road (:class:`marl_attn.world.track.Track`) and returns one message
per problem, each ``field.path: what is wrong and the fix (got VALUE)``:

- the road's extent: the control points must fit in a ``MAX_EXTENT`` square, and the ground
  raster (which grows with the road's area over ``track.resolution`` squared) must hold at
  most ``MAX_RASTER_CELLS`` cells;
- the road meeting itself: two parts of road, each with its markers, must not touch
  (``Track.self_overlaps`` with the markers' reach as the clearance); reported at the
  nearest control point, with the (x, y) of the place;
- curves: on every curve the inner lane's centre (``track.min_radius - lane_width/2`` at the
  tightest) must be no tighter than the robot's tightest forward turn in that direction,
  ``R = (AXLE/2) |wl + wr| / |wr - wl|`` over its motor actions with ``wl != wr``
  (actions that drive backwards, ``wl + wr < 0``, are left out); and the centre line's
  radius must exceed the road's half width, or the inner edge folds over itself;
- obstacles: on an existing lane, the body (``BODY_RADIUS``) within the road's half width at
  ``lane_offset(lane) + offset``, and not on the robot's start pose or another obstacle
  (centres at least ``2 BODY_RADIUS + CONTACT_MARGIN`` apart, from ``Track.pose_at``).

An arc length beyond the track's length is allowed: it wraps around, the way
``Track.pose_at`` reads it (a start at 10 m on a 7 m road is the point at 3 m), so it is not a
problem here. Moving obstacles that share a lane at different speeds are not checked: how
they meet is the world's business.

Units: metres, radians.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from marl_attn.scenario.models import Scenario
from marl_attn.world.epuck import AXLE, BODY_RADIUS, MOTOR_ACTIONS
from marl_attn.world.track import Track, TrackSpec

CONTACT_MARGIN = 0.01  # [m] free space demanded between two robot bodies at the start
MAX_EXTENT = 20.0  # [m] side of the square the control points must fit in
MAX_RASTER_CELLS = 200e6  # cells of the ground raster (1 byte each, and 1 for "on the road")
MAX_PLACES = 5  # at most this many lines for one kind of problem
STRAIGHT = 10.0  # [m] a centre-line radius above this counts as straight road

_NO_VALUE = object()


class Problem(NamedTuple):
    """One problem: where (a field path as in pydantic's ``loc``), what, and the value there."""

    loc: tuple[str | int, ...]
    message: str
    value: object = _NO_VALUE

    def line(self) -> str:
        """``field.path: message (got VALUE)``."""
        return format_problem(self.loc, self.message, self.value)


def dotted(loc: tuple[str | int, ...]) -> str:
    """A field path for people: ``("obstacles", 1, "lane")`` -> ``obstacles[1].lane``."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else str(part)
    return out or "(top level)"


def show(value: object, limit: int = 60) -> str:
    """A short, YAML-like rendering of a value given in a file (strings quoted)."""
    text = _show(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _show(value: object, depth: int = 0) -> str:
    if depth > 4:
        return "..."
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "null"
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_show(v, depth + 1) for v in value[:8]) + "]"
    if isinstance(value, dict):
        items = list(value.items())[:8]
        return "{" + ", ".join(f"{k}: {_show(v, depth + 1)}" for k, v in items) + "}"
    return str(value)


def format_problem(loc: tuple[str | int, ...], message: str, value: object = _NO_VALUE) -> str:
    """``field.path: message (got VALUE)``; without a value, no ``(got ...)``."""
    got = "" if value is _NO_VALUE else f" (got {show(value)})"
    return f"{dotted(loc)}: {message}{got}"


def check(scenario: Scenario) -> list[str]:
    """Problem messages, ``field.path: message (got VALUE)``; empty when the scenario is fine."""
    return [p.line() for p in find_problems(scenario)]


def find_problems(scenario: Scenario) -> list[Problem]:
    """The problems of :func:`check` with their field paths as tuples (for line numbers)."""
    problems = _extent(scenario)
    if problems:
        return problems
    track = Track(TrackSpec.from_model(scenario.track))
    return _overlaps(scenario, track) + _curves(scenario, track) + _obstacles(scenario, track)


# -- the road ----------------------------------------------------------------------------
def _extent(scenario: Scenario) -> list[Problem]:
    pts = np.asarray(scenario.track.control_points, dtype=float)
    size = float((pts.max(0) - pts.min(0)).max())
    if size <= MAX_EXTENT:
        t = scenario.track
        side = (pts.max(0) - pts.min(0) + 2 * (t.margin + t.half_width)) / t.resolution
        cells = float(side[0] * side[1])
        if cells <= MAX_RASTER_CELLS:
            return []
        return [
            Problem(
                ("track", "resolution"),
                f"the ground raster would hold {cells / 1e6:,.0f} million cells of "
                f"{t.resolution:g} m, more than {MAX_RASTER_CELLS / 1e6:.0f} million; raise "
                "the resolution (or shrink the road or track.margin)",
                t.resolution,
            )
        ]
    return [
        Problem(
            ("track", "control_points"),
            f"the control points span {size:.1f} m; keep them within {MAX_EXTENT:.0f} m "
            "(the points are in metres)",
        )
    ]


def marker_clearance(scenario: Scenario) -> float:
    """[m] how far beyond the road's edge its markers reach (0 without markers)."""
    m = scenario.track.markers
    return m.gap + m.size if m.enabled else 0.0


def _nearest_point(scenario: Scenario, xy) -> int:
    pts = np.asarray(scenario.track.control_points, dtype=float)
    return int(np.argmin(np.hypot(pts[:, 0] - xy[0], pts[:, 1] - xy[1])))


def _at_point(scenario: Scenario, xy, message: str) -> Problem:
    k = _nearest_point(scenario, xy)
    return Problem(("track", "control_points", k), message, scenario.track.control_points[k])


def _overlaps(scenario: Scenario, track: Track) -> list[Problem]:
    clearance = marker_clearance(scenario)
    reach = 2.0 * (track.half_width + clearance)
    out = []
    for x, y in _clusters(track.self_overlaps(clearance), 2.0 * reach)[:MAX_PLACES]:
        out.append(
            _at_point(
                scenario,
                (x, y),
                f"the road meets another part of itself near {_xy(x, y)} m: two parts "
                f"of road with their markers need {reach:.2f} m between their centre lines; "
                "move the control points there apart",
            )
        )
    return out


def _clusters(places: list[tuple[float, float]], radius: float) -> list[tuple[float, float]]:
    """The first of each group of places within ``radius`` [m] of one already kept."""
    kept: list[tuple[float, float]] = []
    for p in places:
        if all(math.dist(p, q) > radius for q in kept):
            kept.append(p)
    return kept


def _xy(x: float, y: float) -> str:
    """``(x, y)`` to the centimetre, without a minus sign on zero."""
    return f"({x:.2f}, {y:.2f})".replace("-0.00", "0.00")


def turning_radius(wheels: tuple[float, float]) -> float:
    """[m] radius of the robot's centre path for wheel speeds (left, right); inf if straight."""
    wl, wr = wheels
    if wl == wr:
        return math.inf
    return (AXLE / 2.0) * abs(wl + wr) / abs(wr - wl)


def tightest_turns(scenario: Scenario) -> dict[int, tuple[float, str | None]]:
    """[m] the tightest forward turn of the motor actions, by direction (+1 left, -1 right).

    Each value is (radius, action name); (inf, None) when no action turns that way.
    """
    best: dict[int, tuple[float, str | None]] = {1: (math.inf, None), -1: (math.inf, None)}
    actions = scenario.robot.motor_actions
    for name in MOTOR_ACTIONS:
        wl, wr = getattr(actions, name)
        if wl == wr or wl + wr < 0:
            continue
        side = 1 if wr > wl else -1
        r = turning_radius((wl, wr))
        if r < best[side][0]:
            best[side] = (r, name)
    return best


def _runs(mask: np.ndarray) -> list[np.ndarray]:
    """Index arrays of the contiguous True runs of a circular mask."""
    if not mask.any():
        return []
    if mask.all():
        return [np.arange(len(mask))]
    start = int(np.argmin(mask))  # a False sample: no run crosses it
    order = (np.arange(len(mask)) + start) % len(mask)
    m = mask[order]
    edges = np.flatnonzero(np.diff(np.r_[0, m.astype(int), 0]))
    return [order[a:b] for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _curves(scenario: Scenario, track: Track) -> list[Problem]:
    turns = tightest_turns(scenario)
    inner = track.half_width - scenario.track.lane_width / 2.0  # inner lane centre offset
    k = track.curvature
    radius = 1.0 / np.maximum(np.abs(k), 1e-12)
    side = np.where(k >= 0, 1, -1)
    need = np.minimum(np.where(side > 0, turns[1][0], turns[-1][0]) + inner, STRAIGHT)
    bad = (radius < need) | (radius <= track.half_width)
    out = []
    for run in _runs(bad)[:MAX_PLACES]:
        i = int(run[np.argmin(radius[run])])
        out.append(_curve_problem(scenario, track, i, turns, inner))
    return out


def _curve_problem(scenario, track, i: int, turns, inner: float) -> Problem:
    r = float(1.0 / max(abs(track.curvature[i]), 1e-12))
    s = int(np.sign(track.curvature[i])) or 1
    word = "left" if s > 0 else "right"
    x, y = (float(v) for v in track.points[i])
    where = f"the {word} curve near {_xy(x, y)} m (arc length {track.s[i]:.2f} m)"
    if r <= track.half_width:
        msg = (
            f"{where} has a centre-line radius of {r:.3f} m, not more than the road's half "
            f"width {track.half_width:.3f} m, so its inner edge folds; "
            "move the control points there apart"
        )
        return _at_point(scenario, (x, y), msg)
    tight, name = turns[s]
    if name is None:
        msg = (
            f"{where} cannot be followed: no motor action turns {word} "
            f"(robot.motor_actions); give one a faster {'right' if s > 0 else 'left'} wheel"
        )
        return _at_point(scenario, (x, y), msg)
    msg = (
        f"{where} has a radius of {r - inner:.3f} m at the inner lane's centre, tighter "
        f"than the robot's tightest {word} turn of {tight:.3f} m "
        f"(robot.motor_actions.{name}); widen the curve (centre-line radius at least "
        f"{tight + inner:.3f} m) by moving the control points there apart"
    )
    return _at_point(scenario, (x, y), msg)


# -- obstacles ---------------------------------------------------------------------------
def _obstacles(scenario: Scenario, track: Track) -> list[Problem]:
    out: list[Problem] = []
    start = scenario.robot.start
    placed: list[tuple[int, tuple[float, float]]] = []
    for i, ob in enumerate(scenario.obstacles):
        problem = _off_road(scenario, track, i)
        if problem is not None:
            out.append(problem)
            continue
        xy = track.pose_at(ob.arc_length, track.lane_offset(ob.lane) + ob.offset)[:2]
        # the robot's start nearest the obstacle (with a jitter: anywhere on its stretch)
        ahead = (ob.arc_length - start.arc_length + track.length / 2) % track.length
        j = start.jitter.arc_length
        shift = float(np.clip(ahead - track.length / 2, -j, j))
        robot = track.pose_at(start.arc_length + shift, track.lane_offset(start.lane))[:2]
        out += _contacts(scenario, i, xy, robot, placed)
        placed.append((i, xy))
    return out


def _off_road(scenario: Scenario, track: Track, i: int) -> Problem | None:
    ob = scenario.obstacles[i]
    lanes = scenario.track.lanes
    if ob.lane >= lanes:
        return Problem(
            ("obstacles", i, "lane"),
            f"lane {ob.lane} does not exist; the road has lanes 0..{lanes - 1}",
            ob.lane,
        )
    centre = track.lane_offset(ob.lane)
    lateral = centre + ob.offset
    room = track.half_width - BODY_RADIUS
    if abs(lateral) <= room + 1e-9:
        return None
    return Problem(
        ("obstacles", i, "offset"),
        f"puts the obstacle's body {abs(lateral) - room:.3f} m beyond the road's edge "
        f"(lateral {lateral:+.3f} m, half width {track.half_width:.3f} m); on lane {ob.lane} "
        f"keep offset between {-room - centre:+.3f} and {room - centre:+.3f} m",
        ob.offset,
    )


def _contacts(scenario: Scenario, i: int, xy, robot, placed) -> list[Problem]:
    ob = scenario.obstacles[i]
    limit = 2.0 * BODY_RADIUS + CONTACT_MARGIN
    out = []
    jittered = scenario.robot.start.jitter.arc_length > 0
    where = "the stretch the robot may start on (robot.start and its jitter)"
    others = [(where if jittered else "the robot's start pose (robot.start)", robot)]
    others += [(f"obstacles[{j}]", other) for j, other in placed]
    for label, other in others:
        d = math.dist(xy, other)
        if d < limit:
            out.append(
                Problem(
                    ("obstacles", i, "arc_length"),
                    f"the obstacle sits on {label}: their centres are {d:.3f} m apart, less "
                    f"than {limit:.3f} m; move it along the road or to the other lane",
                    ob.arc_length,
                )
            )
    return out
