"""The other robots: passive E-pucks that stand or move along their lane.

An obstacle is placed by arc length along the centre line and a lateral offset (its lane's
centre plus an offset); a moving one advances ``speed`` metres of centre-line arc length per
second. Obstacles do not interact with each other.
"""

from __future__ import annotations

from dataclasses import dataclass

from marl_attn.world.camera import Box
from marl_attn.world.track import Track


@dataclass
class ObstacleState:
    """Where one obstacle is along the road."""

    arc_length: float  # [m]
    lateral: float  # [m] + left of the centre line
    speed: float  # [m/s]
    half_size: float  # [m] of the red box
    height: float  # [m] of the red box
    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0

    def place(self, track: Track) -> None:
        self.x, self.y, self.yaw = track.pose_at(self.arc_length, self.lateral)

    def advance(self, track: Track, dt: float) -> bool:
        """Move ``dt`` seconds along the lane; True if it moved."""
        if self.speed <= 0.0:
            return False
        self.arc_length = (self.arc_length + self.speed * dt) % track.length
        self.place(track)
        return True

    @property
    def box(self) -> Box:
        return Box(self.x, self.y, self.yaw, self.half_size, self.height)


def from_scenario(obstacles, track: Track) -> list[ObstacleState]:
    """Initial states of the scenario's obstacles."""
    out = []
    for ob in obstacles:
        st = ObstacleState(
            arc_length=ob.arc_length % track.length,
            lateral=track.lane_offset(ob.lane) + ob.offset,
            speed=ob.speed,
            half_size=ob.box_half_size,
            height=ob.box_height,
        )
        st.place(track)
        out.append(st)
    return out
