"""The World hook: where each robot is, at any simulated time.

Everything position-dependent reads the robots' poses through one object with this interface:
the plate field at the accelerometer, the gyro, the time-of-flight rays, the radio links, the
base station's position replies. The swarm world (host.sim.world.World, pymunk) implements it
with its pose history, and is what every mission runs in; :class:`StandingWorld` is the world
of robots that never move (for tests of what reads the hook).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

from host.sim.devices.scene import Pose


class World(Protocol):
    def pose_at(self, robot: int, t_us: int) -> Pose:
        """Pose of robot ``robot`` at true time ``t_us`` (past times within the history kept)."""

    def position_at(self, robot: int, t_us: int) -> tuple[float, float]:
        """``(x_m, y_m)`` of robot ``robot`` at true time ``t_us``."""


class StandingWorld:
    """Robots that stand where they were put, for good."""

    def __init__(self, poses: Sequence[Pose]) -> None:
        self.poses = list(poses)

    def pose_at(self, robot: int, t_us: int) -> Pose:
        return self.poses[robot]

    def position_at(self, robot: int, t_us: int) -> tuple[float, float]:
        pose = self.poses[robot]
        return pose.x_m, pose.y_m
