"""Mission configuration: dataclasses with documented defaults, read from TOML.

Every key of the TOML file is a field below; its ``doc`` metadata is what ``swarm-emu config
show`` prints beside it. Command-line flags override the file; the file overrides the
defaults. Unknown sections or keys and values of the wrong type are errors that name the key.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


class ConfigError(ValueError):
    """A configuration file or value is wrong; the message names the key."""


def _doc(text: str, **extra: Any) -> dict[str, Any]:
    return {"doc": text, **extra}


@dataclass(frozen=True)
class MissionConfig:
    robots: int = field(default=5, metadata=_doc("number of robots in the swarm (1..100)"))
    duration_s: float = field(default=60.0, metadata=_doc(
        "simulated time limit of the mission, s; the run ends earlier when every robot is done"))
    seed: int = field(default=0, metadata=_doc("seed of every random process; same seed, same run"))
    positions_m: tuple[tuple[float, float], ...] = field(default=(), metadata=_doc(
        "[x, y] of each robot's start, m; empty: five default points that follow the plate's "
        "size (the midpoint of the edge y = 0, 2 cm in, and four inner points; on the paper's "
        "plate (0.5, 0.02), (0.25, 0.3), (0.75, 0.3), (0.3, 0.75), (0.7, 0.7)); robots beyond "
        "the list start at seeded random points", item=(0.0, 0.0)))
    cpu_time: bool = field(default=True, metadata=_doc(
        "charge each firmware step the SAMD21 time it costs (CPU cycles at 48 MHz and bus "
        "transfers): the robot is busy that long and interrupts arrive in between; false: every "
        "step takes no time"))
    wake_jitter_us: int = field(default=0, metadata=_doc(
        "wake each robot up to this many µs late, seeded (a loaded main loop); 0: always on time"))
    clock_ppm: float = field(default=30.0, metadata=_doc(
        "spread of the robots' crystal errors, ppm: each robot's clock runs fast or slow by a "
        "seeded uniform draw within +-clock_ppm, and starts at a seeded offset within 1 s"))

    def __post_init__(self) -> None:
        if not 1 <= self.robots <= 100:
            raise ConfigError(f"mission.robots: must be 1..100, got {self.robots}")
        if not (math.isfinite(self.duration_s) and 0 < self.duration_s <= 7 * 24 * 3600):
            raise ConfigError(f"mission.duration_s: must be > 0 and at most a week, got {self.duration_s}")
        if self.seed < 0:
            raise ConfigError(f"mission.seed: must be >= 0, got {self.seed}")
        for i, position in enumerate(self.positions_m):
            if len(position) != 2:
                raise ConfigError(f"mission.positions_m[{i}]: expected [x, y], got {list(position)}")
        if not (math.isfinite(self.clock_ppm) and 0 <= self.clock_ppm <= 1000):
            raise ConfigError(f"mission.clock_ppm: must be 0..1000, got {self.clock_ppm}")
        if not 0 <= self.wake_jitter_us <= 10_000_000:
            raise ConfigError(f"mission.wake_jitter_us: must be 0..10000000, got {self.wake_jitter_us}")


@dataclass(frozen=True)
class PlateConfig:
    """The plate's excitation; the plate itself comes from the scenario file."""

    time_model: str = field(default="continuous", metadata=_doc(
        "continuous: one stationary process over the mission; frozen: the paper's one 30 s record"))
    excitation_psd_m2_s3: float = field(default=1.0e-4, metadata=_doc(
        "one-sided PSD of the uniform white-noise base acceleration, (m/s²)²/Hz"))
    modes: int = field(default=12, metadata=_doc("number of modes in the modal superposition"))

    def __post_init__(self) -> None:
        if self.time_model not in ("continuous", "frozen"):
            raise ConfigError(f"plate.time_model: must be continuous or frozen, got {self.time_model!r}")
        if not (math.isfinite(self.excitation_psd_m2_s3) and self.excitation_psd_m2_s3 >= 0):
            raise ConfigError(f"plate.excitation_psd_m2_s3: must be >= 0, got {self.excitation_psd_m2_s3}")
        if not 1 <= self.modes <= 100:
            raise ConfigError(f"plate.modes: must be 1..100, got {self.modes}")


LOSS_MODELS = ("none", "bernoulli", "log_distance", "gilbert_elliott")


@dataclass(frozen=True)
class MediumConfig:
    """The shared 2.4 GHz medium of the swarm and the base station (host.radio.medium)."""

    channel: int = field(default=76, metadata=_doc("RF channel of every radio, 0..125: 2400 + channel MHz"))
    data_rate: int = field(default=1, metadata=_doc("air data rate of every radio: 0 250 kbps, 1 1 Mbps, 2 2 Mbps"))
    loss_model: str = field(default="none", metadata=_doc(
        "none; bernoulli (each frame lost at each receiver with loss_probability); log_distance "
        "(path loss, shadowing, packet error rate from the received power); gilbert_elliott "
        "(bursts: a good and a bad state per link)"))
    loss_probability: float = field(default=0.0, metadata=_doc("bernoulli: loss probability 0..1"))
    path_loss_exponent: float = field(default=2.0, metadata=_doc(
        "log-distance path-loss exponent (2: free space)"))
    path_loss_at_1m_db: float = field(default=40.2, metadata=_doc(
        "path loss at 1 m, dB (40.2: free space at 2.4 GHz)"))
    shadowing_sigma_db: float = field(default=0.0, metadata=_doc(
        "log-normal shadowing per link, standard deviation in dB"))
    burst_loss_good: float = field(default=0.0, metadata=_doc("gilbert_elliott: loss probability in the good state"))
    burst_loss_bad: float = field(default=1.0, metadata=_doc("gilbert_elliott: loss probability in the bad state"))
    burst_mean_good_ms: float = field(default=400.0, metadata=_doc("gilbert_elliott: mean time in the good state, ms"))
    burst_mean_bad_ms: float = field(default=20.0, metadata=_doc("gilbert_elliott: mean time in the bad state, ms"))
    capture_margin_db: float = field(default=12.0, metadata=_doc(
        "a frame survives overlapping frames on its channel when stronger than their sum by this, dB"))

    def __post_init__(self) -> None:
        if not 0 <= self.channel <= 125:
            raise ConfigError(f"radio.channel: must be 0..125, got {self.channel}")
        if self.data_rate not in (0, 1, 2):
            raise ConfigError(f"radio.data_rate: must be 0, 1 or 2, got {self.data_rate}")
        if self.loss_model not in LOSS_MODELS:
            raise ConfigError(f"radio.loss_model: must be one of {', '.join(LOSS_MODELS)}, "
                              f"got {self.loss_model!r}")
        for name in ("loss_probability", "burst_loss_good", "burst_loss_bad"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 <= value <= 1.0):
                raise ConfigError(f"radio.{name}: must be 0..1, got {value}")
        for name in ("path_loss_exponent", "burst_mean_good_ms", "burst_mean_bad_ms"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"radio.{name}: must be > 0, got {value}")
        for name in ("path_loss_at_1m_db", "shadowing_sigma_db", "capture_margin_db"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ConfigError(f"radio.{name}: must be >= 0, got {value}")


@dataclass(frozen=True)
class BaseStationConfig:
    """The supervisor node (host.radio.base_station): position replies and time beacons."""

    beacon_period_ms: int = field(default=1000, metadata=_doc(
        "time beacons every so long, ms; 0: none (the robots' clocks are then not synchronised)"))
    position_noise_mm: float = field(default=0.0, metadata=_doc(
        "Gaussian noise on each coordinate of a position reply, standard deviation in mm"))
    heading_noise_deg: float = field(default=0.0, metadata=_doc(
        "Gaussian noise on the heading of a position reply, standard deviation in degrees"))

    def __post_init__(self) -> None:
        if not (self.beacon_period_ms == 0 or 1 <= self.beacon_period_ms <= 60_000):
            raise ConfigError(f"base_station.beacon_period_ms: must be 0 or 1..60000, "
                              f"got {self.beacon_period_ms}")
        for name in ("position_noise_mm", "heading_noise_deg"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0 <= value <= 1000):
                raise ConfigError(f"base_station.{name}: must be 0..1000, got {value}")


@dataclass(frozen=True)
class SensorConfig:
    accel_noise_density_ug_rthz: float = field(default=400.0, metadata=_doc(
        "MPU6050 accelerometer noise density, µg/√Hz (datasheet 400; the paper 60)"))

    def __post_init__(self) -> None:
        if not (math.isfinite(self.accel_noise_density_ug_rthz) and self.accel_noise_density_ug_rthz >= 0):
            raise ConfigError("sensors.accel_noise_density_ug_rthz: must be >= 0, got "
                              f"{self.accel_noise_density_ug_rthz}")


@dataclass(frozen=True)
class HeartbeatConfig:
    """The LED heartbeat that shows a robot is alive (``struct fw_heartbeat_config``)."""

    period_us: int = field(default=1_000_000, metadata=_doc("LED toggle and heartbeat period, µs (1000..60000000)"))
    log: int = field(default=0, metadata=_doc("1: log every heartbeat; 0: only count them"))
    limit: int = field(default=0, metadata=_doc("heartbeat mission: done after this many heartbeats; 0: never"))


@dataclass(frozen=True)
class ImuConfig:
    """The MPU6050 and the records taken with it (``struct fw_imu_config``)."""

    sample_rate_hz: int = field(default=400, metadata=_doc(
        "requested MPU6050 sample rate, Hz; it runs at the nearest rate it can (see the run summary)"))
    dlpf_cfg: int = field(default=1, metadata=_doc(
        "MPU6050 DLPF_CFG 0..6: 0 filter off (8 kHz gyro clock), 1 184 Hz, 2 94 Hz, ... 6 5 Hz"))
    accel_range: int = field(default=0, metadata=_doc("accelerometer range: 0 ±2 g, 1 ±4 g, 2 ±8 g, 3 ±16 g"))
    record_duration_ms: int = field(default=15_000, metadata=_doc(
        "record length T, ms (the paper: 15 s); at most 8192 samples at the real rate"))


@dataclass(frozen=True)
class BandsConfig:
    """The bands kept of each record's spectrum (``struct fw_bands_config``)."""

    count: int = field(default=2, metadata=_doc("number M of bands kept of the spectrum, 1..4"))
    centre_mhz: tuple[int, ...] = field(default=(17_000, 90_000), metadata=_doc(
        "band centres f_i, millihertz (the paper: 17 Hz and 90 Hz)"))
    width_mhz: tuple[int, ...] = field(default=(10_000, 10_000), metadata=_doc(
        "band widths delta_f_i, millihertz (the paper: 10 Hz)"))

    def __post_init__(self) -> None:
        # The firmware would see missing entries as zeros and ignore extra ones: say so here.
        for name in ("centre_mhz", "width_mhz"):
            if len(getattr(self, name)) != self.count:
                raise ConfigError(f"firmware.bands.{name}: {len(getattr(self, name))} values for "
                                  f"count = {self.count}")


@dataclass(frozen=True)
class RadioConfig:
    """The robot's nRF24L01 (``struct fw_radio_config``)."""

    channel: int = field(default=76, metadata=_doc("set from radio.channel", per_robot=True))
    data_rate: int = field(default=1, metadata=_doc("set from radio.data_rate", per_robot=True))
    retries: int = field(default=5, metadata=_doc("auto-retransmits of an acked packet, 0..15"))
    retry_delay_us: int = field(default=500, metadata=_doc(
        "auto-retransmit delay, µs, 250..4000 in steps of 250"))
    repair: int = field(default=2, metadata=_doc(
        "repair of broadcast losses: 0 none, 1 repeat every fragment repeat_count times, "
        "2 NACK (receivers ask for what they miss, the sender sends it again)"))
    repeat_count: int = field(default=2, metadata=_doc(
        "repair 1: transmissions of each fragment (and of one-fragment broadcasts under 2), 1..8"))
    listen_before_talk: int = field(default=1, metadata=_doc(
        "1: a send waits while the radio hears another transmitter (RPD), with a random backoff"))


@dataclass(frozen=True)
class ListenConfig:
    """The listen mission's rounds of records shared by radio (``struct fw_listen_config``)."""

    rounds: int = field(default=3, metadata=_doc("records per robot, 1..8"))
    first_record_ms: int = field(default=3000, metadata=_doc(
        "swarm time of the first record's start, ms (the clock needs a few beacons first)"))
    period_ms: int = field(default=16000, metadata=_doc(
        "between two record starts, ms: the record, its processing and 0.5 s at least"))
    timeout_ms: int = field(default=10000, metadata=_doc(
        "after its last record a robot waits at most this long for the others' records, ms"))
    share_slot_ms: int = field(default=500, metadata=_doc(
        "the robots broadcast their records in turn: robot i's goes i slots of this many ms "
        "after the round's record ends (and its processing), each slot at most period_ms / "
        "robots; 0: every robot at once (0..60000)"))


@dataclass(frozen=True)
class NavigationConfig:
    """The explore mission: Algorithm 1's GP target selection, collision avoidance and motion
    (``struct fw_navigation_config``). Defaults are the paper's values (§IV-C, §IV-D, §V)."""

    r_t_m: float = field(default=0.15, metadata=_doc(
        "r_t: candidate targets on s_t rings up to this radius around the last sample, m "
        "(the paper's Stage I sweeps 0.05, 0.10, 0.15 and keeps 0.15)"))
    r_e_margin_m: float = field(default=0.1, metadata=_doc(
        "r_e = r_t + r_e_margin_m: samples within r_e train the GP, m (the paper: 0.1)"))
    s_t: int = field(default=10, metadata=_doc("s_t: rings and spokes of the candidates, 1..10 "
                                                "(s_t^2 candidates)"))
    theta_var: float = field(default=0.025, metadata=_doc(
        "theta_Sigma: a target's GP variance must exceed this, units of sigma_v^2 (the paper's "
        "Stage II: 0.025)"))
    theta_x_m: float = field(default=0.01, metadata=_doc(
        "theta_x: a target keeps at least this far from every sample, m (the paper: 0.01)"))
    length_m: float = field(default=0.1, metadata=_doc("l: length scale of the RBF kernel, m (0.1)"))
    sigma_v: float = field(default=1.0, metadata=_doc("sigma_v: kernel signal standard deviation (1)"))
    sigma_n: float = field(default=0.01, metadata=_doc(
        "sigma_n: noise standard deviation (0.01); at least sigma_v / 1024"))
    plate_x_mm: int = field(default=1000, metadata=_doc("set from the scenario's plate", per_robot=True))
    plate_y_mm: int = field(default=1000, metadata=_doc("set from the scenario's plate", per_robot=True))
    edge_margin_mm: int = field(default=50, metadata=_doc(
        "targets keep this far from every edge of the plate, mm (the body's half diagonal, "
        "36 mm, and slack for odometry): the robots never leave the plate"))
    avoid_range_mm: int = field(default=90, metadata=_doc(
        "a ToF range nearer than this is an obstacle, mm (the paper: 1.5 body lengths, 60 mm "
        "bodies); the rim where the robot expects it is not one"))
    avoid_drive_min_mm: int = field(default=50, metadata=_doc(
        "an avoidance turns by U(-pi, pi) and drives U(min, max), mm (the paper: 0.05..0.2 m)"))
    avoid_drive_max_mm: int = field(default=200, metadata=_doc("see avoid_drive_min_mm"))
    avoid_max: int = field(default=5, metadata=_doc(
        "avoidances within one navigation step before the robot replans from where it is (5)"))
    rim_tolerance_mm: int = field(default=40, metadata=_doc(
        "a range within this of where the pose estimate puts the rim is the rim, not an "
        "obstacle, mm"))
    settle_ms: int = field(default=500, metadata=_doc(
        "standing still before a record, ms: the motors' lag dies out (the accelerometer hears "
        "the plate, not the robot) and the gyro bias is measured"))
    arrive_mm: int = field(default=5, metadata=_doc(
        "a leg that ends this near its target has arrived, mm (below r_t / s_t)"))
    legs_max: int = field(default=3, metadata=_doc(
        "legs (turn, drive, position fix) toward one target at most; then the robot samples "
        "where it stands"))
    stuck_max: int = field(default=5, metadata=_doc(
        "stuck events in a row (a wheel stalled, or a leg that did not move the robot) that "
        "stop the robot in its fault state"))
    backoff_mm: int = field(default=40, metadata=_doc("after a stuck event the robot backs off "
                                                       "this far, mm, and replans"))
    fix_timeout_ms: int = field(default=1000, metadata=_doc(
        "a position request unanswered this long is given up (odometry goes on), ms"))
    wheel_radius_um: int = field(default=6000, metadata=_doc(
        "wheel radius for the odometry, µm (host/robot_params.toml: 6 mm)"))
    wheel_base_um: int = field(default=36000, metadata=_doc(
        "distance between the wheels, µm (host/robot_params.toml: 36 mm)"))
    counts_per_rev: int = field(default=12, metadata=_doc(
        "encoder counts per wheel revolution (the paper: 12)"))
    control_period_us: int = field(default=100000, metadata=_doc(
        "motion control period, µs (100 ms: at 27 mm/s an encoder count, 3.1 mm, comes every "
        "115 ms; a turn near its heading, at the least duty, moves 1.8 degrees in a period)"))
    drive_duty: int = field(default=29491, metadata=_doc(
        "motor duty driving straight, 1..32767 (90 %: room for the heading correction)"))
    turn_duty: int = field(default=16384, metadata=_doc("motor duty turning in place, 1..32767 (50 %)"))
    duty_min: int = field(default=8192, metadata=_doc(
        "least duty near a target, 0..32767 (25 %: well above the motors' 8 % dead band, so a "
        "wheel still passes an encoder count, 3.1 mm, well within the stall timeout)"))
    heading_tolerance_mdeg: int = field(default=2000, metadata=_doc(
        "a turn ends within this of its heading, millidegrees"))
    tof_budget_ms: int = field(default=200, metadata=_doc(
        "VL53L0X timing budget of every mission, ms, 20..500; 0: the profile's (33 ms). 200 ms "
        "(ST's high-accuracy budget): five ranges a second per sensor, 5.4 mm of travel between "
        "two at full speed, against avoid_range_mm of 90 mm"))
    stall_timeout_ms: int = field(default=2000, metadata=_doc(
        "a driven wheel whose encoder does not move this long has stalled: a stuck event, ms"))


@dataclass(frozen=True)
class FirmwareConfig:
    """Mirrors ``struct fw_config`` field by field (the binding checks that they agree).

    The firmware itself judges the values (``fw_config_check``); the defaults are the paper's.
    ``mission`` is a name; the firmware's table of missions (``fw_mission_name``) says which.
    """

    robot_id: int = field(default=0, metadata=_doc("assigned per robot by the mission", per_robot=True))
    swarm_size: int = field(default=1, metadata=_doc("set from mission.robots", per_robot=True))
    mission: str = field(default="listen", metadata=_doc(
        "what the robots do: heartbeat (boot the devices, beat the LED), listen (stand still, "
        "synchronise the clock, record the plate listen.rounds times at swarm-wide instants, "
        "broadcast each band record, collect everyone's, done), explore (Algorithm 1: sample, "
        "broadcast, choose the next target by GP variance, drive there avoiding obstacles, "
        "repeat until no target is left; see [firmware.navigation])"))
    heartbeat: HeartbeatConfig = field(default_factory=HeartbeatConfig)
    imu: ImuConfig = field(default_factory=ImuConfig)
    bands: BandsConfig = field(default_factory=BandsConfig)
    radio: RadioConfig = field(default_factory=RadioConfig)
    listen: ListenConfig = field(default_factory=ListenConfig)
    navigation: NavigationConfig = field(default_factory=NavigationConfig)


@dataclass(frozen=True)
class Config:
    mission: MissionConfig = field(default_factory=MissionConfig)
    plate: PlateConfig = field(default_factory=PlateConfig)
    sensors: SensorConfig = field(default_factory=SensorConfig)
    radio: MediumConfig = field(default_factory=MediumConfig)
    base_station: BaseStationConfig = field(default_factory=BaseStationConfig)
    firmware: FirmwareConfig = field(default_factory=FirmwareConfig)


def _sections(config: Config) -> list[tuple[str, Any]]:
    return [(f.name, getattr(config, f.name)) for f in dataclasses.fields(config)]


def _is_section(value: Any) -> bool:
    return dataclasses.is_dataclass(value) and not isinstance(value, type)


def _file_fields(section: Any) -> list[dataclasses.Field]:
    """The keys of a section a file may set (sub-sections excluded)."""
    return [f for f in dataclasses.fields(section)
            if not f.metadata.get("per_robot") and not _is_section(getattr(section, f.name))]


def _subsections(section: Any) -> list[tuple[str, Any]]:
    return [(f.name, getattr(section, f.name)) for f in dataclasses.fields(section)
            if _is_section(getattr(section, f.name))]


def _coerce(key: str, value: Any, default: Any) -> Any:
    expected = type(default)
    if expected is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{key}: expected a list, got {type(value).__name__} {value!r}")
        item_default = default[0] if default else 0
        return tuple(_coerce(f"{key}[{i}]", v, item_default) for i, v in enumerate(value))
    if expected is str and not isinstance(value, str):
        raise ConfigError(f"{key}: expected str, got {type(value).__name__} {value!r}")
    if expected is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if isinstance(value, bool) != isinstance(default, bool) or not isinstance(value, expected):
        raise ConfigError(f"{key}: expected {expected.__name__}, got {type(value).__name__} {value!r}")
    return value


def _apply(path: str, section: Any, values: Any) -> Any:
    """``section`` with the keys of the table ``values`` applied, sub-tables recursively."""
    if not isinstance(values, dict):
        raise ConfigError(f"{path}: expected a table, got {type(values).__name__}")
    fields = {f.name: f for f in _file_fields(section)}
    keys = set(fields)
    subs = dict(_subsections(section))
    for key in values:
        if key not in keys and key not in subs:
            known = ", ".join([*sorted(keys), *(f"[{path}.{k}]" for k in subs)])
            raise ConfigError(f"{path}.{key}: unknown key (known: {known})")
    changes: dict[str, Any] = {}
    for key, value in values.items():
        if key in subs:
            changes[key] = _apply(f"{path}.{key}", subs[key], value)
        else:
            default = getattr(section, key)
            if default == () and "item" in fields[key].metadata:
                default = (fields[key].metadata["item"],)  # an empty list's element type
            changes[key] = _coerce(f"{path}.{key}", value, default)
    return dataclasses.replace(section, **changes) if changes else section


def updated(section: Any, **changes: Any) -> Any:
    """``section`` with ``changes`` applied; a dict given for a sub-section updates it in turn:
    ``updated(FirmwareConfig(), mission="heartbeat", imu={"record_duration_ms": 200})``."""
    values = {}
    for key, value in changes.items():
        current = getattr(section, key)
        values[key] = updated(current, **value) if isinstance(value, dict) and _is_section(current) else value
    return dataclasses.replace(section, **values)


def config_from_mapping(data: dict[str, Any], base: Config | None = None) -> Config:
    """Apply a parsed TOML document (nested dicts) on top of ``base`` (default: defaults)."""
    config = base or Config()
    sections = dict(_sections(config))
    unknown = sorted(set(data) - set(sections))
    if unknown:
        raise ConfigError(f"{unknown[0]}: unknown section (known: {', '.join(sections)})")
    replaced = {name: _apply(name, section, data[name]) for name, section in sections.items()
                if name in data}
    return dataclasses.replace(config, **replaced)


def read_text_file(path: Path, what: str, error: type[ValueError]) -> str:
    """The text of ``path``, or ``error`` with one line naming the file and why it cannot be
    read (missing, a directory, no permission, not UTF-8)."""
    path = Path(path)
    try:
        return path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise error(f"{path}: no such {what}") from None
    except IsADirectoryError:
        raise error(f"{path}: is a directory, not a {what}") from None
    except PermissionError:
        raise error(f"{path}: cannot read the {what} (permission denied)") from None
    except UnicodeDecodeError as exc:
        line = path.read_bytes()[: exc.start].count(b"\n") + 1
        raise error(f"{path}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} on line {line})") from None
    except OSError as exc:
        raise error(f"{path}: cannot read the {what} ({exc.strerror or exc})") from None


def load_config(path: Path | None) -> Config:
    """Defaults, overridden by the TOML file at ``path`` if given."""
    if path is None:
        return Config()
    text = read_text_file(path, "configuration file", ConfigError)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    return config_from_mapping(data)


def config_to_dict(config: Config) -> dict[str, Any]:
    """The configuration as plain data (for metrics.json): every key a configuration file sets,
    so that ``config_from_mapping(config_to_dict(c)) == c``. Values the mission assigns per
    robot (``firmware.robot_id``, ...) are not configuration and are left out."""

    def plain(value: Any) -> Any:
        return [plain(v) for v in value] if isinstance(value, (list, tuple)) else value

    def section_dict(section: Any) -> dict[str, Any]:
        data = {f.name: plain(getattr(section, f.name)) for f in _file_fields(section)}
        data.update((name, section_dict(sub)) for name, sub in _subsections(section))
        return data

    return {name: section_dict(section) for name, section in _sections(config)}


def with_overrides(config: Config, section: str, **values: Any) -> Config:
    """Replace keys of one section (``firmware.imu`` for a sub-section), skipping those given
    as None (flags not set)."""
    changes: Any = {k: v for k, v in values.items() if v is not None}
    if not changes:
        return config
    for part in reversed(section.split(".")):
        changes = {part: changes}
    return config_from_mapping(changes, base=config)


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return repr(value)


def _section_toml(path: str, section: Any, lines: list[str]) -> None:
    lines.append(f"[{path}]")
    doc = section.__doc__ or ""
    if doc and not doc.startswith(type(section).__name__ + "("):
        lines.append("# " + " ".join(doc.split("\n\n")[0].replace("``", "").split()))
    for f in _file_fields(section):
        lines.append(f"# {f.metadata.get('doc', '')}")
        lines.append(f"{f.name} = {_toml_value(getattr(section, f.name))}")
    lines.append("")
    for name, sub in _subsections(section):
        _section_toml(f"{path}.{name}", sub, lines)


def config_to_toml(config: Config) -> str:
    """The configuration as a TOML document, each key with its documentation."""
    lines = ["# swarm-emu mission configuration", ""]
    for name, section in _sections(config):
        _section_toml(name, section, lines)
    return "\n".join(lines)
