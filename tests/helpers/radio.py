"""Shared rigs for the nRF24L01 model, driver and fragmentation tests.

``ModelRig`` talks raw SPI to a chip model; ``RadioNode`` is one robot's radio as the firmware
sees it: the Python model behind the real HAL path (RobotHardware -> cffi callbacks) driven by
the C driver, polled at the wake-up times it asks for and on IRQ events.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from host.binding import HalBinding, ffi, lib
from host.radio import AirFrame, Nrf24Config, Nrf24Faults, Nrf24l01, PointToPointMedium
from host.radio import nrf24l01 as chip
from host.sim.hardware import RobotHardware
from host.sim.kernel import PRIORITY_FIRMWARE, PRIORITY_IRQ, Event, Scheduler

WAKE_NEVER = lib.HAL_WAKE_NEVER


class ModelRig:
    """Raw SPI access to one chip model."""

    def __init__(self, scheduler: Scheduler, medium=None, config: Nrf24Config | None = None,
                 faults: Nrf24Faults | None = None, name: str = "chip") -> None:
        self.s = scheduler
        self.chip = Nrf24l01(scheduler, medium, config=config, faults=faults, name=name)
        self.irq_levels: list[tuple[int, bool]] = []
        self.chip.connect_irq(lambda level: self.irq_levels.append((scheduler.now_us, level)))

    def xfer(self, *data: int) -> bytes:
        return self.chip.spi_transfer(bytes(data), self.s.now_us)

    def w(self, reg: int, *data: int) -> int:
        """W_REGISTER; returns the STATUS byte shifted out."""
        return self.xfer(chip.CMD_W_REGISTER | reg, *data)[0]

    def r(self, reg: int, n: int = 1) -> bytes:
        return self.xfer(chip.CMD_R_REGISTER | reg, *([0xFF] * n))[1:]

    def r1(self, reg: int) -> int:
        return self.r(reg)[0]

    def status(self) -> int:
        return self.xfer(chip.CMD_NOP)[0]

    def load(self, payload: bytes, no_ack: bool = False) -> int:
        cmd = chip.CMD_W_TX_PAYLOAD_NOACK if no_ack else chip.CMD_W_TX_PAYLOAD
        return self.xfer(cmd, *payload)[0]

    def read_payload(self, n: int) -> bytes:
        return self.xfer(chip.CMD_R_RX_PAYLOAD, *([0xFF] * n))[1:]

    def ce(self, level: bool) -> None:
        self.chip.set_ce(level, self.s.now_us)

    def pulse(self, width_us: int = 15) -> None:
        self.ce(True)
        self.run_for(width_us)
        self.ce(False)

    def run_for(self, us: int) -> None:
        self.s.run(self.s.now_us + us)

    def power_up(self, prim_rx: bool, extra: int = 0) -> None:
        """CONFIG with PWR_UP (and PRIM_RX), then wait Tpd2stby."""
        self.w(chip.CONFIG, chip.EN_CRC | chip.PWR_UP | (chip.PRIM_RX if prim_rx else 0) | extra)
        self.run_for(self.chip.config.startup_us)


class ScriptedMedium:
    """A medium that drops the frames a predicate picks: losses chosen by the test.

    Implements the same interface as PointToPointMedium (which shows the interface is all a
    chip model relies on).
    """

    def __init__(self, scheduler: Scheduler, drop: Callable[[AirFrame, int], bool] | None = None):
        self._s = scheduler
        self._radios: list = []
        self.drop = drop or (lambda frame, receiver: False)
        self.frames: list[tuple[int, AirFrame]] = []

    def attach(self, radio) -> None:
        self._radios.append(radio)

    def transmit(self, frame: AirFrame, sender) -> None:
        sender_index = next(i for i, r in enumerate(self._radios) if r is sender)
        self.frames.append((sender_index, frame))
        for index, radio in enumerate(self._radios):
            if index != sender_index and not self.drop(frame, index):
                self._s.at(frame.end_us, lambda radio=radio, frame=frame: radio.receive(frame, frame.end_us))


@dataclass
class TxResult:
    status: int
    retransmits: int
    time_us: int


@dataclass
class Received:
    pipe: int
    data: bytes
    time_us: int


def _without_radio_irq_line(hardware: RobotHardware) -> None:
    """A board on which the radio's IRQ pin is not wired: the HAL has no such line."""
    from host.hal import HalUnsupported

    enable, read = hardware.irq_line_enable, hardware.irq_line_read

    def line_enable(line: int, on: bool) -> None:
        if line == lib.HAL_IRQ_RADIO:
            raise HalUnsupported("the radio's IRQ pin is not wired")
        enable(line, on)

    def line_read(line: int) -> bool:
        if line == lib.HAL_IRQ_RADIO:
            raise HalUnsupported("the radio's IRQ pin is not wired")
        return read(line)

    hardware.irq_line_enable = line_enable  # type: ignore[method-assign]
    hardware.irq_line_read = line_read  # type: ignore[method-assign]


class RadioNode:
    """One robot's radio: model + HAL binding + C driver, run by the scheduler.

    ``outbox`` entries ``(dest or None for broadcast, payload)`` are sent one after the other
    whenever the driver is idle in RX (as the mission would).
    """

    def __init__(self, scheduler: Scheduler, medium, node_address: int, seed: int = 0,
                 model_config: Nrf24Config | None = None, faults: Nrf24Faults | None = None,
                 use_irq: bool = True, rx_capacity: int = 3, attach_chip: bool = True,
                 on_packet: Callable[[Received], None] | None = None, **cfg: int) -> None:
        self.s = scheduler
        self.hardware = RobotHardware(clock=lambda: scheduler.now_us, seed=seed)
        self.chip = Nrf24l01(scheduler, medium, config=model_config, faults=faults,
                             name=f"robot{node_address}")
        if attach_chip:
            self.chip.attach(self.hardware)
        self.binding = HalBinding(self.hardware)
        self.dev = ffi.new("struct nrf24l01_dev *")
        self.cfg = ffi.new("struct nrf24l01_config *")
        lib.nrf24l01_config_default(self.cfg)
        self.cfg.node_address = node_address
        self.cfg.instance = node_address
        for name, value in cfg.items():
            setattr(self.cfg, name, value)
        self.rx_capacity = rx_capacity
        self._rx = ffi.new("struct nrf24l01_packet[]", max(rx_capacity, 1))
        self._events = ffi.new("struct nrf24l01_events *")
        self._next = ffi.new("uint64_t *")
        self._wake: Event | None = None
        self.received: list[Received] = []
        self.tx_results: list[TxResult] = []
        self.poll_status: list[int] = []
        self.outbox: list[tuple[int | None, bytes]] = []
        self.on_packet = on_packet
        self.auto = True  # poll at wake-ups and IRQs
        line = self.hardware.irq_lines[lib.HAL_IRQ_RADIO]
        line.on_event = self._on_irq_line
        if not use_irq:
            _without_radio_irq_line(self.hardware)

    # -- driver calls -----------------------------------------------------------------------------
    def init(self) -> int:
        rc = lib.nrf24l01_init(self.dev, self.binding.hal, self.cfg, self.s.now_us, self._next)
        self.binding.raise_pending()
        self._schedule(self._next[0])
        return rc

    def poll(self) -> int:
        rc = lib.nrf24l01_poll(self.dev, self.s.now_us, self._rx, self.rx_capacity, self._events,
                               self._next)
        self.binding.raise_pending()
        self.poll_status.append(rc)
        ev = self._events
        for i in range(ev.rx_count):
            pkt = Received(self._rx[i].pipe, bytes(ffi.buffer(self._rx[i].data, self._rx[i].len)),
                           self.s.now_us)
            self.received.append(pkt)
            if self.on_packet is not None:
                self.on_packet(pkt)
        if ev.tx_finished:
            self.tx_results.append(TxResult(ev.tx_status, ev.tx_retransmits, self.s.now_us))
        self._schedule(self._next[0])
        self._send_next()
        return rc

    def send_unicast(self, dest: int, payload: bytes) -> int:
        rc = lib.nrf24l01_send_unicast(self.dev, dest, payload, len(payload), self.s.now_us,
                                       self._next)
        self.binding.raise_pending()
        if rc == lib.FW_OK:
            self._schedule(self._next[0])
        return rc

    def send_broadcast(self, payload: bytes) -> int:
        rc = lib.nrf24l01_send_broadcast(self.dev, payload, len(payload), self.s.now_us, self._next)
        self.binding.raise_pending()
        if rc == lib.FW_OK:
            self._schedule(self._next[0])
        return rc

    @property
    def state(self) -> int:
        out = ffi.new("uint32_t *")
        lib.nrf24l01_state_get(self.dev, out)
        return out[0]

    @property
    def fault(self) -> int:
        out = ffi.new("int32_t *")
        lib.nrf24l01_fault_get(self.dev, out)
        return out[0]

    def stats(self):
        out = ffi.new("struct nrf24l01_stats *")
        lib.nrf24l01_stats_get(self.dev, out)
        return out

    # -- scheduling ---------------------------------------------------------------------------------
    def _schedule(self, wake_us: int) -> None:
        if self._wake is not None:
            self._wake.cancel()
            self._wake = None
        if self.auto and wake_us != WAKE_NEVER:
            self._wake = self.s.at(max(wake_us, self.s.now_us), self._on_wake, PRIORITY_FIRMWARE)

    def _on_wake(self) -> None:
        self._wake = None
        self.poll()

    def _on_irq_line(self, _line: int) -> None:
        if self.auto:
            self.s.at(self.s.now_us, self._on_irq, PRIORITY_IRQ)

    def _on_irq(self) -> None:
        lib.nrf24l01_irq_handle(self.dev, self.s.now_us)
        self.poll()

    def _send_next(self) -> None:
        if not self.outbox or self.state != lib.NRF24L01_STATE_RX:
            return
        dest, payload = self.outbox.pop(0)
        rc = self.send_broadcast(payload) if dest is None else self.send_unicast(dest, payload)
        if rc != lib.FW_OK:
            raise AssertionError(f"queued send failed: {rc}")

    def kick(self) -> None:
        """Start sending the outbox now (if idle)."""
        self._send_next()


@dataclass
class SpiSpy:
    """Records every SPI transaction of a chip with the STATUS it had just before."""

    chip: Nrf24l01
    log: list[tuple[bytes, bytes, int]] = field(default_factory=list)

    def __post_init__(self) -> None:
        original = self.chip.spi_transfer

        def spy(tx: bytes, now_us: int) -> bytes:
            before = self.chip.status_register()
            rx = original(tx, now_us)
            self.log.append((bytes(tx), bytes(rx), before))
            return rx

        self.chip.spi_transfer = spy  # type: ignore[method-assign]


def two_robot_link(seed: int = 1, loss: float = 0.0, **cfg: int) -> tuple[Scheduler, PointToPointMedium, RadioNode, RadioNode]:
    """Two initialised robots (addresses 1 and 2) on a point-to-point medium, both listening."""
    s = Scheduler()
    medium = PointToPointMedium(s, loss_probability=loss, rng=seed)
    a = RadioNode(s, medium, 1, seed=seed, **cfg)
    b = RadioNode(s, medium, 2, seed=seed + 1, **cfg)
    for node in (a, b):
        assert node.init() == lib.FW_OK
    s.run(s.now_us + 2000)
    assert a.state == b.state == lib.NRF24L01_STATE_RX
    return s, medium, a, b


def impostor_station(setup, node_id: int, beacon_period_us: int):
    """A second supervisor on a mission's medium under a node id other than the base
    station's: its beacons and position replies are what a robot gone wrong (or a forger)
    would send. Its own pose lookup answers (0.123, 0.456) m."""
    from host.radio.base_station import BaseStation, BaseStationConfig

    station = BaseStation(setup.scheduler, Nrf24l01(setup.scheduler, setup.medium, name="impostor"),
                          lambda robot, t: (0.123, 0.456, 0.0),
                          BaseStationConfig(node_id=node_id, beacon_period_us=beacon_period_us,
                                            channel=setup.config.radio.channel, seed=99))
    station.start()
    return station


def position_reply(robot_id: int, x_mm: int, y_mm: int, seq: int) -> bytes:
    from host.radio.base_station import pack_message

    return pack_message(lib.MSG_TYPE_POSITION_REPLY, robot_id=robot_id, seq=seq, x_mm=x_mm,
                        y_mm=y_mm, heading_cdeg=0, fix_us=0)
