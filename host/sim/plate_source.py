"""The plate as the MPU6050 model's signal source: a robot standing at one point, or driving.

Both sources are functions of time only, as the MPU6050 model requires (it reads them lazily,
in vectorised blocks, possibly for times in the past).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from host.sim.plate import PlateField
from host.sim.devices.signal_sources import sample_times_s

if TYPE_CHECKING:  # pragma: no cover
    from host.sim.world import World

# A driving robot's plate samples are computed in chunks of at most this many samples, so the
# field is never evaluated at more than a few dozen path points at once.
_PATH_CHUNK_SAMPLES = 1024
# Path points whose field coefficients a driving robot's source keeps (oldest dropped).
_COEF_CACHE_ENTRIES = 64


class PlatePointSource:
    """What an accelerometer standing still at ``position_m`` feels of the plate.

    The plate's normal acceleration goes on the sensor's z axis; the plate has no in-plane
    motion in a thin-plate model and a standing robot does not turn, so x, y and the angular
    rate are zero. A function of time only, as the MPU6050 model requires.
    """

    def __init__(self, field: PlateField, position_m: Sequence[float]) -> None:
        self.field = field
        self.position_m = (float(position_m[0]), float(position_m[1]))
        self._points = np.array([self.position_m])
        self.record_start_s = 0.0

    def start_record(self, now_us: int) -> None:
        """A record starts now. Under the ``frozen`` time model it reads the one segment from
        its beginning, as every record of the paper's experiment does; ``continuous`` ignores it."""
        self.record_start_s = now_us / 1e6

    def acceleration(self, t0_s: float, n: int, rate_hz: float) -> np.ndarray:
        out = np.zeros((n, 3))
        out[:, 2] = self.field.acceleration(self._points, t0_s, n, rate_hz,
                                            record_start_s=self.record_start_s)[:, 0]
        return out

    def angular_rate(self, t0_s: float, n: int, rate_hz: float) -> np.ndarray:
        return np.zeros((n, 3))


def _sample_times_us(t0_s: float, n: int, rate_hz: float) -> np.ndarray:
    """Sample instants in µs, rounded to the nanosecond (so step boundaries compare exactly)."""
    return np.rint(sample_times_s(t0_s, n, rate_hz) * 1e9) / 1e3


class PathCoefficients:
    """The plate field's coefficients at every robot's position of each pose-history entry,
    shared by the robots' sources: an entry's positions are looked up for all robots at once
    (one finite-element interpolation instead of one per robot), and each is kept while the
    reads of the blocks around it need it.

    Parameters
    ----------
    world
        The world whose pose history the entries are of.
    field
        The plate's vibration field.
    keep
        How many entries to keep (oldest dropped).
    """

    def __init__(self, world: "World", field: PlateField, keep: int = _COEF_CACHE_ENTRIES) -> None:
        self.world = world
        self.field = field
        self.keep = keep
        self._rows: dict[tuple[float, bytes], np.ndarray] = {}

    def rows(self, robot: int, entries: np.ndarray) -> np.ndarray:
        """``(len(entries), C)``: the coefficients at ``robot``'s positions of ``entries``
        (absolute pose-history indices); the entries not kept yet are computed together."""
        history = self.world.history
        times = history.times(entries).tolist()
        keys = []
        missing = []
        for i, (index, t) in enumerate(zip(entries.tolist(), times)):
            poses = history.entry_positions(index)
            key = (t, poses.tobytes())  # the time and every robot's position: one entry
            keys.append(key)
            if key not in self._rows:
                missing.append((key, poses))
        if missing:
            n = len(missing[0][1])
            fresh = self.field.acceleration_coefficients(np.concatenate([p for _, p in missing]))
            for k, (key, _) in enumerate(missing):
                self._rows[key] = fresh[k * n:(k + 1) * n]
        out = np.stack([self._rows[key][robot] for key in keys])
        # Trimmed after the lookup: an entry kept from before may be among the oldest.
        while len(self._rows) > self.keep:
            del self._rows[next(iter(self._rows))]
        return out


class RobotSource:
    """What a robot's MPU6050 feels as it stands or drives on the plate (sensor frame).

    - acceleration x, y: the in-plane acceleration of the robot's centre in the robot frame
      (x forward, y left), from the world's pose history (host.sim.world.history: constant
      per physics step, the difference of consecutive steps' mean velocities, so it holds
      the tangential and the centripetal parts); the IMU is taken to sit at the centre;
    - acceleration z: the plate's normal acceleration under the robot (``field``, optional),
      at the robot's position at each sample's time. Along a path the field is evaluated at
      the pose-history entries around each sample (one per physics step) and interpolated
      linearly in between (each entry's field coefficients are computed once and kept while
      consecutive reads need them); a robot at rest reads exactly :class:`PlatePointSource`'s
      values;
    - angular rate z: the yaw rate (x, y: 0, the plate is level).

    Parameters
    ----------
    world
        The world the robot lives in.
    robot
        Its index.
    field
        The plate's vibration field, or None for a rigid plate.
    path
        The coefficients along the robots' paths, shared by all robots of ``world`` on
        ``field`` (default: this source's own).
    """

    def __init__(self, world: "World", robot: int, field: PlateField | None = None,
                 path: PathCoefficients | None = None) -> None:
        world._robot_index(robot)
        self.world = world
        self.robot = int(robot)
        self.field = field
        self.record_start_s = 0.0
        if path is not None and (path.world is not world or path.field is not field):
            raise ValueError("path coefficients of another world or field")
        self.path = path if path is not None or field is None else PathCoefficients(world, field)

    def start_record(self, now_us: int) -> None:
        """A record starts now (the ``frozen`` time model maps it to its segment's start)."""
        self.record_start_s = now_us / 1e6

    def acceleration(self, t0_s: float, n: int, rate_hz: float) -> np.ndarray:
        t_us = _sample_times_us(t0_s, n, rate_hz)
        out = np.zeros((n, 3))
        if n == 0:
            return out
        world = self.world
        world.check_known(float(t_us[-1]))
        history = world.history
        if history.still(self.robot, float(t_us[0]), float(t_us[-1])):
            if self.field is not None:
                out[:, 2] = self.field.acceleration(history.track(self.robot, t_us[:1])[:, 0:2], t0_s, n, rate_hz,
                                                    record_start_s=self.record_start_s)[:, 0]
            return out
        j0, j1, w = history.track_entries(t_us)
        a_world = history.acceleration_world(self.robot, t_us)
        h0, h1 = history.headings(self.robot, j0), history.headings(self.robot, j1)
        heading = h0 + w * (h1 - h0)
        c, s = np.cos(heading), np.sin(heading)
        out[:, 0] = a_world[:, 0] * c + a_world[:, 1] * s
        out[:, 1] = -a_world[:, 0] * s + a_world[:, 1] * c
        if self.field is not None:
            out[:, 2] = self._plate(t0_s, n, rate_hz, j0, j1, w)
        return out

    def angular_rate(self, t0_s: float, n: int, rate_hz: float) -> np.ndarray:
        t_us = _sample_times_us(t0_s, n, rate_hz)
        out = np.zeros((n, 3))
        if n:
            self.world.check_known(float(t_us[-1]))
            history = self.world.history
            if not history.still(self.robot, float(t_us[0]), float(t_us[-1])):
                out[:, 2] = history.yaw_rate(self.robot, t_us)
        return out

    def _plate(self, t0_s: float, n: int, rate_hz: float, j0: np.ndarray, j1: np.ndarray,
               w: np.ndarray) -> np.ndarray:
        history = self.world.history
        points = history.positions(self.robot, np.arange(int(j0[0]), int(j1[-1]) + 1))
        if np.all(points == points[0]):
            # At rest over the whole block: one point, exactly the standing robot's samples.
            return self.field.acceleration(points[:1], t0_s, n, rate_hz,
                                           record_start_s=self.record_start_s)[:, 0]
        out = np.empty(n)
        for lo in range(0, n, _PATH_CHUNK_SAMPLES):
            hi = min(n, lo + _PATH_CHUNK_SAMPLES)
            a, b, wc = j0[lo:hi], j1[lo:hi], w[lo:hi]
            first = int(a[0])
            coef = self.path.rows(self.robot, np.arange(first, int(b[-1]) + 1))
            values = self.field.acceleration_of(coef, t0_s + lo / rate_hz, hi - lo, rate_hz,
                                                record_start_s=self.record_start_s)
            rows = np.arange(hi - lo)
            v0, v1 = values[rows, a - first], values[rows, b - first]
            out[lo:hi] = v0 + wc * (v1 - v0)
        return out
