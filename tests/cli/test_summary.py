"""The text a run prints (host/mission/summary.py), read back against the result it prints.

Issue 13: printing the band peaks under "band SNR (dB)" and the SNRs under "band peaks (Hz)"
passed every test. Here each robot row is split into its cells and each cell is compared with
the result's value for the header above it; the cells also start where their headers start.
"""

from __future__ import annotations

import re

import pytest

from host.mission import format_summary
from host.mission.results import RunResult

HEADERS = ["robot", "position (m)", "rate (Hz)", "band peaks (Hz)", "band SNR (dB)", "processing (ms)",
           "held", "sync (µs)"]


def listened(robot_id, position, rate_hz, peaks, snrs, processing_s, **extra):
    return {"robot_id": robot_id, "position_m": list(position), "state": "done", "fault": "FW_OK",
            "sample_rate_hz": rate_hz, "band_peaks_hz": peaks, "band_snr_db": snrs,
            "processing_s": processing_s, "samples": 5000, **extra}


def report(robot_id, state="done", fault="FW_OK", phase="done", degraded=(), device_faults=None,
           **extra):
    return {"robot_id": robot_id, "state": state, "fault": fault, "phase": phase,
            "degraded": list(degraded), "device_faults": device_faults or {}, **extra}


def result(robot_results, robot_reports, plate=None):
    return RunResult(robots=len(robot_reports), seed=42, sim_time_s=20.5, wall_time_s=4.1,
                     realtime_factor=5.0, firmware_steps=12345, events=99999,
                     robot_reports=robot_reports, wall_total_s=9.25,
                     robot_results=robot_results, plate=plate or {})


ROWS = [
    listened(0, (0.25, 0.5), 333.333, [17.0523, 90.125], [63.44, 58.91], 0.1234,
             records_held=2, sync_errors_us=[12, -37]),
    listened(1, (1.0, 0.75), 333.333, [16.98, 89.9], [None, 71.0], 0.0875,
             records_held=1, sync_errors_us=[]),
]


def cells(line: str) -> list[str]:
    return re.split(r"\s{2,}", line.strip())


def floats(cell: str) -> list[float | None]:
    return [None if v == "exact" else float(v) for v in cell.split(", ")]


def table(text: str) -> tuple[str, list[str]]:
    lines = text.splitlines()
    head = next(i for i, line in enumerate(lines) if line.startswith("robot  "))
    rows = []
    for line in lines[head + 1:]:
        if not re.match(r"^\s*\d+  ", line):
            break
        rows.append(line)
    return lines[head], rows


def test_every_value_stands_under_its_own_header():
    text = format_summary(result(ROWS, [report(0), report(1)]))
    head, rows = table(text)
    assert cells(head) == HEADERS
    starts = [head.index(h) for h in HEADERS]
    assert len(rows) == len(ROWS)
    for line, r in zip(rows, ROWS):
        got = dict(zip(HEADERS, cells(line)))
        assert int(got["robot"]) == r["robot_id"]
        assert got["position (m)"] == f"({r['position_m'][0]:.2f}, {r['position_m'][1]:.2f})"
        assert float(got["rate (Hz)"]) == pytest.approx(r["sample_rate_hz"], abs=5e-4)
        assert floats(got["band peaks (Hz)"]) == pytest.approx(r["band_peaks_hz"], abs=5e-3)
        want_snr = r["band_snr_db"]
        got_snr = floats(got["band SNR (dB)"])
        assert [s is None for s in got_snr] == [s is None for s in want_snr]
        assert [s for s in got_snr if s is not None] == pytest.approx(
            [s for s in want_snr if s is not None], abs=0.05)
        assert float(got["processing (ms)"]) == pytest.approx(r["processing_s"] * 1e3, abs=0.05)
        assert int(got["held"]) == r["records_held"]
        worst = max((abs(e) for e in r["sync_errors_us"]), default=None)
        assert got["sync (µs)"] == ("-" if worst is None else str(worst))
        # left-aligned cells begin under their header, right-aligned ones end under it
        for name, start in zip(HEADERS[1:5], starts[1:5]):
            if name == "rate (Hz)":
                end = start + len(name)
                assert line.index(got[name]) + len(got[name]) <= end
            else:
                assert line.index(got[name], start) == start, name


def test_the_header_lines_say_what_the_result_holds():
    plate = {"dominant_modes_hz": [17.031, 41.5, 90.2]}
    text = format_summary(result(ROWS, [report(0), report(1)], plate=plate)).splitlines()
    assert text[0] == "robots          2 (2 done)"
    assert text[1] == "seed            42"
    assert text[2] == "simulated time  20.500 s"
    assert text[3] == ("wall time       4.100 s running (5x real time), 9.250 s with the plate and "
                       "the setup")
    assert text[4] == "firmware steps  12345"
    assert text[5] == "plate modes     17.03 Hz, 41.50 Hz, 90.20 Hz (dominant under uniform excitation)"


def test_a_robot_without_a_record_a_fault_and_a_degraded_robot_are_named():
    rows = [ROWS[0], {"robot_id": 1, "position_m": [0.5, 0.5], "state": "fault", "fault": "FW_ERR_DEVICE"},
            listened(2, (1.5, 0.5), 333.333, [17.0, 90.0], [60.0, 60.0], 0.1, clipped_samples=12)]
    reports = [report(0),
               report(1, state="fault", fault="FW_ERR_DEVICE", phase="record",
                      last_log=["[1.000000 s] mpu6050[0]@0x68: output stuck at 16384 for 64 samples"]),
               report(2, degraded=["tof1"], device_faults={"tof1": "FW_ERR_NACK"})]
    text = format_summary(result(rows, reports))
    lines = text.splitlines()
    assert lines[0] == "robots          3 (2 done, 1 fault)"
    _, table_rows = table(text)
    assert cells(table_rows[1]) == ["1", "(0.50, 0.50)", "fault FW_ERR_DEVICE"]
    assert "robot 1: fault FW_ERR_DEVICE in phase record; its last log lines:" in lines
    assert "    [1.000000 s] mpu6050[0]@0x68: output stuck at 16384 for 64 samples" in lines
    assert "robot 2: degraded, going on without tof1 (FW_ERR_NACK)" in lines
    assert any(line.startswith("robot 2: 12 of 5000 samples clipped") for line in lines)
    assert not any(line.startswith("robot 0: ") for line in lines)
