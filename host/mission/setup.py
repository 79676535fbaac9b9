"""Building a mission's world: the plate, its vibration field, the radio medium, the robots."""

from __future__ import annotations

import functools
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
from host.mission.positions import robot_positions
from host.radio.loss import BernoulliLoss, GilbertElliottLoss, LogDistanceLoss, NoLoss, PathLoss
from host.radio.medium import SwarmMedium
from host.sim.devices import Mpu6050Config
from host.sim.devices.scene import Pose
from host.sim.clock import RobotClock
from host.sim.hardware import LogLine, RobotHardware
from host.sim.kernel import Scheduler
from host.sim.pose import StandingWorld
from host.sim.robot import RobotDevices, build_robot
from host.sim.swarm import SimRobot, Swarm, Timing

def check_firmware_config(config: Config) -> None:
    """Let the firmware itself judge its configuration before any robot starts (the last
    robot's: its id is the largest)."""
    if config.firmware.mission not in MISSIONS:
        raise ConfigError(f"firmware.mission: {config.firmware.mission!r} is not a mission "
                          f"(known: {', '.join(MISSIONS)})")
    probe = RobotHardware(clock=lambda: 0, seed=0)
    try:
        FirmwareRobot(probe, robot_firmware_config(config, config.mission.robots - 1))
    except FirmwareConfigError as exc:
        raise ConfigError(f"firmware.{exc.field}: {config_value(config.firmware, exc.field)!r} "
                          "is out of range (see `swarm-emu config show`)") from None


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


def radio_medium(config: Config, scheduler: Scheduler, world: StandingWorld,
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
        pose = world.pose_at(index, t_us)
        return pose.x_m, pose.y_m

    return SwarmMedium(scheduler, np.random.default_rng([config.mission.seed, 0x2F4]), loss=loss,
                       capture_margin_db=radio.capture_margin_db, positions=position,
                       path_loss=path, trace=frame_trace)


def check_config(config: Config, scenario: Any = None) -> None:
    """Everything a run checks before it starts, without running: the firmware's judgement
    and the robots' start points on the scenario's plate (default: the paper's)."""
    from host.sim.plate import Scenario

    scenario = scenario if scenario is not None else Scenario.default()
    check_firmware_config(config)
    robot_positions(config, tuple(scenario.plate.size_m), scenario.plate.edges)


def robot_firmware_config(config: Config, index: int) -> Any:
    """Robot ``index``'s firmware configuration: its id, the swarm's radio channel and size."""
    from host.config import updated

    return updated(config.firmware, robot_id=index, swarm_size=config.mission.robots,
                   radio={"channel": config.radio.channel, "data_rate": config.radio.data_rate})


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


def base_station(config: Config, scheduler: Scheduler, world: StandingWorld, medium: Any) -> Any:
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
    record_starts_us: list[list[int]]  # per robot: true times its FIFO was enabled
    started_s: float  # perf_counter at the start of the setup
    station_xy: tuple[float, float] = (0.5, 0.5)  # where the base station's radio is, m
    @property
    def robots(self) -> list[SimRobot]:
        return self.swarm.robots


def build_mission(config: Config, scenario: Any = None, progress: bool = True,
                  cache_dir: Path | None = None,
                  log_sink: Callable[[int, LogLine], None] | None = None,
                  frame_trace: int = 0) -> MissionSetup:
    """The plate, the medium and every robot of ``config`` on ``scenario`` (default: the
    paper's intact plate). ``frame_trace``: frames the medium's trace keeps (see
    radio_medium)."""
    from host.sim.plate import Scenario
    from host.sim.plate_source import PlatePointSource

    started_s = time.perf_counter()
    check_firmware_config(config)
    mission = config.mission
    scenario = scenario if scenario is not None else Scenario.default()
    size = tuple(scenario.plate.size_m)
    positions = robot_positions(config, size, scenario.plate.edges)
    plate = solve_plate(config, scenario, progress, cache_dir)
    scheduler = Scheduler()
    world = StandingWorld([Pose(x, y, 0.0) for x, y in positions])
    # The base station looks down on the plate from above its centre.
    station_xy = (size[0] / 2, size[1] / 2)
    medium = radio_medium(config, scheduler, world, station_xy, frame_trace)
    sensor = Mpu6050Config(accel_noise_density_ug_rthz=config.sensors.accel_noise_density_ug_rthz)
    swarm = Swarm(scheduler)
    devices = []
    record_starts: list[list[int]] = []
    for index in range(mission.robots):
        source = PlatePointSource(plate.field, positions[index])
        sink = None if log_sink is None else functools.partial(log_sink, index)
        robot = build_robot(index, scheduler, world, imu_source=source, medium=medium,
                            arena_m=size, seed=mission.seed, imu_config=sensor, log_sink=sink,
                            robot_clock=robot_clock(config, index))
        starts: list[int] = []
        record_starts.append(starts)

        def fifo_enabled(now_us: int, source=source, starts=starts) -> None:
            # Under the frozen time model each record reads the one segment from its start.
            source.start_record(now_us)
            starts.append(now_us)

        robot.imu.on_fifo_enable = fifo_enabled
        robot.imu.fifo_accel_log = []
        devices.append(robot)
        timing = Timing(cpu_time=mission.cpu_time, wake_jitter_us=mission.wake_jitter_us,
                        jitter_seed=mission.seed * 1000 + index)
        swarm.add(robot.hardware, robot_firmware_config(config, index), timing)
    station = base_station(config, scheduler, world, medium)
    station.start()
    return MissionSetup(config, scenario, plate, positions, scheduler, swarm, medium, devices,
                        station, record_starts, started_s, station_xy)
