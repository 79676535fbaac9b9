"""MPU6050 model against the register map and product specification, without the driver.

Reference values are the datasheets' ([RM] register map rev 4.2, [PS] product spec rev 3.4),
recomputed here independently of the model's tables.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
from scipy import signal as sps

from helpers.devices import LineRecorder, RegisterPort
from host.hal import BusTimeout, I2cNack
from host.sim.devices import mpu6050 as m
from host.sim.devices.faults import I2cFaults
from host.sim.devices.signal_sources import (
    CallCountingSource,
    Sine,
    SyntheticSource,
    normal_sine_source,
    still_source,
)

G = 9.80665
QUIET = m.Mpu6050Config(accel_noise_density_ug_rthz=0.0, gyro_noise_density_dps_rthz=0.0)


def make(source=None, config=QUIET, seed=1, **kw):
    model = m.Mpu6050(source or still_source(), np.random.default_rng(seed), config, **kw)
    return model, RegisterPort(model)


def wake(port, t=0, dlpf=0, div=0, fifo_en=m.FIFOEN_ACCEL, int_enable=0, accel_range=0, gyro_range=0):
    port.write(m.PWR_MGMT_1, 0x01, t=t)
    port.write(m.SMPLRT_DIV, div, dlpf, gyro_range << 3, accel_range << 3, t=t)  # burst 0x19..0x1C
    port.write(m.INT_ENABLE, int_enable, t=t)
    port.write(m.FIFO_EN, fifo_en, t=t)
    port.write(m.USER_CTRL, m.USER_FIFO_RESET, t=t)
    port.write(m.USER_CTRL, m.USER_FIFO_EN, t=t)


def fifo_frames(port, t, frame=6):
    count = port.read16(m.FIFO_COUNTH, t)
    data = port.read(m.FIFO_R_W, count, t)
    return np.frombuffer(data, dtype=">i2").reshape(-1, frame // 2)


# ---- reset state -------------------------------------------------------------------------------

def test_reset_values_are_zero_except_pwr_mgmt_1_and_who_am_i():
    _, port = make()
    values = {reg: port.read1(reg, 0) for reg in range(0x0D, 0x76)}
    assert values.pop(0x6B) == 0x40  # [RM] 3: register 107 resets to 0x40
    assert values.pop(0x75) == 0x68  # register 117: WHO_AM_I
    assert set(values.values()) == {0}


def test_a_burst_read_auto_increments_the_register_pointer():
    _, port = make()
    assert port.read(0x6A, 4, 0) == bytes([0x00, 0x40, 0x00, 0x00])  # USER_CTRL, PWR_MGMT_1, 2, 0x6D


def test_the_chip_starts_asleep_and_samples_only_after_pwr_mgmt_1_wakes_it():
    model, port = make()
    port.write(m.FIFO_EN, m.FIFOEN_ACCEL, t=0)
    port.write(m.USER_CTRL, m.USER_FIFO_EN, t=0)
    assert port.read16(m.FIFO_COUNTH, 50_000) == 0
    assert port.read(m.ACCEL_XOUT_H, 6, 50_000) == bytes(6)
    assert not model.awake
    port.write(m.PWR_MGMT_1, 0x00, t=50_000)  # SLEEP cleared
    assert model.awake
    # DLPF_CFG 0, SMPLRT_DIV 0: 8 kHz, one 6-byte frame per 125 us.
    assert port.read16(m.FIFO_COUNTH, 50_000 + 10 * 125) == 60
    port.write(m.PWR_MGMT_1, m.PWR1_SLEEP, t=60_000)
    assert port.read16(m.FIFO_COUNTH, 90_000) == port.read16(m.FIFO_COUNTH, 60_000)


def test_device_reset_restores_defaults_goes_back_to_sleep_and_is_busy_for_a_while():
    cfg = m.Mpu6050Config(reset_busy_us=100_000)
    model, port = make(config=cfg)
    wake(port, dlpf=3, div=9)
    port.write(m.PWR_MGMT_1, m.PWR1_DEVICE_RESET, t=1000)
    with pytest.raises(I2cNack):
        port.read1(m.WHO_AM_I, 1000 + 99_999)
    assert port.read1(m.PWR_MGMT_1, 101_000) == 0x40  # DEVICE_RESET cleared itself, SLEEP set
    assert port.read1(m.CONFIG, 101_000) == 0 and port.read1(m.SMPLRT_DIV, 101_000) == 0
    assert port.read16(m.FIFO_COUNTH, 101_000) == 0
    assert not model.awake


# ---- sample timing ([RM] 4.2) -----------------------------------------------------------------------

@pytest.mark.parametrize("dlpf", [0, 1])
def test_sample_rate_is_the_gyro_output_rate_over_one_plus_smplrt_div(dlpf):
    model, port = make()
    wake(port, dlpf=dlpf)
    gyro_rate = 8000 if dlpf == 0 else 1000  # [RM] 4.2, independent of the model's table
    t = 0
    for div in range(256):
        port.write(m.USER_CTRL, 0, t=t)
        port.write(m.SMPLRT_DIV, div, t=t)
        port.write(m.USER_CTRL, m.USER_FIFO_RESET, t=t)
        port.write(m.USER_CTRL, m.USER_FIFO_EN, t=t)
        period = Fraction(1, gyro_rate) * (1 + div)  # seconds
        assert model.sample_period_us == period * 1_000_000
        # 7.5 periods later 7 samples are in the FIFO (the first one a full period after the write).
        dt = int(period * 1_000_000 * Fraction(15, 2))
        assert port.read16(m.FIFO_COUNTH, t + dt) == 7 * 6, f"DLPF_CFG {dlpf}, SMPLRT_DIV {div}"
        t = (t + dt) // 1000 * 1000 + 1000  # next write on the 1 ms grid (a gyro tick)


def test_fifo_count_after_a_known_time_at_333_hz():
    _, port = make()
    wake(port, dlpf=1, div=2)  # 1 kHz / 3
    assert port.read16(m.FIFO_COUNTH, 999) == 0
    assert port.read16(m.FIFO_COUNTH, 150_000) == 50 * 6
    assert port.read16(m.FIFO_COUNTH, 152_999) == 50 * 6
    assert port.read16(m.FIFO_COUNTH, 153_000) == 51 * 6


def ramp_source(slope_m_s3: float) -> SyntheticSource:
    """z acceleration slope * t: the sample values reveal the accelerometer sample times."""
    # A very slow sine is a ramp near t = 0 (sin x ~ x to 1e-9 for x < 2e-3).
    omega = 1e-3
    return SyntheticSource(accel_sines=(Sine(omega / (2 * np.pi), (0.0, 0.0, slope_m_s3 / omega)),))


def test_above_1_khz_the_accelerometer_sample_repeats():
    # DLPF_CFG 7 (reserved: unfiltered in the model), 8 kHz sample rate, 1 kHz accelerometer.
    _, port = make(source=ramp_source(G * 1.0))  # +1 g per second
    wake(port, dlpf=7, div=0, accel_range=3)
    z = fifo_frames(port, 20_000)[:, 2]
    assert len(z) == 160
    # Sample j (at j * 125 us) carries accelerometer output k = floor(j / 8) (at k ms).
    k = np.arange(1, 161) // 8
    assert np.array_equal(z, np.rint(2048 * (1 + k * 1e-3)))
    assert np.array_equal(np.bincount(k), [7] + [8] * 19 + [1])


def test_at_400_hz_without_dlpf_the_samples_carry_unevenly_spaced_accelerometer_outputs():
    _, port = make(source=ramp_source(G * 1.0))
    wake(port, dlpf=7, div=19, accel_range=3)  # 8 kHz / 20 = 400 Hz exactly
    z = fifo_frames(port, 100_000)[:, 2].astype(float)
    k = np.floor(np.arange(1, 41) * 2.5)  # accelerometer output index of sample j (2.5 ms apart)
    lsb_per_ms = 2048 * 1e-3  # +-16 g: 2048 LSB/g; 1 g/s
    expected = np.round(2048 + k * lsb_per_ms)
    np.testing.assert_allclose(z, expected, atol=1)
    assert set(np.diff(k)) == {2.0, 3.0}


# ---- ranges, scaling, saturation ---------------------------------------------------------------------

@pytest.mark.parametrize("afs_sel,lsb_per_g", [(0, 16384), (1, 8192), (2, 4096), (3, 2048)])
def test_accel_full_scale_ranges_scale_and_saturate(afs_sel, lsb_per_g):
    source = SyntheticSource(accel_offset_m_s2=(1.5 * G, -3.0 * G, 2.0 * G))  # z: 3 g with gravity
    _, port = make(source=source)
    wake(port, dlpf=1, accel_range=afs_sel)
    x, y, z = (port.read16(m.ACCEL_XOUT_H + 2 * i, 5000, signed=True) for i in range(3))
    clip = lambda v: max(-32768, min(32767, round(v)))  # noqa: E731
    assert (x, y, z) == (clip(1.5 * lsb_per_g), clip(-3.0 * lsb_per_g), clip(3.0 * lsb_per_g))


@pytest.mark.parametrize("fs_sel,lsb_per_dps", [(0, 131.0), (1, 65.5), (2, 32.8), (3, 16.4)])
def test_gyro_full_scale_ranges_scale_and_saturate(fs_sel, lsb_per_dps):
    source = SyntheticSource(rate_offset_rad_s=tuple(np.radians([100.0, -300.0, 1500.0])))
    _, port = make(source=source)
    wake(port, dlpf=1, gyro_range=fs_sel)
    got = [port.read16(m.GYRO_XOUT_H + 2 * i, 5000, signed=True) for i in range(3)]
    clip = lambda v: max(-32768, min(32767, round(v)))  # noqa: E731
    assert got == [clip(100 * lsb_per_dps), clip(-300 * lsb_per_dps), clip(1500 * lsb_per_dps)]


def test_output_registers_are_big_endian_and_one_burst_is_one_sampling_instant():
    _, port = make(source=ramp_source(G * 10))
    wake(port, dlpf=7, div=7)  # unfiltered, 1 kHz
    burst = port.read(m.ACCEL_XOUT_H, 14, 7000)
    z_burst = int.from_bytes(burst[4:6], "big", signed=True)
    hi, lo = port.read1(0x3F, 7000), port.read1(0x40, 7000)
    assert z_burst == int.from_bytes(bytes([hi, lo]), "big", signed=True)
    assert z_burst == round(16384 * (1 + 10 * 0.007))  # accelerometer output at 7 ms


def test_temperature_register_follows_the_register_map_formula():
    for temp_c in (-10.0, 25.0, 36.53, 60.0):
        _, port = make(config=m.Mpu6050Config(temperature_c=temp_c))
        wake(port)
        raw = port.read16(m.TEMP_OUT_H, 2000, signed=True)
        assert raw / 340 + 36.53 == pytest.approx(temp_c, abs=0.5 / 340)  # [RM] 4.18


def test_bias_and_gravity_add_to_the_signal():
    cfg = m.Mpu6050Config(accel_noise_density_ug_rthz=0, gyro_noise_density_dps_rthz=0,
                          accel_bias_m_s2=(0.1 * G, 0.0, 0.0), gyro_bias_rad_s=(0.0, np.radians(2.0), 0.0))
    _, port = make(config=cfg)
    wake(port, dlpf=1)
    assert port.read16(m.ACCEL_XOUT_H, 3000, signed=True) == round(0.1 * 16384)
    assert port.read16(m.ACCEL_XOUT_H + 4, 3000, signed=True) == 16384
    assert port.read16(m.GYRO_XOUT_H + 2, 3000, signed=True) == round(2.0 * 131)


# ---- noise --------------------------------------------------------------------------------------

@pytest.mark.parametrize("config, density_ug", [
    (m.Mpu6050Config(), 400.0),  # [PS] 6.2: 400 ug/rtHz at AFS_SEL 0, ODR 1 kHz, the default
    (m.Mpu6050Config(accel_noise_density_ug_rthz=60.0), 60.0),  # the paper's sensor, an option
])
def test_accelerometer_noise_density_in_the_passband_is_the_datasheets(config, density_ug):
    _, port = make(config=config, seed=11)
    wake(port, dlpf=1, div=0, accel_range=0)
    z = np.concatenate([fifo_frames(port, t)[:, 2] for t in range(150_000, 20_000_001, 150_000)])
    g = (z - z.mean()) / 16384.0
    f, psd = sps.welch(g, fs=1000.0, nperseg=1024)
    band = (f > 5) & (f < 60)
    measured = np.sqrt(psd[band].mean()) * 1e6  # ug/sqrt(Hz)
    # LSB quantisation adds (61 ug)^2/12 over 500 Hz: ~0.8 ug/rtHz, negligible against both.
    assert measured == pytest.approx(density_ug, rel=0.08)


def test_same_seed_same_bits_whatever_the_read_chunking():
    src = normal_sine_source(17.0, 0.5)
    _, a = make(source=src, config=m.Mpu6050Config(), seed=5)
    _, b = make(source=src, config=m.Mpu6050Config(), seed=5)
    wake(a, dlpf=1, div=2)
    wake(b, dlpf=1, div=2)
    one = fifo_frames(a, 500_000)
    many = np.concatenate([fifo_frames(b, t) for t in range(7_000, 500_001, 7_000)] + [fifo_frames(b, 500_000)])
    assert np.array_equal(one, many)
    _, c = make(source=src, config=m.Mpu6050Config(), seed=6)
    wake(c, dlpf=1, div=2)
    assert not np.array_equal(one, fifo_frames(c, 500_000))


# ---- DLPF ([RM] 4.3) -------------------------------------------------------------------------------

RM_DLPF = {  # cfg: (accel bandwidth Hz, delay ms, gyro bandwidth Hz, delay ms)
    0: (260, 0.0, 256, 0.98), 1: (184, 2.0, 188, 1.9), 2: (94, 3.0, 98, 2.8), 3: (44, 4.9, 42, 4.8),
    4: (21, 8.5, 20, 8.3), 5: (10, 13.8, 10, 13.4), 6: (5, 19.0, 5, 18.6),
}


@pytest.mark.parametrize("cfg", range(7))
def test_dlpf_bandwidth_matches_the_table_and_delay_where_a_butterworth_allows(cfg):
    accel_bw, accel_ms, gyro_bw, gyro_ms = RM_DLPF[cfg]
    for sensor, bw, delay_ms in (("accel", accel_bw, accel_ms), ("gyro", gyro_bw, gyro_ms)):
        got = m.dlpf_response(cfg, sensor)
        assert got.bandwidth_hz == pytest.approx(bw, rel=0.01)
        butterworth_ms = np.sqrt(2) / (2 * np.pi * bw) * 1e3  # analog 2nd-order Butterworth delay
        if delay_ms >= butterworth_ms * 1.05:
            assert got.delay_s * 1e3 == pytest.approx(delay_ms, abs=0.01)
        else:  # documented: the table's delay is below what a non-resonant 2-pole filter has
            assert got.delay_s * 1e3 >= delay_ms


def sine_gain_through_the_model(sensor: str, dlpf: int, frequency_hz: float) -> float:
    """Gain of the model's delivered samples for a sine at ``frequency_hz`` (FIFO frames).

    The sine drives the source; the samples come out of the FIFO at the Sample Rate (1 kHz
    for the accelerometer, the gyro's output rate for the gyro: 8 kHz at DLPF_CFG 0, [RM] 4.2)
    and a least-squares fit of sine and cosine at the known sample times gives the amplitude.
    """
    if sensor == "accel":
        amp, lsb = 0.5, 16384.0  # g, AFS_SEL 0
        source = SyntheticSource(accel_sines=(Sine(frequency_hz, (0.0, 0.0, amp * G)),))
        div = 7 if dlpf == 0 else 0  # 1 kHz: every accelerometer output once
        rate_hz = 1000.0
        fifo_en, column, offset = m.FIFOEN_ACCEL, 2, 1.0
    else:
        amp, lsb = 100.0, 131.0  # deg/s, FS_SEL 0
        source = SyntheticSource(rate_sines=(Sine(frequency_hz, (0.0, 0.0, np.radians(amp))),))
        div = 0
        rate_hz = 8000.0 if dlpf == 0 else 1000.0
        fifo_en, column, offset = m.FIFOEN_XG | m.FIFOEN_YG | m.FIFOEN_ZG, 2, 0.0
    _, port = make(source=source)
    wake(port, dlpf=dlpf, div=div, fifo_en=fifo_en)
    # The FIFO holds 170 frames; read it every 100 frames. Settle for 10 time constants.
    duration_s = max(0.4, 24.0 / frequency_hz)
    step_us = int(100 * 1e6 / rate_hz)
    z = np.concatenate([fifo_frames(port, t)[:, column]
                        for t in range(step_us, int(duration_s * 1e6) + 1, step_us)]) / lsb - offset
    t = (np.arange(len(z)) + 1) / rate_hz  # sample j at j periods after the wake-up at t = 0
    keep = t > duration_s / 2
    basis = np.column_stack([np.sin(2 * np.pi * frequency_hz * t[keep]),
                             np.cos(2 * np.pi * frequency_hz * t[keep]), np.ones(keep.sum())])
    coef, *_ = np.linalg.lstsq(basis, z[keep], rcond=None)
    return float(np.hypot(coef[0], coef[1]) / amp)


@pytest.mark.parametrize("sensor", ["accel", "gyro"])
@pytest.mark.parametrize("cfg", range(7))
def test_the_samples_delivered_are_filtered_at_the_register_maps_bandwidth(sensor, cfg):
    # [RM] 4.3, typed from the datasheet: the bandwidth is where the response is 3 dB down.
    bandwidth_hz = RM_DLPF[cfg][0 if sensor == "accel" else 2]
    at_bandwidth_db = 20 * np.log10(sine_gain_through_the_model(sensor, cfg, bandwidth_hz))
    assert at_bandwidth_db == pytest.approx(-3.0, abs=0.3), f"{sensor} DLPF_CFG {cfg}"
    # A low-pass: well inside the band the signal passes whole.
    in_band_db = 20 * np.log10(sine_gain_through_the_model(sensor, cfg, bandwidth_hz / 5))
    assert in_band_db == pytest.approx(0.0, abs=0.1), f"{sensor} DLPF_CFG {cfg}"


def test_a_sine_at_the_dlpf_bandwidth_comes_out_3_db_down():
    amp = 0.2 * G
    _, port = make(source=normal_sine_source(94.0, amp))  # DLPF_CFG 2: 94 Hz
    wake(port, dlpf=2, div=0)
    z = np.concatenate([fifo_frames(port, t)[:, 2] for t in range(100_000, 2_100_001, 100_000)])
    z = (z[500:] - 16384) / 16384.0  # after the start transient, in g
    t = np.arange(len(z)) / 1000.0
    basis = np.column_stack([np.sin(2 * np.pi * 94 * t), np.cos(2 * np.pi * 94 * t)])
    coef, *_ = np.linalg.lstsq(basis, z, rcond=None)
    assert np.hypot(*coef) / 0.2 == pytest.approx(10 ** (-3 / 20), rel=0.01)


def test_dlpf_delay_shows_in_the_signal():
    # DLPF_CFG 1: 2.0 ms accelerometer delay; a slow sine lags by it.
    f = 5.0
    _, port = make(source=normal_sine_source(f, 0.5 * G))
    wake(port, dlpf=1, div=0)
    z = np.concatenate([fifo_frames(port, t)[:, 2] for t in range(100_000, 1_100_001, 100_000)])
    z = (z[200:] - 16384) / 16384.0
    t = (np.arange(len(z)) + 200 + 1) * 1e-3  # sample j at j ms after wake-up
    coef, *_ = np.linalg.lstsq(np.column_stack([np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t)]), z, rcond=None)
    lag_s = -np.arctan2(coef[1], coef[0]) / (2 * np.pi * f)
    # The accelerometer output at t is the filtered value of its sample at floor(t), here = t.
    assert lag_s * 1e3 == pytest.approx(2.0, abs=0.05)


# ---- FIFO ([RM] 4.6, 4.27, 4.30, 4.31) ----------------------------------------------------------

@pytest.mark.parametrize("fifo_en,frame", [(m.FIFOEN_ACCEL, 6), (m.FIFOEN_ACCEL | m.FIFOEN_TEMP, 8),
                                           (m.FIFOEN_XG | m.FIFOEN_YG | m.FIFOEN_ZG, 6), (0xF8, 14),
                                           (m.FIFOEN_TEMP | m.FIFOEN_ZG, 4)])
def test_fifo_frames_hold_the_enabled_registers_in_register_order(fifo_en, frame):
    source = SyntheticSource(accel_offset_m_s2=(0.25 * G, -0.5 * G, 0.0), rate_offset_rad_s=tuple(np.radians([10, 20, -30])))
    _, port = make(source=source)
    wake(port, dlpf=1, fifo_en=fifo_en)
    data = port.read(m.FIFO_R_W, port.read16(m.FIFO_COUNTH, 10_000), 10_000)
    assert len(data) == 10 * frame
    image = port.read(m.ACCEL_XOUT_H, 14, 10_000)
    offsets = [o for bit, offs in ((m.FIFOEN_ACCEL, range(0, 6)), (m.FIFOEN_TEMP, range(6, 8)),
                                   (m.FIFOEN_XG, range(8, 10)), (m.FIFOEN_YG, range(10, 12)),
                                   (m.FIFOEN_ZG, range(12, 14))) if fifo_en & bit for o in offs]
    assert data[-frame:] == bytes(image[o] for o in offsets)


def test_fifo_count_latches_on_the_high_byte_read_only():
    _, port = make()
    wake(port, dlpf=1)
    assert port.read16(m.FIFO_COUNTH, 10_000) == 60
    # [RM] 4.30: reading only FIFO_COUNT_L does not update the count.
    assert port.read1(m.FIFO_COUNTL, 20_000) == 60
    assert port.read1(m.FIFO_COUNTH, 20_000) == 0 and port.read1(m.FIFO_COUNTL, 20_000) == 120


def test_fifo_reads_pop_and_an_empty_fifo_repeats_the_last_byte():
    _, port = make(source=ramp_source(G))
    wake(port, dlpf=1)
    first = port.read(m.FIFO_R_W, 7, 2000)  # 2 frames = 12 bytes in; take 7
    assert port.read16(m.FIFO_COUNTH, 2000) == 5
    rest = port.read(m.FIFO_R_W, 8, 2000)
    assert rest[5:] == bytes([rest[4]]) * 3  # [RM] 4.31
    assert port.read16(m.FIFO_COUNTH, 2000) == 0
    assert len(first + rest[:5]) == 12


def test_fifo_reset_acts_only_while_fifo_en_is_zero():
    _, port = make()
    wake(port, dlpf=1)
    assert port.read16(m.FIFO_COUNTH, 10_000) == 60
    port.write(m.USER_CTRL, m.USER_FIFO_EN | m.USER_FIFO_RESET, t=10_000)
    assert port.read16(m.FIFO_COUNTH, 10_000) == 60
    port.write(m.USER_CTRL, m.USER_FIFO_RESET, t=10_000)
    assert port.read16(m.FIFO_COUNTH, 10_000) == 0
    assert port.read1(m.USER_CTRL, 10_000) == 0  # the reset bit clears itself
    assert port.read16(m.FIFO_COUNTH, 20_000) == 0  # FIFO disabled: nothing enters


def test_overflow_keeps_the_newest_1024_bytes_and_sets_fifo_oflow_int():
    _, port = make(source=ramp_source(G * 2), config=QUIET)
    wake(port, dlpf=7, div=7, accel_range=3, int_enable=m.INT_FIFO_OFLOW)  # unfiltered, 1 kHz
    assert port.read1(m.INT_STATUS, 170_000) == 0  # 170 frames = 1020 bytes: full, no overflow
    assert port.read1(m.INT_STATUS, 171_000) == m.INT_FIFO_OFLOW
    assert port.read16(m.FIFO_COUNTH, 300_000) == 1024
    data = port.read(m.FIFO_R_W, 1024, 300_000)
    # 300 samples made 1800 bytes; the newest 1024 = 170 frames + 4 bytes remain: the oldest
    # surviving sample (130) has lost its first two bytes (its X), the FIFO is misaligned.
    raw_z = lambda j: round(2048 * (1 + 2 * j * 1e-3))  # noqa: E731  sample j at j ms, +-16 g
    assert int.from_bytes(data[2:4], "big", signed=True) == raw_z(130)
    frames = np.frombuffer(data[4:], dtype=">i2").reshape(-1, 3)
    assert frames[:, 2].tolist() == [raw_z(j) for j in range(131, 301)]


def test_a_fifo_exactly_full_has_not_overflowed():
    """[PS] 7.17: the FIFO holds 1024 bytes; [RM] 4.31: it overflows when a sample finds it
    full. With GYRO_ZOUT alone (2-byte frames) 512 samples fill it exactly: no FIFO_OFLOW_INT,
    nothing lost. The 513th sample is the first that cannot be stored."""
    _, port = make(config=QUIET)
    wake(port, dlpf=7, div=7, fifo_en=m.FIFOEN_ZG, int_enable=m.INT_FIFO_OFLOW)  # 1 kHz
    assert port.read16(m.FIFO_COUNTH, 512_000) == 1024
    assert port.read1(m.INT_STATUS, 512_000) == 0
    assert port.read1(m.INT_STATUS, 512_999) == 0
    assert port.read1(m.INT_STATUS, 513_000) == m.INT_FIFO_OFLOW
    assert port.read16(m.FIFO_COUNTH, 513_000) == 1024


# ---- interrupts ([RM] 4.14-4.16) --------------------------------------------------------------

def test_int_status_is_cleared_by_reading_it():
    _, port = make()
    wake(port, dlpf=1, int_enable=m.INT_DATA_RDY)
    assert port.read1(m.INT_STATUS, 500) == 0
    assert port.read1(m.INT_STATUS, 1000) == m.INT_DATA_RDY
    assert port.read1(m.INT_STATUS, 1000) == 0
    assert port.read1(m.INT_STATUS, 1999) == 0
    assert port.read1(m.INT_STATUS, 2000) == m.INT_DATA_RDY


def test_status_bits_of_disabled_interrupts_stay_clear():
    _, port = make()
    wake(port, dlpf=1, int_enable=0)
    assert port.read1(m.INT_STATUS, 300_000) == 0


def test_latched_int_pin_is_held_until_int_status_is_read():
    line = LineRecorder()
    model, port = make(irq_line=line)
    wake(port, dlpf=1, int_enable=m.INT_DATA_RDY)
    port.write(m.INT_PIN_CFG, m.INTCFG_LATCH_INT_EN, t=0)
    model.update(999)
    assert line.level is False
    assert model.next_event_us(999) == 1000
    model.update(1000)
    assert line.level is True
    assert model.next_event_us(1500) is None  # held: only a read changes it
    port.read1(m.WHO_AM_I, 1500)  # another register: not cleared (INT_RD_CLEAR = 0)
    assert line.level is True
    port.read1(m.INT_STATUS, 1600)
    assert line.level is False


def test_int_rd_clear_clears_on_any_read_and_int_level_inverts_the_pin():
    line = LineRecorder()
    model, port = make(irq_line=line)
    wake(port, dlpf=1, int_enable=m.INT_DATA_RDY)
    port.write(m.INT_PIN_CFG, m.INTCFG_LATCH_INT_EN | m.INTCFG_INT_RD_CLEAR | m.INTCFG_INT_LEVEL, t=0)
    assert line.level is True  # active low: idle high
    model.update(1000)
    assert line.level is False
    port.read1(m.WHO_AM_I, 1100)
    assert line.level is True
    assert port.read1(m.INT_STATUS, 1100) == 0


def test_unlatched_int_pin_emits_a_50_us_pulse_per_sample():
    line = LineRecorder()
    model, port = make(irq_line=line)
    wake(port, dlpf=1, int_enable=m.INT_DATA_RDY)  # INT_PIN_CFG 0: 50 us pulses
    model.update(1000)
    assert line.level is True
    assert model.next_event_us(1000) == 1050
    model.update(1050)
    assert line.level is False
    assert model.next_event_us(1050) == 2000
    model.update(2600)  # a late update still shows the edge
    assert line.levels[-2:] == [True, False]


def test_fifo_overflow_interrupt_drives_the_pin():
    line = LineRecorder()
    model, port = make(irq_line=line)
    wake(port, dlpf=1, int_enable=m.INT_FIFO_OFLOW)
    port.write(m.INT_PIN_CFG, m.INTCFG_LATCH_INT_EN, t=0)
    assert model.next_event_us(0) == 171_000
    model.update(170_999)
    assert line.level is False
    model.update(171_000)
    assert line.level is True


# ---- laziness -----------------------------------------------------------------------------------

def test_the_source_is_called_once_per_data_read_for_exactly_the_samples_due():
    src = CallCountingSource(normal_sine_source(17.0, 1.0))
    _, port = make(source=src)
    wake(port, dlpf=1, div=2)
    for t in range(10_000, 400_001, 10_000):
        port.read16(m.FIFO_COUNTH, t)
        port.read1(m.INT_STATUS, t)
    assert src.accel_calls == []  # counting needs no data
    fifo_frames(port, 400_000)
    # Samples every 3 ms from 3 ms: the 1 kHz accelerometer outputs from 3 ms to 399 ms.
    assert [(round(t0, 6), n, rate) for t0, n, rate in src.accel_calls] == [(0.003, 397, 1000.0)]
    fifo_frames(port, 430_000)
    assert [(round(t0, 6), n) for t0, n, _ in src.accel_calls[1:]] == [(0.4, 30)]
    assert len(src.rate_calls) == 2


def test_a_fifo_drained_in_bursts_synthesises_the_head_once_and_gives_the_same_bytes():
    # The driver's drain: the count at half full, then 72-byte bursts back to back (2 ms
    # apart). The backlog was synthesised with the count's first burst: the later bursts find
    # their bytes there and leave the new samples for the next block.
    # The reference reads the sample registers before each burst: that synthesises every
    # sample counted, as every FIFO read did before.
    lazy, eager = CallCountingSource(normal_sine_source(17.0, 1.0)), CallCountingSource(normal_sine_source(17.0, 1.0))
    _, a = make(source=lazy, config=m.Mpu6050Config(), seed=4)
    _, b = make(source=eager, config=m.Mpu6050Config(), seed=4)
    wake(a, dlpf=1, div=1)  # 500 Hz
    wake(b, dlpf=1, div=1)
    got, want, t = [], [], 170_000
    for _ in range(3):
        count = a.read16(m.FIFO_COUNTH, t)
        assert b.read16(m.FIFO_COUNTH, t) == count
        while count >= 72:
            got.append(a.read(m.FIFO_R_W, 72, t))
            b.read(m.ACCEL_XOUT_H, 6, t)
            want.append(b.read(m.FIFO_R_W, 72, t))
            count -= 72
            t += 2_000
        t += 150_000
    assert len(got) >= 20 and b"".join(got) == b"".join(want)
    assert len(lazy.accel_calls) <= 3 < len(got) <= len(eager.accel_calls)  # one block per count
    # An overflow among the samples not synthesised yet: the head is no longer what was
    # synthesised, so the next burst synthesises again and returns the survivors.
    _, c = make(source=normal_sine_source(17.0, 1.0), config=QUIET)
    _, d = make(source=normal_sine_source(17.0, 1.0), config=QUIET)
    wake(c, dlpf=7, div=7)  # 1 kHz, 6-byte frames: 170 fit
    wake(d, dlpf=7, div=7)
    c.read16(m.FIFO_COUNTH, 100_000)
    head = c.read(m.FIFO_R_W, 72, 100_000)  # samples 1..12 synthesised with the other 88
    assert head == d.read(m.FIFO_R_W, 72, 100_000)
    assert c.read(m.FIFO_R_W, 72, 300_000) == d.read(m.FIFO_R_W, 72, 300_000)  # overflowed by then


def test_an_accelerometer_nobody_reads_runs_late_in_blocks_and_reads_the_same():
    # The gyro stream of a navigating robot: only GYRO_ZOUT in the FIFO, read every 100 ms.
    # The accelerometer stream then runs at the catch-up period, not at every read; when its
    # registers are read they hold what an eager model (reading them every time) holds.
    lazy, eager = CallCountingSource(normal_sine_source(17.0, 1.0)), CallCountingSource(normal_sine_source(17.0, 1.0))
    _, a = make(source=lazy, config=m.Mpu6050Config(), seed=9)
    _, b = make(source=eager, config=m.Mpu6050Config(), seed=9)
    wake(a, dlpf=1, div=0, fifo_en=m.FIFOEN_ZG)
    wake(b, dlpf=1, div=0, fifo_en=m.FIFOEN_ZG)
    for t in range(100_000, 12_000_001, 100_000):
        assert a.read(m.FIFO_R_W, a.read16(m.FIFO_COUNTH, t), t) == b.read(m.FIFO_R_W, b.read16(m.FIFO_COUNTH, t), t)
        b.read(m.ACCEL_XOUT_H, 6, t)
    assert len(lazy.rate_calls) == len(eager.rate_calls) == 120
    assert len(lazy.accel_calls) == 12_000_000 // m.ACCEL_CATCH_UP_US and len(eager.accel_calls) == 120
    t = 12_000_000
    assert a.read(m.ACCEL_XOUT_H, 14, t) == b.read(m.ACCEL_XOUT_H, 14, t)  # no new sample: refreshed
    t = 12_050_000
    assert a.read(m.ACCEL_XOUT_H, 14, t) == b.read(m.ACCEL_XOUT_H, 14, t)
    wake(a, t=t, dlpf=1, div=0)  # a record: accelerometer frames in the FIFO
    wake(b, t=t, dlpf=1, div=0)
    assert np.array_equal(fifo_frames(a, t + 100_000), fifo_frames(b, t + 100_000))


# ---- faults -------------------------------------------------------------------------------------

def test_injected_faults_show_on_the_bus():
    faults = I2cFaults()
    model, port = make(faults=faults)
    faults.wrong_id = 0x72
    assert port.read1(m.WHO_AM_I, 0) == 0x72
    faults.wrong_id = None
    faults.nack_next = 1
    with pytest.raises(I2cNack):
        port.read1(m.WHO_AM_I, 0)
    assert port.read1(m.WHO_AM_I, 0) == 0x68
    faults.dead = True
    assert model.i2c_address() is None
    faults.dead = False
    faults.bus_hold = True
    with pytest.raises(BusTimeout):
        port.read1(m.WHO_AM_I, 0)


def test_a_stuck_sensor_repeats_its_last_sample():
    faults = I2cFaults()
    _, port = make(source=normal_sine_source(17.0, 3.0), config=m.Mpu6050Config(), faults=faults)
    wake(port, dlpf=1)
    live = fifo_frames(port, 50_000)
    assert len(np.unique(live[:, 2])) > 10
    faults.stuck = True
    frozen = fifo_frames(port, 100_000)
    assert (frozen == live[-1]).all()


def test_configuration_is_validated():
    with pytest.raises(ValueError, match="address"):
        m.Mpu6050Config(address=0x50)
    with pytest.raises(ValueError, match="noise"):
        m.Mpu6050Config(accel_noise_density_ug_rthz=-1)
    with pytest.raises(ValueError, match="nack_every"):
        I2cFaults(nack_every=1)
