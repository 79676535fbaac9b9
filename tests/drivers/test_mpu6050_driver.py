"""The C MPU6050 driver against the Python model, through the real HAL path:
C driver -> hal_* -> cffi callbacks -> RobotHardware -> I2cBus -> Mpu6050 model.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from helpers.devices import make_mpu_rig
from host.binding import ffi, lib
from host.sim.devices import mpu6050 as m
from host.sim.devices.faults import I2cFaults
from host.sim.devices.signal_sources import normal_sine_source

G = 9.80665
QUIET = m.Mpu6050Config(accel_noise_density_ug_rthz=0.0, gyro_noise_density_dps_rthz=0.0)


def rate(requested_hz, dlpf_cfg):
    out = ffi.new("struct mpu6050_rate *")
    rc = lib.mpu6050_rate_compute(requested_hz, dlpf_cfg, out)
    return rc, out


def nearest_divisor(requested_hz, gyro_rate):
    """Brute force over all 256 divisors, exact rational errors; a tie takes the higher rate."""
    errors = [(abs(Fraction(gyro_rate, q) - requested_hz), q) for q in range(1, 257)]
    best = min(err for err, _ in errors)
    return min(q for err, q in errors if err == best)


# ---- pure functions ------------------------------------------------------------------------------

@pytest.mark.parametrize("dlpf,gyro_rate", [(0, 8000), (1, 1000), (6, 1000), (7, 8000)])
def test_rate_compute_picks_the_nearest_achievable_rate(dlpf, gyro_rate):
    for requested in list(range(1, 1200, 7)) + [31, 32, 33, 333, 334, 400, 500, 666, 667, 8000, 9000, 100000]:
        rc, out = rate(requested, dlpf)
        assert rc == lib.FW_OK
        q = nearest_divisor(requested, gyro_rate)
        assert out.smplrt_div == q - 1, f"{requested} Hz, DLPF_CFG {dlpf}"
        assert out.gyro_output_hz == gyro_rate
        assert out.period_us == q * 1_000_000 // gyro_rate
        assert out.rate_mhz == round(Fraction(gyro_rate * 1000, q))
        assert bool(out.exact) == (Fraction(gyro_rate, q) == requested)


def test_400_hz_is_exact_only_with_the_dlpf_off():
    rc, on = rate(400, 1)
    assert rc == lib.FW_OK
    assert (on.smplrt_div, on.period_us, on.rate_mhz, on.exact) == (2, 3000, 333333, False)
    _, off = rate(400, 0)
    assert (off.smplrt_div, off.period_us, off.rate_mhz, off.exact) == (19, 2500, 400000, True)


def test_rate_table_for_dlpf_0_and_1():
    # The datasheet formula, for a few SMPLRT_DIV: Sample Rate = gyro rate / (1 + SMPLRT_DIV).
    for div in (0, 1, 2, 3, 4, 7, 9, 19, 39, 99, 255):
        for dlpf, gyro_rate in ((0, 8000), (1, 1000)):
            target = Fraction(gyro_rate, 1 + div)
            if target.denominator == 1:
                _, out = rate(int(target), dlpf)
                assert out.smplrt_div == div and out.exact


def test_rate_compute_rejects_bad_arguments():
    assert rate(0, 1)[0] == lib.FW_ERR_INVALID_ARG
    assert rate(400, 8)[0] == lib.FW_ERR_INVALID_ARG
    assert lib.mpu6050_rate_compute(400, 1, ffi.NULL) == lib.FW_ERR_INVALID_ARG


def test_conversions_match_the_datasheet_scales():
    raws = np.array([-32768, -32767, -16384, -1000, -1, 0, 1, 3, 1000, 16384, 32767])
    for afs, lsb_per_g in enumerate((16384, 8192, 4096, 2048)):
        got = [lib.mpu6050_accel_raw_to_ug(int(r), afs) for r in raws]
        assert got == [int(np.sign(r) * np.floor(abs(Fraction(int(r) * 10**6, lsb_per_g)) + Fraction(1, 2))) for r in raws]
    for fs, lsb_per_dps in enumerate((Fraction(131), Fraction(131, 2), Fraction(164, 5), Fraction(82, 5))):
        got = [lib.mpu6050_gyro_raw_to_mdps(int(r), fs) for r in raws]
        want = [int(np.sign(r) * np.floor(abs(int(r) * 1000 / lsb_per_dps) + Fraction(1, 2))) for r in raws]
        assert got == want
    for r in raws:
        assert lib.mpu6050_temp_raw_to_mdegc(int(r)) == pytest.approx((int(r) / 340 + 36.53) * 1000, abs=0.5)


# ---- boot -----------------------------------------------------------------------------------------

def test_boot_resets_the_chip_waits_100_ms_and_finds_it_asleep_before_waking_it():
    rig = make_mpu_rig(config=QUIET)
    assert rig.init() == lib.FW_OK
    assert rig.poll() == lib.FW_ERR_BUSY
    assert rig.next[0] == 100_000  # [RM] 4.28: 100 ms after DEVICE_RESET
    writes = list(rig.model.register_writes)
    assert [(reg, value) for _, reg, value in writes] == [(m.PWR_MGMT_1, m.PWR1_DEVICE_RESET)]
    rig.clock.now_us = 60_000
    transactions = rig.hardware.i2c.transactions
    assert rig.poll() == lib.FW_ERR_BUSY  # too early: no bus traffic
    assert rig.hardware.i2c.transactions == transactions
    rig.clock.now_us = rig.next[0]
    assert rig.poll() == lib.FW_OK
    assert rig.dev.state == lib.MPU6050_STATE_READY
    assert rig.model.awake
    port_regs = rig.model.regs
    assert port_regs[m.PWR_MGMT_1] == 0x01  # awake, PLL with the X gyro
    assert port_regs[m.SMPLRT_DIV] == 2 and port_regs[m.CONFIG] == 1  # 400 Hz requested -> 333 Hz
    assert rig.model.sample_period_us == rig.dev.rate.period_us == 3000
    assert "ready, 333333 mHz" in rig.log_text()[-1]


def test_the_driver_checks_that_the_chip_came_out_of_reset_asleep():
    rig = make_mpu_rig(config=QUIET)
    rig.init()
    rig.poll()
    rig.model.regs[m.PWR_MGMT_1] = 0x00  # a chip that did not reset
    rig.clock.now_us = rig.next[0]
    assert rig.poll() == lib.FW_ERR_DEVICE
    assert rig.dev.state == lib.MPU6050_STATE_FAULT


def test_a_wrong_who_am_i_stops_the_driver_before_it_writes_anything():
    rig = make_mpu_rig(faults=I2cFaults(wrong_id=0x98))
    rig.init()
    assert rig.poll() == lib.FW_ERR_DEVICE_ID
    assert list(rig.model.register_writes) == []
    assert rig.dev.state == lib.MPU6050_STATE_FAULT and rig.dev.fault == lib.FW_ERR_DEVICE_ID
    assert "mpu6050[0]@0x68: WHO_AM_I 0x98, expected 0x68" in rig.log_text()
    assert rig.poll() == lib.FW_ERR_DEVICE_ID  # stays in its fault state
    buf = ffi.new("int16_t[]", 8)
    assert lib.mpu6050_record_start(rig.dev, buf, 8, 0) == lib.FW_ERR_DEVICE_ID


def test_a_robot_clock_fast_of_the_chip_is_given_a_grace_after_the_reset_wait():
    """100 ms on a robot clock 1 % fast are 99 ms of the chip's: it still NACKs, is asked
    again 1 ms later, and answers."""
    rig = make_mpu_rig(config=m.Mpu6050Config(reset_busy_us=101_000))
    rig.init()
    rig.poll()
    rig.clock.now_us = rig.next[0]
    assert rig.poll() == lib.FW_ERR_BUSY and rig.dev.state == lib.MPU6050_STATE_RESETTING
    assert rig.next[0] == 101_000
    assert "still in reset, asking again" in rig.log_text()[-1]
    rig.clock.now_us = rig.next[0]
    assert rig.poll() == lib.FW_OK and rig.dev.state == lib.MPU6050_STATE_READY


def test_a_chip_slower_than_the_100_ms_reset_ends_in_a_nack_fault():
    rig = make_mpu_rig(config=m.Mpu6050Config(reset_busy_us=150_000))
    rig.init()
    assert rig.boot() == lib.FW_ERR_NACK
    assert "mpu6050[0]@0x68: read PWR_MGMT_1 failed (-4)" in rig.log_text()


def test_config_is_validated_without_bus_traffic():
    for field, value in (("dlpf_cfg", 7), ("addr7", 0x50), ("accel_range", 4), ("normal_axis", 3),
                         ("sample_rate_hz", 0), ("max_overflow_restarts", 0)):
        rig = make_mpu_rig(**{field: value})
        assert rig.init() == lib.FW_ERR_CONFIG, field
    assert rig.hardware.i2c.transactions == 0
    assert lib.mpu6050_init(ffi.NULL, rig.binding.hal, rig.cfg) == lib.FW_ERR_INVALID_ARG


def test_sample_read_gives_gravity_and_temperature():
    rig = make_mpu_rig(config=m.Mpu6050Config(temperature_c=28.0))
    rig.init()
    assert rig.boot() == lib.FW_OK
    rig.clock.now_us += 10_000
    sample = ffi.new("struct mpu6050_sample *")
    assert lib.mpu6050_sample_read(rig.dev, sample) == lib.FW_OK
    assert lib.mpu6050_accel_raw_to_ug(sample.accel[2], 0) == pytest.approx(1e6, abs=20_000)  # 1 g
    assert lib.mpu6050_temp_raw_to_mdegc(sample.temp) == pytest.approx(28_000, abs=5)


@pytest.mark.parametrize("dlpf,gyro_rate", [(0, 8000), (1, 1000)])
def test_every_divider_the_driver_selects_is_the_rate_the_chip_runs_at(dlpf, gyro_rate):
    rig = make_mpu_rig(config=QUIET, dlpf_cfg=dlpf)
    reached = set()
    for requested in sorted({max(1, round(gyro_rate / q)) for q in range(1, 257)} | {1, 2, 3}):
        rig.cfg.sample_rate_hz = requested
        assert rig.init() == lib.FW_OK and rig.boot() == lib.FW_OK  # DEVICE_RESET each time
        div = rig.dev.rate.smplrt_div
        assert div == nearest_divisor(requested, gyro_rate) - 1
        reached.add(div)
        assert rig.model.regs[m.SMPLRT_DIV] == div and rig.model.regs[m.CONFIG] == dlpf
        # [RM] 4.2, from the datasheet formula, not the driver's numbers:
        assert rig.model.sample_period_us == Fraction(1_000_000 * (1 + div), gyro_rate) == rig.dev.rate.period_us
    # Integer-Hz requests reach the fast end fully; at the slow end neighbouring dividers
    # differ by less than 1 Hz, so only some are selectable (the model tests cover all 256).
    assert set(range(0, 40 if gyro_rate == 8000 else 20)) | {255} <= reached


@pytest.mark.parametrize("dlpf,requested,period_us", [(0, 8000, 125), (0, 400, 2500), (1, 1000, 1000),
                                                      (1, 400, 3000), (1, 4, 250_000)])
def test_fifo_samples_arrive_at_the_reported_rate_through_the_hal(dlpf, requested, period_us):
    rig = booted(config=QUIET, dlpf_cfg=dlpf, sample_rate_hz=requested)
    assert rig.dev.rate.period_us == period_us
    t0 = rig.clock.now_us
    rc, _ = rig.record(40)
    assert rc == lib.FW_OK
    first = rig.model.next_sample_us(t0)
    # The record is complete exactly when its 40th sample has arrived, if polled then.
    assert rig.clock.now_us >= first + 39 * period_us


# ---- records -------------------------------------------------------------------------------------

def booted(**kw):
    rig = make_mpu_rig(**kw)
    assert rig.init() == lib.FW_OK
    assert rig.boot() == lib.FW_OK
    return rig


def test_a_record_holds_the_normal_axis_at_the_real_rate():
    amp = 0.5 * G
    rig = booted(source=normal_sine_source(17.0, amp), config=QUIET)
    t_start = rig.clock.now_us
    rc, z = rig.record(999)
    assert rc == lib.FW_OK
    assert rig.dev.state == lib.MPU6050_STATE_READY
    assert rig.model.regs[m.USER_CTRL] == 0  # FIFO off again
    # 999 samples at 3 ms: the record completes 2.997 s after it started (+ one poll step).
    assert 2_997_000 <= rig.clock.now_us - t_start <= 2_997_000 + 85 * 3000
    g = z / 16384.0
    t = t_start * 1e-6 + (np.arange(999) + 1) * 3e-3
    basis = np.column_stack([np.ones_like(t), np.sin(2 * np.pi * 17 * t), np.cos(2 * np.pi * 17 * t)])
    coef, *_ = np.linalg.lstsq(basis, g, rcond=None)
    assert coef[0] == pytest.approx(1.0, abs=1e-3)  # gravity
    assert np.hypot(coef[1], coef[2]) == pytest.approx(0.5, rel=0.005)  # |H(17 Hz)| of 184 Hz ~ 1
    # No gap or jump anywhere (after the DLPF's start-up transient: the filter started when the
    # boot configured it, just before the record).
    assert np.abs(g - basis @ coef)[10:].max() < 3e-4
    # Each poll read at most one 12-frame burst (1.7 ms of the bus): ceil(999 / 12) polls,
    # and the count reads at half FIFO (every 85 samples) break a burst or two more.
    assert -(-999 // 12) <= rig.polls <= -(-999 // 12) + 999 // 85 + 2


FIFO_BYTES_DATASHEET = 1024  # [PS] 7.17: "1024-byte FIFO buffer"
ACCEL_FRAME_BYTES = 6  # [RM] 4.6 / 4.31: ACCEL_XOUT_H .. ACCEL_ZOUT_L, 2 bytes per axis


@pytest.mark.parametrize("requested_hz", [333, 1000])
def test_the_driver_asks_to_wake_when_the_fifo_is_half_full(requested_hz):
    # The margin against a late main loop: at the wake-up it asks for, the FIFO holds at most
    # half its 1024 bytes (so a wake as late again still loses nothing), and not a frame less
    # than it could hold below half (no polls for nothing), until the record's last frames.
    rig = booted(source=normal_sine_source(17.0, 0.5 * G), config=QUIET, sample_rate_hz=requested_hz)
    half = FIFO_BYTES_DATASHEET // 2
    n = 1000
    buf = ffi.new("int16_t[]", n)
    assert lib.mpu6050_record_start(rig.dev, buf, n, rig.clock.now_us) == lib.FW_OK
    rig.clock.now_us += 7 * rig.dev.rate.period_us // 2  # the first poll: off the sample grid
    rc = lib.mpu6050_record_poll(rig.dev, rig.clock.now_us, rig.next)
    wakes = 0
    while rc == lib.FW_ERR_BUSY:
        rig.clock.now_us = rig.next[0]
        at_wake = rig.model.fifo_count(rig.clock.now_us)  # what the driver finds when it wakes
        assert at_wake <= half, f"wake-up {wakes}: {at_wake} bytes in the FIFO"
        if rig.dev.rec.backlog == 0:  # a wake-up for a count read, not the next burst
            remaining_bytes = (n - rig.dev.rec.filled) * ACCEL_FRAME_BYTES
            assert at_wake >= min(half - ACCEL_FRAME_BYTES + 1, remaining_bytes), f"wake-up {wakes}"
            wakes += 1
        rc = lib.mpu6050_record_poll(rig.dev, rig.clock.now_us, rig.next)
    assert rc == lib.FW_OK and wakes >= n * ACCEL_FRAME_BYTES // half


def test_each_axis_can_be_the_normal_axis():
    source = normal_sine_source(17.0, 0.0)
    for axis, expected in ((0, 0), (1, 0), (2, 16384)):
        rig = booted(source=source, config=QUIET, normal_axis=axis)
        rc, data = rig.record(20)
        assert rc == lib.FW_OK
        assert set(data.tolist()) == {expected}


def test_one_late_poll_restarts_the_record_which_still_completes_without_a_gap():
    rig = booted(source=normal_sine_source(17.0, 0.5 * G), config=QUIET)
    buf = ffi.new("int16_t[]", 600)
    assert lib.mpu6050_record_start(rig.dev, buf, 600, rig.clock.now_us) == lib.FW_OK
    rig.clock.now_us += 200_000
    assert lib.mpu6050_record_poll(rig.dev, rig.clock.now_us, rig.next) == lib.FW_ERR_BUSY
    rig.clock.now_us += 600_000  # 200 samples > the FIFO's 170: overflow
    assert lib.mpu6050_record_poll(rig.dev, rig.clock.now_us, rig.next) == lib.FW_ERR_BUSY
    assert rig.dev.rec.overflows == 1 and rig.dev.rec.filled == 0
    first_sample_us = rig.model.next_sample_us(rig.clock.now_us)
    assert any("FIFO overflow (count 1024), record restarted (1)" in text for text in rig.log_text())
    rc = lib.FW_ERR_BUSY
    while rc == lib.FW_ERR_BUSY:
        rig.clock.now_us = rig.next[0]
        rc = lib.mpu6050_record_poll(rig.dev, rig.clock.now_us, rig.next)
    assert rc == lib.FW_OK
    z = np.frombuffer(ffi.buffer(buf, 1200), dtype=np.int16) / 16384.0
    # The record is the 600 samples after the restart: contiguous, phase-consistent.
    t = (first_sample_us + np.arange(600) * 3000) * 1e-6
    model = 1.0 + 0.5 * np.sin(2 * np.pi * 17 * (t - 0.002))  # the 2 ms delay of DLPF_CFG 1
    assert np.abs(z - model).max() < 0.01


def test_always_late_reads_end_in_the_overflow_fault():
    rig = booted(config=QUIET, max_overflow_restarts=3)
    rc, _ = rig.record(2000, late_us=700_000)
    assert rc == lib.FW_ERR_OVERFLOW
    assert rig.dev.state == lib.MPU6050_STATE_FAULT and rig.dev.rec.overflows == 4
    assert rig.model.regs[m.USER_CTRL] & m.USER_FIFO_EN == 0  # the driver switched the FIFO off


def test_fifo_overflow_raises_the_imu_interrupt_line():
    rig = booted(config=QUIET)
    buf = ffi.new("int16_t[]", 400)
    start = rig.clock.now_us
    assert lib.mpu6050_record_start(rig.dev, buf, 400, start) == lib.FW_OK
    level = ffi.new("bool *")
    # The first sample's DATA_RDY raises INT once (the record's timestamp); served, it is
    # disarmed and only an overflow raises the line again.
    first = rig.model.next_sample_us(start)
    rig.model.update(first)
    assert lib.hal_irq_line_read(rig.binding.hal, lib.HAL_IRQ_IMU, level) == lib.FW_OK and level[0]
    rig.clock.now_us = first
    assert lib.mpu6050_irq(rig.dev, first) == lib.FW_OK
    assert lib.mpu6050_record_poll(rig.dev, first, rig.next) == lib.FW_ERR_BUSY
    rig.model.update(start + 100_000)
    assert lib.hal_irq_line_read(rig.binding.hal, lib.HAL_IRQ_IMU, level) == lib.FW_OK and not level[0]
    rig.model.update(start + 600_000)
    assert lib.hal_irq_line_read(rig.binding.hal, lib.HAL_IRQ_IMU, level) == lib.FW_OK and level[0]


def test_injected_nacks_are_retried_and_change_nothing():
    clean = booted(source=normal_sine_source(17.0, 0.5 * G), seed=21)
    rc, want = clean.record(500)
    assert rc == lib.FW_OK
    faults = I2cFaults(nack_every=4)
    rig = make_mpu_rig(source=normal_sine_source(17.0, 0.5 * G), faults=faults, seed=21)
    rig.init()
    assert rig.boot() == lib.FW_OK
    rc, got = rig.record(500)
    assert rc == lib.FW_OK
    assert faults.transactions > clean.hardware.i2c.transactions  # refused ones were repeated
    assert np.array_equal(got, want)  # same seed, same bits, despite the NACKs


def test_a_sensor_that_dies_during_a_record_ends_in_a_nack_fault():
    faults = I2cFaults()
    rig = booted(faults=faults)
    buf = ffi.new("int16_t[]", 1000)
    assert lib.mpu6050_record_start(rig.dev, buf, 1000, rig.clock.now_us) == lib.FW_OK
    rig.clock.now_us += 30_000  # 10 samples: one burst reads them, the next poll reads the count
    assert lib.mpu6050_record_poll(rig.dev, rig.clock.now_us, rig.next) == lib.FW_ERR_BUSY
    assert rig.dev.rec.backlog == 0
    faults.dead = True
    before = rig.hardware.i2c.transactions
    rig.clock.now_us = rig.next[0]
    assert lib.mpu6050_record_poll(rig.dev, rig.clock.now_us, rig.next) == lib.FW_ERR_NACK
    assert rig.hardware.i2c.transactions - before == lib.MPU6050_I2C_ATTEMPTS  # retried, then gave up
    assert rig.dev.fault == lib.FW_ERR_NACK
    assert "mpu6050[0]@0x68: read INT_STATUS failed (-4)" in rig.log_text()
    assert lib.mpu6050_record_poll(rig.dev, rig.clock.now_us, rig.next) == lib.FW_ERR_NACK


def _record_until_reset(rig, n: int, reset_after_us: int):
    buf = ffi.new("int16_t[]", n)
    start = rig.clock.now_us
    assert lib.mpu6050_record_start(rig.dev, buf, n, start) == lib.FW_OK
    rc = lib.FW_ERR_BUSY
    # until reset_after_us has passed and the FIFO is read out (a backlog counted before the
    # reset would be read from the empty FIFO as zeros: the stuck check's case)
    while rc == lib.FW_ERR_BUSY and (rig.clock.now_us < start + reset_after_us or rig.dev.rec.backlog):
        rig.clock.now_us = rig.next[0] if rig.clock.now_us > start else start + 10_000
        rc = lib.mpu6050_record_poll(rig.dev, rig.clock.now_us, rig.next)
    assert rc == lib.FW_ERR_BUSY and rig.dev.rec.filled > 0
    return buf, start


def test_a_chip_that_resets_mid_record_is_a_device_fault_at_the_next_count():
    # A brown-out: the chip comes back with its reset values ([RM 3]: PWR_MGMT_1 0x40, SLEEP,
    # FIFO off), so FIFO_COUNT reads 0 for ever. mpu6050.h: a zero count two periods after the
    # last count makes the driver read PWR_MGMT_1; SLEEP set is FW_ERR_DEVICE, logged.
    rig = booted(source=normal_sine_source(17.0, 0.5 * G), config=QUIET)
    period = rig.dev.rate.period_us
    _buf, _ = _record_until_reset(rig, 1000, 600_000)
    rig.model._power_on_reset(rig.clock.now_us)
    assert rig.model.regs[m.PWR_MGMT_1] == 0x40
    polls = 0
    rc = lib.FW_ERR_BUSY
    while rc == lib.FW_ERR_BUSY:
        rig.clock.now_us = rig.next[0]
        rc = lib.mpu6050_record_poll(rig.dev, rig.clock.now_us, rig.next)
        polls += 1
    assert rc == lib.FW_ERR_DEVICE and polls == 1  # at the first count after the reset
    assert rig.dev.state == lib.MPU6050_STATE_FAULT and rig.dev.fault == lib.FW_ERR_DEVICE
    assert any("PWR_MGMT_1 0x40: the chip reset during the record" in t for t in rig.log_text())
    assert rig.dev.rec.filled < 1000 and period > 0


def test_an_empty_fifo_on_an_awake_chip_is_not_a_reset():
    # A zero count with SLEEP clear is no reset: the record goes on (here it fills, as the
    # FIFO is fed again before the deadline).
    rig = booted(source=normal_sine_source(17.0, 0.5 * G), config=QUIET)
    _buf, _ = _record_until_reset(rig, 1000, 300_000)
    off = rig.clock.now_us
    rig.model._write_register(m.FIFO_EN, 0, off)  # nothing enters the FIFO for a while
    zero_counts = 0
    while rig.clock.now_us < off + 600_000:
        rig.clock.now_us = rig.next[0]
        assert lib.mpu6050_record_poll(rig.dev, rig.clock.now_us, rig.next) == lib.FW_ERR_BUSY
        zero_counts += rig.dev.rec.count_us == rig.clock.now_us and rig.dev.rec.backlog == 0
    assert zero_counts >= 2 and rig.model.fifo_count(rig.clock.now_us) == 0
    rig.model._write_register(m.FIFO_EN, 0x08, rig.clock.now_us)  # accel X, Y, Z again
    rc = lib.FW_ERR_BUSY
    while rc == lib.FW_ERR_BUSY:
        rig.clock.now_us = rig.next[0]
        rc = lib.mpu6050_record_poll(rig.dev, rig.clock.now_us, rig.next)
    assert rc == lib.FW_OK and rig.dev.state == lib.MPU6050_STATE_READY


@pytest.mark.parametrize("margin_ms", [100, 7])
def test_a_record_that_stops_filling_times_out_at_its_documented_deadline(margin_ms):
    # mpu6050.h: not full by start + n * period * 5/4 + record_margin_ms: FW_ERR_TIMEOUT, and
    # record_poll's wake-up never lies beyond that deadline.
    n = 400
    rig = booted(source=normal_sine_source(17.0, 0.5 * G), config=QUIET, record_margin_ms=margin_ms)
    period = rig.dev.rate.period_us
    _buf, start = _record_until_reset(rig, n, 200_000)
    rig.model._write_register(m.FIFO_EN, 0, rig.clock.now_us)  # awake, but the FIFO is not fed
    deadline = start + n * period + n * period // 4 + margin_ms * 1000
    rc = lib.FW_ERR_BUSY
    while rc == lib.FW_ERR_BUSY:
        assert rig.next[0] <= deadline + 1
        rig.clock.now_us = rig.next[0]
        rc = lib.mpu6050_record_poll(rig.dev, rig.clock.now_us, rig.next)
    assert rc == lib.FW_ERR_TIMEOUT and rig.clock.now_us == deadline + 1
    assert rig.dev.state == lib.MPU6050_STATE_FAULT
    assert rig.model.regs[m.USER_CTRL] & m.USER_FIFO_EN == 0  # the FIFO is switched off
    assert any(f"record not full in time ({rig.dev.rec.filled} of {n} samples)" in t
               for t in rig.log_text())


def test_the_record_margin_is_checked():
    for bad in (0, 60001):
        rig = make_mpu_rig(record_margin_ms=bad)
        assert rig.init() == lib.FW_ERR_CONFIG


def test_a_bus_held_low_is_a_timeout_and_not_retried():
    faults = I2cFaults()
    rig = booted(faults=faults)
    faults.bus_hold = True
    before = faults.transactions
    sample = ffi.new("struct mpu6050_sample *")
    assert lib.mpu6050_sample_read(rig.dev, sample) == lib.FW_ERR_TIMEOUT
    assert faults.transactions - before == 1
    assert rig.dev.state == lib.MPU6050_STATE_FAULT


def test_a_stuck_sensor_is_reported_instead_of_recorded():
    faults = I2cFaults()
    rig = booted(faults=faults)  # default noise: real data never repeat 64 times
    rc, data = rig.record(300)
    assert rc == lib.FW_OK and len(set(data.tolist())) > 50
    faults.stuck = True
    rc, _ = rig.record(300)
    assert rc == lib.FW_ERR_DEVICE
    assert any("output stuck at" in text for text in rig.log_text())


@pytest.mark.parametrize("run", [1, 8, 64])
def test_stuck_means_stuck_run_samples_identical_samples_in_a_row(run):
    """mpu6050.h: stuck_run_samples identical samples in a row mean "stuck". A stuck sensor
    repeats one value: a record of run - 1 samples is whole, one of run samples is refused."""
    faults = I2cFaults()
    rig = booted(faults=faults, stuck_run_samples=run)
    faults.stuck = True
    if run > 1:
        rc, data = rig.record(run - 1)
        assert rc == lib.FW_OK and len(set(data.tolist())) == 1
    rc, _ = rig.record(run)
    assert rc == lib.FW_ERR_DEVICE
    assert any(f"for {run} samples" in text for text in rig.log_text())


def test_record_calls_in_the_wrong_state():
    rig = make_mpu_rig()
    rig.init()
    buf = ffi.new("int16_t[]", 4)
    assert lib.mpu6050_record_start(rig.dev, buf, 4, 0) == lib.FW_ERR_BUSY  # not booted yet
    assert lib.mpu6050_record_poll(rig.dev, 0, rig.next) == lib.FW_ERR_STATE
    assert lib.mpu6050_record_stop(rig.dev) == lib.FW_ERR_STATE
    assert rig.boot() == lib.FW_OK
    assert lib.mpu6050_record_start(rig.dev, ffi.NULL, 4, 0) == lib.FW_ERR_INVALID_ARG
    assert lib.mpu6050_record_start(rig.dev, buf, 0, 0) == lib.FW_ERR_INVALID_ARG
    assert lib.mpu6050_record_start(rig.dev, buf, 4, rig.clock.now_us) == lib.FW_OK
    assert lib.mpu6050_record_start(rig.dev, buf, 4, rig.clock.now_us) == lib.FW_ERR_STATE
    assert lib.mpu6050_record_stop(rig.dev) == lib.FW_OK
    assert rig.dev.state == lib.MPU6050_STATE_READY
