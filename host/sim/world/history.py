"""Pose history: where every robot was at every physics step end, for any past time kept.

An entry holds the time, every robot's pose (x, y, unwrapped heading) and wheel angles. The
interval that ends at an entry is either a physics step (``stepped``: exactly one step long,
on the world's step grid) or a rest gap (the physics was idle: nothing moved, the two end
poses are equal). Between entries poses are interpolated linearly; the motion derivatives
that the IMU needs are defined on the step grid:

- yaw rate: the step's heading change over its length, constant over the step (so its
  integral is the heading, exactly); 0 in rest gaps;
- in-plane acceleration of the centre: the difference of consecutive steps' mean velocities
  over one step, constant between step midpoints (the mean velocities interpolated linearly
  between midpoints, differentiated); rest steps have zero velocity.

Memory is bounded: entries older than ``horizon_us`` before the newest one are dropped (the
newest entry before the cut is kept for interpolation), and asking for a time before what is
kept raises :class:`PoseHistoryError`.
"""

from __future__ import annotations

import numpy as np


class PoseHistoryError(ValueError):
    """A time outside the pose history kept."""


class PoseHistory:
    """Bounded history of all robots' poses (module docstring).

    Parameters
    ----------
    start_us
        Time of the first entry (the robots' initial poses).
    poses, wheels
        ``(N, 3)`` initial poses and ``(N, 2)`` wheel angles.
    step_us
        Length of a physics step (the grid of stepped intervals).
    horizon_us
        How far back from the newest entry the history reaches at least.
    """

    def __init__(self, start_us: int, poses: np.ndarray, wheels: np.ndarray, step_us: int,
                 horizon_us: int) -> None:
        n = poses.shape[0]
        self.step_us = int(step_us)
        self.horizon_us = int(horizon_us)
        cap = 64  # grows (doubling) up to what the horizon holds
        self._t = np.zeros(cap)
        self._p = np.zeros((cap, n, 3))
        self._w = np.zeros((cap, n, 2))
        self._stepped = np.zeros(cap, dtype=bool)
        self._s = 0
        self._e = 1
        self._t[0] = start_us
        self._p[0] = poses
        self._w[0] = wheels
        self.dropped = False
        self.version = 0  # changes with every write
        # Per robot: the time of the last entry whose pose differs from the one before (-inf:
        # never moved), so that "still since" is answered without looking at the entries.
        self._last_change = np.full(n, -np.inf)

    # -- writing --------------------------------------------------------------------------
    def append(self, t_us: int, poses: np.ndarray, wheels: np.ndarray, stepped: bool) -> None:
        if t_us < self._t[self._e - 1]:
            raise ValueError(f"history entries must not go back in time ({t_us} < {self._t[self._e - 1]})")
        if self._e == len(self._t):
            self._make_room()
        e = self._e
        changed = (poses != self._p[e - 1]).any(axis=1)
        if changed.any():
            self._last_change[changed] = t_us
        self._t[e] = t_us
        self._p[e] = poses
        self._w[e] = wheels
        self._stepped[e] = stepped
        self._e = e + 1
        self.version += 1
        # Drop what lies before the horizon, keeping one entry at or before the cut.
        cut = t_us - self.horizon_us
        s = self._s
        if self._t[s + 1] <= cut:
            s = int(np.searchsorted(self._t[s:self._e], cut, side="right")) - 1 + s
            self._s = s
            self.dropped = True

    def _make_room(self) -> None:
        live = self._e - self._s
        cap = len(self._t)
        if live > cap // 2:
            cap *= 2
        for name in ("_t", "_p", "_w", "_stepped"):
            old = getattr(self, name)
            new = np.zeros((cap,) + old.shape[1:], dtype=old.dtype)
            new[:live] = old[self._s:self._e]
            setattr(self, name, new)
        self._s, self._e = 0, live

    def add_robot(self, pose: np.ndarray, wheels: np.ndarray) -> None:
        """A robot that stood at ``pose`` for all the time kept."""
        self._p = np.concatenate([self._p, np.broadcast_to(pose, (len(self._t), 1, 3))], axis=1)
        self._w = np.concatenate([self._w, np.broadcast_to(wheels, (len(self._t), 1, 2))], axis=1)
        self._last_change = np.append(self._last_change, -np.inf)
        self.version += 1

    # -- reading --------------------------------------------------------------------------
    @property
    def newest_us(self) -> float:
        return float(self._t[self._e - 1])

    @property
    def oldest_us(self) -> float:
        return float(self._t[self._s])

    @property
    def entries(self) -> int:
        return self._e - self._s

    def last_poses(self) -> np.ndarray:
        return self._p[self._e - 1]

    def _check_kept(self, t_min: float) -> None:
        if self.dropped and t_min < self._t[self._s]:
            raise PoseHistoryError(f"pose at {t_min:.0f} us is no longer kept (history from "
                                   f"{self._t[self._s]:.0f} us, horizon {self.horizon_us} us)")

    def _bracket(self, t_us: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Absolute indices (j0, j1) of the entries around each time and the weight of j1."""
        s, e = self._s, self._e
        times = self._t[s:e]
        j1 = np.searchsorted(times, t_us, side="right")
        j1 = np.clip(j1, 1, max(1, e - s - 1)) if e - s > 1 else np.zeros_like(j1)
        j0 = np.maximum(j1 - 1, 0)
        t0, t1 = times[j0], times[j1]
        span = t1 - t0
        with np.errstate(invalid="ignore", divide="ignore"):
            w = np.where(span > 0, (np.asarray(t_us, dtype=np.float64) - t0) / np.where(span > 0, span, 1.0), 0.0)
        return j0 + s, j1 + s, np.clip(w, 0.0, 1.0)

    def poses_at(self, t_us: float) -> np.ndarray:
        """``(N, 3)`` poses of every robot at one time (clamped to the newest entry)."""
        s, e = self._s, self._e
        times = self._t
        if t_us >= times[e - 1]:
            return self._p[e - 1]
        if t_us <= times[s]:
            self._check_kept(t_us)
            return self._p[s]
        j1 = int(times[s:e].searchsorted(t_us, side="right")) + s
        t0, t1 = times[j1 - 1], times[j1]
        p0 = self._p[j1 - 1]
        return p0 + ((t_us - t0) / (t1 - t0)) * (self._p[j1] - p0)

    def track(self, robot: int, t_us: np.ndarray) -> np.ndarray:
        """``(n, 3)`` poses of one robot at many times."""
        t_us = np.asarray(t_us, dtype=np.float64)
        if t_us.size:
            self._check_kept(float(t_us.min()))
        j0, j1, w = self._bracket(t_us)
        p0, p1 = self._p[j0, robot], self._p[j1, robot]
        return p0 + w[:, None] * (p1 - p0)

    def track_entries(self, t_us: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For each time, the two entries around it (absolute indices, for :meth:`positions`)
        and the weight of the second."""
        t_us = np.asarray(t_us, dtype=np.float64)
        if t_us.size:
            self._check_kept(float(t_us.min()))
        return self._bracket(t_us)

    def positions(self, robot: int, indices: np.ndarray) -> np.ndarray:
        """``(n, 2)`` positions of one robot at the entries of absolute ``indices``."""
        return self._p[indices, robot, :2]

    def headings(self, robot: int, indices: np.ndarray) -> np.ndarray:
        """Unwrapped headings of one robot at the entries of absolute ``indices``."""
        return self._p[indices, robot, 2]

    def entry_positions(self, index: int) -> np.ndarray:
        """``(N, 2)`` positions of every robot at the entry of absolute ``index`` (a copy)."""
        return self._p[index, :, :2].copy()

    def times(self, indices: np.ndarray) -> np.ndarray:
        """The times of the entries of absolute ``indices`` (valid until the next append)."""
        return self._t[indices]

    def wheels_at(self, robot: int, t_us: float) -> np.ndarray:
        self._check_kept(t_us)
        j0, j1, w = self._bracket(float(t_us))
        w0, w1 = self._w[j0, robot], self._w[j1, robot]
        return w0 + float(w) * (w1 - w0)

    def still(self, robot: int, t0_us: float, t1_us: float) -> bool:
        """Whether the robot stood still over ``[t0_us, t1_us]`` (and the step before)."""
        s, e = self._s, self._e
        times = self._t
        lo = t0_us - 2 * self.step_us
        if times[e - 1] <= lo:
            return True  # nothing was stepped since
        if self._last_change[robot] <= lo and (not self.dropped or lo >= times[s]):
            return True  # its pose has not changed since before the window
        self._check_kept(lo)
        j0 = max(s, int(times[s:e].searchsorted(lo, side="right")) + s - 1)
        j1 = min(e, int(times[s:e].searchsorted(t1_us, side="left")) + s + 1)
        track = self._p[j0:j1, robot]
        return bool((track == track[0]).all())

    def yaw_rate(self, robot: int, t_us: np.ndarray) -> np.ndarray:
        """Yaw rate (rad/s) of one robot at many times: constant over each step, 0 at rest."""
        t_us = np.asarray(t_us, dtype=np.float64)
        if t_us.size:
            self._check_kept(float(t_us.min()))
        s, e = self._s, self._e
        times = self._t[s:e]
        j = np.searchsorted(times, t_us, side="right")  # interval (j - 1, j] holds t
        inside = (j >= 1) & (j < e - s)
        jj = np.where(inside, j, 1) + s if e - s > 1 else np.full(j.shape, s)
        if e - s <= 1:
            return np.zeros(t_us.shape)
        stepped = inside & self._stepped[jj]
        dtheta = self._p[jj, robot, 2] - self._p[jj - 1, robot, 2]
        return np.where(stepped, dtheta / (self.step_us * 1e-6), 0.0)

    def step_velocity(self, robot: int, k: np.ndarray) -> np.ndarray:
        """Mean velocity ``(n, 2)`` (m/s) of one robot over the grid steps ``k`` (0 at rest)."""
        s, e = self._s, self._e
        times = self._t[s:e]
        if e - s <= 1:
            return np.zeros(k.shape + (2,))
        end = (k + 1).astype(np.float64) * self.step_us
        j = np.searchsorted(times, end, side="left")
        found = (j >= 1) & (j < e - s)
        jj = np.where(found, j, 1) + s
        found &= (self._t[jj] == end) & self._stepped[jj]
        dp = self._p[jj, robot, :2] - self._p[jj - 1, robot, :2]
        return np.where(found[:, None], dp / (self.step_us * 1e-6), 0.0)

    def acceleration_world(self, robot: int, t_us: np.ndarray) -> np.ndarray:
        """In-plane acceleration ``(n, 2)`` (m/s^2, world frame) of one robot's centre."""
        t_us = np.asarray(t_us, dtype=np.float64)
        if t_us.size:
            self._check_kept(float(t_us.min()) - 1.5 * self.step_us)
        k0 = np.floor(t_us / self.step_us - 0.5).astype(np.int64)
        v0 = self.step_velocity(robot, k0)
        v1 = self.step_velocity(robot, k0 + 1)
        return (v1 - v0) / (self.step_us * 1e-6)
