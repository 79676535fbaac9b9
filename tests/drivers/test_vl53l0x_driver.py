"""The C VL53L0X driver and tof_array against three Python models, through the real HAL path
(XSHUT pins through hal_gpio_write, GPIO1 lines through the IRQ lines, registers through
hal_i2c_*). References: ST's API (register sequences, sigma estimator, profiles, range status)
and the datasheet (Tables 11 and 13), written out here.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from helpers.devices import make_tof_rig
from host.binding import ffi, lib
from host.sim.devices import vl53l0x as v
from host.sim.devices.faults import I2cFaults
from host.sim.devices.scene import SegmentScene, SensorMount

# Three walls, one in front of each sensor: left sees 0.4 m, centre 0.8 m, right nothing.
MOUNTS = (SensorMount(0.0, 0.0, math.radians(30)), SensorMount(0.0, 0.0, 0.0), SensorMount(0.0, 0.0, math.radians(-30)))
WHITE, GREY = 0.88, 0.17


def wall(distance_m, angle_deg, half_length_m=0.1):
    """A short wall facing a sensor at the origin that looks along angle_deg."""
    u = np.array([math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))])
    w = np.array([-u[1], u[0]])
    centre = distance_m * u
    return [centre - half_length_m * w, centre + half_length_m * w]


def scene():
    return SegmentScene([wall(0.4, 30.0), wall(0.8, 0.0)], mounts=MOUNTS, rays=1)


def centre_scene(distance_m, reflectance):
    """Only the centre sensor sees a wall (reflectance), at distance_m."""
    return SegmentScene([wall(distance_m, 0.0, half_length_m=2.0)], mounts=MOUNTS, rays=1,
                        reflectance=reflectance, max_range_m=5.0)


def booted_rig(scene_=None, **kw):
    rig = make_tof_rig(scene_ or scene(), **kw)
    assert rig.init() == lib.FW_OK
    return rig


def counting_transfers(hardware):
    """Counts HAL I2C calls (a register read is one write-read)."""
    calls = []
    for name in ("i2c_write", "i2c_read", "i2c_write_read"):
        original = getattr(hardware, name)

        def wrapped(*args, _original=original, _name=name):
            calls.append(_name)
            return _original(*args)
        setattr(hardware, name, wrapped)
    return calls


# ---- pure functions ---------------------------------------------------------------------------------

def test_timing_arithmetic_matches_st_formulas():
    for pclks in (8, 10, 12, 14, 16, 18):
        assert lib.vl53l0x_macro_period_ns(pclks) == (2304 * pclks * 1655 + 500) // 1000
    for mclks in (0, 1, 2, 37, 255, 256, 669, 1000, 30000, 65536):
        assert lib.vl53l0x_timeout_encode(mclks) == v.encode_timeout(mclks)
    for reg in (0x0000, 0x0023, 0x02A7, 0x0A11, 0x09FF):
        assert lib.vl53l0x_timeout_decode_mclks(reg) == ((reg & 0xFF) << (reg >> 8)) + 1


def tuned_timing():
    """The timing ST's tuning settings leave: DSS + pre + final, 14/10 PCLKs, MSRC 0x25,
    pre-range 0x0096, final range 0x01FE."""
    t = ffi.new("struct vl53l0x_timing *")
    t.sequence_config, t.pre_vcsel_pclks, t.final_vcsel_pclks = 0xE8, 14, 10
    t.msrc_mclks, t.pre_range_mclks, t.final_range_mclks = 0x25 + 1, 0x96 + 1, 509 - 151
    return t


def test_budget_and_final_range_timeout_agree_with_the_model():
    t = tuned_timing()
    budget = ffi.new("uint32_t *")
    assert lib.vl53l0x_budget_compute_us(t, budget) == lib.FW_OK
    regs = bytearray(256)
    regs[0x01], regs[0x50], regs[0x70], regs[0x46] = 0xE8, 0x06, 0x04, 0x25
    regs[0x51:0x53], regs[0x71:0x73] = (0x0096).to_bytes(2, "big"), (0x01FE).to_bytes(2, "big")
    assert budget[0] == v.timing_budget_us(regs)
    reg = ffi.new("uint16_t *")
    for want_us in (20_000, 33_000, 50_000, 100_000, 200_000):
        assert lib.vl53l0x_final_range_compute(t, want_us, reg) == lib.FW_OK
        regs[0x71:0x73] = reg[0].to_bytes(2, "big")
        # Rounded to whole macro periods (38 us), then encoded with 8 significant bits, truncated:
        # at most 1 % below the request, at most a macro period above.
        assert want_us * 0.99 <= v.timing_budget_us(regs) <= want_us + 39
    assert lib.vl53l0x_final_range_compute(t, 19_999, reg) == lib.FW_ERR_INVALID_ARG
    t.pre_range_mclks = 400  # the other steps alone take more than 20 ms
    assert lib.vl53l0x_final_range_compute(t, 20_000, reg) == lib.FW_ERR_INVALID_ARG


def test_the_profiles_are_st_s_ranging_examples():
    # vl53l0x_SingleRanging_{HighAccuracy,LongRange,HighSpeed}_Example: budget, signal limit
    # (MCPS, as 16.16 shifted to 9.7 by ST's macro), sigma limit (mm), VCSEL periods.
    st = {lib.VL53L0X_PROFILE_DEFAULT: (33000, 0.25, 18, 14, 10),
          lib.VL53L0X_PROFILE_HIGH_ACCURACY: (200000, 0.25, 18, 14, 10),
          lib.VL53L0X_PROFILE_LONG_RANGE: (33000, 0.1, 60, 18, 14),
          lib.VL53L0X_PROFILE_HIGH_SPEED: (20000, 0.25, 32, 14, 10)}
    out = ffi.new("struct vl53l0x_profile_params *")
    for profile, (budget, signal, sigma, pre, final) in st.items():
        assert lib.vl53l0x_profile_get(profile, out) == lib.FW_OK
        assert out.budget_us == budget and out.signal_limit_q9_7 == int(signal * 65536) >> 9
        assert out.sigma_limit_mm_q8 == sigma * 256 and (out.pre_vcsel_pclks, out.final_vcsel_pclks) == (pre, final)
    assert lib.vl53l0x_profile_get(lib.VL53L0X_PROFILE_COUNT, out) == lib.FW_ERR_INVALID_ARG


def st_sigma_mm(signal_mcps, ambient_mcps, pre_mclks, final_mclks, integration_ms):
    """VL53L0X_calc_sigma_estimate's law in float64 (ST's constants, no cross-talk)."""
    events = signal_mcps * 3 * 2048 * 1.655e-3 * (pre_mclks + final_mclks)
    p2 = 6.0 * ambient_mcps / signal_mcps
    return math.sqrt((299.7 / 2) ** 2 * (64.0 + p2 ** 2) / (12 * events) + 25.0 / integration_ms)


@pytest.mark.parametrize("signal, ambient", [(0.25, 0.0), (1.0, 0.0), (0.5, 2.2), (0.1, 0.0), (40.0, 0.5), (0.3, 6.0)])
def test_the_sigma_estimate_is_st_s_within_its_integer_precision(signal, ambient):
    t = tuned_timing()
    pre_us = round(t.pre_range_mclks * 53384 / 1000)
    final_us = round(t.final_range_mclks * 38131 / 1000)
    expected = st_sigma_mm(round(signal * 128) / 128, round(ambient * 128) / 128, t.pre_range_mclks,
                           t.final_range_mclks, round((pre_us + final_us) / 1000))
    got = lib.vl53l0x_sigma_compute_mm_q8(round(signal * 128), round(ambient * 128), t) / 256
    assert got == pytest.approx(expected, rel=0.002, abs=1 / 128)
    assert lib.vl53l0x_sigma_compute_mm_q8(0, 0, t) == lib.VL53L0X_SIGMA_MAX_MM_Q8


def test_result_decoding_maps_device_status_to_st_s_range_status():
    raw = ffi.new("uint8_t[12]", [0x59, 0, 0x08, 0x00, 0, 0, 0x01, 0x40, 0x00, 0x10, 0x01, 0xF4])
    out = ffi.new("struct vl53l0x_result *")
    assert lib.vl53l0x_result_decode(raw, out) == lib.FW_OK
    assert (out.device_status, out.range_mm, out.valid, out.out_of_range) == (11, 500, True, False)
    assert (out.signal_rate_q9_7, out.ambient_rate_q9_7, out.spad_count_q8_8) == (0x0140, 0x0010, 0x0800)
    # VL53L0X_get_pal_range_status: 1-3 hardware, 6 and 9 phase, 8 and 10 min range, 4 signal,
    # 11 valid, the rest none.
    expected = {0: 255, 1: 5, 2: 5, 3: 5, 4: 2, 5: 255, 6: 4, 7: 255, 8: 3, 9: 4, 10: 3, 11: 0, 12: 255,
                13: 255, 14: 255, 15: 255}
    for status, range_status in expected.items():
        raw[0] = (status << 3) | 1
        lib.vl53l0x_result_decode(raw, out)
        assert (out.range_status, out.valid) == (range_status, range_status == 0), status
    raw[0], raw[10], raw[11] = 0x31, 0x1F, 0xFE  # status 6, 8190
    lib.vl53l0x_result_decode(raw, out)
    assert (out.device_status, out.valid, out.out_of_range) == (6, False, True)
    assert lib.vl53l0x_result_decode(ffi.NULL, out) == lib.FW_ERR_INVALID_ARG


def test_the_sigma_check_turns_a_complete_range_into_a_sigma_fail():
    raw = ffi.new("uint8_t[12]", [0x59, 0, 0xDC, 0x00, 0, 0, 0x00, 0x20, 0x01, 0x1A, 0x01, 0xF4])  # S 0.25, A 2.2
    out = ffi.new("struct vl53l0x_result *")
    lib.vl53l0x_result_decode(raw, out)
    assert lib.vl53l0x_result_evaluate(out, tuned_timing(), 18 * 256) == lib.FW_OK
    assert out.sigma_mm_q8 > 18 * 256 and out.range_status == lib.VL53L0X_RANGE_SIGMA_FAIL and not out.valid
    lib.vl53l0x_result_decode(raw, out)
    lib.vl53l0x_result_evaluate(out, tuned_timing(), 0)  # no check
    assert out.valid
    raw[0] = (4 << 3) | 1  # a signal fail stays a signal fail
    lib.vl53l0x_result_decode(raw, out)
    lib.vl53l0x_result_evaluate(out, tuned_timing(), 18 * 256)
    assert out.range_status == lib.VL53L0X_RANGE_SIGNAL_FAIL


def test_the_reference_spad_map_takes_the_first_good_spads_of_the_type():
    good = ffi.new("uint8_t[6]", [0xFF, 0xDF, 0xFF, 0xFF, 0xFF, 0x0F])  # SPAD 13 bad
    out = ffi.new("uint8_t[6]")
    assert lib.vl53l0x_ref_spad_map_compute(good, 5, True, out) == lib.FW_OK
    assert bytes(out) == bytes([0x00, 0xD0, 0x03, 0, 0, 0])  # aperture from 12: 12, 14, 15, 16, 17
    assert lib.vl53l0x_ref_spad_map_compute(good, 3, False, out) == lib.FW_OK
    assert bytes(out) == bytes([0x07, 0, 0, 0, 0, 0])
    assert lib.vl53l0x_ref_spad_map_compute(good, 13, False, out) == lib.FW_ERR_DEVICE  # only 12
    assert lib.vl53l0x_ref_spad_map_compute(good, 32, True, out) == lib.FW_ERR_DEVICE  # 31 good


# ---- ST's initialisation against the model ----------------------------------------------------------

def single_dev(rig, index=0):
    """A vl53l0x handle on sensor `index` alone (the others held in reset), booted."""
    for i in range(3):
        rig.hardware.gpio_write(lib.HAL_PIN_TOF0_XSHUT + i, i == index)
    rig.clock.now_us += 2000
    dev = ffi.new("struct vl53l0x_dev *")
    assert lib.vl53l0x_init(dev, rig.binding.hal, index, 0x29) == lib.FW_OK
    return dev


def run_init(rig, dev, profile=lib.VL53L0X_PROFILE_DEFAULT, per_step=None):
    params = ffi.new("struct vl53l0x_profile_params *")
    lib.vl53l0x_profile_get(profile, params)
    assert lib.vl53l0x_init_begin(dev, params) == lib.FW_OK
    wake = ffi.new("uint64_t *")
    calls = counting_transfers(rig.hardware) if per_step is not None else None
    steps = 0
    while True:
        before = len(calls) if calls is not None else 0
        rc = lib.vl53l0x_init_step(dev, rig.clock.now_us, wake)
        rig.binding.raise_pending()
        steps += 1
        if per_step is not None:
            per_step.append(len(calls) - before)
        if rc != lib.FW_ERR_BUSY:
            return rc, steps
        rig.clock.now_us = max(rig.clock.now_us, wake[0])


def test_the_initialisation_brings_the_chip_to_st_s_initialised_state_in_small_steps():
    rig = booted_rig()
    dev = single_dev(rig)
    model = rig.models[0]
    transfers = []
    start = rig.clock.now_us
    rc, steps = run_init(rig, dev, per_step=transfers)
    assert rc == lib.FW_OK
    assert max(transfers) <= 9 and steps > 25
    assert model.vhv_calibrated and model.phase_calibrated and model.tuned
    assert model.ref_rate_mcps() == pytest.approx(20.0)  # the NVM's count of good SPADs enabled
    assert model.regs[0x89] & 0x01 and model.regs[0x84] & 0x10  # 2V8 pads, GPIO1 active high
    assert model.regs[0x01] == 0xE8 and model.regs[0x0A] == 0x04
    assert int.from_bytes(model.regs[0x44:0x46], "big") == 32  # ST's 0.25 MCPS
    assert dev.budget_us == pytest.approx(33_000, abs=200) and dev.budget_us == model.measurement_period_us()
    assert (dev.spad_count, dev.spad_aperture) == (5, 1) and dev.stop_variable == model.stop_variable
    # Two calibrations, each waited for (first look after VL53L0X_CAL_WAIT_US).
    assert model.calibrations == 2 and rig.clock.now_us - start >= 2 * lib.VL53L0X_CAL_WAIT_US
    assert lib.vl53l0x_init_step(dev, rig.clock.now_us, ffi.new("uint64_t *")) == lib.FW_OK  # done stays done
    assert any("initialised, 5 reference SPADs (aperture 1)" in line for line in rig.log_text())


def test_the_tuning_settings_reach_the_chip_in_st_s_order():
    rig = booted_rig()
    dev = single_dev(rig)
    assert run_init(rig, dev)[0] == lib.FW_OK
    writes = [(reg, value) for _, reg, value in rig.models[0].register_writes]
    table = list(v.TUNING_SETTINGS)
    starts = [i for i in range(len(writes)) if writes[i:i + len(table)] == table]
    assert len(starts) == 1


def test_the_long_range_profile_sets_st_s_vcsel_settings_and_recalibrates_the_phase():
    rig = booted_rig()
    dev = single_dev(rig)
    assert run_init(rig, dev, lib.VL53L0X_PROFILE_LONG_RANGE)[0] == lib.FW_OK
    m = rig.models[0]
    assert (v.vcsel_period_pclks(m.regs[0x50]), v.vcsel_period_pclks(m.regs[0x70])) == (18, 14)
    assert (m.regs[0x57], m.regs[0x56], m.regs[0x48], m.regs[0x47]) == (0x50, 0x08, 0x48, 0x08)
    assert (m.regs[0x32], m.regs[0x30], m.pages[1][0x30]) == (0x03, 0x07, 0x20)
    assert int.from_bytes(m.regs[0x44:0x46], "big") == 12
    assert m.phase_calibrated and dev.budget_us == pytest.approx(33_000, abs=300)
    # The pre-range kept its time: ~8 ms at 14 PCLKs, the same at 18.
    assert v.StepTiming.from_registers(m.regs).pre_us == pytest.approx(151 * 53384 / 1000, rel=0.02)


def test_an_unusable_nvm_is_a_device_error():
    rig = booted_rig(config=v.Vl53l0xConfig(ref_spad_count=40, ref_spad_aperture=True))
    dev = single_dev(rig)
    assert run_init(rig, dev)[0] == lib.FW_ERR_DEVICE
    assert any("NVM reference SPAD info unusable, count/aperture 40/1" in line for line in rig.log_text())


def test_a_calibration_that_never_completes_times_out():
    faults = [I2cFaults(stuck=True), I2cFaults(), I2cFaults()]
    rig = booted_rig(faults=faults)
    dev = single_dev(rig)
    start = rig.clock.now_us
    assert run_init(rig, dev)[0] == lib.FW_ERR_TIMEOUT
    assert rig.clock.now_us - start >= lib.VL53L0X_CAL_TIMEOUT_US
    assert any("VHV calibration not done, timeout us/polls 100000/" in line for line in rig.log_text())


def test_init_step_refuses_before_begin_and_bad_profiles():
    rig = booted_rig()
    dev = single_dev(rig)
    wake = ffi.new("uint64_t *")
    assert lib.vl53l0x_init_step(dev, 0, wake) == lib.FW_ERR_STATE
    params = ffi.new("struct vl53l0x_profile_params *")
    lib.vl53l0x_profile_get(lib.VL53L0X_PROFILE_DEFAULT, params)
    params.final_vcsel_pclks = 11
    assert lib.vl53l0x_init_begin(dev, params) == lib.FW_ERR_CONFIG
    params.final_vcsel_pclks, params.budget_us = 10, 19_999
    assert lib.vl53l0x_init_begin(dev, params) == lib.FW_ERR_CONFIG


# ---- boot sequence and ranging ------------------------------------------------------------------------

def test_boot_holds_all_in_reset_then_gives_each_its_own_address_one_after_the_other():
    rig = booted_rig()
    assert [m.address for m in rig.models] == [0x29, 0x29, 0x29]  # power-up: all at 0x29
    rc = rig.poll()
    assert rc == lib.FW_ERR_BUSY and rig.next[0] == 1000
    assert rig.boot() == lib.FW_OK
    assert [m.address for m in rig.models] == [0x2A, 0x2B, 0x2C]
    assert all(m.ranging and m.vhv_calibrated and m.phase_calibrated and m.tuned for m in rig.models)
    xshut = [(t, pin - lib.HAL_PIN_TOF0_XSHUT, level) for t, pin, level in rig.hardware.trace.gpio]
    assert xshut[:3] == [(0, 0, False), (0, 1, False), (0, 2, False)]
    releases = [(t, i) for t, i, level in xshut if level]
    assert [i for _, i in releases] == [0, 1, 2]
    assert releases[0][0] == 1000
    # Each release waits the 1.2 ms boot of the previous sensor, which is then moved first.
    assert [b[0] - a[0] for a, b in zip(releases, releases[1:])] == [lib.VL53L0X_BOOT_US] * 2
    assert all(rig.arr.sensor[i].dev.budget_us == pytest.approx(33_000, abs=200) for i in range(3))
    assert all(rig.hardware.irq_lines[lib.HAL_IRQ_TOF0 + i].enabled for i in range(3))


def test_a_poll_runs_at_most_one_initialisation_step():
    rig = booted_rig()
    calls = counting_transfers(rig.hardware)
    per_poll = []
    rc = lib.FW_ERR_BUSY
    while rc == lib.FW_ERR_BUSY:
        before = len(calls)
        rc = rig.poll()
        per_poll.append(len(calls) - before)
        rig.clock.now_us = max(rig.clock.now_us, rig.next[0])
    # At most one multi-transfer step (9 while initialising, 8 for the start) and a boot's ID,
    # address and ID (3) in one poll.
    assert max(per_poll) <= 12


def test_ranging_gives_each_sensor_its_own_distance_continuously_by_interrupt():
    rig = booted_rig()
    assert rig.boot() == lib.FW_OK
    started, polls = rig.clock.now_us, len(rig.statuses)
    assert rig.run_until(1_000_000) == lib.FW_OK
    left, centre, right = (rig.reading(i) for i in range(3))
    assert left.status == lib.TOF_READING_VALID and left.valid and left.range_status == 0
    assert abs(left.range_mm - 400) <= 8
    assert centre.status == lib.TOF_READING_VALID and abs(centre.range_mm - 800) <= 12
    assert right.status == lib.TOF_READING_OUT_OF_RANGE and not right.valid
    assert right.range_mm == lib.VL53L0X_OUT_OF_RANGE_MM and right.range_status == lib.VL53L0X_RANGE_SIGNAL_FAIL
    budget = rig.arr.sensor[1].dev.budget_us
    assert budget == rig.models[1].measurement_period_us()
    # One measurement per budget, every one read (no result overwritten), each by its interrupt.
    first_irq = min(t for t, i in rig.irqs if i == 1)
    assert first_irq - budget <= started
    assert centre.count == (1_000_000 - (first_irq - budget)) // budget
    assert rig.models[1].measurements == centre.count
    assert sum(1 for _, i in rig.irqs if i == 1) == centre.count
    assert all(rig.arr.sensor[i].irq_missed == 0 for i in range(3))
    assert set(rig.statuses[polls:]) == {lib.FW_OK}


def test_a_line_that_never_fires_is_served_by_polling():
    rig = booted_rig(irqs=False)
    rig.wire_irqs((0, 2))  # sensor 1's line stays quiet
    assert rig.boot() == lib.FW_OK
    started = rig.clock.now_us
    rig.run_until(600_000)
    centre = rig.reading(1)
    assert centre.valid and centre.count >= (600_000 - started) // rig.arr.sensor[1].dev.budget_us - 1
    assert rig.arr.sensor[1].irq_missed == centre.count and rig.arr.sensor[0].irq_missed == 0
    assert sum(1 for line in rig.log_text() if "vl53l0x[1]@0x2b: GPIO1 stayed quiet, result polled" in line) == 1


def test_the_interrupt_only_records_and_refuses_a_bad_index():
    rig = booted_rig()
    calls = counting_transfers(rig.hardware)
    assert lib.tof_array_irq(rig.arr, 2, 123) == lib.FW_OK
    assert calls == [] and rig.arr.sensor[2].irq_count == 1 and rig.arr.sensor[2].irq_time_us == 123
    assert lib.tof_array_irq(rig.arr, 3, 0) == lib.FW_ERR_INVALID_ARG
    assert lib.tof_array_irq(ffi.NULL, 0, 0) == lib.FW_ERR_INVALID_ARG


def test_ranging_off_stops_with_st_s_sequence_and_on_starts_back_to_back_again():
    rig = booted_rig()
    rig.run_until(300_000)
    counts = [rig.reading(i).count for i in range(3)]
    assert lib.tof_array_ranging_set(rig.arr, False) == lib.FW_OK
    rig.run_until(400_000)
    assert not any(m.ranging for m in rig.models)
    assert all(rig.arr.sensor[i].state == lib.TOF_SENSOR_IDLE for i in range(3))
    assert all(m.pages[1][0x91] == m.stop_variable for m in rig.models)  # restored after the stop
    stopped = [rig.reading(i).count for i in range(3)]
    assert all(0 < b - a <= 4 for a, b in zip(counts, stopped))  # the last one completes and is read
    rig.run_until(700_000)
    assert [rig.reading(i).count for i in range(3)] == stopped
    assert not rig.reading(1).valid  # stale after stale_after_us
    assert lib.tof_array_ranging_set(rig.arr, True) == lib.FW_OK
    rig.run_until(1_000_000)
    assert all(m.ranging for m in rig.models) and all(m.refused_starts == 0 for m in rig.models)
    assert rig.reading(1).valid and rig.reading(1).count >= stopped[1] + 8


def stop_status_reads(model):
    """Counts the reads of page 1 0x04 (ST's stop-completed status) that found it still busy,
    and all of them."""
    counts = {"busy": 0, "all": 0}
    original = model._read

    def read(reg, _original=original):
        value = _original(reg)
        if model._page == 1 and reg == v.P1_STOP_STATUS:
            counts["all"] += 1
            counts["busy"] += value != 0
        return value
    model._read = read
    return counts


def test_a_stop_right_after_a_result_waits_for_the_interrupt_of_the_measurement_in_flight():
    # The stop comes when sensor 1's measurement has just completed, its line fired, its result
    # unread (the array had not polled yet). The stop first reads that result (the line drops),
    # then the measurement in flight (a whole budget long) fires the line again: one stop check
    # per sensor, at that edge, none that finds the chip still busy, and every result read.
    rig = booted_rig()
    assert rig.boot() == lib.FW_OK
    rig.run_until(500_000)
    counts = [stop_status_reads(m) for m in rig.models]
    done_us = rig.models[1].next_event_us(rig.clock.now_us)
    rig.clock.now_us = done_us
    for model in rig.models:
        model.update(done_us)  # sensor 1's line fires; nobody polls yet
    assert rig.irqs[-1] == (done_us, 1)
    # The MCU's clock and the chip's drift apart: the driver expects this measurement a
    # little later than it came (here 300 us), so by its grid alone it would still be in flight.
    rig.arr.sensor[1].due_us = done_us + 300
    assert lib.tof_array_ranging_set(rig.arr, False) == lib.FW_OK
    polls = rig.polls
    assert rig.run_until(done_us + 450_000) == lib.FW_OK
    assert all(rig.arr.sensor[i].state == lib.TOF_SENSOR_IDLE for i in range(3))
    assert not any(m.ranging for m in rig.models)
    assert [c["busy"] for c in counts] == [0, 0, 0] and [c["all"] for c in counts] == [1, 1, 1]
    assert [rig.reading(i).count for i in range(3)] == [m.measurements for m in rig.models]
    assert rig.polls - polls <= 12  # three stops, three stop checks, the reads: no busy wait


def test_ranging_off_before_boot_leaves_the_sensors_initialised_and_idle():
    rig = booted_rig()
    lib.tof_array_ranging_set(rig.arr, False)
    assert rig.boot() == lib.FW_OK
    assert not any(m.ranging for m in rig.models) and all(m.vhv_calibrated for m in rig.models)
    assert rig.next[0] == lib.HAL_WAKE_NEVER


def test_a_longer_timing_budget_measures_less_often():
    rig = booted_rig(timing_budget_us=66_000)
    assert rig.boot() == lib.FW_OK
    started = rig.clock.now_us
    rig.run_until(1_000_000)
    assert 66_000 * 0.99 <= rig.arr.sensor[0].dev.budget_us <= 66_000
    assert rig.models[0].measurement_period_us() == rig.arr.sensor[0].dev.budget_us
    assert rig.reading(0).count == (1_000_000 - started) // rig.arr.sensor[0].dev.budget_us


def test_readings_go_stale_when_nobody_polls():
    rig = booted_rig()
    rig.run_until(200_000)
    assert rig.reading(1).valid
    rig.clock.now_us = 500_000
    assert not rig.reading(1).valid


def test_config_is_validated():
    for field, value in (("timing_budget_us", 19_000), ("result_timeout_us", 10_000), ("reset_hold_us", 0),
                         ("profile", lib.VL53L0X_PROFILE_COUNT)):
        assert make_tof_rig(scene(), **{field: value}).init() == lib.FW_ERR_CONFIG, field
    # The high-accuracy profile's 200 ms budget needs a longer timeout than the default 100 ms.
    assert make_tof_rig(scene(), profile=lib.VL53L0X_PROFILE_HIGH_ACCURACY).init() == lib.FW_ERR_CONFIG
    rig = make_tof_rig(scene())
    rig.cfg.addr7[1] = rig.cfg.addr7[0]
    assert rig.init() == lib.FW_ERR_CONFIG
    rig.cfg.addr7[1] = 0x29
    assert rig.init() == lib.FW_ERR_CONFIG


# ---- range failures through the driver (the law of host.sim.devices.vl53l0x) -----------------------------

def centre_reading(distance_m, reflectance, until_us=400_000, config=None, **cfg):
    rig = booted_rig(centre_scene(distance_m, reflectance), config=config, **cfg)
    rig.run_until(until_us)
    return rig.reading(1), rig


@pytest.mark.parametrize("distance_m, reflectance, status, range_status", [
    (0.70, GREY, lib.TOF_READING_VALID, lib.VL53L0X_RANGE_VALID),          # Table 11: grey 80 cm
    (0.90, GREY, lib.TOF_READING_OUT_OF_RANGE, lib.VL53L0X_RANGE_SIGNAL_FAIL),  # far
    (0.50, 0.04, lib.TOF_READING_OUT_OF_RANGE, lib.VL53L0X_RANGE_SIGNAL_FAIL),  # dark
    (1.20, WHITE, lib.TOF_READING_VALID, lib.VL53L0X_RANGE_VALID),         # white at least 120 cm
    (1.35, WHITE, lib.TOF_READING_OUT_OF_RANGE, lib.VL53L0X_RANGE_PHASE_FAIL),  # beyond 1.2 m (Table 13)
    (0.02, WHITE, lib.TOF_READING_TOO_NEAR, lib.VL53L0X_RANGE_MIN_RANGE_FAIL),  # too near
])
def test_range_failures_reach_the_reading_with_st_s_status(distance_m, reflectance, status, range_status):
    reading, _ = centre_reading(distance_m, reflectance)
    assert (reading.status, reading.range_status) == (status, range_status)
    assert bool(reading.valid) == (status == lib.TOF_READING_VALID)


def test_a_small_target_is_a_signal_fail_where_a_wall_ranges():
    post = SegmentScene([wall(0.5, 0.0, half_length_m=0.01)], mounts=MOUNTS, rays=61)
    rig = booted_rig(post)
    rig.run_until(400_000)
    assert rig.reading(1).range_status == lib.VL53L0X_RANGE_SIGNAL_FAIL
    assert centre_reading(0.5, 0.5)[0].valid


def test_in_ambient_light_the_sigma_check_fails_where_the_signal_is_enough():
    # The datasheet's outdoor overcast (10 kcps/SPAD): grey 17 % ranges to 50 cm typical.
    outdoor = v.Vl53l0xConfig(ambient_kcps_per_spad=10.0)
    near, _ = centre_reading(0.45, GREY, config=outdoor)
    assert near.valid
    far, rig = centre_reading(0.65, GREY, config=outdoor)
    assert far.range_status == lib.VL53L0X_RANGE_SIGMA_FAIL and far.sigma_mm_q8 > 18 * 256
    assert centre_reading(0.65, GREY)[0].valid  # indoors the same target ranges
    # The driver's estimate is the model's sigma (ST's law) for what the registers say.
    m = rig.models[1]
    signal = v.return_signal_mcps(rig.scene.hit(1, rig.clock.now_us))
    expected = v.sigma_mm(signal, 2.2, v.StepTiming.from_registers(m.regs))
    assert far.sigma_mm_q8 / 256 == pytest.approx(expected, rel=0.03)


def test_the_long_range_profile_ranges_white_to_2_m():
    reading, rig = centre_reading(2.0, WHITE, profile=lib.VL53L0X_PROFILE_LONG_RANGE)
    assert reading.valid and abs(reading.range_mm - 2000) < 60
    assert centre_reading(2.0, WHITE)[0].range_status == lib.VL53L0X_RANGE_PHASE_FAIL  # not by default
    assert centre_reading(2.4, WHITE, profile=lib.VL53L0X_PROFILE_LONG_RANGE)[0].range_status == \
        lib.VL53L0X_RANGE_PHASE_FAIL


def test_high_accuracy_sigma_is_smaller_by_the_square_root_of_the_longer_integration():
    def sigma(profile, timeout):
        reading, rig = centre_reading(0.6, 0.5, until_us=700_000, profile=profile, result_timeout_us=timeout,
                                      stale_after_us=timeout)
        assert reading.valid
        return reading.sigma_mm_q8 / 256, rig

    default, rig_d = sigma(lib.VL53L0X_PROFILE_DEFAULT, 100_000)
    accurate, rig_a = sigma(lib.VL53L0X_PROFILE_HIGH_ACCURACY, 300_000)
    timing_d = v.StepTiming.from_registers(rig_d.models[1].regs)
    timing_a = v.StepTiming.from_registers(rig_a.models[1].regs)
    # The return term scales with 1/sqrt(macro periods); the reference term is small at 0.6 m.
    ratio = math.sqrt((timing_d.pre_mclks + timing_d.final_mclks) / (timing_a.pre_mclks + timing_a.final_mclks))
    assert accurate / default == pytest.approx(ratio, rel=0.1)


# ---- faults -------------------------------------------------------------------------------------

def test_a_wrong_model_id_faults_that_sensor_holds_it_in_reset_and_the_others_range():
    faults = [I2cFaults(), I2cFaults(wrong_id=0xEA), I2cFaults()]
    rig = booted_rig(faults=faults)
    assert rig.run_until(300_000) == lib.FW_OK
    middle = rig.reading(1)
    assert middle.status == lib.TOF_READING_FAULT and middle.fault == lib.FW_ERR_DEVICE_ID
    assert rig.hardware.pins[lib.HAL_PIN_TOF1_XSHUT] is False
    assert not rig.hardware.irq_lines[lib.HAL_IRQ_TOF1].enabled
    assert rig.models[1].i2c_address() is None
    assert [rig.models[i].address for i in (0, 2)] == [0x2A, 0x2C]
    assert rig.reading(0).valid and rig.reading(2).status == lib.TOF_READING_OUT_OF_RANGE
    assert "vl53l0x[1]@0x29: model ID 0xea, expected 0xee" in rig.log_text()


def test_a_dead_sensor_at_boot_is_a_nack_fault():
    faults = [I2cFaults(), I2cFaults(), I2cFaults(dead=True)]
    rig = booted_rig(faults=faults)
    assert rig.run_until(300_000) == lib.FW_OK
    assert rig.reading(2).fault == lib.FW_ERR_NACK
    assert "vl53l0x[2]@0x29: read IDENTIFICATION_MODEL_ID failed (-4)" in rig.log_text()
    assert rig.reading(0).valid and rig.reading(1).valid


def test_injected_nacks_are_retried_transparently():
    faults = [I2cFaults(nack_every=3) for _ in range(3)]
    rig = booted_rig(faults=faults)
    assert rig.run_until(600_000) == lib.FW_OK
    assert all(rig.arr.sensor[i].state == lib.TOF_SENSOR_RANGING for i in range(3))
    assert all(m.tuned and m.phase_calibrated for m in rig.models)
    assert rig.reading(1).valid and rig.reading(1).count >= 12


@pytest.mark.parametrize("irqs", [True, False])
def test_a_sensor_killed_mid_mission_is_faulted_and_reported_while_the_array_runs_on(irqs):
    faults = [I2cFaults(), I2cFaults(), I2cFaults()]
    rig = booted_rig(faults=faults, irqs=irqs)
    rig.run_until(200_000)
    faults[1].dead = True
    assert rig.run_until(400_000) == lib.FW_OK
    assert rig.reading(1).fault == lib.FW_ERR_NACK and not rig.reading(1).valid
    assert rig.reading(1).status == lib.TOF_READING_FAULT and rig.arr.sensor[1].state == lib.TOF_SENSOR_FAULT
    what = "RESULT_RANGE_STATUS" if irqs else "RESULT_INTERRUPT_STATUS"  # the line, or the fallback
    assert f"vl53l0x[1]@0x2b: read {what} failed (-4)" in rig.log_text()
    assert "vl53l0x[1]@0x2b: fault (-4), held in reset" in rig.log_text()
    count = rig.reading(0).count
    rig.run_until(600_000)
    assert rig.reading(0).valid and rig.reading(0).count > count  # the others go on


def test_a_stuck_sensor_is_restarted_once_then_faulted_with_a_timeout():
    faults = [I2cFaults(), I2cFaults(), I2cFaults()]
    rig = booted_rig(faults=faults)
    rig.run_until(200_000)
    faults[0].stuck = True
    rig.run_until(260_000)
    assert rig.arr.sensor[0].state == lib.TOF_SENSOR_RANGING  # not yet: waits for the timeout
    rig.run_until(600_000)
    assert rig.reading(0).fault == lib.FW_ERR_TIMEOUT
    log = rig.log_text()
    assert any("vl53l0x[0]@0x2a: no result, restarting ranging" in line for line in log)
    assert any("vl53l0x[0]@0x2a: no result for" in line for line in log)
    assert rig.reading(1).valid


def test_a_sensor_stuck_during_its_initialisation_is_faulted_and_the_others_range():
    rig = booted_rig(faults=[I2cFaults(), I2cFaults(stuck=True), I2cFaults()])
    assert rig.boot() == lib.FW_OK
    assert rig.reading(1).fault == lib.FW_ERR_TIMEOUT
    rig.run_until(rig.clock.now_us + 200_000)
    assert rig.reading(0).valid


def test_a_bus_held_low_is_a_timeout():
    faults = [I2cFaults(), I2cFaults(), I2cFaults()]
    rig = booted_rig(faults=faults)
    rig.run_until(150_000)
    faults[2].bus_hold = True
    rig.run_until(300_000)
    assert rig.reading(2).fault == lib.FW_ERR_TIMEOUT


def test_no_sensor_left_is_a_device_error():
    faults = [I2cFaults(dead=True) for _ in range(3)]
    rig = booted_rig(faults=faults)
    assert rig.run_until(100_000) == lib.FW_ERR_DEVICE
    assert all(rig.reading(i).status == lib.TOF_READING_FAULT for i in range(3))


def test_per_sensor_api_single_shot():
    rig = booted_rig()
    dev = single_dev(rig)
    assert lib.vl53l0x_id_check(dev) == lib.FW_OK
    assert run_init(rig, dev)[0] == lib.FW_OK
    assert lib.vl53l0x_timing_budget_set(dev, 40_000) == lib.FW_OK
    assert lib.vl53l0x_start_single(dev) == lib.FW_OK
    ready = ffi.new("bool *")
    rig.clock.now_us += dev.budget_us - 1
    assert lib.vl53l0x_result_ready(dev, ready) == lib.FW_OK and not ready[0]
    rig.clock.now_us += 1
    assert lib.vl53l0x_result_ready(dev, ready) == lib.FW_OK and ready[0]
    level = ffi.new("bool *")
    lib.hal_irq_line_read(rig.binding.hal, lib.HAL_IRQ_TOF0, level)
    assert level[0]  # GPIO1 active high, as configured
    out = ffi.new("struct vl53l0x_result *")
    assert lib.vl53l0x_result_read(dev, out) == lib.FW_OK
    assert out.valid and abs(out.range_mm - 400) <= 8 and 0 < out.sigma_mm_q8 < 18 * 256
    lib.hal_irq_line_read(rig.binding.hal, lib.HAL_IRQ_TOF0, level)
    assert not level[0]  # cleared by the read
    done = ffi.new("bool *")
    assert lib.vl53l0x_stop_poll(dev, done) == lib.FW_OK and done[0]
    assert lib.vl53l0x_timing_budget_set(dev, 10_000) == lib.FW_ERR_INVALID_ARG
    assert lib.vl53l0x_address_set(dev, 0x80) == lib.FW_ERR_INVALID_ARG


@pytest.mark.parametrize("register, value", [
    (v.PRE_RANGE_CONFIG_VCSEL_PERIOD, 0x7F),  # (0x7F + 1) * 2 wraps to 0 pclks: a zero period
    (v.FINAL_RANGE_CONFIG_VCSEL_PERIOD, 0xFF),
    (v.PRE_RANGE_CONFIG_TIMEOUT_MACROP_HI, 0xFF),  # a timeout exponent of 255
])
def test_impossible_timing_registers_are_a_device_error_not_arithmetic_on_garbage(register, value):
    rig = booted_rig()
    dev = single_dev(rig)
    assert lib.vl53l0x_id_check(dev) == lib.FW_OK
    rig.models[0].regs[register] = value
    assert lib.vl53l0x_timing_read(dev, ffi.NULL) == lib.FW_ERR_DEVICE
    assert lib.vl53l0x_timing_budget_set(dev, 40_000) == lib.FW_ERR_DEVICE
    assert any("impossible timing registers" in line.text for line in rig.hardware.log)


def test_timeout_decoding_saturates_on_an_exponent_no_chip_sends():
    assert lib.vl53l0x_timeout_decode_mclks(0x0102) == (0x02 << 1) + 1
    assert lib.vl53l0x_timeout_decode_mclks(0xFF01) == 0xFFFFFFFF
