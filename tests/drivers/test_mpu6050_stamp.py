"""When a record's sample 0 was taken: the MPU6050 driver's DATA_RDY timestamp.

References: the Python model knows when it wrote each FIFO sample (``fifo_accel_log``), as the
chip's sample clock [RM 4.2] places it; DATA_RDY [RM 4.14-4.16] rises at every sample and,
latched, holds INT high until INT_STATUS is read. The pure resolution is checked against an
explicit enumeration of the sample instants.
"""

from __future__ import annotations

import numpy as np
import pytest

from helpers.devices import make_mpu_rig
from host.binding import ffi, lib
from host.hal import HalError
from host.sim.devices import mpu6050 as m
from host.sim.devices.signal_sources import normal_sine_source

G = 9.80665
QUIET = m.Mpu6050Config(accel_noise_density_ug_rthz=0.0, gyro_noise_density_dps_rthz=0.0)


def booted(**kw):
    rig = make_mpu_rig(source=normal_sine_source(17.0, 0.3 * G), config=QUIET, **kw)
    assert rig.init() == lib.FW_OK
    assert rig.boot() == lib.FW_OK
    return rig


def first_fifo_sample_us(rig, after_us: int) -> int:
    """The model's own record: the first sample it put into the FIFO after ``after_us``."""
    times = np.concatenate([t for t, _ in rig.model.fifo_accel_log])
    return int(times[times > after_us][0])


def start(rig, n: int, at_us: int):
    rig.clock.now_us = at_us
    rig.model.fifo_accel_log = []
    buf = ffi.new("int16_t[]", n)
    rig._buf = buf
    assert lib.mpu6050_record_start(rig.dev, buf, n, at_us) == lib.FW_OK
    rig.next[0] = at_us  # the mission polls at once
    return buf


def edge_us(rig) -> int:
    """Run the model to its next INT event and return it (the line must have risen)."""
    t = rig.model.next_event_us(rig.clock.now_us)
    assert t is not None
    rig.model.update(t)
    assert rig.hardware.irq_lines[lib.HAL_IRQ_IMU].level
    return t


def poll(rig, at_us: int) -> int:
    rig.clock.now_us = at_us
    rc = lib.mpu6050_record_poll(rig.dev, at_us, rig.next)
    rig.binding.raise_pending()
    return rc


def finish(rig) -> int:
    rc = lib.FW_ERR_BUSY
    while rc == lib.FW_ERR_BUSY:
        rc = poll(rig, rig.next[0])
    return rc


# ---- the driver on the model -------------------------------------------------------------------

@pytest.mark.parametrize("requested_hz,dlpf_cfg", [(400, 1), (400, 0), (100, 1), (1000, 1)])
@pytest.mark.parametrize("phase_us", [0, 1, 777, 1499, 2999])
@pytest.mark.parametrize("latency_us", [0, 13, 1700])
def test_the_first_sample_is_the_data_ready_edge(requested_hz, dlpf_cfg, phase_us, latency_us):
    rig = booted(sample_rate_hz=requested_hz, dlpf_cfg=dlpf_cfg)
    at = 1_000_000 + phase_us
    start(rig, 400, at)
    assert rig.model.peek(m.INT_ENABLE) & m.INT_DATA_RDY  # armed with the FIFO
    t = edge_us(rig)
    assert lib.mpu6050_irq(rig.dev, t) == lib.FW_OK
    rc = poll(rig, t + latency_us)  # the main loop serves it some time later
    assert rc == lib.FW_ERR_BUSY
    want = first_fifo_sample_us(rig, at)
    assert rig.dev.rec.stamp == lib.MPU6050_STAMP_EXACT
    assert rig.dev.rec.first_sample_us == want
    assert at < want <= at + rig.dev.rate.period_us
    # One interrupt per record: DATA_RDY is off again, the line low until an overflow.
    assert not rig.model.peek(m.INT_ENABLE) & m.INT_DATA_RDY
    assert rig.model.next_event_us(rig.clock.now_us) != rig.model.next_sample_us(rig.clock.now_us)
    assert finish(rig) == lib.FW_OK
    assert rig.dev.rec.first_sample_us == want  # the record kept it


def test_an_edge_handed_over_a_period_late_still_places_sample_0():
    # The ISR missed the first edge (or was served after INT_STATUS was read): the edge
    # handed over is sample 1's. The FIFO count says so.
    rig = booted()
    at = 2_000_123
    start(rig, 300, at)
    first = edge_us(rig)
    assert poll(rig, first + 10) == lib.FW_ERR_BUSY  # the poll clears INT_STATUS
    second = edge_us(rig)
    assert second == first + 3000
    assert lib.mpu6050_irq(rig.dev, second) == lib.FW_OK
    assert poll(rig, second + 40) == lib.FW_ERR_BUSY
    assert rig.dev.rec.stamp == lib.MPU6050_STAMP_EXACT
    assert rig.dev.rec.first_sample_us == first_fifo_sample_us(rig, at) == first


def test_a_poll_on_a_sample_instant_waits_half_a_period_then_resolves():
    rig = booted()
    at = 5_000_500
    start(rig, 300, at)
    t = edge_us(rig)
    lib.mpu6050_irq(rig.dev, t)
    on_grid = t + 2 * 3000  # the count read could have come just before or after a sample
    assert poll(rig, on_grid) == lib.FW_ERR_BUSY
    assert rig.dev.rec.stamp == lib.MPU6050_STAMP_RESOLVING
    assert rig.next[0] == on_grid + 1500
    assert poll(rig, rig.next[0]) == lib.FW_ERR_BUSY
    assert rig.dev.rec.stamp == lib.MPU6050_STAMP_EXACT
    assert rig.dev.rec.first_sample_us == first_fifo_sample_us(rig, at) == t


def test_a_first_count_read_that_comes_late_falls_back_to_the_estimate_at_once():
    # 40 periods after the edge the guard (4 us + 1/64 of 120 ms = 1879 us) is more than half
    # the 3 ms period: every bracket then holds a sample instant, a read half a period later
    # cannot do better. mpu6050.h: sample 0 is estimated (start + period / 2), logged, and the
    # rest of the record is read at the FIFO's pace, not every half period.
    rig = booted()
    at = 3_000_250
    n = 600
    start(rig, n, at)
    t = edge_us(rig)
    lib.mpu6050_irq(rig.dev, t)
    late = t + 40 * 3000 + 700  # off the grid: only the guard makes it undecidable
    assert 2 * lib.mpu6050_stamp_guard_us(late - t) >= 3000
    assert poll(rig, late) == lib.FW_ERR_BUSY
    assert rig.dev.rec.stamp == lib.MPU6050_STAMP_ESTIMATED
    assert rig.dev.rec.first_sample_us == at + 3000 // 2
    assert any("DATA_RDY edge not placed after 1 count reads, first sample estimated" in text
               for text in rig.log_text())
    polls = 0
    rc = lib.FW_ERR_BUSY
    while rc == lib.FW_ERR_BUSY:
        rc = poll(rig, rig.next[0])
        polls += 1
    assert rc == lib.FW_OK and rig.dev.rec.stamp == lib.MPU6050_STAMP_ESTIMATED
    # what the FIFO asks for: one burst per 12 frames, a count read per 85: no half-period polls
    left = n - 40
    assert polls <= -(-left // lib.MPU6050_FIFO_CHUNK_FRAMES) + left // 85 + 3
    assert polls < (n * 3000 - (late - at)) // 1500 // 2


def test_count_reads_that_keep_straddling_a_sample_end_in_the_estimate():
    # A poller that comes back on the sample grid every time (a caller that ignores the
    # wake-up it was given): after MPU6050_STAMP_BUSY_MAX straddling reads, the estimate.
    rig = booted()
    at = 4_000_100
    start(rig, 300, at)
    t = edge_us(rig)
    lib.mpu6050_irq(rig.dev, t)
    for k in range(1, lib.MPU6050_STAMP_BUSY_MAX + 1):
        assert poll(rig, t + 2 * k * 3000) == lib.FW_ERR_BUSY
        expected = lib.MPU6050_STAMP_ESTIMATED if k == lib.MPU6050_STAMP_BUSY_MAX \
            else lib.MPU6050_STAMP_RESOLVING
        assert rig.dev.rec.stamp == expected, k
    assert rig.dev.rec.first_sample_us == at + 1500
    assert any(f"after {lib.MPU6050_STAMP_BUSY_MAX} count reads" in text for text in rig.log_text())
    assert finish(rig) == lib.FW_OK and rig.dev.rec.stamp == lib.MPU6050_STAMP_ESTIMATED


def test_the_stamp_guard_is_the_documented_formula():
    for elapsed in (0, 63, 64, 120_000, 10**9):
        assert lib.mpu6050_stamp_guard_us(elapsed) == lib.MPU6050_STAMP_GUARD_US + (elapsed >> 6)


def test_stale_edges_from_before_the_record_are_ignored():
    rig = booted()
    at = 3_000_000
    start(rig, 50, at)
    assert lib.mpu6050_irq(rig.dev, at - 1) == lib.FW_OK
    assert rig.dev.rec.stamp == lib.MPU6050_STAMP_WAITING
    assert lib.mpu6050_irq(ffi.NULL, at) == lib.FW_ERR_INVALID_ARG


def test_without_an_edge_sample_0_is_estimated_within_half_a_period():
    rig = booted()
    at = 4_000_200
    start(rig, 200, at)
    assert finish(rig) == lib.FW_OK  # nobody handed an edge over
    want = first_fifo_sample_us(rig, at)
    assert rig.dev.rec.stamp == lib.MPU6050_STAMP_ESTIMATED
    assert rig.dev.rec.first_sample_us == at + 1500
    assert abs(rig.dev.rec.first_sample_us - want) <= 1500
    assert rig.model.peek(m.INT_ENABLE) == m.INT_FIFO_OFLOW  # disarmed at the end
    assert "no DATA_RDY edge placed, first sample estimated" in rig.log_text()[-1]


def test_a_board_without_the_int_line_never_arms_data_ready():
    rig = make_mpu_rig(source=normal_sine_source(17.0, 0.3 * G), config=QUIET)

    class NoLine(HalError):
        status = "FW_ERR_NOT_SUPPORTED"

    def no_line(line, enable):
        raise NoLine("no INT line on this board")

    rig.hardware.irq_line_enable = no_line
    assert rig.init() == lib.FW_OK and rig.boot() == lib.FW_OK
    at = 1_000_010
    start(rig, 100, at)
    assert rig.model.peek(m.INT_ENABLE) == m.INT_FIFO_OFLOW
    assert rig.dev.rec.stamp == lib.MPU6050_STAMP_ESTIMATED
    assert rig.dev.rec.first_sample_us == at + 1500
    assert finish(rig) == lib.FW_OK


def test_an_overflow_restart_arms_data_ready_again():
    rig = booted()
    at = 6_000_000
    start(rig, 600, at)
    t = edge_us(rig)
    lib.mpu6050_irq(rig.dev, t)
    assert poll(rig, t) == lib.FW_ERR_BUSY
    assert rig.dev.rec.stamp == lib.MPU6050_STAMP_EXACT
    late = t + 700_000  # > 170 samples: the FIFO overflows, the record restarts
    assert poll(rig, late) == lib.FW_ERR_BUSY
    assert rig.dev.rec.restarts == 1
    assert rig.dev.rec.stamp == lib.MPU6050_STAMP_WAITING
    assert rig.model.peek(m.INT_ENABLE) & m.INT_DATA_RDY
    t2 = edge_us(rig)
    lib.mpu6050_irq(rig.dev, t2)
    assert poll(rig, t2 + 5) == lib.FW_ERR_BUSY
    assert rig.dev.rec.first_sample_us == first_fifo_sample_us(rig, late) == t2
    assert finish(rig) == lib.FW_OK


def test_stopping_a_record_disarms_data_ready():
    rig = booted()
    start(rig, 100, 1_000_000)
    assert lib.mpu6050_record_stop(rig.dev) == lib.FW_OK
    assert rig.model.peek(m.INT_ENABLE) == m.INT_FIFO_OFLOW
    assert rig.dev.rec.stamp == lib.MPU6050_STAMP_NONE


# ---- the pure resolution -------------------------------------------------------------------------

def resolve(irq, before, after, total, period):
    out = ffi.new("uint64_t *")
    rc = lib.mpu6050_first_sample_resolve(irq, before, after, total, period, out)
    return rc, int(out[0])


def reference(s0: int, period: int, read_us: int) -> int:
    """Samples s0, s0 + P, ... taken by ``read_us``: an explicit count."""
    instants = s0 + period * np.arange(0, 10_000)
    return int(np.count_nonzero(instants <= read_us))


def test_resolution_against_an_enumeration_of_the_sample_instants():
    rng = np.random.default_rng(5)
    guard = lib.MPU6050_STAMP_GUARD_US
    checked = busy = 0
    for _ in range(4000):
        period = int(rng.choice([125, 1000, 2500, 3000, 10_000, 256_000]))
        s0 = int(rng.integers(period, 10**9))
        k = int(rng.integers(-1, 2))  # the edge: sample -1 (before the FIFO), 0 or 1
        irq = s0 + k * period
        before = irq + int(rng.integers(0, 5 * period))
        after = before + int(rng.integers(0, 40))
        # the read happened somewhere in [before, after]; its count, if that is unambiguous
        totals = {reference(s0, period, t) for t in (before, after)}
        rc, first = resolve(irq, before, after, min(totals), period)
        # Could a sample instant (on the edge's grid: the edge is one) lie within the guard of
        # the read? The edge itself came before the read: nothing earlier counts.
        margin = guard + ((after - irq) >> lib.MPU6050_STAMP_GUARD_SHIFT)
        early = max(irq, before - margin)
        straddles = reference(irq, period, early) != reference(irq, period, after + margin)
        if rc == lib.FW_ERR_BUSY:
            assert straddles
            busy += 1
            continue
        assert len(totals) == 1 and not straddles
        assert rc == lib.FW_OK and first == s0
        checked += 1
    assert checked > 3000 and busy > 10


def test_resolution_refuses_what_cannot_be():
    assert resolve(10_000, 10_100, 10_100, 5, 3000)[0] == lib.FW_ERR_DEVICE  # 1 sample since, 5 counted
    assert resolve(10_000, 10_100, 10_100, 1, 3000) == (lib.FW_OK, 10_000)
    assert resolve(10_000, 10_100, 10_100, 0, 3000) == (lib.FW_OK, 13_000)
    assert resolve(10_000, 10_100, 10_100, 2, 3000) == (lib.FW_OK, 7_000)
    assert resolve(1_000, 1_100, 1_100, 2, 3000)[0] == lib.FW_ERR_DEVICE  # sample 0 before t = 0
    assert resolve(10_000, 9_999, 10_100, 1, 3000)[0] == lib.FW_ERR_INVALID_ARG
    assert resolve(10_000, 10_100, 10_099, 1, 3000)[0] == lib.FW_ERR_INVALID_ARG
    assert resolve(10_000, 10_100, 10_100, 1, 0)[0] == lib.FW_ERR_INVALID_ARG
    assert lib.mpu6050_first_sample_resolve(1, 2, 3, 1, 3000, ffi.NULL) == lib.FW_ERR_INVALID_ARG
