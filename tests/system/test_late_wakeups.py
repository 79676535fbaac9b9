"""A real main loop wakes late under load (mission.wake_jitter_us): the MPU6050 driver must
still record without loss, or see the FIFO overflow and restart the record, as its header says.

The FIFO holds 1024 bytes, 170 six-byte frames: 510 ms at 333.3 Hz ([PS] 7.17). The driver asks
to be woken when it is half full (85 frames, 255 ms): up to about 255 ms late it loses nothing;
later than 510 ms it must overflow."""

from __future__ import annotations

import numpy as np

from host.config import Config, FirmwareConfig, MissionConfig, updated
from host.mission import run_mission

FIFO_FULL_US = 1024 // 6 * 3000


def _record(jitter_us: int, seed: int, record_ms: int):
    config = Config(mission=MissionConfig(robots=1, seed=seed, duration_s=40.0, clock_ppm=0,
                                          wake_jitter_us=jitter_us),
                    firmware=updated(FirmwareConfig(mission="listen"), listen={"rounds": 1},
                                     imu={"record_duration_ms": record_ms}))
    return run_mission(config, show_progress=False)


def _continuous(trace) -> bool:
    return bool(np.all(np.diff(trace.times_us) == 3000))


def test_wakeups_late_by_less_than_half_the_fifo_lose_nothing():
    result = _record(jitter_us=200_000, seed=2, record_ms=6000)
    (r,), (trace,) = result.robot_results, result.traces
    assert r["record_restarts"] == 0
    assert r["samples"] == len(trace.samples) == 2000 and _continuous(trace)


def test_an_overflow_restarts_the_record_which_then_is_whole():
    # Up to 450 ms late, seed 4: twice. (The radio asks for a step every 100 ms; a late poll
    # reads the whole FIFO at once; what overflows is a count read more than 510 ms after
    # the one before. Seed 0 was the case before a late first count read gave up placing
    # sample 0 at once: the re-polls every half period it used to make kept the FIFO short
    # there; without them that run overflows a fifth time and faults, as a loop this late may.)
    result = _record(jitter_us=450_000, seed=4, record_ms=1500)
    (r,), (trace,) = result.robot_results, result.traces
    assert r["record_restarts"] == 2 and result.robot_reports[0]["state"] == "done"
    # The record kept is whole: every sample, on the sample clock, none repeated.
    assert r["samples"] == len(trace.samples) == 500 and _continuous(trace)


def test_a_loop_always_later_than_a_full_fifo_ends_in_the_overflow_fault():
    result = _record(jitter_us=3 * FIFO_FULL_US, seed=2, record_ms=6000)
    report = result.robot_reports[0]
    assert (report["state"], report["fault"], report["phase"]) == ("fault", "FW_ERR_OVERFLOW", "record")
    restarts = [line for line in report["last_log"] if "record restarted" in line]
    # The driver allows 3 restarts of a record (mpu6050_config_default): the 4th overflow faults.
    assert restarts and restarts[-1].endswith("record restarted (4)")
