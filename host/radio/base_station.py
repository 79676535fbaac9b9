"""The base station: the paper's supervisor node, on the medium with its own nRF24L01 model.

It answers position requests (MSG_TYPE_POSITION_REQUEST, unicast to it) with the robot's true
pose from a ``pose(robot_id, t_us) -> (x_m, y_m, heading_rad)`` callable plus seeded Gaussian
noise, broadcasts time beacons every ``beacon_period_us``, and logs every frame it hears and
every message it completes. Its clock is the swarm clock: swarm time is simulated time.

It is Python, not firmware, but it obeys the same air rules: it owns an nRF24L01 chip model
(host/radio/nrf24l01.py) attached to a medium and operates it only by SPI commands, CE and the
IRQ pin, as the firmware's driver does, with a minimal driver (:class:`Nrf24Driver`). The wire
format has one implementation: messages are packed and parsed, fragmented and reassembled,
repaired and backed off by the C protocol code (swarmfw/msg.h, frag.h, link.h) through the
binding; this module holds no byte layout of its own.

Time beacons carry the swarm time at the start of their own frame. The driver raises CE at
``now``; the chip leaves standby after Tstby2a = 130 us (nRF24L01+ PS §6.1.7, Table 16) and the
frame starts then, so the beacon is packed at the instant it is sent with ``now + 130``
(tests/system/test_base_station.py checks it against the medium's trace).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from host.binding import ffi, lib
from host.sim.kernel import PRIORITY_FIRMWARE, PRIORITY_IRQ, Event, Scheduler

# ---- nRF24L01+ commands and registers the driver uses (PS+ §8.3.1 Table 20, §9.1 Table 28) ---
CMD_R_REGISTER = 0x00
CMD_W_REGISTER = 0x20
CMD_R_RX_PAYLOAD = 0x61
CMD_W_TX_PAYLOAD = 0xA0
CMD_W_TX_PAYLOAD_NOACK = 0xB0
CMD_FLUSH_TX = 0xE1
CMD_FLUSH_RX = 0xE2
CMD_R_RX_PL_WID = 0x60
CMD_NOP = 0xFF
REG_CONFIG = 0x00
REG_EN_AA = 0x01
REG_EN_RXADDR = 0x02
REG_SETUP_AW = 0x03
REG_SETUP_RETR = 0x04
REG_RF_CH = 0x05
REG_RF_SETUP = 0x06
REG_STATUS = 0x07
REG_RPD = 0x09
REG_RX_ADDR_P0 = 0x0A
REG_RX_ADDR_P1 = 0x0B
REG_RX_ADDR_P2 = 0x0C
REG_TX_ADDR = 0x10
REG_FIFO_STATUS = 0x17
REG_DYNPD = 0x1C
REG_FEATURE = 0x1D
CONFIG_EN_CRC = 0x08
CONFIG_CRCO = 0x04  # 2-byte CRC
CONFIG_PWR_UP = 0x02
CONFIG_PRIM_RX = 0x01
STATUS_RX_DR = 0x40
STATUS_TX_DS = 0x20
STATUS_MAX_RT = 0x10
FIFO_RX_EMPTY = 0x01
FEATURE_EN_DPL = 0x04
FEATURE_EN_DYN_ACK = 0x01
RF_SETUP_RATE = {250_000: 0x20, 1_000_000: 0x00, 2_000_000: 0x08}  # RF_DR_LOW / RF_DR_HIGH
RF_SETUP_POWER_0DBM = 0x06
PIPES_LISTEN = 0x06  # P1 (own address), P2 (broadcast)
PIPES_SEND_ACKED = 0x07  # + P0 for the ACK
PIPES_ALL_DPL = 0x07
TPD2STBY_US = 1500  # power down -> standby with the crystal (PS+ Table 16)
TSTBY2A_US = 130  # standby -> TX or RX (PS+ Table 16): the frame starts this long after CE
RPD_VALID_US = 170  # RPD is valid this long after RX starts (PS+ §6.4: Tstby2a + 40 us)


# ---- messages through the C code ------------------------------------------------------------------

_MEMBERS = {
    lib.MSG_TYPE_HEARTBEAT: "heartbeat", lib.MSG_TYPE_POSITION_REQUEST: "position_request",
    lib.MSG_TYPE_POSITION_REPLY: "position_reply", lib.MSG_TYPE_TIME_BEACON: "time_beacon",
    lib.MSG_TYPE_BAND_RECORD: "band_record", lib.MSG_TYPE_SAMPLE: "sample",
    lib.MSG_TYPE_NACK: "nack", lib.MSG_TYPE_DETECTION_MAP: "detection_map",
}
_POINTERS = {"bands": "bands_len", "data": "data_len"}
_ARRAYS = ("mant", "missing")


def pack_message(type_: int, **fields: Any) -> bytes:
    """msg_pack() of one message; ``fields`` are those of its member of ``struct msg``
    (byte strings for ``bands`` / ``data``, lists for ``mant`` / ``missing``).

    Raises ValueError with the C status when msg_pack refuses a field."""
    m = ffi.new("struct msg *")
    m.type = type_
    keep = []
    member = _MEMBERS.get(type_)
    if member is not None:
        target = getattr(m.u, member)
        for name, value in fields.items():
            if name in _POINTERS:
                buf = ffi.new("uint8_t[]", bytes(value) or b"\0")
                keep.append(buf)
                setattr(target, name, buf)
                if _POINTERS[name] not in fields:
                    setattr(target, _POINTERS[name], len(value))
            elif name in _ARRAYS:
                arr = getattr(target, name)
                for i, v in enumerate(value):
                    arr[i] = v
            else:
                setattr(target, name, value)
    out = ffi.new("uint8_t[]", lib.MSG_MAX_BYTES)
    n = ffi.new("uint16_t *")
    rc = lib.msg_pack(m, out, lib.MSG_MAX_BYTES, n)
    if rc != lib.FW_OK:
        raise ValueError(f"msg_pack refused the message: status {rc}")
    return bytes(ffi.buffer(out, n[0]))


def parse_message(data: bytes) -> dict[str, Any] | None:
    """msg_parse(); the fields as a dict (with "type"), or None if the C code refuses it."""
    buf = ffi.new("uint8_t[]", bytes(data) or b"\0")
    m = ffi.new("struct msg *")
    if lib.msg_parse(buf, len(data), m) != lib.FW_OK:
        return None
    target = getattr(m.u, _MEMBERS[m.type])
    out: dict[str, Any] = {"type": int(m.type)}
    for name, _ in ffi.typeof(target).fields:
        value = getattr(target, name)
        if name in _POINTERS:
            value = bytes(ffi.buffer(value, getattr(target, _POINTERS[name])))
        elif name in _ARRAYS:
            value = list(value)
        out[name] = value
    return out


# ---- the driver -----------------------------------------------------------------------------------

class Nrf24Driver:
    """The minimum the base station needs of an nRF24L01+, by SPI commands and CE.

    The same addressing as the firmware driver (swarmfw/nrf24l01.h): 5-byte addresses, the
    upper four bytes shared (``address_base``), pipe 1 on the own address byte, pipe 2 on the
    broadcast byte, pipe 0 only while an acked packet waits for its ACK; dynamic payloads,
    2-byte CRC, auto-ack on pipes 0..2, NOACK broadcasts. Half duplex: RX whenever not sending.
    """

    def __init__(self, chip: Any, node_address: int, broadcast_address: int = 0xFF,
                 address_base: bytes = bytes([0xA5, 0x3C, 0x96, 0x5A]), channel: int = 76,
                 data_rate_bps: int = 1_000_000, retries: int = 5, retry_delay_us: int = 500):
        if node_address == broadcast_address:
            raise ValueError("node_address must differ from broadcast_address")
        if data_rate_bps not in RF_SETUP_RATE:
            raise ValueError(f"data_rate_bps must be one of {sorted(RF_SETUP_RATE)}")
        if not 0 <= channel <= 125 or not 0 <= retries <= 15 or retry_delay_us not in range(250, 4001, 250):
            raise ValueError("channel 0..125, retries 0..15, retry_delay_us 250..4000 by 250")
        self.chip = chip
        self.node = node_address
        self.broadcast = broadcast_address
        self.base = bytes(address_base)
        self.channel = channel
        self.rate = data_rate_bps
        self.retries = retries
        self.retry_delay_us = retry_delay_us
        self.sending = False
        self.spi_commands = 0
        self.rx_period_us = 0  # when the current receive period (the one RPD reports on) began
        self.rx_dirty = False  # a packet arrived in it: RPD is latched high until RX restarts

    def _xfer(self, now_us: int, *data: int) -> bytes:
        self.spi_commands += 1
        return self.chip.spi_transfer(bytes(data), now_us)

    def _w(self, now_us: int, reg: int, *data: int) -> None:
        self._xfer(now_us, CMD_W_REGISTER | reg, *data)

    def _r1(self, now_us: int, reg: int) -> int:
        return self._xfer(now_us, CMD_R_REGISTER | reg, 0xFF)[1]

    def address(self, lsb: int) -> bytes:
        return bytes([lsb]) + self.base  # LSByte first (PS+ §9.1)

    def init(self, now_us: int) -> int:
        """Configure in power down, then power up as PRX; returns when to call :meth:`listen`."""
        self.chip.set_ce(False, now_us)
        self._w(now_us, REG_CONFIG, CONFIG_EN_CRC | CONFIG_CRCO)
        self._w(now_us, REG_SETUP_AW, 0x03)  # 5-byte addresses
        self._w(now_us, REG_EN_AA, PIPES_SEND_ACKED)
        self._w(now_us, REG_EN_RXADDR, PIPES_LISTEN)
        self._w(now_us, REG_SETUP_RETR, ((self.retry_delay_us // 250 - 1) << 4) | self.retries)
        self._w(now_us, REG_RF_CH, self.channel)
        self._w(now_us, REG_RF_SETUP, RF_SETUP_RATE[self.rate] | RF_SETUP_POWER_0DBM)
        self._w(now_us, REG_RX_ADDR_P1, *self.address(self.node))
        self._w(now_us, REG_RX_ADDR_P2, self.broadcast)
        self._w(now_us, REG_FEATURE, FEATURE_EN_DPL | FEATURE_EN_DYN_ACK)
        self._w(now_us, REG_DYNPD, PIPES_ALL_DPL)
        self._xfer(now_us, CMD_FLUSH_TX)
        self._xfer(now_us, CMD_FLUSH_RX)
        self._w(now_us, REG_STATUS, STATUS_RX_DR | STATUS_TX_DS | STATUS_MAX_RT)
        self._w(now_us, REG_CONFIG, CONFIG_EN_CRC | CONFIG_CRCO | CONFIG_PWR_UP | CONFIG_PRIM_RX)
        return now_us + TPD2STBY_US

    def listen(self, now_us: int) -> None:
        """RX: pipe 0 off, PRIM_RX, CE high."""
        self.chip.set_ce(False, now_us)
        self._w(now_us, REG_EN_RXADDR, PIPES_LISTEN)
        self._w(now_us, REG_CONFIG, CONFIG_EN_CRC | CONFIG_CRCO | CONFIG_PWR_UP | CONFIG_PRIM_RX)
        self.chip.set_ce(True, now_us)
        self.sending = False
        self.rx_period_us = now_us
        self.rx_dirty = False

    def carrier(self, now_us: int) -> tuple[bool, int]:
        """RPD (received power above -64 dBm), the listen-before-talk input, as
        ``(busy, ready_us)``: until ``ready_us`` RPD says nothing yet and ``busy`` is False.

        RPD latches a received packet's power for the rest of the receive period, so after a
        reception the period is restarted (CE low, high) the way the firmware driver does."""
        if self.rx_dirty:
            self.chip.set_ce(False, now_us)
            self.chip.set_ce(True, now_us)
            self.rx_period_us = now_us
            self.rx_dirty = False
        ready = self.rx_period_us + RPD_VALID_US
        if now_us < ready:
            return False, ready
        return bool(self._r1(now_us, REG_RPD) & 0x01), now_us

    def send(self, now_us: int, dest: int, payload: bytes, ack: bool) -> int:
        """Start one packet; returns the time its frame starts on air (CE high + Tstby2a)."""
        if not 1 <= len(payload) <= 32:
            raise ValueError("payload must be 1..32 bytes")
        addr = self.address(dest)
        self.chip.set_ce(False, now_us)
        self._w(now_us, REG_TX_ADDR, *addr)
        if ack:
            self._w(now_us, REG_RX_ADDR_P0, *addr)  # the ACK comes on pipe 0 (PS+ §7.5.1)
            self._w(now_us, REG_EN_RXADDR, PIPES_SEND_ACKED)
        self._w(now_us, REG_CONFIG, CONFIG_EN_CRC | CONFIG_CRCO | CONFIG_PWR_UP)
        self._xfer(now_us, CMD_W_TX_PAYLOAD if ack else CMD_W_TX_PAYLOAD_NOACK, *payload)
        self.chip.set_ce(True, now_us)  # high until the outcome: one packet, then standby-II
        self.sending = True
        return now_us + TSTBY2A_US

    def service(self, now_us: int) -> tuple[list[tuple[int, bytes]], int | None]:
        """After the IRQ: drain the RX FIFO (pipe, payload) and the send's outcome (FW_OK,
        FW_ERR_TIMEOUT or None); clears the flags it handled."""
        status = self._xfer(now_us, CMD_NOP)[0]
        received = []
        if status & STATUS_RX_DR:
            while not self._r1(now_us, REG_FIFO_STATUS) & FIFO_RX_EMPTY:
                pipe = (self._xfer(now_us, CMD_NOP)[0] >> 1) & 0x07
                width = self._xfer(now_us, CMD_R_RX_PL_WID, 0xFF)[1]
                if not 1 <= width <= 32:
                    self._xfer(now_us, CMD_FLUSH_RX)  # PS+ §7.3.4: a width above 32 is corrupt
                    break
                payload = self._xfer(now_us, CMD_R_RX_PAYLOAD, *([0xFF] * width))[1:]
                received.append((pipe, bytes(payload)))
                self.rx_dirty = True
            self._w(now_us, REG_STATUS, STATUS_RX_DR)
        outcome = None
        if status & (STATUS_TX_DS | STATUS_MAX_RT):
            outcome = lib.FW_OK if status & STATUS_TX_DS else lib.FW_ERR_TIMEOUT
            if status & STATUS_MAX_RT:
                self._xfer(now_us, CMD_FLUSH_TX)  # MAX_RT leaves the payload (PS+ §7.8.7)
            self._w(now_us, REG_STATUS, STATUS_TX_DS | STATUS_MAX_RT)
        return received, outcome


# ---- the station ----------------------------------------------------------------------------------

Pose = Callable[[int, int], tuple[float, float, float]]


@dataclass(frozen=True)
class BaseStationConfig:
    """Parameters of the base station.

    ``node_id`` is its radio's address byte and its sender id (robots send position requests
    there). Noise is Gaussian, per coordinate, drawn from a generator seeded with ``seed``.
    ``link`` overrides fields of ``struct link_config``.
    """

    node_id: int = 0xFE
    beacon_period_us: int = 1_000_000  # 0: no beacons
    position_noise_mm: float = 0.0
    heading_noise_deg: float = 0.0
    seed: int = 0
    channel: int = 76
    data_rate_bps: int = 1_000_000
    broadcast_address: int = 0xFF
    address_base: bytes = bytes([0xA5, 0x3C, 0x96, 0x5A])
    retries: int = 5
    retry_delay_us: int = 500
    link: dict[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not 0 <= self.node_id <= 0xFE or self.node_id == self.broadcast_address:
            raise ValueError("node_id must be 0..254 and differ from broadcast_address")
        if self.beacon_period_us < 0 or 0 < self.beacon_period_us < 1000:
            raise ValueError("beacon_period_us must be 0 (off) or at least 1000")
        if self.position_noise_mm < 0 or self.heading_noise_deg < 0:
            raise ValueError("noise must be >= 0")


@dataclass(frozen=True)
class HeardFrame:
    """A packet the station's chip received (raw: the C code says what it is)."""

    time_us: int
    pipe: int
    data: bytes


class OutboxFull(RuntimeError):
    """The base station's link has no room for another message now."""


@dataclass(frozen=True)
class LoggedMessage:
    time_us: int
    sender: int
    fields: dict[str, Any]


class BaseStation:
    """The supervisor node. ``start()`` powers the radio; the scheduler runs the rest."""

    def __init__(self, scheduler: Scheduler, chip: Any, pose: Pose,
                 config: BaseStationConfig | None = None) -> None:
        self.s = scheduler
        self.cfg = config if config is not None else BaseStationConfig()
        self.pose = pose
        self.chip = chip
        # Keyed: a plain seed would draw robot 0's entropy stream (host.sim.hardware).
        self.rng = np.random.default_rng([self.cfg.seed, 0xBA5E])
        self.driver = Nrf24Driver(chip, self.cfg.node_id, self.cfg.broadcast_address,
                                  self.cfg.address_base, self.cfg.channel, self.cfg.data_rate_bps,
                                  self.cfg.retries, self.cfg.retry_delay_us)
        link_cfg = ffi.new("struct link_config *")
        lib.link_config_default(link_cfg)
        for name, value in self.cfg.link.items():
            setattr(link_cfg, name, value)
        self.link = ffi.new("struct link *")
        rc = lib.link_init(self.link, link_cfg, self.cfg.node_id, self.cfg.seed & 0xFFFFFFFF)
        if rc != lib.FW_OK:
            raise ValueError(f"link_init refused the configuration: status {rc}")
        self.heard: list[HeardFrame] = []
        self.messages: list[LoggedMessage] = []
        self.beacons_sent: list[tuple[int, int]] = []  # (swarm_us carried, seq)
        self.replies_sent = 0
        self.replies_dropped = 0  # requests not answered: the outbox was full (the robot asks again)
        self._ready = False
        self._inflight: str | None = None  # "link" or "beacon"
        self._beacon_due_us: int | None = None
        self._beacon_seq = 0
        self._wake: Event | None = None
        self._pkt = ffi.new("struct link_packet *")
        self._wake_out = ffi.new("uint64_t *")
        self._msg = ffi.new("struct link_message *")
        self._keep: dict[int, Any] = {}
        chip.connect_irq(self._irq_level)

    # ---- life cycle -----------------------------------------------------------------------------
    def start(self) -> None:
        ready = self.driver.init(self.s.now_us)
        self.s.at(ready, self._on_ready, PRIORITY_FIRMWARE)

    def _on_ready(self) -> None:
        self.driver.listen(self.s.now_us)
        self._ready = True
        if self.cfg.beacon_period_us:
            self._beacon_due_us = self.s.now_us
        self._service()

    def _irq_level(self, level: bool) -> None:
        if not level:  # active low
            self.s.at(self.s.now_us, self._on_irq, PRIORITY_IRQ)

    def _on_irq(self) -> None:
        if not self._ready:
            return
        now = self.s.now_us
        received, outcome = self.driver.service(now)
        for pipe, data in received:
            self.heard.append(HeardFrame(now, pipe, data))
            lib.link_receive(self.link, data, len(data), now)
        if outcome is not None and self._inflight is not None:
            if self._inflight == "link":
                lib.link_tx_done(self.link, outcome, now)
            self._inflight = None
            self.driver.listen(now)
        self._drain_inbox(now)
        self._forget_finished()
        self._service()

    def _forget_finished(self) -> None:
        """Drop the buffers of outbox messages the link no longer reads."""
        state = ffi.new("uint32_t *")
        for mid in list(self._keep):
            rc = lib.link_message_state(self.link, mid, state)
            if rc != lib.FW_OK or state[0] not in (lib.LINK_MSG_QUEUED, lib.LINK_MSG_SENDING,
                                                   lib.LINK_MSG_REPAIR_WAIT):
                del self._keep[mid]

    # ---- messages ---------------------------------------------------------------------------------
    def _drain_inbox(self, now: int) -> None:
        while lib.link_inbox_take(self.link, self._msg) == lib.FW_OK:
            m = self._msg
            data = bytes(ffi.buffer(m.data, m.len))
            fields = parse_message(data)
            sender = int(m.sender_id)
            if fields is None:
                continue
            self.messages.append(LoggedMessage(int(m.rx_us), sender, fields))
            if fields["type"] == lib.MSG_TYPE_POSITION_REQUEST:
                self._reply_position(sender, fields["seq"], now)
        lib.link_inbox_release(self.link)

    def _reply_position(self, robot: int, seq: int, now: int) -> None:
        x_m, y_m, heading = self.pose(robot, now)
        noise = self.cfg.position_noise_mm
        x_mm = 1000.0 * x_m + (self.rng.normal(0.0, noise) if noise else 0.0)
        y_mm = 1000.0 * y_m + (self.rng.normal(0.0, noise) if noise else 0.0)
        deg = math.degrees(heading)
        if self.cfg.heading_noise_deg:
            deg += self.rng.normal(0.0, self.cfg.heading_noise_deg)
        cdeg = int(round(deg * 100.0))
        cdeg = (cdeg + 18000) % 36000 - 18000  # -18000..17999
        reply = pack_message(lib.MSG_TYPE_POSITION_REPLY, robot_id=robot, seq=seq,
                             x_mm=int(round(x_mm)), y_mm=int(round(y_mm)), heading_cdeg=cdeg,
                             fix_us=now)
        try:
            self.send(robot, reply)
        except OutboxFull:
            # Many robots asking at once fill the link's outbox: the request goes unanswered,
            # as an overloaded supervisor's would; the robot asks again when its reply does not
            # come (listen: every 200 ms), as it would if the reply were lost.
            self.replies_dropped += 1
            return
        self.replies_sent += 1

    def send(self, dest: int, message: bytes) -> int:
        """Queue a packed message (unicast, or broadcast with LINK_DEST_BROADCAST)."""
        buf = ffi.new("uint8_t[]", message)
        mid = ffi.new("uint8_t *")
        rc = lib.link_send(self.link, dest, buf, len(message), self.s.now_us, mid)
        if rc == lib.FW_ERR_NO_MEMORY:
            raise OutboxFull("link_send refused the message: the outbox is full")
        if rc != lib.FW_OK:
            raise RuntimeError(f"link_send refused the message: status {rc}")
        self._keep[int(mid[0])] = buf  # referenced by the outbox until it is done
        if self._ready:
            self.s.at(self.s.now_us, self._service, PRIORITY_FIRMWARE)
        return int(mid[0])

    # ---- sending ----------------------------------------------------------------------------------
    def _send_beacon(self, now: int) -> None:
        mid = ffi.new("uint8_t *")
        lib.link_message_id_reserve(self.link, mid)
        start_us = now + TSTBY2A_US  # the swarm time at the frame's start
        self._beacon_seq = (self._beacon_seq + 1) & 0xFFFF
        message = pack_message(lib.MSG_TYPE_TIME_BEACON, swarm_us=start_us, seq=self._beacon_seq)
        keep = ffi.new("uint8_t[]", message)
        tx = ffi.new("struct frag_tx *")
        packet = ffi.new("uint8_t[32]")
        n = ffi.new("uint8_t *")
        rc = lib.frag_tx_begin(tx, lib.MSG_TYPE_TIME_BEACON, self.cfg.node_id, mid[0], 0, keep,
                               len(message))
        if rc != lib.FW_OK or lib.frag_tx_fragment(tx, 0, packet, 32, n) != lib.FW_OK:
            raise RuntimeError("the C fragmenter refused a time beacon")
        self.driver.send(now, self.cfg.broadcast_address, bytes(ffi.buffer(packet, n[0])), ack=False)
        self._inflight = "beacon"
        self.beacons_sent.append((start_us, self._beacon_seq))
        self._beacon_due_us = now + self.cfg.beacon_period_us

    def _service(self) -> None:
        if not self._ready or self._inflight is not None:
            return
        now = self.s.now_us
        busy, ready_us = self.driver.carrier(now)
        if ready_us > now:  # the channel cannot be judged yet
            self._schedule(ready_us)
            return
        if self._beacon_due_us is not None and now >= self._beacon_due_us:
            if busy:  # listen before talk: try again a random 0.1..1 ms later
                self._schedule(now + int(self.rng.integers(100, 1000)))
                return
            self._send_beacon(now)
            return
        rc = lib.link_next_packet(self.link, now, busy, self._pkt, self._wake_out)
        if rc == lib.FW_OK:
            p = self._pkt
            self.driver.send(now, int(p.dest), bytes(ffi.buffer(p.data, p.len)), ack=bool(p.ack))
            self._inflight = "link"
            return
        wake = int(self._wake_out[0])
        if self._beacon_due_us is not None:
            wake = min(wake, self._beacon_due_us)
        self._schedule(wake)

    def _schedule(self, wake_us: int) -> None:
        if self._wake is not None:
            self._wake.cancel()
            self._wake = None
        if wake_us != lib.HAL_WAKE_NEVER:
            self._wake = self.s.at(max(wake_us, self.s.now_us), self._on_wake, PRIORITY_FIRMWARE)

    def _on_wake(self) -> None:
        self._wake = None
        lib.link_poll(self.link, self.s.now_us, self._wake_out)
        self._service()

    def link_stats(self) -> dict[str, int]:
        st = ffi.new("struct link_stats *")
        lib.link_stats_get(self.link, st)
        return {name: int(getattr(st, name)) for name, _ in ffi.typeof("struct link_stats").fields
                if name != "frag"}
