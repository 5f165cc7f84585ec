"""The eight IR proximity sensors ps0..ps7 (Webots ``E-puck.proto`` placements and table).

Each sensor casts one ray of the table's range (0.07 m) with ``rayTestBatch``; the hit
distance is divided by the reflection factor of what it hit (Webots:
f = 0.2 + 0.8 * red * (1 - 0.5 * roughness) * (1 - 0.5 * occlusion); the other robots are red,
so f = 1), looked up in the distance -> raw table with linear interpolation, and given
Gaussian noise with sigma = the table's fraction * value. A sensor that meets nothing reads
the table's last value. Raw readings lie in 0..4095; normalised ones are raw / 4095.
"""

from __future__ import annotations

import math

import numpy as np

SENSOR_Z = 0.033  # [m]
#: (x [m], y [m], heading [deg]) of ps0..ps7 in the robot frame.
SENSORS = np.array(
    [
        (0.030, -0.010, -17.2),
        (0.022, -0.025, -45.9),
        (0.000, -0.031, -90.0),
        (-0.030, -0.015, -151.5),
        (-0.030, 0.015, 151.2),
        (0.000, 0.031, 90.0),
        (0.022, 0.025, 45.8),
        (0.030, 0.010, 17.1),
    ]
)
#: distance [m], raw value, noise (sigma as a fraction of the value)
TABLE = np.array(
    [
        (0.000, 4095.0, 0.002),
        (0.005, 2133.33, 0.003),
        (0.010, 1465.73, 0.007),
        (0.015, 601.46, 0.0406),
        (0.020, 383.84, 0.01472),
        (0.030, 234.93, 0.0241),
        (0.040, 158.03, 0.0287),
        (0.050, 120.0, 0.04225),
        (0.060, 104.09, 0.03065),
        (0.070, 67.19, 0.04897),
    ]
)
RANGE = float(TABLE[-1, 0])
MAX_RAW = 4095.0
#: The farthest a sensor sits from the robot's centre [m].
SENSOR_REACH = float(np.hypot(SENSORS[:, 0], SENSORS[:, 1]).max())


def _ray_circle(start, end, client, body: int, radius: float, fallback: float) -> float:
    """[m] from ``start`` along the ray to the circle of ``body``'s cylinder (or fallback)."""
    (cx, cy, _), _ = client.getBasePositionAndOrientation(body)
    dx, dy = end[0] - start[0], end[1] - start[1]
    n = math.hypot(dx, dy)
    dx, dy = dx / n, dy / n
    ox, oy = start[0] - cx, start[1] - cy
    b = ox * dx + oy * dy
    disc = b * b - (ox * ox + oy * oy - radius * radius)
    if disc < 0.0:
        return fallback  # a grazing ray Bullet counted as a hit
    t = -b - math.sqrt(disc)
    return t if 0.0 <= t <= RANGE else fallback


def reflection_factor(red: float, roughness: float = 0.0, occlusion: float = 0.0) -> float:
    """Webots' reflection factor of a surface."""
    return 0.2 + 0.8 * red * (1.0 - 0.5 * roughness) * (1.0 - 0.5 * occlusion)


def lookup(distance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(raw value, noise fraction) at effective distances [m]; beyond range: the last row."""
    d = np.clip(distance, 0.0, RANGE)
    return np.interp(d, TABLE[:, 0], TABLE[:, 1]), np.interp(d, TABLE[:, 0], TABLE[:, 2])


class IRSensors:
    """Reads the eight sensors of one robot in one PyBullet client."""

    def __init__(self, client, robot: int, noise: bool, rng: np.random.Generator):
        self.client = client
        self.robot = robot
        self.noise = noise
        self.rng = rng
        self.factors: dict[int, float] = {}  # body id -> reflection factor (default 1)
        # body id -> radius [m] of a vertical cylinder whose distance is computed exactly
        self.cylinders: dict[int, float] = {}
        rad = np.radians(SENSORS[:, 2])
        self._local = SENSORS[:, :2]
        self._dirs = np.stack([np.cos(rad), np.sin(rad)], axis=1)
        self._idle = lookup(np.full(8, np.inf))
        self._ray_from, self._ray_to = np.full((8, 3), SENSOR_Z), np.full((8, 3), SENSOR_Z)
        self._idle_sigma = self._idle[0] * self._idle[1]

    def read(self, x: float, y: float, yaw: float, cast: bool = True) -> np.ndarray:
        """(8,) raw readings at a ground pose; ``cast=False`` when nothing is in range."""
        if cast:
            c, s = math.cos(yaw), math.sin(yaw)
            rot = np.array([[c, -s], [s, c]])
            start = self._local @ rot.T + (x, y)
            end = start + RANGE * (self._dirs @ rot.T)
            ray_from, ray_to = self._ray_from, self._ray_to  # z is the sensors' height
            ray_from[:, :2] = start
            ray_to[:, :2] = end
            hits = self.client.rayTestBatch(ray_from.tolist(), ray_to.tolist())
            dist = np.full(8, np.inf)
            for i, h in enumerate(hits):
                body = h[0]
                if body < 0 or body == self.robot:
                    continue
                d = h[2] * RANGE
                radius = self.cylinders.get(body)
                if radius is not None:
                    # Bullet's ray test meets a convex cylinder a few mm off at oblique
                    # incidence; the body is a known circle, so take the exact distance.
                    d = _ray_circle(start[i], end[i], self.client, body, radius, d)
                dist[i] = d / self.factors.get(body, 1.0)
            value, frac = lookup(dist)
        else:
            value, frac = self._idle
            if self.noise:
                # 67.19 +- 3.3: no clipping can bite (0 and 4095 are over 20 sigma away).
                out = self.rng.standard_normal(8)
                out *= self._idle_sigma
                out += value
                return out
            return value.copy()
        if self.noise:
            value = value + self.rng.standard_normal(8) * frac * value
            np.minimum(np.maximum(value, 0.0, out=value), MAX_RAW, out=value)
        else:
            value = value.copy()
        return value
