"""Track geometry: a smooth closed centre line and the class of every ground point.

Numpy and SciPy only. The centre line is a periodic cubic spline through the control points
(parameterised by chord length), resampled every ``step`` metres of arc length. Lateral
offsets are signed, positive to the left of the driving direction. The ground classes are
kept in a raster (``resolution`` metres a cell) so that a ground point's class is one lookup;
the same raster, coloured, is the texture of the PyBullet ground, so the two renderers share
one picture of the road.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.spatial import cKDTree

from marl_attn.world.palette import GRASS, LINE, MARKER, ROAD, SKY


@dataclass(frozen=True)
class TrackSpec:
    """The numbers a track is built from (a plain, hashable copy of the scenario's section)."""

    control_points: tuple[tuple[float, float], ...]
    lanes: int = 2
    lane_width: float = 0.11
    line_width: float = 0.012
    centre_line: str = "dashed"
    dash_length: float = 0.05
    dash_gap: float = 0.05
    markers: bool = True
    marker_spacing: float = 0.40
    marker_size: float = 0.03
    marker_gap: float = 0.02
    margin: float = 1.0
    resolution: float = 0.0025

    @classmethod
    def from_model(cls, track) -> TrackSpec:
        """From a :class:`marl_attn.scenario.Track`."""
        return cls(
            control_points=tuple((float(x), float(y)) for x, y in track.control_points),
            lanes=track.lanes,
            lane_width=track.lane_width,
            line_width=track.line_width,
            centre_line=track.centre_line,
            dash_length=track.dash_length,
            dash_gap=track.dash_gap,
            markers=track.markers.enabled,
            marker_spacing=track.markers.spacing,
            marker_size=track.markers.size,
            marker_gap=track.markers.gap,
            margin=track.margin,
            resolution=track.resolution,
        )

    @property
    def half_width(self) -> float:
        return self.lanes * self.lane_width / 2.0


@dataclass(slots=True)
class Projection:
    """The nearest centre-line point to a ground point."""

    arc_length: float  # [m] along the centre line, in [0, length)
    lateral: float  # [m] signed offset, + to the left
    heading: float  # [rad] direction of the road there
    curvature: float  # [1/m] signed, + for a left turn
    index: int  # index of the nearest sample (a hint for the next query)


class Track:
    """A closed road: centre-line queries and the class raster."""

    def __init__(self, spec: TrackSpec, step: float = 0.002):
        self.spec = spec
        self.half_width = spec.half_width
        pts = np.asarray(spec.control_points, dtype=float)
        closed = np.vstack([pts, pts[:1]])
        chord = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(closed, axis=0), axis=1))]
        spline = CubicSpline(chord, closed, bc_type="periodic")
        # Arc length by dense integration, then resample uniformly in arc length.
        t = np.linspace(0.0, chord[-1], max(2000, int(chord[-1] / step) * 4), endpoint=False)
        d1 = spline(t, 1)
        speed = np.linalg.norm(d1, axis=1)
        dt = t[1] - t[0]
        s_of_t = np.r_[0.0, np.cumsum(speed) * dt]
        t_full = np.r_[t, chord[-1]]
        self.length = float(s_of_t[-1])
        n = max(16, int(round(self.length / step)))
        self.step = self.length / n
        self.s = np.arange(n) * self.step
        tt = np.interp(self.s, s_of_t, t_full)
        self.points = spline(tt)
        d1 = spline(tt, 1)
        d2 = spline(tt, 2)
        sp = np.linalg.norm(d1, axis=1)
        self.tangents = d1 / sp[:, None]
        self.normals = np.stack([-self.tangents[:, 1], self.tangents[:, 0]], axis=1)
        self.headings = np.arctan2(self.tangents[:, 1], self.tangents[:, 0])
        self.curvature = (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / sp**3
        # Plain floats per sample for scalar queries (numpy scalar indexing is slow).
        self._rows = np.column_stack(
            [self.points, self.tangents, self.s, self.headings, self.curvature]
        ).tolist()
        self._curv_cum = np.r_[0.0, np.cumsum(np.r_[self.curvature, self.curvature])].tolist()
        self._tree = cKDTree(self.points)
        m = spec.margin + self.half_width
        lo = self.points.min(0) - m
        hi = self.points.max(0) + m
        self._bounds = (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))
        self._raster: np.ndarray | None = None
        self._inside: np.ndarray | None = None

    # -- centre line -------------------------------------------------------------------
    def lane_offset(self, lane: int) -> float:
        """[m] lateral offset of a lane's centre; lane 0 is the rightmost."""
        lw = self.spec.lane_width
        return -self.half_width + (lane + 0.5) * lw

    def pose_at(self, arc_length: float, lateral: float = 0.0) -> tuple[float, float, float]:
        """(x, y, heading) at an arc length and lateral offset, interpolated between samples."""
        s = arc_length % self.length
        f = s / self.step
        i = int(f) % len(self.s)
        j = (i + 1) % len(self.s)
        w = f - int(f)
        p = (1 - w) * self.points[i] + w * self.points[j]
        tan = (1 - w) * self.tangents[i] + w * self.tangents[j]
        tan = tan / math.hypot(tan[0], tan[1])
        x = p[0] - tan[1] * lateral
        y = p[1] + tan[0] * lateral
        return float(x), float(y), math.atan2(tan[1], tan[0])

    def project(self, x: float, y: float, hint: int | None = None) -> Projection:
        """The nearest centre-line point; ``hint`` (a previous index) makes it a local search.

        With a hint, the search walks along the samples while the distance falls (a robot
        moves a few samples per control period); far from the road it asks the k-d tree.
        """
        if hint is not None:
            rows = self._rows
            n = len(rows)
            i = hint % n
            px, py = rows[i][0] - x, rows[i][1] - y  # squared distances inline (no calls)
            d = px * px + py * py
            for step in (1, -1):
                j = (i + step) % n
                px, py = rows[j][0] - x, rows[j][1] - y
                dj = px * px + py * py
                if dj < d:
                    for _ in range(400):
                        i, d = j, dj
                        j = (i + step) % n
                        px, py = rows[j][0] - x, rows[j][1] - y
                        dj = px * px + py * py
                        if dj >= d:
                            break
                    break
            if d <= (self.half_width + 0.25) ** 2:
                return self._refine(x, y, i)
        _, i = self._tree.query((x, y))
        return self._refine(x, y, int(i))

    def _refine(self, x: float, y: float, i: int) -> Projection:
        px, py, tx, ty, s0, head, curv = self._rows[i]
        dx, dy = x - px, y - py
        along = dx * tx + dy * ty
        lateral = -dx * ty + dy * tx
        return Projection((s0 + along) % self.length, lateral, head, curv, i)

    def project_many(self, xy: np.ndarray, upper: float = np.inf) -> tuple[np.ndarray, ...]:
        """Vectorised projection of (N, 2) points: (arc length, lateral, index).

        Points farther than ``upper`` from the centre line get index -1 and NaN offsets.
        """
        dist, idx = self._tree.query(xy, distance_upper_bound=upper, workers=-1)
        ok = np.isfinite(dist)
        s = np.full(len(xy), np.nan)
        lat = np.full(len(xy), np.nan)
        i = idx[ok]
        d = xy[ok] - self.points[i]
        t = self.tangents[i]
        s[ok] = (self.s[i] + (d * t).sum(1)) % self.length
        lat[ok] = -d[:, 0] * t[:, 1] + d[:, 1] * t[:, 0]
        out_idx = np.where(ok, idx, -1)
        return s, lat, out_idx

    def curvature_ahead(self, arc_length: float, distance: float) -> float:
        """[1/m] mean signed curvature over the next ``distance`` metres of road."""
        n = len(self.s)
        i0 = int(arc_length / self.step) % n
        k = min(n, max(1, int(distance / self.step)))
        c = self._curv_cum  # cumulative sums over two laps: any window is one difference
        return (c[i0 + k] - c[i0]) / k

    @property
    def min_radius(self) -> float:
        """[m] the smallest radius of curvature of the centre line."""
        return float(1.0 / max(np.abs(self.curvature).max(), 1e-9))

    def self_overlaps(self, clearance: float = 0.0) -> list[tuple[float, float]]:
        """Places where the road band (half width + clearance) meets another part of itself."""
        reach = 2.0 * (self.half_width + clearance)
        pairs = self._tree.query_pairs(reach, output_type="ndarray")
        if len(pairs) == 0:
            return []
        gap = np.abs(self.s[pairs[:, 0]] - self.s[pairs[:, 1]])
        gap = np.minimum(gap, self.length - gap)
        # Neighbours along a smooth curve are always close; only far-apart arcs overlap.
        far = gap > math.pi * (self.half_width + clearance) + 2 * self.step
        bad = pairs[far]
        if len(bad) == 0:
            return []
        # one place per 0.2 m, in the order found (each point once: a crossing has many pairs)
        first, at = np.unique(bad[:, 0], return_index=True)
        out, seen = [], np.empty((0, 2))
        for i in first[np.argsort(at)]:
            p = self.points[i]
            if not len(seen) or np.hypot(*(seen - p).T).min() > 0.2:
                seen = np.vstack([seen, p])
                out.append((float(p[0]), float(p[1])))
        return out

    # -- ground classes ----------------------------------------------------------------
    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(x0, y0, x1, y1) [m] of the class raster: the road's box plus the margin."""
        return self._bounds

    def _ensure_raster(self) -> None:
        if self._raster is None:
            self._raster, self._inside = _raster_for(self.spec)
            self._flat = self._raster.ravel()
            self._flat_inside = self._inside.ravel()
            self._ny, self._nx = self._raster.shape
            self._origin = np.array(self._bounds[:2])
            self._limit = np.array([self._nx, self._ny], dtype=np.uintp)
            self._flat_of = np.array([1, self._nx], dtype=np.intp)  # (col, row) -> flat index

    @property
    def raster_flat(self) -> np.ndarray:
        """The raster as one flat array (index: row * nx + col)."""
        self._ensure_raster()
        return self._flat

    @property
    def raster(self) -> np.ndarray:
        """(ny, nx) uint8 ground classes; row k is y0 + (k + 0.5) * resolution."""
        self._ensure_raster()
        return self._raster

    @property
    def inside(self) -> np.ndarray:
        """(ny, nx) bool: the cell is within the road boundary (|lateral| <= half width)."""
        self._ensure_raster()
        return self._inside

    def cells(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Flat raster index of (N, 2) points, and which fall inside (None: all of them)."""
        self._ensure_raster()
        x0, y0, _, _ = self._bounds
        inv = 1.0 / self.spec.resolution
        return self.cells_scaled((xy[..., 0] - x0) * inv, (xy[..., 1] - y0) * inv)

    def cells_scaled(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Like :meth:`cells` for points already in raster units (column u, row v)."""
        self._ensure_raster()
        # Truncation rounds towards zero: points just below x0 or y0 land on cell 0, which is
        # grass at least a margin away from the road, so no class is misread.
        col = u.astype(np.intp)
        row = v.astype(np.intp)
        ok = (col.view(np.uintp) < self._nx) & (row.view(np.uintp) < self._ny)
        flat = row * self._nx
        flat += col
        if ok.all():
            return flat, None
        flat[~ok] = 0
        return flat, ok

    def classify(self, xy: np.ndarray) -> np.ndarray:
        """Ground class of (..., 2) points; outside the raster nothing is there (``SKY``)."""
        return self.classify_cells(*self.cells(xy))

    def classify_cells(self, flat: np.ndarray, ok: np.ndarray | None) -> np.ndarray:
        """Classes of the cells from :meth:`cells` (``SKY`` where not ``ok``)."""
        out = self._flat[flat]
        if ok is not None:
            out[~ok] = SKY
        return out

    def inside_fraction(self, xy: np.ndarray) -> float:
        """Fraction of the (N, 2) points that lie within the road boundary."""
        self._ensure_raster()
        # The cells of :meth:`cells`, both coordinates at once; all in the raster is the rule.
        cr = ((xy - self._origin) * (1.0 / self.spec.resolution)).astype(np.intp)
        if (cr.view(np.uintp) < self._limit).all():
            inside = self._flat_inside[cr @ self._flat_of]
            return float(np.count_nonzero(inside)) / len(cr)
        flat, ok = self.cells(xy)
        inside = self._flat_inside[flat]
        if ok is not None:
            inside &= ok
        return float(np.count_nonzero(inside)) / len(flat)


@lru_cache(maxsize=8)
def _raster_for(spec: TrackSpec) -> tuple[np.ndarray, np.ndarray]:
    track = Track(spec)
    x0, y0, x1, y1 = track.bounds
    res = spec.resolution
    nx = int(math.ceil((x1 - x0) / res))
    ny = int(math.ceil((y1 - y0) / res))
    raster = np.full((ny, nx), GRASS, dtype=np.uint8)
    inside = np.zeros((ny, nx), dtype=bool)
    hw = spec.half_width
    reach = hw + (spec.marker_gap + spec.marker_size if spec.markers else 0.0) + 2 * res
    # Only cells near the centre line can be anything but grass: find them row band by band.
    xs = x0 + (np.arange(nx) + 0.5) * res
    for r0 in range(0, ny, 256):
        rows = np.arange(r0, min(ny, r0 + 256))
        ys = y0 + (rows + 0.5) * res
        gx, gy = np.meshgrid(xs, ys)
        xy = np.stack([gx.ravel(), gy.ravel()], axis=1)
        s, lat, idx = track.project_many(xy, upper=reach)
        near = idx >= 0
        if not near.any():
            continue
        cls = np.full(len(xy), GRASS, dtype=np.uint8)
        a = np.abs(lat[near])
        sn = s[near]
        c = np.full(a.shape, GRASS, dtype=np.uint8)
        on_road = a <= hw
        c[on_road] = ROAD
        c[on_road & (a >= hw - spec.line_width)] = LINE
        centre = a <= spec.line_width / 2.0
        if spec.centre_line == "dashed":
            centre &= (sn % (spec.dash_length + spec.dash_gap)) < spec.dash_length
        c[centre] = LINE
        if spec.markers:
            m_lo = hw + spec.marker_gap
            band = (a >= m_lo) & (a <= m_lo + spec.marker_size)
            c[band & ((sn % spec.marker_spacing) < spec.marker_size)] = MARKER
        cls[near] = c
        ins = np.zeros(len(xy), dtype=bool)
        ins[near] = on_road
        raster[rows[0] : rows[-1] + 1] = cls.reshape(len(rows), nx)
        inside[rows[0] : rows[-1] + 1] = ins.reshape(len(rows), nx)
    raster.setflags(write=False)
    inside.setflags(write=False)
    return raster, inside
