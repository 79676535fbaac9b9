"""One firmware instance in the host process, wired to its Python hardware."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, NamedTuple

from host.binding import hal_callbacks
from host.binding.library import FirmwareError, check, ffi, lib, status_name


class HalCallbackError(RuntimeError):
    """A HAL callback raised in Python while the firmware was running."""


class FirmwareConfigError(ValueError):
    """The firmware refused a configuration; ``field`` names the offending field, dotted as in
    the configuration (``imu.record_duration_ms``)."""

    def __init__(self, field: str, value: object) -> None:
        self.field = field
        self.value = value
        super().__init__(f"firmware configuration: {field} = {value!r} is out of range")


def mission_names() -> dict[str, int]:
    """The firmware's missions by name (``fw_mission_name``), in their table's order."""
    names = {}
    for index in range(lib.FW_MISSION_COUNT):
        name = lib.fw_mission_name(index)
        if name != ffi.NULL:
            names[ffi.string(name).decode()] = index
    return names


MISSIONS = mission_names()
DEVICES = ("imu", "tof", "radio")  # enum fw_device, in order

_STATES = {lib.FW_STATE_RESET: "reset", lib.FW_STATE_RUNNING: "running",
           lib.FW_STATE_DONE: "done", lib.FW_STATE_FAULT: "fault"}


@dataclass(frozen=True)
class FirmwareReport:
    state: str
    fault: str
    mission: str
    phase: str
    degraded: tuple[str, ...]  # devices the robot goes on without
    device_faults: dict[str, str]  # each failed device's status
    heartbeats: int
    steps: int
    irqs: int
    cycles: int
    longest_step_cycles: int
    radio_rx_packets: int
    radio_rx_ring_overflows: int
    time_beacons: int
    records_held: int


class Run(NamedTuple):
    """What one ``fw_step`` or ``fw_irq`` returned."""

    status: int
    next_wake_us: int  # robot clock; lib.HAL_WAKE_NEVER: only an interrupt
    cycles: int  # SAMD21 CPU cycles the call cost


# Fields given by name whose struct fw_config member is the name's index (the C enum's order).
_NAMED = {"estimator": ("reference", "fdd"),  # enum fw_estimator
          "combine": ("sum", "x", "y", "laplacian", "frobenius")}  # enum damage_combine


def _value_of(config: Any, name: str) -> Any:
    value = getattr(config, name)
    if name == "mission" and isinstance(value, str):
        if value not in MISSIONS:
            raise FirmwareConfigError("mission", value)
        return MISSIONS[value]
    if name in _NAMED and isinstance(value, str):
        if value not in _NAMED[name]:
            raise FirmwareConfigError(name, value)
        return _NAMED[name].index(value)
    if isinstance(value, tuple) and value and isinstance(value[0], tuple):
        return tuple(v for row in value for v in row)  # a table of rows: flattened, row by row
    return value


def _fill(target: Any, ctype: Any, config: Any, path: str) -> None:
    c_fields = [name for name, _ in ctype.fields]
    py_fields = [f.name for f in dataclasses.fields(config)]
    if sorted(c_fields) != sorted(py_fields):
        raise TypeError(f"{type(config).__name__} fields {py_fields} differ from "
                        f"{ctype.cname} {c_fields}")
    for name, c_field in ctype.fields:
        dotted = f"{path}{name}"
        if c_field.type.kind == "struct":
            _fill(getattr(target, name), c_field.type, getattr(config, name), f"{dotted}.")
            continue
        value = _value_of(config, name)
        try:
            if c_field.type.kind == "array":
                if len(value) > c_field.type.length:
                    raise FirmwareConfigError(dotted, value)
                convert = float if c_field.type.item.cname in ("float", "double") else int
                setattr(target, name, [convert(v) for v in value]
                        + [0] * (c_field.type.length - len(value)))
            elif c_field.type.cname in ("float", "double"):
                setattr(target, name, float(value))
            else:
                setattr(target, name, int(value))
        except (OverflowError, TypeError):
            raise FirmwareConfigError(dotted, value) from None


def c_config(config: Any) -> Any:
    """A ``struct fw_config`` filled from a dataclass tree whose fields have the same names.

    Refuses a dataclass whose fields differ from the struct's, so the two cannot drift. The
    mission is given by name and stored as its number.
    """
    cfg = ffi.new("struct fw_config *")
    _fill(cfg, ffi.typeof("struct fw_config"), config, "")
    return cfg


def config_value(config: Any, dotted: str) -> Any:
    """The value of a dotted field (``imu.record_duration_ms``) of a configuration tree."""
    value = config
    for part in dotted.split("."):
        value = getattr(value, part, None)
    return value


class HalBinding:
    """A ``struct hal`` whose operations call ``hardware``'s methods.

    Keep the object alive as long as C may call through ``hal`` (it owns the handle, the
    context holding the error state, and the operation table). Tests use it to drive one
    driver's C functions directly.
    """

    def __init__(self, hardware: Any) -> None:
        self.hardware = hardware
        self.context = hal_callbacks.HalContext(hardware)
        self._handle = ffi.new_handle(self.context)
        self._ops = hal_callbacks.new_hal_ops()
        self.hal = ffi.new("struct hal *", {"ops": self._ops, "ctx": self._handle})

    def raise_pending(self) -> None:
        """Raise what a callback raised since the last check: KeyboardInterrupt and SystemExit
        as themselves, anything else as :class:`HalCallbackError`."""
        error = self.context.error
        if error is None:
            return
        self.context.error = None
        if isinstance(error, (KeyboardInterrupt, SystemExit)):
            raise error
        raise HalCallbackError(f"a HAL callback raised {type(error).__name__}: {error}") from error

    def call(self, code: int, what: str) -> int:
        """Check a firmware call made with ``hal``: host errors first, then the status."""
        self.raise_pending()
        check(code, what)
        return code


class FirmwareRobot:
    """The firmware of one robot: its instance memory, its HAL table and its hardware.

    Parameters
    ----------
    hardware
        The object every HAL operation of this robot is forwarded to.
    config
        A dataclass tree with the fields of ``struct fw_config`` (host.config.FirmwareConfig).
    now_us
        Robot clock at the reset.
    """

    def __init__(self, hardware: Any, config: Any, now_us: int = 0) -> None:
        self.hardware = hardware
        self._binding = HalBinding(hardware)
        size = lib.fw_instance_size()
        self._memory = ffi.new("uint64_t[]", (size + 7) // 8)
        self._robot = ffi.cast("struct fw_robot *", self._memory)
        self._run = ffi.new("struct fw_run *")

        cfg = c_config(config)
        bad = ffi.new("char **")
        if lib.fw_config_check(cfg, ffi.cast("const char **", bad)) != lib.FW_OK:
            field = ffi.string(bad[0]).decode()
            raise FirmwareConfigError(field, config_value(config, field))
        self._binding.call(lib.fw_init(self._robot, size, self._binding.hal, cfg, now_us), "fw_init")

    def step(self, now_us: int) -> Run:
        """Run the firmware at ``now_us`` (robot clock).

        A failing status means the robot went into (or is in) its fault state; that is the
        firmware's business and is returned, not raised. A Python error inside a HAL callback
        is raised as :class:`HalCallbackError`.
        """
        code = lib.fw_step(self._robot, now_us, self._run)
        if self._binding.context.error is not None:
            self._binding.raise_pending()
        if code == lib.FW_ERR_INVALID_ARG:
            raise FirmwareError(code, f"fw_step(now_us={now_us})")
        return Run(code, self._run.next_wake_us, self._run.cycles)

    def irq(self, line: int, now_us: int) -> Run:
        """Deliver interrupt ``line`` at ``now_us`` (robot clock): the firmware's ISR path."""
        code = lib.fw_irq(self._robot, line, now_us, self._run)
        self._binding.call(code, f"fw_irq(line={line})")
        return Run(code, self._run.next_wake_us, self._run.cycles)

    def listen_result(self) -> tuple[Any, Any] | None:
        """The listen mission's ``struct fw_listen_report`` and ``struct bands_record``, or
        None while the record is not processed (or the robot faulted before). A debug probe."""
        report = ffi.new("struct fw_listen_report *")
        record = ffi.new("struct bands_record *")
        code = lib.fw_listen_report_get(self._robot, report, record)
        if code == lib.FW_ERR_STATE:
            return None
        self._binding.call(code, "fw_listen_report_get")
        return report, record

    def inspect_report(self) -> dict[str, Any] | None:
        """The inspect mission's ``struct fw_inspect_report`` as a dict (None for another
        mission). A debug probe."""
        rep = ffi.new("struct fw_inspect_report *")
        code = lib.fw_inspect_report_get(self._robot, rep)
        if code == lib.FW_ERR_STATE:
            return None
        self._binding.call(code, "fw_inspect_report_get")
        return {name: getattr(rep, name) for name, _ in ffi.typeof(rep[0]).fields}

    def inspect_flags(self, cells: int) -> bytes | None:
        """A rover's on-board damage map (the bitmap MSG_TYPE_DETECTION_MAP carries), None
        before it is done. A debug probe."""
        buf = ffi.new("uint8_t[]", max(1, (cells + 7) // 8))
        code = lib.fw_inspect_flags_get(self._robot, buf, (cells + 7) // 8)
        if code == lib.FW_ERR_STATE:
            return None
        self._binding.call(code, "fw_inspect_flags_get")
        return bytes(ffi.buffer(buf, (cells + 7) // 8))

    def inspect_d_out(self, cells: int) -> Any:
        """Have a rover's map write D of every cell into a buffer (returned; keep it alive,
        read it after the estimation: index i cells_y + j). A debug probe, for the score map."""
        buf = ffi.new("float[]", cells)
        self._binding.call(lib.fw_inspect_debug_d_out(self._robot, buf, cells), "fw_inspect_debug_d_out")
        self._d_out = buf  # the firmware writes into it: it lives as long as the robot
        return buf
    def explore_report(self) -> Any | None:
        """The explore mission's ``struct fw_explore_report`` (counters, pose estimate, the last
        selection), or None for another mission. A debug probe."""
        rep = ffi.new("struct fw_explore_report *")
        code = lib.fw_explore_report_get(self._robot, rep)
        if code == lib.FW_ERR_STATE:
            return None
        self._binding.call(code, "fw_explore_report_get")
        return rep

    def explore_store(self) -> list[tuple[int, int]]:
        """The sample positions the explore mission holds, (x_mm, y_mm) in store order."""
        rep = self.explore_report()
        if rep is None:
            return []
        x, y = ffi.new("int16_t *"), ffi.new("int16_t *")
        out = []
        for i in range(rep.samples_held):
            self._binding.call(lib.fw_explore_sample_get(self._robot, i, x, y), "fw_explore_sample_get")
            out.append((int(x[0]), int(y[0])))
        return out

    def comms_report(self) -> Any:
        """The ``struct fw_comms_report`` (link counters, clock state). A debug probe."""
        rep = ffi.new("struct fw_comms_report *")
        self._binding.call(lib.fw_comms_report_get(self._robot, rep), "fw_comms_report_get")
        return rep

    def report(self) -> FirmwareReport:
        rep = ffi.new("struct fw_report *")
        self._binding.call(lib.fw_report_get(self._robot, rep), "fw_report_get")
        mission = lib.fw_mission_name(rep.mission)
        degraded = tuple(name for i, name in enumerate(DEVICES) if rep.degraded & (1 << i))
        return FirmwareReport(
            state=_STATES.get(rep.state, f"state {rep.state}"),
            fault=status_name(rep.fault),
            mission=ffi.string(mission).decode() if mission != ffi.NULL else str(rep.mission),
            phase=ffi.string(rep.phase_name).decode() if rep.phase_name != ffi.NULL else str(rep.phase),
            degraded=degraded,
            device_faults={name: status_name(rep.device_fault[i]) for i, name in enumerate(DEVICES)
                           if rep.device_fault[i] != lib.FW_OK},
            heartbeats=rep.heartbeats,
            steps=rep.steps,
            irqs=rep.irqs,
            cycles=rep.cycles,
            longest_step_cycles=rep.longest_step_cycles,
            radio_rx_packets=rep.radio_rx_packets,
            radio_rx_ring_overflows=rep.radio_rx_ring_overflows,
            time_beacons=rep.time_beacons,
            records_held=rep.records_held,
        )
