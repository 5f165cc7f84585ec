"""The robot's camera: pinhole geometry, the six regions, and two renderers of a class map.

Image rows run top to bottom, columns left to right as the camera sees them. A pixel's ray
leaves the lens at the mount point; the optical axis points forward, tilted down by
``tilt``. Both renderers return the class of every pixel (see :mod:`palette`):

- :class:`AnalyticRenderer`: numpy only. On flat ground each pixel's ray meets the ground at
  a fixed point in the robot's frame (precomputed); per frame those points are moved to the
  world and looked up in the track's class raster, and rays are intersected with the other
  robots' boxes. No PyBullet rendering.
- :class:`PyBulletRenderer`: ``getCameraImage`` with TinyRenderer and flat lighting, each
  pixel classified by its nearest palette colour (the background is ``SKY``).

Regions: rows ``0 .. near_far_row - 1`` are far, the rest near; columns are split in thirds
(left, middle, right). Region order MN, LN, RN, MF, LF, RF.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from marl_attn.world.bullet import pybullet as p
from marl_attn.world.palette import N_CLASSES, OBSTACLE, SKY, STATE_CLASSES, classify_rgb
from marl_attn.world.track import Track

REGIONS = ("MN", "LN", "RN", "MF", "LF", "RF")
_SQRT2 = math.sqrt(2.0)
PIXEL_SHIFT = (1.0, 1.0)  # [NDC * size] the half-pixel correction of TinyRenderer's sampling


@dataclass(frozen=True)
class Box:
    """An obstacle's red bounding box on the ground: centre [m], heading [rad], size [m]."""

    x: float
    y: float
    yaw: float
    half_size: float
    height: float


class CameraModel:
    """Pinhole geometry of the robot's camera and its region layout."""

    def __init__(self, cam):
        """``cam``: a :class:`marl_attn.scenario.Camera`."""
        self.width, self.height = cam.width, cam.height
        self.fov, self.vfov = cam.fov, cam.vertical_fov
        self.mount = np.asarray(cam.mount, dtype=float)
        self._mount = tuple(float(v) for v in cam.mount)
        self.tilt = cam.tilt
        self.near, self.far = cam.near_clip, cam.far_clip
        self.near_far_row = cam.near_far_row
        w, h = self.width, self.height
        u = (np.arange(w) + 0.5 - w / 2) / (w / 2) * math.tan(self.fov / 2)  # + right
        v = (np.arange(h) + 0.5 - h / 2) / (h / 2) * math.tan(self.vfov / 2)  # + down
        uu, vv = np.meshgrid(u, v)
        ct, st = math.cos(self.tilt), math.sin(self.tilt)
        self.axis = np.array([ct, 0.0, -st])
        self.up = np.array([st, 0.0, ct])
        # Ray directions in the robot frame (x forward, y left, z up), optical depth 1.
        d = self.axis[None, None, :] - uu[..., None] * np.array([0.0, 1.0, 0.0])
        d = d - vv[..., None] * self.up[None, None, :]
        self.rays = d.reshape(-1, 3)
        dz = self.rays[:, 2]
        with np.errstate(divide="ignore"):
            t = np.where(dz < 0, self.mount[2] / -np.where(dz < 0, dz, -1.0), np.inf)
        self.ground_ok = (t >= self.near) & (t <= self.far)
        self.ground_t = np.where(self.ground_ok, t, np.inf)
        self.ground_xy = (
            self.mount[None, :2] + np.where(self.ground_ok, t, 0.0)[:, None] * (self.rays[:, :2])
        )
        # How far from the lens anything can be seen: the farthest ground hit, or the far
        # clip if some ray misses the ground.
        horiz = np.hypot(self.ground_xy[:, 0] - self.mount[0], self.ground_xy[:, 1] - self.mount[1])
        self.reach = float(horiz.max()) if self.ground_ok.all() else self.far
        self.left = np.array([0.0, 1.0, 0.0])
        self._fx = (w / 2) / math.tan(self.fov / 2)
        self._fy = (h / 2) / math.tan(self.vfov / 2)
        self.all_pixels = np.arange(w * h)
        self.pixel_grid = self.all_pixels.reshape(h, w)
        self.region_id = self._regions().ravel()
        self.region_sizes = np.bincount(self.region_id, minlength=6).astype(float)
        # bincount keys region * N_CLASSES + class, in uint8 (6 * 6 keys): the key array is
        # one uint8 addition; the state classes' counts are picked by one index array.
        assert 6 * N_CLASSES <= 256 and STATE_CLASSES == tuple(range(len(STATE_CLASSES)))
        self._region_base = (self.region_id * N_CLASSES).astype(np.uint8)
        self._state_keys = (np.arange(6)[:, None] * N_CLASSES + np.arange(4)).ravel()
        self._state_inv = np.repeat(1.0 / self.region_sizes, len(STATE_CLASSES))

    def _regions(self) -> np.ndarray:
        w, h = self.width, self.height
        col = np.arange(w)
        third = np.where(col < round(w / 3), 1, np.where(col < round(2 * w / 3), 0, 2))
        row = np.arange(h)
        far = (row < self.near_far_row).astype(int) * 3
        return far[:, None] + third[None, :]  # 0 MN, 1 LN, 2 RN, 3 MF, 4 LF, 5 RF

    def lens_world(self, x: float, y: float, yaw: float) -> tuple[float, float, float]:
        """The lens position in the world for a robot ground pose."""
        c, s = math.cos(yaw), math.sin(yaw)
        mx, my, mz = self._mount
        return (x + c * mx - s * my, y + s * mx + c * my, mz)

    def region_fractions(self, classes: np.ndarray) -> np.ndarray:
        """(6, 4) fractions of road, line, obstacle, grass per region (MN, LN, RN, MF, LF, RF)."""
        counts = np.bincount(self._region_base + classes.ravel(), minlength=6 * N_CLASSES)
        return (counts[self._state_keys] * self._state_inv).reshape(6, len(STATE_CLASSES))


class AnalyticRenderer:
    """Class maps by ray casting in numpy: the ground raster and the obstacles' boxes."""

    def __init__(self, model: CameraModel, track: Track):
        self.model = model
        self.track = track
        self._inv = 1.0 / track.spec.resolution
        self._g = model.ground_xy * self._inv
        self._gx = np.ascontiguousarray(self._g[:, 0])
        self._gy = np.ascontiguousarray(self._g[:, 1])
        ny, nx = track.raster.shape
        self._nx = nx
        self._raster_flat = track.raster_flat
        self._origin = track.bounds[:2]
        self._limits = (nx - 1.0, ny - 1.0)
        # The ground points' bounding box in the robot frame: if its four corners fall in the
        # raster, so does every point (the raster is a rectangle), and no per-pixel check is
        # needed. Quicker and enough almost always: the disc around the robot that holds
        # every ground point (its radius plus a cell of slack for rounding).
        lo, hi = self._g.min(0), self._g.max(0)
        self._corners = [(lo[0], lo[1]), (lo[0], hi[1]), (hi[0], lo[1]), (hi[0], hi[1])]
        self._radius = float(np.hypot(self._g[:, 0], self._g[:, 1]).max()) + 1.0
        miss = np.flatnonzero(~model.ground_ok)
        self._miss = miss if len(miss) else None
        # Per pixel, as (H, W) images: the rays' x and y and the ground hit's ray parameter.
        # A box is tested on the image rectangle of its corners: views, no index arrays.
        shape = (model.height, model.width)
        self._rx = np.ascontiguousarray(model.rays[:, 0].reshape(shape))
        self._ry = np.ascontiguousarray(model.rays[:, 1].reshape(shape))
        self._ground_t = model.ground_t.reshape(shape)
        self._all = (slice(0, model.height), slice(0, model.width))
        ax, up = model.axis.tolist(), model.up.tolist()  # plain floats: quicker scalar maths
        self._frame = (ax[0], ax[2], up[0], up[2], float(model.near))
        self._z_slabs: dict[float, tuple[np.ndarray, np.ndarray]] = {}

    def _hull_inside(self, c: float, s: float, off: tuple[float, float]) -> bool:
        nx1, ny1 = self._limits
        for gx, gy in self._corners:
            u = gx * c - gy * s + off[0]
            v = gx * s + gy * c + off[1]
            if not (0.0 <= u < nx1 and 0.0 <= v < ny1):
                return False
        return True

    def render(self, x: float, y: float, yaw: float, boxes: list[Box]) -> np.ndarray:
        """(H, W) uint8 class map seen from a robot ground pose.

        ``boxes``: the obstacles, anything with ``x, y, yaw, half_size, height``.
        """
        m = self.model
        c, s = math.cos(yaw), math.sin(yaw)
        # Ground hits straight into raster units: one rotation, one shift.
        x0, y0 = self._origin
        off = ((x - x0) * self._inv, (y - y0) * self._inv)
        gx, gy = self._gx, self._gy
        u = gx * c
        u -= gy * s
        u += off[0]
        v = gx * s
        v += gy * c
        v += off[1]
        r, (nx1, ny1) = self._radius, self._limits
        inside = r <= off[0] < nx1 - r and r <= off[1] < ny1 - r
        if inside or self._hull_inside(c, s, off):
            flat = v.astype(np.intp)
            flat *= self._nx
            flat += u.astype(np.intp)
            classes = self._raster_flat[flat]
        else:
            classes = self.track.classify_cells(*self.track.cells_scaled(u, v))
        if self._miss is not None:
            classes[self._miss] = SKY
        image = classes.reshape(m.height, m.width)
        lens = None
        for b in boxes:
            r = m.reach + 1.5 * b.half_size
            if (b.x - x) ** 2 + (b.y - y) ** 2 > r * r:
                continue
            win = self._candidates(x, y, c, s, b)
            if win is None:
                continue
            if lens is None:
                lens = m.lens_world(x, y, yaw)
            image[win][self._box_hits(lens, c, s, b, win)] = OBSTACLE
        return image

    def _candidates(self, x: float, y: float, c: float, s: float, b: Box) -> tuple | None:
        """(rows, cols) slices of the pixels that may see the box: its corners' image rectangle
        (the whole image, if it is at the lens)."""
        m = self.model
        h = b.half_size
        mx, my, mz = m._mount
        ax0, ax2, up0, up2, near = self._frame
        qz0, qz1 = -mz, b.height - mz
        # No corner is farther forward than the centre plus h * sqrt(2): if even that is
        # behind the near plane (with a margin for rounding), so are all eight corners.
        if ax0 >= 0.0:
            qx_max = c * (b.x - x) + s * (b.y - y) - mx + h * _SQRT2
            if qx_max * ax0 + max(qz0 * ax2, qz1 * ax2) < near - 1e-9:
                return None
        cb, sb = math.cos(b.yaw), math.sin(b.yaw)
        fx, fy, half_w, half_h = m._fx, m._fy, m.width / 2, m.height / 2
        cols, rows, behind = [], [], 0
        for ex, ey in ((h, h), (h, -h), (-h, h), (-h, -h)):
            wx = b.x + ex * cb - ey * sb - x
            wy = b.y + ex * sb + ey * cb - y
            qx = c * wx + s * wy - mx  # corner relative to the lens, robot frame
            qy = -s * wx + c * wy - my
            for qz in (qz0, qz1):
                depth = qx * ax0 + qz * ax2
                if depth <= near:
                    behind += 1
                    continue
                cols.append(-qy / depth * fx + half_w)
                rows.append(-(qx * up0 + qz * up2) / depth * fy + half_h)
        if behind == 8:
            return None  # wholly behind the lens
        if behind:
            return self._all
        c0, c1 = max(0, int(min(cols)) - 1), min(m.width - 1, int(max(cols)) + 1)
        r0, r1 = max(0, int(min(rows)) - 1), min(m.height - 1, int(max(rows)) + 1)
        if c0 > c1 or r0 > r1:
            return None
        return slice(r0, r1 + 1), slice(c0, c1 + 1)

    def _box_hits(self, lens: tuple, c: float, s: float, b: Box, win: tuple) -> np.ndarray:
        """Which pixels of the window ``win`` see the box before the ground (slab method)."""
        m = self.model
        rx, ry = self._rx[win], self._ry[win]
        # Rays and lens in the box's frame: the rays turn by the robot's yaw less the box's.
        rel = math.atan2(s, c) - b.yaw
        cr, sr = math.cos(rel), math.sin(rel)
        dx = cr * rx - sr * ry
        dy = sr * rx + cr * ry
        cb, sb = math.cos(b.yaw), math.sin(b.yaw)
        lx, ly = lens[0] - b.x, lens[1] - b.y
        ox, oy = cb * lx + sb * ly, -sb * lx + cb * ly
        h = b.half_size
        tz0, tz1 = self._z_slab(b.height)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / dx
            t1 = (-h - ox) * inv
            t2 = (h - ox) * inv
            tmin = np.maximum(np.minimum(t1, t2), tz0[win])
            tmax = np.minimum(np.maximum(t1, t2), tz1[win])
            inv = 1.0 / dy
            t1 = (-h - oy) * inv
            t2 = (h - oy) * inv
            np.maximum(tmin, np.minimum(t1, t2), out=tmin)
            np.minimum(tmax, np.maximum(t1, t2), out=tmax)
        np.maximum(tmin, m.near, out=tmin)
        return (tmax >= tmin) & (tmin <= m.far) & (tmin < self._ground_t[win])

    def _z_slab(self, height: float) -> tuple[np.ndarray, np.ndarray]:
        """Per pixel (an (H, W) image), the ray's parameter interval between z = 0 and
        z = height (cached)."""
        slab = self._z_slabs.get(height)
        if slab is None:
            m = self.model
            rz = m.rays[:, 2]
            with np.errstate(divide="ignore", invalid="ignore"):
                t1 = (0.0 - m.mount[2]) / rz
                t2 = (height - m.mount[2]) / rz
            flat = np.abs(rz) < 1e-12
            inside = 0.0 <= m.mount[2] <= height
            lo = np.where(flat, -np.inf if inside else np.inf, np.minimum(t1, t2))
            hi = np.where(flat, np.inf if inside else -np.inf, np.maximum(t1, t2))
            shape = (m.height, m.width)
            slab = self._z_slabs[height] = (lo.reshape(shape), hi.reshape(shape))
        return slab


class PyBulletRenderer:
    """Class maps from TinyRenderer frames of the world's PyBullet scene."""

    def __init__(self, model: CameraModel, client):
        self.model = model
        self.client = client
        m = model
        proj = list(
            client.computeProjectionMatrixFOV(
                math.degrees(m.vfov), m.width / m.height, m.near, m.far
            )
        )
        # TinyRenderer samples each pixel at its corner (x) and the corner below (y); move
        # the principal point half a pixel so that its samples fall on the pixel centres
        # where the analytic renderer casts its rays.
        proj[8] += PIXEL_SHIFT[0] / m.width
        proj[9] += PIXEL_SHIFT[1] / m.height
        self.projection = proj

    def frame(self, x: float, y: float, yaw: float) -> tuple[np.ndarray, np.ndarray]:
        """The raw (H, W, 3) RGB frame and (H, W) segmentation mask from a ground pose."""
        m = self.model
        c, s = math.cos(yaw), math.sin(yaw)
        lens = m.lens_world(x, y, yaw)
        ax = np.array([c * m.axis[0], s * m.axis[0], m.axis[2]])
        up = np.array([c * m.up[0], s * m.up[0], m.up[2]])
        lens = np.array(lens)
        view = self.client.computeViewMatrix(lens.tolist(), (lens + ax).tolist(), up.tolist())
        _, _, rgba, _, seg = self.client.getCameraImage(
            m.width,
            m.height,
            view,
            self.projection,
            renderer=p.ER_TINY_RENDERER,
            lightAmbientCoeff=1.0,
            lightDiffuseCoeff=0.0,
            lightSpecularCoeff=0.0,
            shadow=0,
        )
        rgb = np.reshape(np.asarray(rgba, dtype=np.uint8), (m.height, m.width, 4))[..., :3]
        return rgb, np.reshape(np.asarray(seg), (m.height, m.width))

    def render(self, x: float, y: float, yaw: float, boxes: list[Box] | None = None) -> np.ndarray:
        """(H, W) uint8 class map of the scene's frame.

        TinyRenderer culls back faces, so a lens inside another robot's red box (a robot
        pressed against another one) would see through it; every ray starts inside the box
        then, so the camera sees only the box: ``boxes`` is used for that test alone.
        """
        if boxes and any(_inside(self.model.lens_world(x, y, yaw), b) for b in boxes):
            return np.full((self.model.height, self.model.width), OBSTACLE, dtype=np.uint8)
        rgb, seg = self.frame(x, y, yaw)
        classes = classify_rgb(rgb)
        classes[seg < 0] = SKY
        return classes


def _inside(lens: tuple[float, float, float], b) -> bool:
    """Whether a point lies inside a box (x, y, yaw, half_size, height)."""
    c, s = math.cos(b.yaw), math.sin(b.yaw)
    dx, dy = lens[0] - b.x, lens[1] - b.y
    u, v = c * dx + s * dy, -s * dx + c * dy
    return abs(u) <= b.half_size and abs(v) <= b.half_size and 0.0 <= lens[2] <= b.height
