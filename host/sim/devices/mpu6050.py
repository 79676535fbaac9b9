"""MPU6050 model: the register file, the sample clock, the FIFO and the INT pin.

References (cited as [RM] and [PS] next to each behaviour):

- [RM] MPU-6000/MPU-6050 Register Map and Descriptions, RM-MPU-6000A-00 revision 4.2;
- [PS] MPU-6000/MPU-6050 Product Specification, PS-MPU-6000A-00 revision 3.4.

The model is lazy. Nothing runs per sample: the sample clock is arithmetic on simulated time,
and the data of the samples that fell due since the last look are synthesised when the
firmware reads data (FIFO_R_W or the sensor registers), in one vectorised call to the signal
source per stream. Event bookkeeping (DATA_RDY, FIFO count, overflow, the INT pin) is done
without synthesising data, so FIFO_COUNT and INT_STATUS polls cost nothing.

The model is three modules:

- this one, the register file: register semantics, the sample clock ([RM] 4.2), the FIFO
  and the INT pin; it picks the stream values at the Sample Rate (the accelerometer sample
  repeats above 1 kHz), scales them by the full-scale range, rounds and saturates to int16;
- :mod:`host.sim.devices.mpu6050_dlpf`: the [RM] 4.3 table, the rates it implies and the
  filter the model designs for each setting (2nd-order Butterworth at the table's bandwidth,
  plus a delay where the table's is longer);
- :mod:`host.sim.devices.mpu6050_stream`: one sensor's sample stream (source + gravity + bias,
  white noise of the configured density before the filter, as in the chip, then the DLPF),
  with its filter state across reads.

Not modelled: self-test, the auxiliary I2C master and slaves, the DMP, FSYNC, cycle mode
(CYCLE is stored but the device samples continuously), motion interrupts, clock-source
accuracy (all clocks are exact), start-up settling (data are valid from the first sample).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from host.hal import I2cNack
from host.sim.devices.faults import WRITE_LOG_LENGTH, I2cFaults
# The DLPF module's names are part of this model's API too (m.DLPF_TABLE, m.dlpf_response).
from host.sim.devices.mpu6050_dlpf import (  # noqa: F401
    ACCEL_OUTPUT_RATE_HZ, DLPF_CFG_MASK, DLPF_TABLE, DlpfResponse, DlpfSetting,
    dc_group_delay_samples, design_dlpf, dlpf_response, gyro_output_rate_hz, sample_period_us,
    sample_rate_hz)
from host.sim.devices.mpu6050_stream import STREAM_ACCEL, STREAM_GYRO, SampleStream, quantise
from host.sim.devices.signal_sources import SignalSource

# ---- register map [RM] section 3 -----------------------------------------------------------
SMPLRT_DIV = 0x19
CONFIG = 0x1A
GYRO_CONFIG = 0x1B
ACCEL_CONFIG = 0x1C
FIFO_EN = 0x23
INT_PIN_CFG = 0x37
INT_ENABLE = 0x38
INT_STATUS = 0x3A
ACCEL_XOUT_H = 0x3B
TEMP_OUT_H = 0x41
GYRO_XOUT_H = 0x43
GYRO_ZOUT_L = 0x48
SIGNAL_PATH_RESET = 0x68
USER_CTRL = 0x6A
PWR_MGMT_1 = 0x6B
PWR_MGMT_2 = 0x6C
FIFO_COUNTH = 0x72
FIFO_COUNTL = 0x73
FIFO_R_W = 0x74
WHO_AM_I = 0x75
REGISTER_COUNT = 0x76  # 0x00 .. 0x75

# [RM] section 3: "The reset value is 0x00 for all registers other than ... 107: 0x40, 117: 0x68".
RESET_VALUES = {PWR_MGMT_1: 0x40, WHO_AM_I: 0x68}
WHO_AM_I_VALUE = 0x68
I2C_ADDRESS_AD0_LOW = 0x68
I2C_ADDRESS_AD0_HIGH = 0x69

# Bit fields.
PWR1_DEVICE_RESET = 0x80
PWR1_SLEEP = 0x40
PWR1_CYCLE = 0x20
PWR1_TEMP_DIS = 0x08
PWR1_CLKSEL_MASK = 0x07
CLKSEL_STOP = 7  # [RM] 4.28: "Stops the clock and keeps the timing generator in reset"
PWR2_STBY_XG, PWR2_STBY_YG, PWR2_STBY_ZG = 0x04, 0x02, 0x01
USER_FIFO_EN = 0x40
USER_FIFO_RESET = 0x04
USER_I2C_MST_RESET = 0x02
USER_SIG_COND_RESET = 0x01
FIFOEN_TEMP = 0x80
FIFOEN_XG = 0x40
FIFOEN_YG = 0x20
FIFOEN_ZG = 0x10
FIFOEN_ACCEL = 0x08
INTCFG_INT_LEVEL = 0x80  # 1: active low
INTCFG_LATCH_INT_EN = 0x20  # 1: held until cleared, 0: 50 us pulse
INTCFG_INT_RD_CLEAR = 0x10  # 1: any read clears the status
INT_FIFO_OFLOW = 0x10
INT_I2C_MST = 0x08
INT_DATA_RDY = 0x01
CONFIG_DLPF_MASK = DLPF_CFG_MASK
FS_SEL_SHIFT = 3

FIFO_BYTES = 1024  # [PS] 7.17
INT_PULSE_US = 50  # [RM] 4.15 LATCH_INT_EN = 0
ACCEL_OUTPUT_PERIOD_US = 1_000_000 // ACCEL_OUTPUT_RATE_HZ  # [RM] 4.2: 1 kHz accelerometer output
# Synthesis only: the accelerometer stream of a chip whose accelerometer data nobody reads
# (the FIFO holds only gyro data) runs at the next read that needs it, or at the first read
# once it lags this far (its source, e.g. the pose history, keeps a minute at least).
ACCEL_CATCH_UP_US = 5_000_000
ACCEL_LAST = ACCEL_XOUT_H + 5  # ACCEL_ZOUT_L
STANDARD_GRAVITY_M_S2 = 9.80665
ACCEL_LSB_PER_G = (16384, 8192, 4096, 2048)  # [PS] 6.2, AFS_SEL 0..3
GYRO_LSB_PER_DPS = (131.0, 65.5, 32.8, 16.4)  # [PS] 6.1, FS_SEL 0..3
TEMP_LSB_PER_C = 340.0  # [RM] 4.18: T = TEMP_OUT / 340 + 36.53
TEMP_OFFSET_C = 36.53
ACCEL_NOISE_DENSITY_UG_RTHZ = 400.0  # [PS] 6.2, AFS_SEL=0, ODR=1 kHz
PAPER_ACCEL_NOISE_DENSITY_UG_RTHZ = 60.0  # the paper's sensor figure (option)
GYRO_NOISE_DENSITY_DPS_RTHZ = 0.005  # [PS] 6.1


class IrqOutput(Protocol):
    """An interrupt line the device drives (host.sim.hardware.IrqLine)."""

    def drive(self, level: bool) -> None: ...


@dataclass(frozen=True)
class Mpu6050Config:
    """Configuration of one MPU6050 model.

    Attributes
    ----------
    address
        7-bit I2C address: 0x68 with AD0 low, 0x69 with AD0 high ([PS] 9.2).
    accel_noise_density_ug_rthz
        Accelerometer noise density (µg/√Hz); [PS] 6.2 gives 400. The paper's sensor figure is
        :data:`PAPER_ACCEL_NOISE_DENSITY_UG_RTHZ` (60). 0 disables the noise.
    gyro_noise_density_dps_rthz
        Gyro rate noise density (°/s/√Hz); [PS] 6.1 gives 0.005.
    accel_bias_m_s2, gyro_bias_rad_s
        Constant offsets added to the signal (zero-g and zero-rate output).
    gravity_m_s2
        Specific force of gravity in the sensor frame; +1 g on z for a sensor lying on a
        horizontal plate.
    temperature_c
        Die temperature reported in TEMP_OUT.
    reset_busy_us
        After DEVICE_RESET the device refuses transactions this long: [RM] 4.28 tells the host
        to wait 100 ms.
    noise_block_samples
        Noise is drawn per block of this many samples of each stream from
        ``SeedSequence(key, spawn_key=(epoch, stream, block))``, so it does not depend on how
        the reads are chunked.
    max_source_block
        Longest single call to the source (samples); longer spans are split (memory bound).
    """

    address: int = I2C_ADDRESS_AD0_LOW
    accel_noise_density_ug_rthz: float = ACCEL_NOISE_DENSITY_UG_RTHZ
    gyro_noise_density_dps_rthz: float = GYRO_NOISE_DENSITY_DPS_RTHZ
    accel_bias_m_s2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gyro_bias_rad_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gravity_m_s2: tuple[float, float, float] = (0.0, 0.0, STANDARD_GRAVITY_M_S2)
    temperature_c: float = 25.0
    reset_busy_us: int = 100_000
    noise_block_samples: int = 4096
    max_source_block: int = 1 << 18

    def __post_init__(self) -> None:
        if self.address not in (I2C_ADDRESS_AD0_LOW, I2C_ADDRESS_AD0_HIGH):
            raise ValueError(f"address must be 0x68 or 0x69, got {self.address:#x}")
        if self.accel_noise_density_ug_rthz < 0 or self.gyro_noise_density_dps_rthz < 0:
            raise ValueError("noise densities must be >= 0")
        for name in ("accel_bias_m_s2", "gyro_bias_rad_s", "gravity_m_s2"):
            if len(getattr(self, name)) != 3:
                raise ValueError(f"{name} must have 3 components")
        if self.reset_busy_us < 0:
            raise ValueError(f"reset_busy_us must be >= 0, got {self.reset_busy_us}")
        if self.noise_block_samples < 1 or self.max_source_block < 1:
            raise ValueError("noise_block_samples and max_source_block must be >= 1")


class Mpu6050:
    """Register-level model of one MPU6050 on the I2C bus.

    Parameters
    ----------
    source
        Signal source (acceleration and angular rate in the sensor frame).
    rng
        Seeded by the caller; the model draws its noise key from it once, here.
    config, faults
        Model configuration and fault settings (faults may be changed at any time).
    irq_line
        The line the INT pin drives (``RobotHardware.irq_lines[HAL_IRQ_IMU]``), or None.
    """

    def __init__(self, source: SignalSource, rng: np.random.Generator,
                 config: Mpu6050Config | None = None, faults: I2cFaults | None = None,
                 irq_line: IrqOutput | None = None) -> None:
        self.source = source
        self.config = config or Mpu6050Config()
        self.faults = faults or I2cFaults()
        self.irq_line = irq_line
        self._key = int(rng.integers(0, 2**63))
        # The most recent register writes (time_us, register, value), for tests and debugging.
        self.register_writes: deque[tuple[int, int, int]] = deque(maxlen=WRITE_LOG_LENGTH)
        # Set to a list to observe what enters the FIFO: (sample times µs, (n, 3) int16 raw
        # acceleration) per update. The host's float64 reference is computed from it.
        self.fifo_accel_log: list[tuple[np.ndarray, np.ndarray]] | None = None
        # Called with the time the FIFO is enabled (a record starts): the frozen plate
        # model maps each record to the start of its segment from there.
        self.on_fifo_enable: Callable[[int], None] | None = None
        self._epoch = 0
        self._busy_until_us = -1
        self._pin_level: bool | None = None
        self._power_on_reset(0)

    # ---- reset ------------------------------------------------------------------------------
    def _power_on_reset(self, now_us: int) -> None:
        self.regs = bytearray(REGISTER_COUNT)
        for reg, value in RESET_VALUES.items():
            self.regs[reg] = value
        self._pointer = 0
        self._out = bytearray(14)  # ACCEL_XOUT_H .. GYRO_ZOUT_L, the user-facing copy
        self._fifo = bytearray()
        self._fifo_count = 0  # bytes in the FIFO, including samples not yet synthesised
        self._fifo_last_read = 0
        self._count_latch = 0
        self._int_status = 0
        self._awake = False
        self._t_on = now_us
        self._t_s0 = now_us
        self._period_us = sample_period_us(0, 0)
        self._j_events = 0  # samples 1 .. j_events have been counted (events, FIFO count)
        self._j_done = 0  # samples 1 .. j_done have been synthesised
        self._last_event_us: int | None = None
        self._pulsed_event_us: int | None = None
        self._pulse_end_us: int | None = None
        self._accel: SampleStream | None = None
        self._gyro: SampleStream | None = None
        self._accel_stale = False  # _out's accelerometer bytes are not sample j_done's
        self._drive_pin()

    # ---- I2C device protocol -----------------------------------------------------------------
    def i2c_address(self) -> int | None:
        return None if self.faults.dead else self.config.address

    def i2c_write(self, data: bytes, now_us: int) -> None:
        self._begin_transaction("write", now_us)
        if not data:
            return  # address-only probe
        self._pointer = data[0] % 0x80
        for value in data[1:]:
            self._write_register(self._pointer, value, now_us)
            # [PS] 9.3: burst writes auto-increment the register address (not past FIFO_R_W,
            # which takes successive bytes).
            if self._pointer != FIFO_R_W:
                self._pointer = (self._pointer + 1) % 0x80
        self.update(now_us)

    def i2c_read(self, length: int, now_us: int) -> bytes:
        self._begin_transaction("read", now_us)
        start = self._pointer
        if self._touches_data(start, length) and not self._fifo_head_ready(start, length, now_us):
            # [RM] 4.17: the user-facing registers copy the internal ones while the serial
            # interface is idle, so one burst read sees one sampling instant.
            self._materialize(now_us, accel=self._read_needs_accel(start, length))
        else:
            self._advance_events(now_us)
        if start == FIFO_R_W:
            # [PS] 7.17: the FIFO supports burst reads; the pointer stays on FIFO_R_W.
            out = self._fifo_pop_many(length)
        else:
            buf = bytearray()
            for _ in range(length):
                buf.append(self._read_register(self._pointer))
                # [PS] 9.3: burst reads auto-increment the register address.
                if self._pointer != FIFO_R_W:
                    self._pointer = (self._pointer + 1) % 0x80
            out = bytes(buf)
        if self.regs[INT_PIN_CFG] & INTCFG_INT_RD_CLEAR:
            self._int_status = 0  # [RM] 4.15 INT_RD_CLEAR = 1: cleared on any read operation
        self.update(now_us)
        return out

    def _begin_transaction(self, what: str, now_us: int) -> None:
        self.faults.on_transaction(f"mpu6050@{self.config.address:#04x} {what}")
        if now_us < self._busy_until_us:
            raise I2cNack(f"mpu6050@{self.config.address:#04x}: busy with DEVICE_RESET")

    def _fifo_head_ready(self, start: int, length: int, now_us: int) -> bool:
        """Whether a FIFO read of ``length`` bytes finds them synthesised already, with nothing
        lost since (no overflow among the samples counted but not synthesised yet): then the
        newer samples wait for a later read, which synthesises them in one block (a FIFO
        drained in bursts would otherwise run the streams for a sample or two per burst)."""
        if start != FIFO_R_W or len(self._fifo) < length:
            return False
        self._advance_events(now_us)
        pending = self._j_events - self._j_done
        return pending == 0 or (self._fifo_active() and len(self._fifo) + pending * len(self._frame_layout())
                                == self._fifo_count)

    def _read_needs_accel(self, start: int, length: int) -> bool:
        """Whether a data read sees accelerometer data (FIFO frames with them, the
        accelerometer registers, or a stuck sensor's frozen image)."""
        if self.faults.stuck or self.regs[FIFO_EN] & FIFOEN_ACCEL:
            return True
        return start != FIFO_R_W and start <= ACCEL_LAST and start + length - 1 >= ACCEL_XOUT_H

    @staticmethod
    def _touches_data(start: int, length: int) -> bool:
        return start == FIFO_R_W or (start <= GYRO_ZOUT_L and start + length - 1 >= ACCEL_XOUT_H)

    # ---- register semantics ------------------------------------------------------------------
    def _read_register(self, reg: int) -> int:
        if reg == WHO_AM_I:
            return self.faults.wrong_id if self.faults.wrong_id is not None else WHO_AM_I_VALUE
        if reg == INT_STATUS:
            value = self._int_status
            self._int_status = 0  # [RM] 4.16: "Each bit will clear after the register is read"
            return value
        if ACCEL_XOUT_H <= reg <= GYRO_ZOUT_L:
            return self._out[reg - ACCEL_XOUT_H]
        if reg == FIFO_COUNTH:
            # [RM] 4.30: both count registers are loaded when FIFO_COUNT_H is read.
            self._count_latch = self._fifo_count
            return (self._count_latch >> 8) & 0xFF
        if reg == FIFO_COUNTL:
            return self._count_latch & 0xFF  # reading only COUNT_L does not update it
        if reg == FIFO_R_W:
            return self._fifo_pop_many(1)[0]
        if reg >= REGISTER_COUNT:
            return 0
        return self.regs[reg]

    def _write_register(self, reg: int, value: int, now_us: int) -> None:
        self.register_writes.append((now_us, reg, value))
        if reg >= REGISTER_COUNT or reg in (INT_STATUS, WHO_AM_I, FIFO_COUNTH, FIFO_COUNTL) \
                or ACCEL_XOUT_H <= reg <= GYRO_ZOUT_L:
            return  # read-only or unimplemented: ignored
        if reg == PWR_MGMT_1:
            self._write_pwr_mgmt_1(value, now_us)
        elif reg in (SMPLRT_DIV, CONFIG):
            self._materialize(now_us)
            dlpf_changed = reg == CONFIG and (value ^ self.regs[CONFIG]) & CONFIG_DLPF_MASK
            self.regs[reg] = value
            self._rephase(now_us, restart_filters=bool(dlpf_changed))
        elif reg in (GYRO_CONFIG, ACCEL_CONFIG, FIFO_EN, PWR_MGMT_2, INT_ENABLE, INT_PIN_CFG):
            self._materialize(now_us)
            self.regs[reg] = value
            if reg == INT_PIN_CFG:
                self._pulse_end_us = None
        elif reg == USER_CTRL:
            self._write_user_ctrl(value, now_us)
        elif reg == SIGNAL_PATH_RESET:
            # [RM] 4.26: resets the analog and digital signal paths, not the sensor registers.
            self._materialize(now_us)
            self._restart_streams()
        elif reg == FIFO_R_W:
            self._materialize(now_us)
            self._fifo_push(bytes([value]))
        else:
            self.regs[reg] = value

    def _write_pwr_mgmt_1(self, value: int, now_us: int) -> None:
        if value & PWR1_DEVICE_RESET:
            # [RM] 4.28: DEVICE_RESET resets all registers to their defaults and clears itself;
            # the device is asleep again afterwards (PWR_MGMT_1 = 0x40).
            self._epoch += 1
            self._power_on_reset(now_us)
            self._busy_until_us = now_us + self.config.reset_busy_us
            return
        self._materialize(now_us)
        was_awake = self._awake
        self.regs[PWR_MGMT_1] = value & 0x7F
        self._awake = not (value & PWR1_SLEEP) and (value & PWR1_CLKSEL_MASK) != CLKSEL_STOP
        if self._awake and not was_awake:
            # The sample clock starts at wake-up; the first sample is one period later.
            self._epoch += 1
            self._t_on = now_us
            self._rephase(now_us, restart_filters=True)

    def _write_user_ctrl(self, value: int, now_us: int) -> None:
        self._materialize(now_us)
        if value & USER_FIFO_RESET and not value & USER_FIFO_EN:
            # [RM] 4.27: FIFO_RESET resets the FIFO when set to 1 while FIFO_EN equals 0; the
            # bit clears itself.
            self._fifo.clear()
            self._fifo_count = 0
        if value & USER_SIG_COND_RESET:
            # [RM] 4.27: resets the signal paths and clears the sensor registers.
            self._out[:] = bytes(14)
            self._restart_streams()
        was_enabled = bool(self.regs[USER_CTRL] & USER_FIFO_EN)
        self.regs[USER_CTRL] = value & ~(USER_FIFO_RESET | USER_I2C_MST_RESET | USER_SIG_COND_RESET) & 0xFF
        if value & USER_FIFO_EN and not was_enabled and self.on_fifo_enable is not None:
            self.on_fifo_enable(now_us)

    # ---- sample clock --------------------------------------------------------------------------
    def _dlpf_cfg(self) -> int:
        return self.regs[CONFIG] & CONFIG_DLPF_MASK

    def _rephase(self, now_us: int, restart_filters: bool) -> None:
        """Start counting samples with the current SMPLRT_DIV / DLPF from ``now_us``.

        The divider counts ticks of the gyro output clock that started at wake-up; after a
        change, counting restarts at the first tick at or after the write.
        """
        tick_us = 1_000_000 // gyro_output_rate_hz(self._dlpf_cfg())
        elapsed = max(0, now_us - self._t_on)
        self._t_s0 = self._t_on + -(-elapsed // tick_us) * tick_us
        self._period_us = sample_period_us(self._dlpf_cfg(), self.regs[SMPLRT_DIV])
        self._j_events = 0
        self._j_done = 0
        if restart_filters or self._accel is None:
            self._restart_streams()

    def _restart_streams(self) -> None:
        """New accelerometer and gyro streams (fresh filter state and noise epoch).

        Called with every counted sample synthesised; the streams start on their clock grids
        (1 kHz accelerometer, gyro output rate, both from wake-up) at or before the next sample.
        """
        cfg = self.config
        row = DLPF_TABLE[self._dlpf_cfg()]
        self._epoch += 1
        t_first = self._sample_time(self._j_done + 1)
        accel_origin = self._t_on + (t_first - self._t_on) // ACCEL_OUTPUT_PERIOD_US * ACCEL_OUTPUT_PERIOD_US
        accel_rate = 1e6 / ACCEL_OUTPUT_PERIOD_US
        # White noise of density rho sampled at fs has sigma = rho * sqrt(fs / 2).
        accel_sigma_g = cfg.accel_noise_density_ug_rthz * 1e-6 * math.sqrt(accel_rate / 2.0)
        self._accel = SampleStream(
            self.source.acceleration,
            np.asarray(cfg.gravity_m_s2, dtype=np.float64) + np.asarray(cfg.accel_bias_m_s2, dtype=np.float64),
            1.0 / STANDARD_GRAVITY_M_S2, accel_sigma_g, self._key, self._epoch, STREAM_ACCEL,
            accel_origin, ACCEL_OUTPUT_PERIOD_US,
            design_dlpf(row.accel_bandwidth_hz, row.accel_delay_s, accel_rate),
            cfg.noise_block_samples, cfg.max_source_block)
        gyro_rate = float(row.gyro_output_rate_hz)
        tick_us = 1_000_000 // row.gyro_output_rate_hz
        gyro_origin = self._t_on + (t_first - self._t_on) // tick_us * tick_us
        gyro_sigma_dps = cfg.gyro_noise_density_dps_rthz * math.sqrt(gyro_rate / 2.0)
        self._gyro = SampleStream(
            self.source.angular_rate, np.asarray(cfg.gyro_bias_rad_s, dtype=np.float64),
            180.0 / math.pi, gyro_sigma_dps, self._key, self._epoch, STREAM_GYRO,
            gyro_origin, tick_us,
            design_dlpf(row.gyro_bandwidth_hz, row.gyro_delay_s, gyro_rate),
            cfg.noise_block_samples, cfg.max_source_block)

    def _sample_time(self, j: int) -> int:
        return self._t_s0 + j * self._period_us

    def _j_at(self, now_us: int) -> int:
        if not self._awake or now_us < self._t_s0:
            return self._j_events
        return max(self._j_events, (now_us - self._t_s0) // self._period_us)

    def _frame_layout(self) -> list[int]:
        """Offsets in the 14-byte sensor image of the bytes each FIFO frame holds.

        [RM] 4.31: data are written to the FIFO in order of register number.
        """
        sel = self.regs[FIFO_EN]
        offsets: list[int] = []
        if sel & FIFOEN_ACCEL:
            offsets += list(range(0, 6))
        if sel & FIFOEN_TEMP:
            offsets += [6, 7]
        for bit, base in ((FIFOEN_XG, 8), (FIFOEN_YG, 10), (FIFOEN_ZG, 12)):
            if sel & bit:
                offsets += [base, base + 1]
        return offsets

    def _fifo_active(self) -> bool:
        return bool(self.regs[USER_CTRL] & USER_FIFO_EN) and bool(self._frame_layout())

    def _advance_events(self, now_us: int) -> None:
        """Count the samples due by ``now_us``: DATA_RDY, FIFO count and overflow, no data."""
        j_now = self._j_at(now_us)
        n = j_now - self._j_events
        if n <= 0:
            return
        enable = self.regs[INT_ENABLE]
        event_us = None
        if enable & INT_DATA_RDY:
            # [RM] 4.14/4.16: DATA_RDY is set each time all sensor registers have been written.
            self._int_status |= INT_DATA_RDY
            event_us = self._sample_time(j_now)
        if self._fifo_active():
            frame = len(self._frame_layout())
            total = self._fifo_count + n * frame
            if total > FIFO_BYTES:
                # [RM] 4.31: on overflow FIFO_OFLOW_INT is set, the oldest data are lost and the
                # new data are written. Once full, every further sample overflows again.
                if enable & INT_FIFO_OFLOW:
                    self._int_status |= INT_FIFO_OFLOW
                    first = self._j_events + (FIFO_BYTES - self._fifo_count) // frame + 1
                    event_us = self._sample_time(first) if event_us is None else event_us
            self._fifo_count = min(FIFO_BYTES, total)
        if event_us is not None:
            self._last_event_us = event_us
        self._j_events = j_now

    def _materialize(self, now_us: int, accel: bool = True) -> None:
        """Synthesise the data of all samples counted so far (registers and FIFO bytes).

        ``accel`` False: the read sees no accelerometer data; its stream waits (the same
        values later, in one longer block), unless it lags by ACCEL_CATCH_UP_US.
        """
        self._advance_events(now_us)
        first, last = self._j_done + 1, self._j_events
        if last < first:
            if accel and self._accel_stale:
                self._refresh_accel()
            return
        if not accel and self._accel is not None:
            behind_us = now_us - (self._accel.origin_us + self._accel.done * self._accel.period_us)
            accel = behind_us >= ACCEL_CATCH_UP_US
        layout = self._frame_layout() if self._fifo_active() else []
        keep_fifo = min(last - first + 1, FIFO_BYTES // len(layout) + 2) if layout else 0
        keep = max(1, keep_fifo)
        js = np.arange(last - keep + 1, last + 1, dtype=np.int64)
        images = self._synthesise(js, accel)
        self._accel_stale = not accel
        self._out[:] = images[-1].tobytes()
        if layout:
            if self.fifo_accel_log is not None:
                pushed = images[-keep_fifo:]
                accel = pushed[:, 0:6].copy().view(">i2").astype(np.int16)
                self.fifo_accel_log.append((self._t_s0 + js[-keep_fifo:] * self._period_us, accel))
            frames = images[-keep_fifo:][:, layout].reshape(-1)
            real = self._fifo + frames.tobytes()
            self._fifo = bytearray(real[len(real) - self._fifo_count:]) if self._fifo_count else bytearray()
        self._j_done = last

    def _accel_raw(self, times: np.ndarray) -> np.ndarray:
        """(n, 3) int16 accelerometer outputs at sample ``times`` (the stream runs up to them)."""
        accel_range = (self.regs[ACCEL_CONFIG] >> FS_SEL_SHIFT) & 3
        a = self._accel.values_at(self._accel.index_at(times))
        return quantise(a * ACCEL_LSB_PER_G[accel_range])

    def _refresh_accel(self) -> None:
        """Put sample j_done's accelerometer data into the registers (they were skipped)."""
        if self._accel is None:
            raise RuntimeError("mpu6050 model: samples counted before the streams started")
        raw = self._accel_raw(np.array([self._sample_time(self._j_done)], dtype=np.int64))
        self._out[0:6] = raw.astype(">i2").tobytes()
        self._accel_stale = False

    def _synthesise(self, js: np.ndarray, accel: bool = True) -> np.ndarray:
        """(len(js), 14) uint8 sensor images of samples ``js`` (the last ones counted);
        ``accel`` False leaves the accelerometer's bytes as they were."""
        if self._accel is None or self._gyro is None:
            raise RuntimeError("mpu6050 model: samples counted before the streams started")
        times = self._t_s0 + js * self._period_us
        raw = np.zeros((len(js), 7), dtype=np.int16)
        if self.faults.stuck:
            # A stuck sensor: every new sample repeats the last output.
            frozen = np.frombuffer(bytes(self._out), dtype=">i2").astype(np.int16)
            raw[:] = frozen[None, :]
        else:
            gyro_range = (self.regs[GYRO_CONFIG] >> FS_SEL_SHIFT) & 3
            # The streams run over every one of their samples up to the last one needed.
            if accel:
                raw[:, 0:3] = self._accel_raw(times)
            else:
                raw[:, 0:3] = np.frombuffer(bytes(self._out[0:6]), dtype=">i2")[None, :]
            if self._temp_enabled():
                t_raw = round((self.config.temperature_c - TEMP_OFFSET_C) * TEMP_LSB_PER_C)
                raw[:, 3] = np.int16(max(-32768, min(32767, t_raw)))
            else:
                raw[:, 3] = np.frombuffer(bytes(self._out[6:8]), dtype=">i2")[0]
            if self._gyro_enabled():
                g = self._gyro.values_at(self._gyro.index_at(times))
                raw[:, 4:7] = quantise(g * GYRO_LSB_PER_DPS[gyro_range])
        return raw.astype(">i2").view(np.uint8).reshape(len(js), 14)

    def _temp_enabled(self) -> bool:
        return not self.regs[PWR_MGMT_1] & PWR1_TEMP_DIS

    def _gyro_enabled(self) -> bool:
        # Gyro axes in standby (PWR_MGMT_2) read 0 in the model; all three off skips the stream.
        return (self.regs[PWR_MGMT_2] & (PWR2_STBY_XG | PWR2_STBY_YG | PWR2_STBY_ZG)) != 0x07

    # ---- FIFO --------------------------------------------------------------------------------
    def _fifo_pop_many(self, length: int) -> bytes:
        take = min(length, len(self._fifo))
        out = bytes(self._fifo[:take])
        del self._fifo[:take]
        self._fifo_count -= take
        if take:
            self._fifo_last_read = out[-1]
        # [RM] 4.31: reading an empty FIFO returns the last byte read until new data arrive.
        return out + bytes([self._fifo_last_read]) * (length - take)

    def _fifo_push(self, data: bytes) -> None:
        self._fifo += data
        if len(self._fifo) > FIFO_BYTES:
            del self._fifo[: len(self._fifo) - FIFO_BYTES]
            self._int_status |= INT_FIFO_OFLOW if self.regs[INT_ENABLE] & INT_FIFO_OFLOW else 0
        self._fifo_count = len(self._fifo)

    # ---- INT pin -----------------------------------------------------------------------------
    def _pin_asserted(self, now_us: int | None = None) -> bool:
        cfg = self.regs[INT_PIN_CFG]
        pending = bool(self._int_status & self.regs[INT_ENABLE])
        if cfg & INTCFG_LATCH_INT_EN:
            return pending  # [RM] 4.15: held until the interrupt is cleared
        return self._pulse_end_us is not None and (now_us is None or now_us < self._pulse_end_us)

    def _drive_pin(self, now_us: int | None = None) -> None:
        asserted = self._pin_asserted(now_us)
        level = asserted != bool(self.regs[INT_PIN_CFG] & INTCFG_INT_LEVEL)  # INT_LEVEL 1: active low
        if level != self._pin_level:
            self._pin_level = level
            if self.irq_line is not None:
                self.irq_line.drive(level)

    def update(self, now_us: int) -> None:
        """Bring the interrupt state to ``now_us`` and drive the INT pin (no data synthesis).

        The co-simulation calls this at :meth:`next_event_us`; every bus transaction does it too.
        """
        self._advance_events(now_us)
        if not self.regs[INT_PIN_CFG] & INTCFG_LATCH_INT_EN:
            if self._last_event_us is not None and self._last_event_us != self._pulsed_event_us:
                # [RM] 4.15: a 50 µs pulse per event; a late update still shows the edge.
                self._pulsed_event_us = self._last_event_us
                self._pulse_end_us = self._last_event_us + INT_PULSE_US
                self._drive_pin(self._last_event_us)
            if self._pulse_end_us is not None and now_us >= self._pulse_end_us:
                self._pulse_end_us = None
        self._drive_pin(now_us)

    def next_event_us(self, now_us: int) -> int | None:
        """When the INT pin can next change by itself (None: only a bus read changes it)."""
        self._advance_events(now_us)
        if self._pulse_end_us is not None and self._pulse_end_us > now_us:
            return self._pulse_end_us
        latched = bool(self.regs[INT_PIN_CFG] & INTCFG_LATCH_INT_EN)
        if latched and self._pin_asserted():
            return None
        if not self._awake:
            return None
        enable = self.regs[INT_ENABLE]
        times = []
        if enable & INT_DATA_RDY:
            times.append(self._sample_time(self._j_events + 1))
        if enable & INT_FIFO_OFLOW and self._fifo_active():
            frame = len(self._frame_layout())
            times.append(self._sample_time(self._j_events + (FIFO_BYTES - self._fifo_count) // frame + 1))
        return min(times) if times else None

    # ---- inspection (tests, recordings): no side effects ---------------------------------------
    @property
    def awake(self) -> bool:
        return self._awake

    @property
    def sample_period_us(self) -> int:
        return self._period_us

    def next_sample_us(self, now_us: int) -> int | None:
        """Time of the first sample after ``now_us`` (None while asleep)."""
        if not self._awake:
            return None
        if now_us < self._t_s0:
            return self._t_s0 + self._period_us
        return self._t_s0 + ((now_us - self._t_s0) // self._period_us + 1) * self._period_us

    def fifo_count(self, now_us: int) -> int:
        """FIFO_COUNT as the chip would report it at ``now_us``."""
        self._advance_events(now_us)
        return self._fifo_count

    def peek(self, reg: int) -> int:
        """A register's stored value, without read side effects."""
        return self.regs[reg]

