"""The swarm world: the plate as a pymunk arena, robots with differential drive, pose history.

Frames and units: the plate spans ``[0, Lx] x [0, Ly]`` (metres, the plate model's frame);
a robot's pose is (x, y, heading) with the heading in radians counter-clockwise from +x; in
the robot frame x points forward, y to the left (host.sim.devices.scene). Time is the
scheduler's integer microseconds.

Physics
-------
Each robot is a dynamic pymunk body (a box, centred on its wheel axle) on a plate with a
rigid rim at its edges. The world steps on a fixed grid of ``step_us`` only while something
moves, and schedules its steps itself on the :class:`~host.sim.kernel.Scheduler`. A step:

1. applies the duties set since the last step: a duty set at ``t`` takes effect at the first
   step boundary strictly after ``t`` (a motor command latency of at most one step);
2. runs the motor model (host.sim.world.motor: dead band, saturation, per-motor gain, exact
   first-order lag) to the wheels' angles and speeds; the encoders count these angles;
3. turns each wheel's rotation into ground travel (its own radius, seeded slip noise) and the
   differential-drive kinematics into the body's motion over the step: heading change
   ``(s_r - s_l) / b``, travel ``(s_l + s_r) / 2`` along the arc (exact for constant
   curvature), no sideways motion but seeded lateral slip;
4. gives pymunk that motion as the bodies' velocities and steps the space, which stops robots
   at the rim (its faces 1 mm inside the plate's edge) and at each other (robots that are
   pushed are dragged; their wheels skid);
5. stores the resulting poses in the pose history and updates the statistics.

The step event runs before every other event of its instant (``WORLD_STEP_PRIORITY``), so at
any time ``t`` the history covers the step that contains ``t``: position-dependent models can
read the pose of any robot at any ``t`` up to now, and for past times within the history kept
(:meth:`World.pose_at`), consistently: a pose once computed never changes. The ToF cones see
the world at the last step boundary (host.sim.world.tof).

Cost: a step is a few dozen numpy operations over all robots plus one pymunk step, whatever
the number of robots moving; ``step_us`` trades it against the motor command latency and the
IMU's resolution of the motion (``bench/bench_world.py --step-us``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import pymunk

from host.sim.devices.scene import (DEFAULT_FOV_DEG, DEFAULT_MAX_RANGE_M, DEFAULT_MOUNTS, DEFAULT_RAYS,
                                    Hit, Pose, SensorMount)
from host.sim.kernel import PRIORITY_DEVICE, Event, Scheduler
from host.sim.world.bodies import BodyAccess
from host.sim.world.history import PoseHistory
from host.sim.world.motor import check_duty, commanded_speed_scalar
from host.sim.world.params import RobotParams, load_robot_params
from host.sim.world.tof import FEW_ROBOTS, ConeBatch, ConeCaster

# Before devices, interrupts and firmware of the same instant: whoever reads a pose at t finds
# the step that contains t already computed.
WORLD_STEP_PRIORITY = PRIORITY_DEVICE - 10
MOTOR_COUNT = 2
_RIM_THICKNESS_M = 0.1
# The rim's contact faces stand this far inside the plate's edge: pymunk lets a body sink into
# a contact by up to about half a millimetre (its slop, and the linearised rotation of a step),
# and the body must stay on the plate. The ToF cones see the rim at the edge itself.
_RIM_INSET_M = 0.001
_MOVED_EPS_M = 1e-9
_NOISE_BLOCK = 512
_TRAJECTORY_EVERY = 4  # steps between trajectory checks


@dataclass(frozen=True)
class WorldConfig:
    """How the world is simulated (the robot itself is in :class:`RobotParams`).

    Attributes
    ----------
    step_us : int
        Physics step. Also the motor command latency bound and the resolution of the yaw
        rate and acceleration the IMU sees.

    history_s : float
        How far back poses are kept (the IMU model reads its samples lazily, for times in
        the past: this must cover the longest the firmware leaves the IMU unread).
    rim_reflectance : float
        What the ToF sensors see of the rim.
    overlap_tolerance_m : float
        Interpenetration of two bodies deeper than this counts as an overlap.
    collision_slop_m : float
        pymunk's allowed overlap (its default, 0.1, is meant for pixels).
    rest_speed_m_s : float
        A wheel with no duty whose ground speed falls below this stops.
    trajectory_spacing_m, trajectory_turn_rad : float
        A trajectory point is recorded when a robot has moved or turned this much since its
        last one (checked every fourth step) and when the world comes to rest.
    tof_rays, tof_fov_deg, tof_max_range_m, mounts
        The ToF cones (defaults of host.sim.devices.scene).
    use_batch : bool
        Use pymunk's batch calls where available (faster; same results).
    """

    step_us: int = 20_000
    history_s: float = 60.0
    rim_reflectance: float = 0.5
    overlap_tolerance_m: float = 0.001
    collision_slop_m: float = 0.0002
    rest_speed_m_s: float = 1e-4
    trajectory_spacing_m: float = 0.005
    trajectory_turn_rad: float = math.radians(5.0)
    tof_rays: int = DEFAULT_RAYS
    tof_fov_deg: float = DEFAULT_FOV_DEG
    tof_max_range_m: float = DEFAULT_MAX_RANGE_M
    mounts: tuple[SensorMount, ...] = DEFAULT_MOUNTS
    use_batch: bool = True

    def __post_init__(self) -> None:
        if isinstance(self.step_us, bool) or not isinstance(self.step_us, int) or not 100 <= self.step_us <= 100_000:
            raise ValueError(f"step_us must be an integer in 100..100000, got {self.step_us!r}")
        for name in ("history_s", "collision_slop_m", "rest_speed_m_s", "trajectory_spacing_m",
                     "trajectory_turn_rad", "tof_max_range_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be finite and > 0, got {value!r}")
        if self.history_s * 1e6 < 10 * self.step_us:
            raise ValueError(f"history_s ({self.history_s}) must hold at least 10 steps")
        if not (math.isfinite(self.overlap_tolerance_m) and self.overlap_tolerance_m >= 0):
            raise ValueError(f"overlap_tolerance_m must be finite and >= 0, got {self.overlap_tolerance_m!r}")
        if not 0.0 <= self.rim_reflectance <= 1.0:
            raise ValueError(f"rim_reflectance must be in [0, 1], got {self.rim_reflectance!r}")


@dataclass
class WorldStats:
    """What the world measured (for metrics.json and recordings).

    Attributes
    ----------
    min_edge_distance_m : float
        Closest approach of any corner of any robot body to the plate's edge (the rim keeps
        it >= 0).
    body_overlaps : int
        Times two robot bodies began to interpenetrate deeper than the tolerance.
    max_penetration_m : float
        Deepest interpenetration of two robot bodies seen.
    distance_m : list of float
        Path length of each robot's centre.
    trajectories : list of list of (t_us, x_m, y_m, heading_rad)
        Each robot's path, thinned to the configured spacing.
    steps : int
        Physics steps run.
    """

    min_edge_distance_m: float = math.inf
    body_overlaps: int = 0
    max_penetration_m: float = 0.0
    distance_m: list[float] = field(default_factory=list)
    trajectories: list[list[tuple[int, float, float, float]]] = field(default_factory=list)
    steps: int = 0


class Drive:
    """One robot's two motors and encoders (motor 0 left, 1 right), as the HAL sees them."""

    def __init__(self, world: "World", robot: int) -> None:
        self._world = world
        self._robot = robot
        self._duty = [0, 0]
        # Called with (motor, duty, now_us) on every set_duty (e.g. a Battery's set_motor_duty).
        self.listeners: list[Callable[[int, int, int], None]] = []

    def set_duty(self, motor: int, duty: int, now_us: int) -> None:
        """Command ``duty`` (int16, full scale 32767) on ``motor`` at ``now_us``. The same duty
        again changes nothing (it is not even passed on to the listeners)."""
        _check_motor(motor)
        duty = check_duty(duty)
        if duty == self._duty[motor]:
            return
        self._duty[motor] = duty
        self._world._command(self._robot, motor, duty, int(now_us))
        for listener in self.listeners:
            listener(motor, duty, now_us)

    def pin_body(self, pinned: bool = True) -> None:
        """A fault: the body is held where it is (caught on something, or boxed in) while its
        wheels turn as commanded and slip: the encoders count, the robot does not move."""
        self._world._pin(self._robot, bool(pinned))

    def block_wheel(self, motor: int, blocked: bool = True) -> None:
        """A fault: the wheel of ``motor`` is jammed (it stops dead at the next step boundary
        and turns no more, whatever its duty; its encoder stands still) or free again."""
        self._world._block(self._robot, _check_motor(motor), bool(blocked))

    def duty(self, motor: int) -> int:
        """The last duty commanded on ``motor``."""
        return self._duty[_check_motor(motor)]

    def wheel_angle_rad(self, motor: int, now_us: int) -> float:
        """The wheel's rotation since start (what the encoder measures), exact within a step."""
        return self._world._wheel_angle(self._robot, _check_motor(motor), now_us)

    def wheel_speed_rad_s(self, motor: int, now_us: int) -> float:
        return self._world._wheel_speed(self._robot, _check_motor(motor), now_us)

    def encoder_count(self, motor: int, now_us: int) -> int:
        """Signed encoder count: whole encoder periods the wheel has turned since start."""
        _check_motor(motor)
        world = self._world
        phase = world._encoder_phase[self._robot, motor]
        cycles = self.wheel_angle_rad(motor, now_us) / (2.0 * math.pi) * world.params.wheels.encoder_counts_per_rev
        return int(math.floor(cycles + phase) - math.floor(phase))


def box_penetration_m(a: np.ndarray, b: np.ndarray, half_size: tuple[float, float]) -> float:
    """How deep two equal boxes at poses ``a`` and ``b`` interpenetrate (0 if apart).

    Separating-axis test: the overlap of the two boxes' projections on each of the four
    edge normals; the smallest is the depth (negative: a gap, returned as 0).
    """
    hl, hw = half_size
    dx, dy = float(b[0] - a[0]), float(b[1] - a[1])
    axes_a = ((math.cos(a[2]), math.sin(a[2])), (-math.sin(a[2]), math.cos(a[2])))
    axes_b = ((math.cos(b[2]), math.sin(b[2])), (-math.sin(b[2]), math.cos(b[2])))
    depth = math.inf
    for ux, uy in axes_a + axes_b:
        reach_a = hl * abs(axes_a[0][0] * ux + axes_a[0][1] * uy) + hw * abs(axes_a[1][0] * ux + axes_a[1][1] * uy)
        reach_b = hl * abs(axes_b[0][0] * ux + axes_b[0][1] * uy) + hw * abs(axes_b[1][0] * ux + axes_b[1][1] * uy)
        depth = min(depth, reach_a + reach_b - abs(dx * ux + dy * uy))
    return max(0.0, depth)


def _check_motor(motor: int) -> int:
    if isinstance(motor, bool) or not isinstance(motor, (int, np.integer)) or not 0 <= motor < MOTOR_COUNT:
        raise ValueError(f"motor must be 0 (left) or 1 (right), got {motor!r}")
    return int(motor)


class RobotScene:
    """One robot's ToF sensors in the world: the :class:`~host.sim.devices.scene.Scene` protocol."""

    def __init__(self, world: "World", robot: int) -> None:
        self._world = world
        self._robot = robot

    def hit(self, sensor_index: int, now_us: int) -> Hit | None:
        """The nearest target in the cone, as the world stands at the last step boundary at or
        before ``now_us`` (at most one step earlier: within the sensor's own ranging time)."""
        world = self._world
        t = world.tof_time_us(now_us)
        poses = world.poses_at(t)
        if len(poses) <= FEW_ROBOTS:
            return world._caster.hit(poses, self._robot, sensor_index)
        return world._cones.hit(poses, (t, world.history.version), self._robot, sensor_index)

    def range_m(self, sensor_index: int, now_us: int) -> float | None:
        hit = self.hit(sensor_index, now_us)
        return None if hit is None else hit.range_m


@dataclass
class WorldRobot:
    """A robot of the world: its index, drive, ToF scene and its drawn variations."""

    index: int
    drive: Drive
    scene: RobotScene
    motor_gain: tuple[float, float]
    wheel_radius_m: tuple[float, float]


class World:
    """Robots on the plate (module docstring).

    Parameters
    ----------
    scheduler
        The co-simulation's event queue; the world schedules its own steps on it.
    plate_size_m
        ``(Lx, Ly)`` of the plate (from the scenario).
    params
        The robot (default: host/robot_params.toml).
    seed
        Seeds every variation and noise; same seed, same world, bit for bit.
    config
        How the world is simulated.
    """

    def __init__(self, scheduler: Scheduler, plate_size_m: Sequence[float], params: RobotParams | None = None,
                 seed: int = 0, config: WorldConfig | None = None) -> None:
        size = tuple(float(v) for v in plate_size_m)
        if len(size) != 2 or not all(math.isfinite(v) and v > 0 for v in size):
            raise ValueError(f"plate_size_m must be two sizes > 0, got {plate_size_m!r}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        self.scheduler = scheduler
        self.plate_size_m = size
        self.params = params if params is not None else load_robot_params()
        self.config = config if config is not None else WorldConfig()
        self.seed = int(seed)
        body = self.params.body
        if body.length_m > min(size) or body.width_m > min(size):
            raise ValueError(f"a {body.length_m} x {body.width_m} m robot does not fit on a "
                             f"{size[0]} x {size[1]} m plate")
        self.robots: list[WorldRobot] = []
        self._stats = WorldStats()
        self._space = pymunk.Space()
        self._space.gravity = (0.0, 0.0)
        self._space.damping = 1.0
        self._space.collision_slop = self.config.collision_slop_m
        self._add_rim()
        self._bodies: list[pymunk.Body] = []
        self._access: BodyAccess | None = None
        self._step_us = self.config.step_us
        self._dt_s = self._step_us * 1e-6
        tau = self.params.motor.time_constant_s
        self._lag_decay = math.exp(-self._dt_s / tau)
        self._lag_gain = tau * (1.0 - self._lag_decay)
        slip = self.params.slip
        decay = math.exp(-self._dt_s / slip.time_constant_s)
        self._slip_decay = decay
        self._slip_kick = np.array([slip.sigma, slip.sigma, slip.lateral_sigma]) * math.sqrt(1.0 - decay * decay)
        base = self.params.wheels.base_m
        self._drive_matrix = np.array([[0.5, -1.0 / base], [0.5, 1.0 / base]])
        self._circumradius = self.params.body.circumradius_m
        self._half_size = (self.params.body.length_m / 2, self.params.body.width_m / 2)
        self._noise_block = -1
        self._noise_table = np.zeros((0, _NOISE_BLOCK, 3))
        self._distance = np.zeros(0)
        self._idle_wheels = np.zeros((0, 2), dtype=bool)
        self._commands = False
        self._w_rest = np.zeros((0, 2))
        self._caster = ConeCaster(self.config.mounts, self.config.tof_fov_deg, self.config.tof_rays,
                                  self.config.tof_max_range_m, size, body.length_m / 2, body.width_m / 2,
                                  self.config.rim_reflectance, body.reflectance)
        self._cones = ConeBatch(self._caster)
        local = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=np.float64)
        self._corners = local * np.array([body.length_m / 2, body.width_m / 2])
        # Per robot state (rows added by add_robot).
        self._gain = np.zeros((0, 2))
        self._radius = np.zeros((0, 2))
        self._encoder_phase = np.zeros((0, 2))
        self._w = np.zeros((0, 2))  # wheel speeds at the end of the computed step
        self._w_cmd = np.zeros((0, 2))  # commanded speeds of the computed step
        self._phi = np.zeros((0, 2))  # wheel angles at the end of the computed step
        self._slip = np.zeros((0, 3))  # OU states: left, right (relative), lateral
        self._blocked = np.zeros((0, 2), dtype=bool)  # jammed wheels (Drive.block_wheel)
        self._pinned = np.zeros(0, dtype=bool)  # bodies held in place (Drive.pin_body)
        self._pending: list[tuple[int, int, int, int]] = []  # (time_us, robot, motor, duty)
        self._history: PoseHistory | None = None
        # The step being computed covers [_step_t0, _step_t0 + step]; its start state:
        self._step_t0 = -1
        self._w0 = np.zeros((0, 2))
        self._phi0 = np.zeros((0, 2))
        self._event: Event | None = None
        self._known_until_us = math.inf  # poses are known up to here (inf: at rest from now on)
        self._contacts: set[tuple[int, int]] = set()
        self._traj_last = np.zeros((0, 3))
        self._poses_cache: tuple[float, int, np.ndarray] | None = None

    # -- setup ---------------------------------------------------------------------------------
    def _add_rim(self) -> None:
        lx, ly = self.plate_size_m
        t, i = _RIM_THICKNESS_M, _RIM_INSET_M
        static = self._space.static_body
        for x0, y0, x1, y1 in ((-t, -t, i, ly + t), (lx - i, -t, lx + t, ly + t),
                               (-t, -t, lx + t, i), (-t, ly - i, lx + t, ly + t)):
            wall = pymunk.Poly(static, [(x0, y0), (x1, y0), (x1, y1), (x0, y1)])
            wall.friction = self.params.body.friction
            wall.elasticity = 0.0
            self._space.add(wall)

    def add_robot(self, x_m: float, y_m: float, heading_rad: float = 0.0) -> WorldRobot:
        """Place a robot at rest; its body must lie on the plate and overlap no other robot."""
        if self._event is not None or self._known_until_us != math.inf:
            raise RuntimeError("robots can only be added while the world is at rest")
        pose = np.array([float(x_m), float(y_m), float(heading_rad)])
        if not np.all(np.isfinite(pose)):
            raise ValueError(f"robot pose must be finite, got {pose.tolist()}")
        edge = float(self._edge_distances(pose[None, :]).min())
        if edge < 0:
            raise ValueError(f"a robot at ({x_m}, {y_m}) heading {heading_rad} rad reaches "
                             f"{-edge:.4f} m past the plate's edge")
        body_params = self.params.body
        body = pymunk.Body(body_params.mass_kg,
                           pymunk.moment_for_box(body_params.mass_kg, (body_params.length_m, body_params.width_m)))
        body.position = (pose[0], pose[1])
        body.angle = pose[2]
        shape = pymunk.Poly.create_box(body, (body_params.length_m, body_params.width_m))
        shape.friction = body_params.friction
        shape.elasticity = 0.0
        self._space.add(body, shape)
        ids = {b.id: i for i, b in enumerate(self._bodies)}
        for info in self._space.shape_query(shape):
            other = ids.get(info.shape.body.id) if info.shape is not None else None
            points = info.contact_point_set.points
            if other is not None and points and min(p.distance for p in points) < -self.config.overlap_tolerance_m:
                self._space.remove(body, shape)
                raise ValueError(f"a robot at ({x_m}, {y_m}) overlaps robot {other}")
        index = len(self._bodies)
        self._bodies.append(body)
        self._access = BodyAccess(self._space, self._bodies, self.config.use_batch)
        rng = np.random.default_rng([self.seed, 0x57A1, index])
        gain = 1.0 + self.params.motor.gain_sigma * rng.standard_normal(2)
        radius = self.params.wheels.radius_m * (1.0 + self.params.wheels.radius_sigma * rng.standard_normal(2))
        phase = rng.random(2)
        self._gain = np.vstack([self._gain, np.maximum(gain, 0.0)])
        self._radius = np.vstack([self._radius, radius])
        self._encoder_phase = np.vstack([self._encoder_phase, phase])
        for name in ("_w", "_w_cmd", "_phi", "_w0", "_phi0"):
            setattr(self, name, np.vstack([getattr(self, name), np.zeros((1, 2))]))
        self._slip = np.vstack([self._slip, np.zeros((1, 3))])
        self._blocked = np.vstack([self._blocked, np.zeros((1, 2), dtype=bool)])
        self._pinned = np.append(self._pinned, False)
        self._distance = np.append(self._distance, 0.0)
        self._idle_wheels = np.vstack([self._idle_wheels, np.ones((1, 2), dtype=bool)])
        self._w_rest = np.vstack([self._w_rest, self.config.rest_speed_m_s / radius[None, :]])
        self._noise_block = -1
        self._traj_last = np.vstack([self._traj_last, pose[None, :]])
        now = self.scheduler.now_us
        if self._history is None:
            self._history = PoseHistory(now, pose[None, :], np.zeros((1, 2)), self._step_us,
                                        int(round(self.config.history_s * 1e6)))
        else:
            self._history.add_robot(pose, np.zeros(2))
        self._poses_cache = None
        self._stats.trajectories.append([(now, float(pose[0]), float(pose[1]), float(pose[2]))])
        self._stats.min_edge_distance_m = min(self._stats.min_edge_distance_m, edge)
        robot = WorldRobot(index, Drive(self, index), RobotScene(self, index),
                           (float(gain[0]), float(gain[1])), (float(radius[0]), float(radius[1])))
        self.robots.append(robot)
        return robot

    # -- queries ---------------------------------------------------------------------------------
    @property
    def stats(self) -> WorldStats:
        """The statistics so far (``distance_m`` is brought up to date on each read)."""
        self._stats.distance_m = [float(d) for d in self._distance]
        return self._stats

    @property
    def moving(self) -> bool:
        """Whether the world is stepping (some robot moves or has a duty)."""
        return self._known_until_us != math.inf

    @property
    def history(self) -> PoseHistory:
        if self._history is None:
            raise RuntimeError("the world has no robots")
        return self._history

    def check_known(self, t_us: float) -> None:
        """Raise ValueError if poses at ``t_us`` are not computed yet (a time in the future)."""
        if t_us > self._known_until_us:
            raise ValueError(f"pose at {t_us} us asked before the world got there "
                             f"(computed up to {self._known_until_us} us)")

    def poses_at(self, t_us: float) -> np.ndarray:
        """``(N, 3)`` poses (x, y, unwrapped heading) of all robots at ``t_us``."""
        history = self.history
        cache = self._poses_cache
        if cache is not None and cache[0] == t_us and cache[1] == history.version:
            return cache[2]
        self.check_known(t_us)
        poses = history.poses_at(t_us)
        self._poses_cache = (t_us, history.version, poses)
        return poses

    def tof_time_us(self, now_us: float) -> float:
        """The instant the ToF cones see at ``now_us``: the last step boundary (poses there are
        the history's own entries while the world steps)."""
        return float(now_us // self._step_us * self._step_us)

    def pose_at(self, robot: int, t_us: float) -> Pose:
        """Pose of one robot at ``t_us`` (now or in the past, within the history kept)."""
        x, y, th = self.poses_at(t_us)[self._robot_index(robot)]
        return Pose(float(x), float(y), float(math.remainder(th, 2.0 * math.pi)))

    def position_at(self, robot: int, t_us: float) -> tuple[float, float]:
        x, y, _ = self.poses_at(t_us)[self._robot_index(robot)]
        return float(x), float(y)

    def _robot_index(self, robot: int) -> int:
        if isinstance(robot, bool) or not isinstance(robot, (int, np.integer)) or not 0 <= robot < len(self.robots):
            raise ValueError(f"robot must be an index in 0..{len(self.robots) - 1}, got {robot!r}")
        return int(robot)

    def _edge_distances(self, poses: np.ndarray) -> np.ndarray:
        """Distance of each body's nearest corner to the plate's edge, ``(N,)``."""
        c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
        lc = self._corners
        cx = poses[:, None, 0] + c[:, None] * lc[None, :, 0] - s[:, None] * lc[None, :, 1]
        cy = poses[:, None, 1] + s[:, None] * lc[None, :, 0] + c[:, None] * lc[None, :, 1]
        lx, ly = self.plate_size_m
        return np.minimum(np.minimum(cx, lx - cx), np.minimum(cy, ly - cy)).min(axis=1)

    # -- motors and encoders ---------------------------------------------------------------------
    def _command(self, robot: int, motor: int, duty: int, now_us: int) -> None:
        speed = self._speed_of(robot, motor, duty)
        if self._event is None and not self._pending and speed == self._w_cmd[robot, motor]:
            return  # at rest and nothing changes (a firmware repeating a zero duty wakes nothing)
        self._pending.append((now_us, robot, motor, duty))
        if self._event is None:
            start = max(now_us, self.scheduler.now_us)
            first = (start // self._step_us + 1) * self._step_us
            self._known_until_us = float(first)
            self._event = self.scheduler.at(first, self._step, WORLD_STEP_PRIORITY)

    def _speed_of(self, robot: int, motor: int, duty: int) -> float:
        if self._blocked[robot, motor]:
            return 0.0
        params = self.params
        return commanded_speed_scalar(duty, float(self._gain[robot, motor]), params.wheel_speed_max_rad_s,
                                      params.motor.dead_band)

    def _block(self, robot: int, motor: int, blocked: bool) -> None:
        self._blocked[robot, motor] = blocked
        # The duty in force is commanded again: 0 while jammed, its own speed once free.
        self._pending.append((self.scheduler.now_us, robot, motor, self.robots[robot].drive.duty(motor)))
        if self._event is None:
            first = (self.scheduler.now_us // self._step_us + 1) * self._step_us
            self._known_until_us = float(first)
            self._event = self.scheduler.at(first, self._step, WORLD_STEP_PRIORITY)

    def _pin(self, robot: int, pinned: bool) -> None:
        self._pinned[robot] = pinned

    def _in_step(self, now_us: float) -> bool:
        return 0 <= self._step_t0 <= now_us <= self._step_t0 + self._step_us

    def _wheel_in_step(self, robot: int, motor: int, now_us: float) -> tuple[float, float, float] | None:
        """(time into the current step, speed at its start, commanded speed), or None when
        ``now_us`` lies outside the step computed last."""
        self.check_known(now_us)
        if not 0 <= self._step_t0 <= now_us <= self._step_t0 + self._step_us:
            return None
        return (now_us - self._step_t0) * 1e-6, float(self._w0[robot, motor]), float(self._w_cmd[robot, motor])

    def _wheel_angle(self, robot: int, motor: int, now_us: float) -> float:
        state = self._wheel_in_step(robot, motor, now_us)
        if state is not None:
            s, w0, wc = state
            tau = self.params.motor.time_constant_s
            return float(self._phi0[robot, motor] + wc * s + (w0 - wc) * tau * (1.0 - math.exp(-s / tau)))
        if now_us >= self.history.newest_us:
            return float(self._phi[robot, motor])
        return float(self.history.wheels_at(robot, now_us)[motor])

    def _wheel_speed(self, robot: int, motor: int, now_us: float) -> float:
        state = self._wheel_in_step(robot, motor, now_us)
        if state is not None:
            s, w0, wc = state
            return wc + (w0 - wc) * math.exp(-s / self.params.motor.time_constant_s)
        if now_us >= self.history.newest_us:
            return float(self._w[robot, motor])
        raise ValueError("wheel speeds are kept for the current step only")

    # -- stepping --------------------------------------------------------------------------------
    def _apply_pending(self, t_us: int) -> None:
        keep = []
        changed = False
        for item in self._pending:
            when, robot, motor, duty = item
            if when < t_us:
                self._w_cmd[robot, motor] = self._speed_of(robot, motor, duty)
                changed = True
            else:
                keep.append(item)
        self._pending = keep
        if changed:
            self._idle_wheels = self._w_cmd == 0.0
            self._commands = bool(not self._idle_wheels.all())

    def _noise(self, step_index: int) -> np.ndarray:
        """``(N, 3)`` standard normals of every robot for grid step ``step_index``.

        Each robot's draws come from its own generator, in blocks of ``_NOISE_BLOCK`` steps
        keyed by (seed, robot, block): a pure function of the robot and the step.
        """
        block, offset = divmod(step_index, _NOISE_BLOCK)
        n = len(self.robots)
        if self._noise_block != block or self._noise_table.shape[0] != n:
            self._noise_table = np.stack([
                np.random.default_rng([self.seed, 0x5119, i, block]).standard_normal((_NOISE_BLOCK, 3))
                for i in range(n)]) if n else np.zeros((0, _NOISE_BLOCK, 3))
            self._noise_block = block
        return self._noise_table[:, offset]

    def _step(self) -> None:
        t0 = self.scheduler.now_us
        history = self.history
        if history.newest_us < t0:
            history.append(t0, history.last_poses(), self._phi, stepped=False)
        if self._pending:
            self._apply_pending(t0)
        if self._blocked.any():
            self._w = np.where(self._blocked, 0.0, self._w)  # a jammed wheel stops dead
        poses0 = history.last_poses()
        self._w0 = w0 = self._w
        self._phi0 = self._phi
        diff = w0 - self._w_cmd
        w1 = self._w_cmd + diff * self._lag_decay
        dphi = self._w_cmd * self._dt_s + diff * self._lag_gain
        if self._idle_wheels.any():
            w1[self._idle_wheels & (np.abs(w1) < self._w_rest)] = 0.0
        turning = dphi.any(axis=1)
        slip = self._slip
        if turning.any():
            fresh = slip * self._slip_decay + self._slip_kick * self._noise(t0 // self._step_us)
            slip = self._slip = np.where(turning[:, None], fresh, slip)
        ground = dphi * self._radius * (1.0 + slip[:, 0:2])
        motion = ground @ self._drive_matrix  # (N, 2): travel and heading change
        ds, dth = motion[:, 0], motion[:, 1]
        mid = poses0[:, 2] + 0.5 * dth
        chord = ds * (1.0 - dth * dth / 24.0)  # sinc(dth / 2) to 1e-12 for the steps' angles
        side = slip[:, 2] * ds
        cm, sm = np.cos(mid), np.sin(mid)
        velocity = np.empty((len(ds), 2))
        velocity[:, 0] = chord * cm - side * sm
        velocity[:, 1] = chord * sm + side * cm
        velocity *= 1.0 / self._dt_s
        if self._pinned.any():
            velocity[self._pinned] = 0.0  # the wheels slip, the body stays
            dth = np.where(self._pinned, 0.0, dth)
        access = self._access
        access.set_velocities(velocity, dth * (1.0 / self._dt_s))
        # pymunk (Chipmunk) moves the bodies with the velocities they have *before* it finds
        # and solves the contacts of a step; so the step is used as a predictor (move with the
        # commanded velocities, find the contacts there, solve them) and the bodies are then
        # moved from where they were with the solved velocities: a body stops where the
        # commanded motion would have overlapped, within one step's motion short of contact.
        self._space.step(self._dt_s)
        solved_v, solved_w = access.velocities()
        poses = poses0.copy()
        poses[:, 0:2] += solved_v * self._dt_s
        poses[:, 2] += solved_w * self._dt_s
        edge = self._edge_approach(poses)
        access.set_poses(poses)
        self._w = w1
        self._phi = self._phi + dphi
        self._step_t0 = t0
        t1 = t0 + self._step_us
        history.append(t1, poses, self._phi, stepped=True)
        self._known_until_us = float(t1)
        delta = poses - poses0
        moved = np.abs(delta).max(axis=1) > _MOVED_EPS_M
        if moved.any():
            self._update_stats(t1, delta, poses, moved, edge)
        self._stats.steps += 1
        if self._commands or w1.any() or moved.any() or self._pending:
            self._event = self.scheduler.at(t1, self._step, WORLD_STEP_PRIORITY)
        else:
            self._event = None
            self._known_until_us = math.inf
            for i in range(len(self.robots)):
                self._record_point(i, t1, poses[i])

    def _edge_approach(self, poses: np.ndarray) -> float:
        """The least distance of a body corner to the plate's edge, where it may be below the
        least seen so far (else inf): only bodies whose centre lies within that plus their
        circumradius of the edge are looked at."""
        lx, ly = self.plate_size_m
        r = self._circumradius + max(0.0, min(self._stats.min_edge_distance_m, max(lx, ly)))
        x, y = poses[:, 0], poses[:, 1]
        near = (np.minimum(x, y) < r) | (x > lx - r) | (y > ly - r)
        if not near.any():
            return math.inf
        return float(self._edge_distances(poses[near]).min())

    def _update_stats(self, t_us: int, delta: np.ndarray, poses: np.ndarray, moved: np.ndarray,
                      edge: float) -> None:
        stats = self._stats
        self._distance += np.hypot(delta[:, 0], delta[:, 1])
        if edge < stats.min_edge_distance_m:
            stats.min_edge_distance_m = edge
        deep = set()
        for i, j in self._access.robot_contact_pairs():
            depth = box_penetration_m(poses[i], poses[j], self._half_size)
            if depth > stats.max_penetration_m:
                stats.max_penetration_m = depth
            if depth > self.config.overlap_tolerance_m:
                deep.add((i, j))
        if deep or self._contacts:
            stats.body_overlaps += len(deep - self._contacts)
            self._contacts = deep
        if stats.steps % _TRAJECTORY_EVERY:
            return
        last = self._traj_last
        far = (np.hypot(poses[:, 0] - last[:, 0], poses[:, 1] - last[:, 1]) >= self.config.trajectory_spacing_m) \
            | (np.abs(poses[:, 2] - last[:, 2]) >= self.config.trajectory_turn_rad)
        if far.any():
            for i in np.flatnonzero(far).tolist():
                self._record_point(i, t_us, poses[i])

    def _record_point(self, robot: int, t_us: int, pose: np.ndarray) -> None:
        track = self._stats.trajectories[robot]
        if track and track[-1][1:] == (float(pose[0]), float(pose[1]), float(pose[2])):
            return
        track.append((int(t_us), float(pose[0]), float(pose[1]), float(pose[2])))
        self._traj_last[robot] = pose
