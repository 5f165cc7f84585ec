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
import pybullet as p

from marl_attn.world.palette import N_CLASSES, OBSTACLE, SKY, STATE_CLASSES, classify_rgb
from marl_attn.world.track import Track

REGIONS = ("MN", "LN", "RN", "MF", "LF", "RF")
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
        self.ground_xy = self.mount[None, :2] + np.where(self.ground_ok, t, 0.0)[:, None] * (
            self.rays[:, :2]
        )
        # How far from the lens anything can be seen: the farthest ground hit, or the far
        # clip if some ray misses the ground.
        horiz = np.hypot(self.ground_xy[:, 0] - self.mount[0], self.ground_xy[:, 1] - self.mount[1])
        self.reach = float(horiz.max()) if self.ground_ok.all() else self.far
        self.left = np.array([0.0, 1.0, 0.0])
        self._fx = (w / 2) / math.tan(self.fov / 2)
        self._fy = (h / 2) / math.tan(self.vfov / 2)
        self.region_id = self._regions().ravel()
        self.region_sizes = np.bincount(self.region_id, minlength=6).astype(float)
        self._region_base = self.region_id * N_CLASSES
        self._inv_sizes = 1.0 / self.region_sizes[:, None]
        assert STATE_CLASSES == tuple(range(len(STATE_CLASSES)))  # sliced, not indexed

    def _regions(self) -> np.ndarray:
        w, h = self.width, self.height
        col = np.arange(w)
        third = np.where(col < round(w / 3), 1, np.where(col < round(2 * w / 3), 0, 2))
        row = np.arange(h)
        far = (row < self.near_far_row).astype(int) * 3
        return far[:, None] + third[None, :]  # 0 MN, 1 LN, 2 RN, 3 MF, 4 LF, 5 RF

    def lens_world(self, x: float, y: float, yaw: float) -> np.ndarray:
        """The lens position in the world for a robot ground pose."""
        c, s = math.cos(yaw), math.sin(yaw)
        mx, my, mz = self.mount
        return np.array([x + c * mx - s * my, y + s * mx + c * my, mz])

    def region_fractions(self, classes: np.ndarray) -> np.ndarray:
        """(6, 4) fractions of road, line, obstacle, grass per region (MN, LN, RN, MF, LF, RF)."""
        counts = np.bincount(self._region_base + classes.ravel(), minlength=6 * N_CLASSES)
        return counts.reshape(6, N_CLASSES)[:, : len(STATE_CLASSES)] * self._inv_sizes


class AnalyticRenderer:
    """Class maps by ray casting in numpy: the ground raster and the obstacles' boxes."""

    def __init__(self, model: CameraModel, track: Track):
        self.model = model
        self.track = track
        self._inv = 1.0 / track.spec.resolution
        self._gx = model.ground_xy[:, 0] * self._inv
        self._gy = model.ground_xy[:, 1] * self._inv
        miss = np.flatnonzero(~model.ground_ok)
        self._miss = miss if len(miss) else None

    def render(self, x: float, y: float, yaw: float, boxes: list[Box]) -> np.ndarray:
        """(H, W) uint8 class map seen from a robot ground pose."""
        m = self.model
        c, s = math.cos(yaw), math.sin(yaw)
        # Ground hits straight into raster units: one rotation, one shift.
        x0, y0, _, _ = self.track.bounds
        u = self._gx * c - self._gy * s
        u += (x - x0) * self._inv
        v = self._gx * s + self._gy * c
        v += (y - y0) * self._inv
        classes = self.track.classify_cells(*self.track.cells_scaled(u, v))
        if self._miss is not None:
            classes[self._miss] = SKY
        if boxes:
            lens = m.lens_world(x, y, yaw)
            for b in boxes:
                if math.hypot(b.x - lens[0], b.y - lens[1]) > m.reach + 1.5 * b.half_size:
                    continue
                pix = self._candidates(x, y, c, s, b)
                if pix is None:
                    continue
                hit = self._box_hits(lens, c, s, b, pix)
                classes[hit] = OBSTACLE
        return classes.reshape(m.height, m.width)

    def _candidates(self, x: float, y: float, c: float, s: float, b: Box) -> np.ndarray | None:
        """Pixels that may see the box: its corners' image rectangle (all, if it is at the lens)."""
        m = self.model
        h = b.half_size
        cb, sb = math.cos(b.yaw), math.sin(b.yaw)
        cx = b.x + np.array([h, h, -h, -h]) * cb - np.array([h, -h, h, -h]) * sb
        cy = b.y + np.array([h, h, -h, -h]) * sb + np.array([h, -h, h, -h]) * cb
        # Corners in the robot frame, relative to the lens.
        qx = c * (cx - x) + s * (cy - y) - m.mount[0]
        qy = -s * (cx - x) + c * (cy - y) - m.mount[1]
        qx = np.concatenate([qx, qx])
        qy = np.concatenate([qy, qy])
        qz = np.array([-m.mount[2]] * 4 + [b.height - m.mount[2]] * 4)
        depth = qx * m.axis[0] + qz * m.axis[2]
        if depth.max() <= m.near:
            return None  # wholly behind the lens
        if depth.min() <= m.near:
            return np.arange(m.width * m.height)
        col = -qy / depth * m._fx + m.width / 2
        row = -(qx * m.up[0] + qz * m.up[2]) / depth * m._fy + m.height / 2
        c0, c1 = max(0, int(col.min()) - 1), min(m.width - 1, int(col.max()) + 1)
        r0, r1 = max(0, int(row.min()) - 1), min(m.height - 1, int(row.max()) + 1)
        if c0 > c1 or r0 > r1:
            return None
        return (np.arange(r0, r1 + 1)[:, None] * m.width + np.arange(c0, c1 + 1)).ravel()

    def _box_hits(
        self, lens: np.ndarray, c: float, s: float, b: Box, pix: np.ndarray
    ) -> np.ndarray:
        """Those of ``pix`` whose ray meets the box before the ground (slab method)."""
        m = self.model
        rays = m.rays[pix]
        # Rays in the world, then in the box's frame.
        rx = c * rays[:, 0] - s * rays[:, 1]
        ry = s * rays[:, 0] + c * rays[:, 1]
        rz = rays[:, 2]
        cb, sb = math.cos(b.yaw), math.sin(b.yaw)
        ox, oy = lens[0] - b.x, lens[1] - b.y
        o = np.array([cb * ox + sb * oy, -sb * ox + cb * oy, lens[2]])
        dx = cb * rx + sb * ry
        dy = -sb * rx + cb * ry
        lo = np.array([-b.half_size, -b.half_size, 0.0])
        hi = np.array([b.half_size, b.half_size, b.height])
        tmin = np.full(len(rx), -np.inf)
        tmax = np.full(len(rx), np.inf)
        with np.errstate(divide="ignore", invalid="ignore"):
            for axis, d in enumerate((dx, dy, rz)):
                t1 = (lo[axis] - o[axis]) / d
                t2 = (hi[axis] - o[axis]) / d
                parallel = np.abs(d) < 1e-12
                inside = (o[axis] >= lo[axis]) & (o[axis] <= hi[axis])
                a = np.where(parallel, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
                z = np.where(parallel, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
                tmin = np.maximum(tmin, a)
                tmax = np.minimum(tmax, z)
        t_enter = np.maximum(tmin, m.near)
        hit = (tmax >= t_enter) & (t_enter <= m.far) & (t_enter < m.ground_t[pix])
        return pix[hit]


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
        """(H, W) uint8 class map; ``boxes`` is ignored (the scene holds the obstacles)."""
        rgb, seg = self.frame(x, y, yaw)
        classes = classify_rgb(rgb)
        classes[seg < 0] = SKY
        return classes
