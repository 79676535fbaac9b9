"""The cffi binding: loading, the ABI check, status names, HAL dispatch and its errors."""

from __future__ import annotations

import subprocess
import sys

import pytest

from host.binding import (
    FirmwareConfigError,
    FirmwareError,
    FirmwareLibraryError,
    FirmwareRobot,
    HalCallbackError,
    check,
    ffi,
    lib,
    status_name,
)
from host.binding import library as library_module
from host.config import FirmwareConfig, updated
from host.hal import BusTimeout
from host.sim.hardware import RobotHardware


def test_status_names_come_from_the_c_enum():
    assert status_name(0) == "FW_OK"
    assert status_name(lib.FW_ERR_NACK) == "FW_ERR_NACK"
    assert lib.FW_ERR_NACK < 0
    assert status_name(-999) == "status -999"
    with pytest.raises(FirmwareError, match=r"reading: FW_ERR_TIMEOUT \(-5\)") as info:
        check(lib.FW_ERR_TIMEOUT, "reading")
    assert info.value.name == "FW_ERR_TIMEOUT"


def test_every_status_code_is_negative_and_unique():
    elements = ffi.typeof("enum fw_status").elements
    assert elements[0] == "FW_OK"
    assert all(code < 0 for code in elements if code != 0)
    assert len(set(elements.values())) == len(elements)


def test_library_and_binding_were_built_from_the_same_headers():
    assert ffi.string(lib.fw_abi_id()) == ffi.string(lib.swarmfw_binding_abi_id())


def test_a_library_built_from_other_headers_is_refused(monkeypatch):
    monkeypatch.setattr(library_module, "headers_abi_id", lambda _path: "0000000000000000")
    with pytest.raises(FirmwareLibraryError, match="stale firmware library.*pip install -e"):
        library_module._check_abi()


def test_a_missing_library_gives_a_clear_message():
    code = (
        "import sys; sys.modules['host.binding._swarmfw'] = None\n"
        "try:\n    import host.binding\n"
        "except ImportError as exc:\n    print(type(exc).__name__, exc)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.startswith("FirmwareLibraryError")
    assert "not built" in out.stdout and "pip install" in out.stdout


def heartbeat(**fields) -> FirmwareConfig:
    """A robot that only runs its heartbeat: it needs none of its devices (on the bare hardware
    of these tests they fail, and the robot goes on degraded)."""
    return updated(FirmwareConfig(), **{"mission": "heartbeat", **fields})


def _led(trace):
    return [entry for entry in trace if entry[1] == lib.HAL_PIN_LED]


def _hardware(clock, **kwargs) -> RobotHardware:
    return RobotHardware(clock=clock, seed=1, **kwargs)


def test_instance_size_is_reported_and_init_refuses_a_short_block(clock):
    size = lib.fw_instance_size()
    assert 0 < size <= lib.FW_INSTANCE_MAX_BYTES
    robot = FirmwareRobot(_hardware(clock), heartbeat())
    short = ffi.new("uint64_t[]", 1)
    cfg = ffi.new("struct fw_config *")
    lib.fw_config_default(cfg)
    code = lib.fw_init(ffi.cast("struct fw_robot *", short), 8, robot._binding.hal, cfg, 0)
    assert code == lib.FW_ERR_ABI


def test_c_functions_refuse_null_handles():
    assert lib.fw_init(ffi.NULL, 0, ffi.NULL, ffi.NULL, 0) == lib.FW_ERR_INVALID_ARG
    run = ffi.new("struct fw_run *")
    assert lib.fw_step(ffi.NULL, 0, run) == lib.FW_ERR_INVALID_ARG
    assert lib.fw_irq(ffi.NULL, 0, 0, run) == lib.FW_ERR_INVALID_ARG
    assert lib.fw_config_check(ffi.NULL, ffi.NULL) == lib.FW_ERR_INVALID_ARG
    # An all-zero block is not an initialised robot.
    block = ffi.new("uint64_t[]", (lib.fw_instance_size() + 7) // 8)
    assert lib.fw_step(ffi.cast("struct fw_robot *", block), 0, run) == lib.FW_ERR_INVALID_ARG


def _dotted(field: str, value) -> dict:
    """{"imu": {"dlpf_cfg": 7}} for ("imu.dlpf_cfg", 7)."""
    *sections, key = field.split(".")
    change = {key: value}
    for section in reversed(sections):
        change = {section: change}
    return change


@pytest.mark.parametrize("field, value", [
    ("heartbeat.period_us", 999),
    ("heartbeat.period_us", 60_000_001),
    ("robot_id", 1),  # ids are below swarm_size (1)
    ("swarm_size", 0),
    ("swarm_size", 255),  # node ids 254 and 255 are the base station's and broadcast
    ("heartbeat.log", 2),
    ("imu.dlpf_cfg", 7),
    ("imu.accel_range", 4),
    ("imu.sample_rate_hz", 0),
    ("imu.record_duration_ms", 0),
    ("imu.record_duration_ms", 60_000),  # 20,000 samples at 333 Hz: more than the 8192 of the FFT
    ("bands.centre_mhz", (17_000, 200_000)),  # above Nyquist of the real 333.3 Hz rate
    ("bands.centre_mhz", (0, 90_000)),
    ("bands.width_mhz", (10_000, 0)),
    ("bands.width_mhz", (12_000, 10_000)),  # 295 bins of the 8192-point FFT at 333.3 Hz: > 256
    ("radio.channel", 126),  # PS+ §6.3: 2.400 .. 2.525 GHz, channels 0..125
    ("radio.data_rate", 3),
    ("radio.retries", 16),  # SETUP_RETR.ARC is 4 bits
    ("radio.retry_delay_us", 4250),  # SETUP_RETR.ARD: 250 .. 4000 us
    ("radio.retry_delay_us", 300),  # in steps of 250 us
])
def test_firmware_refuses_out_of_range_configuration_and_names_the_field(clock, field, value):
    config = heartbeat(**_dotted(field, value))
    with pytest.raises(FirmwareConfigError, match=f"{field} = ") as info:
        FirmwareRobot(_hardware(clock), config)
    assert info.value.field == field


@pytest.mark.parametrize("count, field", [(0, "bands.count"), (5, "bands.centre_mhz")])
def test_band_counts_the_firmware_cannot_hold_are_refused(clock, count, field):
    bands = {"count": count, "centre_mhz": (17_000,) * count, "width_mhz": (10_000,) * count}
    with pytest.raises(FirmwareConfigError, match=field) as info:
        FirmwareRobot(_hardware(clock), heartbeat(bands=bands))
    assert info.value.field == field


def test_a_band_list_that_disagrees_with_the_count_is_refused_before_the_firmware():
    from host.config import ConfigError

    with pytest.raises(ConfigError, match=r"firmware.bands.width_mhz: 2 values for count = 1"):
        heartbeat(bands={"count": 1, "centre_mhz": (17_000,)})


def test_an_unknown_mission_name_is_refused(clock):
    with pytest.raises(FirmwareConfigError, match="mission = 'swim'"):
        FirmwareRobot(_hardware(clock), heartbeat(mission="swim"))


def test_the_firmware_names_its_missions():
    from host.binding.robot import MISSIONS

    assert MISSIONS == {"heartbeat": lib.FW_MISSION_HEARTBEAT, "listen": lib.FW_MISSION_LISTEN,
                        "explore": lib.FW_MISSION_EXPLORE, "inspect": lib.FW_MISSION_INSPECT}
    assert lib.fw_mission_name(lib.FW_MISSION_COUNT) == ffi.NULL


def test_a_value_that_does_not_fit_the_c_field_is_a_config_error(clock):
    with pytest.raises(FirmwareConfigError, match="heartbeat.period_us"):
        FirmwareRobot(_hardware(clock), heartbeat(heartbeat={"period_us": 2**40}))
    with pytest.raises(FirmwareConfigError, match="bands.width_mhz"):
        FirmwareRobot(_hardware(clock), heartbeat(bands={"width_mhz": (2**32, 10_000)}))


def _assert_same_fields(ctype, section, cvalue, path=""):
    import dataclasses

    from host.binding.robot import _NAMED

    c_fields = sorted(name for name, _ in ctype.fields)
    assert c_fields == sorted(f.name for f in dataclasses.fields(section)), path
    for name, c_field in ctype.fields:
        expected = getattr(section, name)
        value = getattr(cvalue, name)
        if c_field.type.kind == "struct":
            _assert_same_fields(c_field.type, expected, value, f"{path}{name}.")
            continue
        if name == "mission":
            value = ffi.string(lib.fw_mission_name(value)).decode()
        if name in _NAMED and isinstance(expected, str):  # a C enum given by name
            expected = _NAMED[name].index(expected)
        if isinstance(expected, tuple) and expected and isinstance(expected[0], tuple):
            expected = tuple(v for row in expected for v in row)  # a table, row by row
        if isinstance(expected, tuple):
            value = tuple(value)[: len(expected)]
            if c_field.type.item.cname == "float":
                expected = tuple(float(ffi.cast("float", e)) for e in expected)
        if c_field.type.cname == "float":  # the Python default as the C float holds it
            expected = float(ffi.cast("float", expected))
        assert value == expected, f"{path}{name}"


def test_python_config_and_c_struct_have_the_same_fields_and_defaults():
    cfg = ffi.new("struct fw_config *")
    lib.fw_config_default(cfg)
    # The firmware's default is one robot's (swarm_size 1): the listen mission; a swarm's run
    # defaults to the inspect mission, which needs two robots at least.
    assert FirmwareConfig().mission == "inspect"
    _assert_same_fields(ffi.typeof("struct fw_config"), FirmwareConfig(mission="listen"), cfg[0])


def test_hal_calls_reach_the_robots_hardware(clock):
    hardware = _hardware(clock, trace=True)
    robot = FirmwareRobot(hardware, heartbeat(robot_id=7, swarm_size=8, heartbeat={"period_us": 1000, "log": 1}))
    status, next_us, cycles = robot.step(0)
    assert (status, next_us) == (lib.FW_OK, 1000)
    assert _led(hardware.trace.gpio) == [(0, lib.HAL_PIN_LED, True)]
    assert hardware.log[0].text == "robot 7: heartbeat 1"


def test_on_bare_hardware_every_device_fails_and_the_heartbeat_goes_on(clock):
    """No chip answers: the IMU NACKs, the ToF sensors NACK, the radio's MISO floats high.
    None is needed by the heartbeat mission, so the robot runs on, degraded, and says so."""
    hardware = _hardware(clock)
    robot = FirmwareRobot(hardware, heartbeat(heartbeat={"period_us": 1000}))
    now = 0
    for _ in range(20):
        status, now, _cycles = robot.step(now)
        assert status == lib.FW_OK
    report = robot.report()
    assert report.state == "running"
    assert report.degraded == ("imu", "tof", "radio")
    assert report.device_faults == {"imu": "FW_ERR_NACK", "tof": "FW_ERR_NACK", "radio": "FW_ERR_DEVICE"}
    warnings = [line.text for line in hardware.log if "degraded" in line.text]
    # The IMU and the radio fail at the first step; the ToF sensors one by one as they boot.
    assert warnings == [f"robot 0: {name} failed ({code}), going on without it (degraded)"
                        for name, code in (("imu", -4), ("radio", -8), ("tof", -4))]


class _RaisingHardware(RobotHardware):
    def __init__(self, clock, exc: BaseException) -> None:
        super().__init__(clock=clock, seed=0)
        self._exc = exc

    def gpio_write(self, pin: int, level: bool) -> None:
        raise self._exc


def test_a_hal_callback_that_raises_is_reported_with_its_cause(clock):
    robot = FirmwareRobot(_RaisingHardware(clock, ZeroDivisionError("model bug")), heartbeat())
    with pytest.raises(HalCallbackError, match="ZeroDivisionError: model bug") as info:
        robot.step(0)
    assert isinstance(info.value.__cause__, ZeroDivisionError)
    # The firmware saw FW_ERR_HOST and stopped in its fault state; the interpreter lives on.
    report = robot.report()
    assert (report.state, report.fault) == ("fault", "FW_ERR_HOST")


def test_a_hal_error_reaches_the_firmware_as_its_status(clock):
    robot = FirmwareRobot(_RaisingHardware(clock, BusTimeout("stuck")), heartbeat())
    status, next_us, _cycles = robot.step(0)
    assert status == lib.FW_ERR_TIMEOUT
    assert next_us == lib.HAL_WAKE_NEVER
    report = robot.report()
    assert (report.state, report.fault) == ("fault", "FW_ERR_TIMEOUT")
    assert robot.step(10)[0] == lib.FW_ERR_FAULT


def test_time_running_backwards_is_refused(clock):
    robot = FirmwareRobot(_hardware(clock), heartbeat())
    robot.step(5000)
    with pytest.raises(FirmwareError, match="FW_ERR_INVALID_ARG"):
        robot.step(4999)


def test_irq_lines_out_of_range_are_refused(clock):
    robot = FirmwareRobot(_hardware(clock), heartbeat())
    robot.irq(lib.HAL_IRQ_IMU, 0)
    assert robot.report().irqs == 1
    with pytest.raises(FirmwareError, match="FW_ERR_INVALID_ARG"):
        robot.irq(lib.HAL_IRQ_COUNT, 0)


def test_log_formatter_handles_widths_signs_and_truncation(clock):
    hardware = _hardware(clock)
    robot = FirmwareRobot(hardware, heartbeat())
    hal = robot._binding.hal
    args = [ffi.cast("int32_t", -2147483648), ffi.cast("uint32_t", 0xBEEF),
            ffi.cast("uint32_t", 7), ffi.new("char[]", b"vl53l0x")]
    lib.hal_logf(hal, lib.HAL_LOG_INFO, b"%d %x %03u %s %% %q", *args)
    assert hardware.log[-1].text == "-2147483648 beef 007 vl53l0x % %q"
    lib.hal_logf(hal, lib.HAL_LOG_INFO, b"x" * 300)
    assert hardware.log[-1].text == "x" * (lib.FW_LOG_LINE_MAX - 1)
