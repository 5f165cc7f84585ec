"""The PyBullet scene: the textured ground and the other robots' bodies.

The ground is drawn as tiles of one mesh whose texture is the track's class raster in the
palette's colours, so TinyRenderer sees exactly the road that the analytic renderer reads.
Collisions with the ground use a separate plane that has no visual shape. The other E-pucks
collide as the body cylinder (r = 0.037 m) and are seen as their red bounding box.
"""

from __future__ import annotations

import hashlib
import math
import struct
import tempfile
import zlib
from pathlib import Path

import numpy as np

from marl_attn.world.bullet import pybullet as p
from marl_attn.world.epuck import BODY_HEIGHT, BODY_RADIUS, BODY_Z
from marl_attn.world.palette import COLOURS, OBSTACLE
from marl_attn.world.track import Track

TILE = 0.25  # [m] side of a ground tile: small tiles keep TinyRenderer's clipping local


def write_png(path: Path, rgb: np.ndarray) -> None:
    """Write an (H, W, 3) uint8 image as an 8-bit RGB PNG (no dependency but zlib)."""
    h, w, _ = rgb.shape
    rows = np.concatenate([np.zeros((h, 1), np.uint8), rgb.reshape(h, w * 3)], axis=1)

    def chunk(tag: bytes, data: bytes) -> bytes:
        body = tag + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body))

    png = (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
        + chunk(b"IDAT", zlib.compress(rows.tobytes(), 6))
        + chunk(b"IEND", b"")
    )
    tmp = path.with_suffix(".tmp")
    tmp.write_bytes(png)
    tmp.replace(path)


def ground_texture(track: Track) -> Path:
    """The raster in colours as a PNG file (cached in the temp directory by content)."""
    raster = track.raster
    digest = hashlib.sha1(raster.tobytes() + str(raster.shape).encode()).hexdigest()[:16]
    path = Path(tempfile.gettempdir()) / f"marl_attn_ground_{digest}.png"
    if not path.exists():
        # Texture row 0 is the raster's last row (the image's v axis points down the y axis).
        write_png(path, np.ascontiguousarray(COLOURS[raster[::-1]]))
    return path


def build_ground(client, track: Track) -> tuple[int, int]:
    """Add the textured ground (visual only) and the collision plane; return both ids."""
    x0, y0, _, _ = track.bounds
    # The texture is the whole raster, whose whole cells reach up to one cell past the
    # bounds: span the mesh over the raster's own extent so texels land on their cells.
    rows, cols = track.raster.shape
    x1 = x0 + cols * track.spec.resolution
    y1 = y0 + rows * track.spec.resolution
    nx = max(1, math.ceil((x1 - x0) / TILE))
    ny = max(1, math.ceil((y1 - y0) / TILE))
    xs = np.linspace(x0, x1, nx + 1)
    ys = np.linspace(y0, y1, ny + 1)
    verts, uvs, idx = [], [], []
    for x in xs:
        for y in ys:
            verts.append([float(x), float(y), 0.0])
            uvs.append([(x - x0) / (x1 - x0), (y - y0) / (y1 - y0)])
    for i in range(nx):
        for j in range(ny):
            a = i * (ny + 1) + j
            b = a + ny + 1
            idx += [a, b, a + 1, a + 1, b, b + 1]
    vis = client.createVisualShape(
        p.GEOM_MESH, vertices=verts, indices=idx, uvs=uvs, rgbaColor=[1, 1, 1, 1]
    )
    ground = client.createMultiBody(0, -1, vis, [0, 0, 0])
    tex = client.loadTexture(str(ground_texture(track)))
    client.changeVisualShape(ground, -1, textureUniqueId=tex)
    plane = client.createMultiBody(0, client.createCollisionShape(p.GEOM_PLANE), -1, [0, 0, 0])
    client.changeDynamics(plane, -1, lateralFriction=1.0)
    # A body without a visual shape is drawn from its collision shape: hide the plane.
    client.changeVisualShape(plane, -1, rgbaColor=[1, 1, 1, 0])
    return ground, plane


def create_obstacle(client, x: float, y: float, yaw: float, half_size: float, height: float) -> int:
    """A passive E-puck: the body cylinder for collisions, a red box for the eye."""
    col = client.createCollisionShape(
        p.GEOM_CYLINDER, radius=BODY_RADIUS, height=BODY_HEIGHT, collisionFramePosition=[0, 0, 0]
    )
    rgba = [c / 255.0 for c in COLOURS[OBSTACLE]] + [1.0]
    vis = client.createVisualShape(
        p.GEOM_BOX,
        halfExtents=[half_size, half_size, height / 2.0],
        rgbaColor=rgba,
        visualFramePosition=[0, 0, height / 2.0 - BODY_Z],
    )
    return client.createMultiBody(
        0, col, vis, [x, y, BODY_Z], client.getQuaternionFromEuler([0, 0, yaw])
    )


def place_obstacle(client, body: int, x: float, y: float, yaw: float) -> None:
    """Move an obstacle to a ground pose."""
    client.resetBasePositionAndOrientation(
        body, [x, y, BODY_Z], client.getQuaternionFromEuler([0, 0, yaw])
    )
