"""Building a mission's world: the plate, its vibration field, the radio medium, the robots.

Every mission runs in the swarm world (host.sim.world): each robot is a body on the plate,
placed at its position, its motors and encoders on the world's wheels, its MPU6050 fed by a
source of its own (the plate's normal acceleration where the robot is at each instant, plus
the body's own acceleration and yaw rate while it drives: host.sim.plate_source.RobotSource),
its ToF sensors looking at the world's cones, its radio placed on the medium by the world's
pose history, as is the base station's view of it, and a battery that browns out. A robot
that never moves sees exactly the plate field a fixed point sees, and the world does not step
while nothing moves.
"""

from __future__ import annotations

import functools
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from host.binding import FirmwareConfigError, FirmwareRobot
from host.binding.robot import MISSIONS, config_value
from host.config import Config, ConfigError
from host.mission.positions import default_positions, random_points, robot_positions
from host.radio.loss import BernoulliLoss, GilbertElliottLoss, LogDistanceLoss, NoLoss, PathLoss
from host.radio.medium import SwarmMedium
from host.sim.devices import Mpu6050Config
from host.sim.clock import RobotClock
from host.sim.hardware import LogLine, RobotHardware
from host.sim.kernel import Scheduler
from host.sim.pose import World
from host.sim.robot import RobotDevices, build_robot
from host.sim.swarm import SimRobot, Swarm, Timing

# Explore: random start points keep this clearance between two robots' circumcircles, m.
_PLACEMENT_CLEARANCE_M = 0.01
# A robot at a random point whose body would overlap another's tries this many other headings.
_HEADING_ATTEMPTS = 16
# Explore: the world is looked at this often for recordings (poses, which ToF sensors range).
SNAPSHOT_PERIOD_US = 1_000_000
# The missions' physics step (host.sim.world.WorldConfig.step_us): 40 ms, 1.1 mm of travel at
# the robots' top speed, below the firmware's 100 ms control period (the motor command latency
# is at most a step) and its ToF cadence (the cones see the world at the last step boundary).
WORLD_STEP_US = 40_000


def check_firmware_config(config: Config, plate_size_m: tuple[float, float] = (1.0, 1.0)) -> None:
    """Let the firmware itself judge its configuration before any robot starts (the last
    robot's: its id is the largest), on a plate of ``plate_size_m``."""
    if config.firmware.mission not in MISSIONS:
        raise ConfigError(f"firmware.mission: {config.firmware.mission!r} is not a mission "
                          f"(known: {', '.join(MISSIONS)})")
    if config.firmware.mission == "inspect":
        _check_inspect(config)
    probe = RobotHardware(clock=lambda: 0, seed=0)
    fw = robot_firmware_config(config, config.mission.robots - 1, plate_size_m)
    try:
        FirmwareRobot(probe, fw)
    except FirmwareConfigError as exc:
        if exc.field == "swarm_size" and config.firmware.mission == "inspect":
            raise ConfigError(f"mission.robots: the inspect mission needs 2 robots at least (robot "
                              f"0 is the stationary reference, the others explore), got "
                              f"{config.mission.robots}") from None
        if exc.field in ("navigation.plate_x_mm", "navigation.plate_y_mm"):
            raise ConfigError(f"plate.size_m: a {plate_size_m[0]} m x {plate_size_m[1]} m plate is "
                              "beyond what the robots' navigation takes (0.1 .. 32 m a side)") from None
        raise ConfigError(f"firmware.{exc.field}: {config_value(config.firmware, exc.field)!r} "
                          "is out of range (see `swarm-emu config show`)") from None


def _check_inspect(config: Config) -> None:
    """What only the whole configuration can tell about an inspect run."""
    inspect, modes = config.firmware.inspect, config.firmware.bands.count
    if len(inspect.kernels) != modes:
        raise ConfigError(f"firmware.inspect.kernels: one [sigma_v, l, sigma_n] per band "
                          f"(firmware.bands.count = {modes}), got {len(inspect.kernels)}")
    if config.mission.duration_s * 1000 <= inspect.explore_ms:
        raise ConfigError(f"mission.duration_s: {config.mission.duration_s:g} s ends before the "
                          f"exploration does (firmware.inspect.explore_ms = {inspect.explore_ms} ms): "
                          "no robot would compute its damage map")


def _explores(config: Config) -> bool:
    """The missions whose robots drive (inspect: all but its reference robot, robot 0)."""
    return config.firmware.mission in ("explore", "inspect")


def _reference_point(size_m: tuple[float, float]) -> tuple[float, float]:
    """The inspect mission's reference robot: the midpoint of the edge y = 0, 2 cm in (a free
    edge on the paper's plate, an antinode of both dominant modes)."""
    return default_positions(size_m)[0]


def _explore_positions(config: Config, size_m: tuple[float, float], params: Any) -> list[tuple[float, float]]:
    """Seeded random start points inside the plate less the navigation margin, the robots
    apart by their bodies' circumcircles (any headings) and a clearance."""
    mission = config.mission
    margin = max(config.firmware.navigation.edge_margin_mm / 1000.0, params.body.circumradius_m)
    spacing = 2.0 * params.body.circumradius_m + _PLACEMENT_CLEARANCE_M
    low, high = margin, np.asarray(size_m) - margin
    if np.any(high < low):
        raise ConfigError(f"firmware.navigation.edge_margin_mm: the {size_m[0]} m x {size_m[1]} m "
                          f"plate has no room for robots {margin} m from its edges")
    rng = np.random.default_rng([mission.seed, 0x505])
    if config.firmware.mission == "inspect":
        # robot 0 stands at the reference point, the rovers keep away from it
        reference = [_reference_point(size_m)]
        return reference + random_points(rng, mission.robots - 1, low, high, reference, spacing)
    return random_points(rng, mission.robots, low, high, [], spacing)


def start_poses(config: Config, size_m: tuple[float, float], params: Any,
                edges: Any = None) -> list[tuple[float, float, float]]:
    """Where each robot starts: (x, y, heading).

    The explore mission without mission.positions_m starts from seeded random points (see
    :func:`_explore_positions`) with seeded random headings: the paper randomises the initial
    positions. Otherwise the points are host.mission.positions' (configured, default, random
    beyond the list), facing +x.
    """
    if _explores(config) and not config.mission.positions_m:
        positions = _explore_positions(config, size_m, params)
        rng = np.random.default_rng([config.mission.seed, 0x4EAD])
        headings = rng.uniform(-math.pi, math.pi, len(positions))
        if config.firmware.mission == "inspect":
            headings[0] = 0.0  # the reference robot, along its edge
        return [(x, y, float(h)) for (x, y), h in zip(positions, headings)]
    spacing = 2.0 * params.body.circumradius_m + _PLACEMENT_CLEARANCE_M
    return [(x, y, 0.0) for x, y in robot_positions(config, size_m, edges, spacing)]


def place_robots(world: Any, poses: list[tuple[float, float, float]], config: Config) -> None:
    """Every robot into the world; a robot at a random point (beyond mission.positions_m) whose
    body would overlap another's tries other seeded headings first."""
    listed = len(config.mission.positions_m)
    rng = np.random.default_rng([config.mission.seed, 0x4EAE])
    for index, (x, y, heading) in enumerate(poses):
        tries = [heading] + ([] if index < listed else
                             [heading + math.pi / 2] + list(rng.uniform(-math.pi, math.pi, _HEADING_ATTEMPTS)))
        for k, h in enumerate(tries):
            try:
                world.add_robot(x, y, float(h))
                break
            except ValueError as exc:
                if k == len(tries) - 1:
                    raise ConfigError(f"mission.positions_m[{index}]: {exc}") from None


@dataclass
class Plate:
    """The plate of a mission: its modes, its random field and the energy of each mode."""

    modes: Any
    field: Any
    time_model: str
    energy_shares: np.ndarray

    def summary(self) -> dict[str, Any]:
        # The two modes carrying most of the acceleration energy; none without excitation.
        shares = self.energy_shares
        dominant = sorted(int(i) for i in np.argsort(shares)[::-1][:2] if shares[i] > 0)
        return {
            "time_model": self.time_model,  # which excitation model the results hold for
            "frequencies_hz": [float(f) for f in self.modes.frequencies_hz],
            "energy_share": [float(e) for e in shares],
            "dominant_modes": dominant,
            "dominant_modes_hz": [float(self.modes.frequencies_hz[i]) for i in dominant],
        }


def solve_plate(config: Config, scenario: Any, progress: bool, cache_dir: Path | None = None) -> Plate:
    from host.sim.plate import ExcitationConfig, PlateField, energy_shares, solve_modes

    log = (lambda line: print(line, file=sys.stderr)) if progress else None
    try:
        modes = solve_modes(scenario, n_modes=config.plate.modes, progress=log, cache_dir=cache_dir)
    except ValueError as exc:
        raise ConfigError(f"plate.modes: {exc}") from None
    excitation = ExcitationConfig(time_model=config.plate.time_model,
                                  uniform_psd_m2_s3=config.plate.excitation_psd_m2_s3)
    field = PlateField(modes, excitation, seed=config.mission.seed)
    return Plate(modes, field, config.plate.time_model, energy_shares(modes, excitation))


def radio_medium(config: Config, scheduler: Scheduler, world: World,
                 station_xy: tuple[float, float], frame_trace: int = 0) -> SwarmMedium:
    """The shared medium of the [radio] section; radios are attached in robot order, the base
    station (at ``station_xy``) last. ``frame_trace``: how many of the latest frames the medium
    keeps in its trace (for recordings; 0: none)."""
    radio = config.radio
    path = PathLoss(exponent=radio.path_loss_exponent, loss_at_1m_db=radio.path_loss_at_1m_db,
                    shadowing_sigma_db=radio.shadowing_sigma_db)
    loss = {
        "none": lambda: NoLoss(),
        "bernoulli": lambda: BernoulliLoss(radio.loss_probability),
        "log_distance": lambda: LogDistanceLoss(path=path),
        "gilbert_elliott": lambda: GilbertElliottLoss(
            loss_good=radio.burst_loss_good, loss_bad=radio.burst_loss_bad,
            mean_good_us=radio.burst_mean_good_ms * 1e3, mean_bad_us=radio.burst_mean_bad_ms * 1e3),
    }[radio.loss_model]()

    robots = config.mission.robots

    def position(index: int, t_us: int) -> tuple[float, float]:
        if index >= robots:
            return station_xy
        return world.position_at(index, t_us)

    return SwarmMedium(scheduler, np.random.default_rng([config.mission.seed, 0x2F4]), loss=loss,
                       capture_margin_db=radio.capture_margin_db, positions=position,
                       path_loss=path, trace=frame_trace)


def check_config(config: Config, scenario: Any = None) -> None:
    """Everything a run checks before it starts, without running: the firmware's judgement
    and the robots' start points on the scenario's plate (default: the paper's)."""
    from host.sim.plate import Scenario
    from host.sim.world import load_robot_params

    scenario = scenario if scenario is not None else Scenario.default()
    check_firmware_config(config, tuple(scenario.plate.size_m))
    start_poses(config, tuple(scenario.plate.size_m), load_robot_params(), scenario.plate.edges)


def robot_firmware_config(config: Config, index: int,
                          plate_size_m: tuple[float, float] = (1.0, 1.0)) -> Any:
    """Robot ``index``'s firmware configuration: its id, the swarm's radio channel and size,
    the plate it must stay on."""
    from host.config import updated

    return updated(config.firmware, robot_id=index, swarm_size=config.mission.robots,
                   radio={"channel": config.radio.channel, "data_rate": config.radio.data_rate},
                   navigation={"plate_x_mm": int(round(plate_size_m[0] * 1000)),
                               "plate_y_mm": int(round(plate_size_m[1] * 1000))})


def robot_clock(config: Config, index: int) -> RobotClock:
    """Robot ``index``'s crystal: a seeded error within +-mission.clock_ppm and a seeded offset
    within a second (0 ppm: every clock reads the true time)."""
    ppm = config.mission.clock_ppm
    if ppm == 0:
        return RobotClock()
    rng = np.random.default_rng([config.mission.seed, 0xC10C, index])
    return RobotClock(ppb=int(round(rng.uniform(-ppm, ppm) * 1000)),
                      offset_us=int(rng.integers(0, 1_000_000)))


_RATE_BPS = {0: 250_000, 1: 1_000_000, 2: 2_000_000}


def base_station(config: Config, scheduler: Scheduler, world: World, medium: Any) -> Any:
    """The supervisor on the medium (attached after the robots): position replies from the
    robots' true poses plus noise, time beacons."""
    from host.radio import Nrf24l01
    from host.radio.base_station import BaseStation, BaseStationConfig as StationConfig

    bs = config.base_station
    station = StationConfig(
        beacon_period_us=bs.beacon_period_ms * 1000, position_noise_mm=bs.position_noise_mm,
        heading_noise_deg=bs.heading_noise_deg, seed=config.mission.seed,
        channel=config.radio.channel, data_rate_bps=_RATE_BPS[config.radio.data_rate],
        retries=config.firmware.radio.retries, retry_delay_us=config.firmware.radio.retry_delay_us)

    def pose(robot: int, t_us: int) -> tuple[float, float, float]:
        p = world.pose_at(robot, t_us)
        return p.x_m, p.y_m, p.heading_rad

    return BaseStation(scheduler, Nrf24l01(scheduler, medium, name="base"), pose, station)


@dataclass
class MissionSetup:
    """Everything a run needs, built and wired, not yet started."""

    config: Config
    scenario: Any
    plate: Plate
    positions: list[tuple[float, float]]
    scheduler: Scheduler
    swarm: Swarm
    medium: Any
    devices: list[RobotDevices]
    station: Any  # the base station
    record_starts_us: list[list[int]]  # per robot: true times an accelerometer record began
    started_s: float  # perf_counter at the start of the setup
    world: Any = None  # the swarm world (host.sim.world.World)
    batteries: list[Any] | None = None  # per robot (host.sim.world.Battery)
    # explore: every SNAPSHOT_PERIOD_US (t_us, poses (N, 3), ToF ranging (N, 3)), for recordings
    snapshots: list[tuple[int, np.ndarray, np.ndarray]] | None = None
    station_xy: tuple[float, float] = (0.5, 0.5)  # where the base station's radio is, m

    @property
    def robots(self) -> list[SimRobot]:
        return self.swarm.robots


def _fifo_records_accel(imu: Any) -> bool:
    from host.sim.devices.mpu6050 import FIFO_EN, FIFOEN_ACCEL

    return bool(imu.peek(FIFO_EN) & FIFOEN_ACCEL)


def _snapshots(scheduler: Scheduler, world: Any, devices: list[RobotDevices]
               ) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """Every SNAPSHOT_PERIOD_US from now on: the world's poses and which ToF sensors range."""
    from host.sim.kernel import PRIORITY_OBSERVER

    kept: list[tuple[int, np.ndarray, np.ndarray]] = []

    def look() -> None:
        now = scheduler.now_us
        ranging = np.array([[sensor.ranging for sensor in d.tof] for d in devices], dtype=bool)
        kept.append((now, world.poses_at(now).copy(), ranging))

    scheduler.every(SNAPSHOT_PERIOD_US, look, PRIORITY_OBSERVER)
    return kept


def build_mission(config: Config, scenario: Any = None, progress: bool = True,
                  cache_dir: Path | None = None,
                  log_sink: Callable[[int, LogLine], None] | None = None,
                  robot_params: Any = None, frame_trace: int = 0) -> MissionSetup:
    """The plate, the world, the medium and every robot of ``config`` on ``scenario``
    (default: the paper's intact plate); ``robot_params`` (host.sim.world.RobotParams, default
    host/robot_params.toml) for every robot. ``frame_trace``: frames the medium's trace keeps
    (see radio_medium)."""
    from host.sim.plate import Scenario
    from host.sim.plate_source import PathCoefficients, RobotSource
    from host.sim.world import Battery, World, WorldConfig, load_robot_params

    started_s = time.perf_counter()
    mission = config.mission
    scenario = scenario if scenario is not None else Scenario.default()
    size = tuple(scenario.plate.size_m)
    check_firmware_config(config, size)
    params = robot_params if robot_params is not None else load_robot_params()
    poses = start_poses(config, size, params, scenario.plate.edges)
    positions = [(x, y) for x, y, _ in poses]
    plate = solve_plate(config, scenario, progress, cache_dir)
    scheduler = Scheduler()
    world = World(scheduler, size, params=params, seed=mission.seed,
                  config=WorldConfig(step_us=WORLD_STEP_US))
    place_robots(world, poses, config)
    # The base station looks down on the plate from above its centre.
    station_xy = (size[0] / 2, size[1] / 2)
    medium = radio_medium(config, scheduler, world, station_xy, frame_trace)
    sensor = Mpu6050Config(accel_noise_density_ug_rthz=config.sensors.accel_noise_density_ug_rthz)
    swarm = Swarm(scheduler)
    devices = []
    batteries = []
    record_starts: list[list[int]] = []
    path = PathCoefficients(world, plate.field)  # the field along every robot's path, shared
    for index in range(mission.robots):
        source = RobotSource(world, index, plate.field, path)
        sink = None if log_sink is None else functools.partial(log_sink, index)
        battery = Battery(scheduler, params)
        batteries.append(battery)
        robot = build_robot(index, scheduler, imu_source=source, scene=world.robots[index].scene,
                            drive=world.robots[index].drive, battery=battery, medium=medium,
                            seed=mission.seed, imu_config=sensor, log_sink=sink,
                            robot_clock=robot_clock(config, index))
        starts: list[int] = []
        record_starts.append(starts)

        def fifo_enabled(now_us: int, source=source, starts=starts, imu=robot.imu) -> None:
            # Under the frozen time model each record reads the one segment from its start
            # (a gyro stream is no record).
            if _fifo_records_accel(imu):
                source.start_record(now_us)
                starts.append(now_us)

        robot.imu.on_fifo_enable = fifo_enabled
        # The listen mission's references need every sample the FIFO took (explore: kept off,
        # an hour of records would be hundreds of MB).
        robot.imu.fifo_accel_log = None if _explores(config) else []
        devices.append(robot)
        timing = Timing(cpu_time=mission.cpu_time, wake_jitter_us=mission.wake_jitter_us,
                        jitter_seed=mission.seed * 1000 + index)
        sim = swarm.add(robot.hardware, robot_firmware_config(config, index, size), timing)
        if robot.power is not None:
            robot.power.attach(sim)
    station = base_station(config, scheduler, world, medium)
    station.start()
    snapshots = _snapshots(scheduler, world, devices) if _explores(config) else None
    return MissionSetup(config, scenario, plate, positions, scheduler, swarm, medium, devices,
                        station, record_starts, started_s, world, batteries, snapshots,
                        station_xy)
