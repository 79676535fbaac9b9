"""The float64 references a run's on-board results are compared with.

The listen mission's band record is compared with numpy's FFT of the very samples the
MPU6050 model put into the FIFO (host.band_analysis): the difference is the error of the
fixed-point pipeline alone. The swarm time a robot stamps on each record (its band record's
``start_us``: "swarm time of the record's first sample") is compared with the true time the
model took that sample (the base station's swarm time is simulated time).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from host import band_analysis
from host.sim.devices.mpu6050 import ACCEL_LSB_PER_G


@dataclass(frozen=True)
class RecordTrace:
    """One robot's record and spectra, for recordings (not written to metrics.json)."""

    record_start_us: int  # the driver started the FIFO then; sample 0 follows on the sample clock
    times_us: np.ndarray
    samples: np.ndarray  # raw int16 counts of the normal axis
    lsb_per_g: int
    onboard: band_analysis.BandSpectra
    reference: band_analysis.BandSpectra


@dataclass(frozen=True)
class RecordStamp:
    """One record's time stamp against the truth."""

    round: int
    stamp_us: int  # the swarm time the robot put on the record
    true_us: int  # when the MPU6050 model took the record's sample 0 (simulated time)
    exact: bool  # the robot stamped it from the DATA_RDY edge (else it estimated it)

    @property
    def error_us(self) -> int:
        return self.stamp_us - self.true_us


def record_groups(fifo_starts_us: list[int], record_us: int) -> list[int]:
    """The FIFO start of each record, in order, from every FIFO start of a robot (overflow
    restarts included): a record's restarts come less than a record's length after the start
    before, the next record more than that after its last one. The last start of each group."""
    if record_us <= 0:
        raise ValueError(f"record_us must be > 0, got {record_us}")
    finals: list[int] = []
    for i, start in enumerate(fifo_starts_us):
        if i + 1 == len(fifo_starts_us) or fifo_starts_us[i + 1] - start >= record_us:
            finals.append(start)
    return finals


def record_stamps(firmware: Any, imu_model: Any, fifo_starts_us: list[int]) -> list[RecordStamp]:
    """Every record a robot stamped, with the true time of its sample 0. ``fifo_starts_us``:
    the true times the robot's FIFO was enabled (host.mission.setup records them)."""
    listened = firmware.listen_result()
    if listened is None or not imu_model.fifo_accel_log:
        return []
    report = listened[0]
    times = np.concatenate([t for t, _ in imu_model.fifo_accel_log])
    starts = record_groups(sorted(fifo_starts_us), int(report.samples) * imu_model.sample_period_us)
    stamps = []
    for r in range(min(int(report.rounds_recorded), len(starts))):
        after = times[times > starts[r]]
        if len(after) == 0:
            continue
        stamps.append(RecordStamp(r, int(report.first_sample_swarm_us[r]), int(after[0]),
                                  bool(report.stamps_exact >> r & 1)))
    return stamps


def _finite_or_none(value: float) -> float | None:
    return value if math.isfinite(value) else None


def listen_result(robot_id: int, position: tuple[float, float], firmware: Any, imu_model: Any,
                  accel_range: int, clock: Any) -> tuple[dict[str, Any], RecordTrace | None]:
    """The listen mission's result of one robot (its last record) beside its float64
    reference. ``clock`` is the robot's crystal: the firmware's times are its local ones."""
    base = {"robot_id": robot_id, "position_m": list(position)}
    listened = firmware.listen_result()
    if listened is None:
        state = firmware.report()
        return {**base, "state": state.state, "fault": state.fault}, None
    report, record = listened
    rate_hz = report.sample_rate_mhz / 1000.0
    onboard = band_analysis.onboard_bands(record, rate_hz)
    start_true_us = clock.true_us(int(report.record_start_us))
    times_us, samples = band_analysis.record_from_fifo_log(
        imu_model.fifo_accel_log, start_true_us, report.samples)
    first = [int(record.first_bin[i]) for i in range(record.count)]
    counts = [int(record.bin_count[i]) for i in range(record.count)]
    reference = band_analysis.reference_bands(samples, report.mean_raw, report.nfft, first,
                                              counts, rate_hz)
    result = {
        **base,
        "sample_rate_hz": rate_hz,
        "samples": int(report.samples),
        "nfft": int(report.nfft),
        "record_restarts": int(report.restarts),
        # Samples at the ADC's ends: the plate (or a knock) exceeded the full scale there.
        "clipped_samples": int(np.count_nonzero((samples == -32768) | (samples == 32767))),
        "band_record_bytes": int(report.record_bytes),
        "data_reduction": report.reduction_ppm / 1e6,
        # From the end of the record to the band record ready, on the robot's clock.
        "processing_s": (int(report.ready_us) - int(report.record_end_us)) / 1e6,
        "band_peaks_hz": band_analysis.peak_frequencies_hz(onboard),
        "reference_peaks_hz": band_analysis.peak_frequencies_hz(reference),
        # None where the reference is exactly reproduced (no noise at all): no finite SNR.
        "band_snr_db": [_finite_or_none(band_analysis.snr_db(o, r))
                        for o, r in zip(onboard.bins, reference.bins)],
    }
    trace = RecordTrace(start_true_us, times_us, samples,
                        ACCEL_LSB_PER_G[accel_range], onboard, reference)
    return result, trace
