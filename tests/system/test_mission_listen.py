"""The first real mission: standing robots listen to the plate through the real drivers.

The firmware (MPU6050 driver, Hann window, fixed-point FFT, band selection) runs in the host
library; its band records are compared with numpy float64 on the samples the MPU6050 model
delivered, and the band peaks with the plate's finite-element modes.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from host.binding import status_name
from host.cli import main
from host.config import Config, FirmwareConfig, MissionConfig, updated
from host.mission import run_mission
from host.sim.devices import attach_mpu6050
from host.sim.devices.faults import I2cFaults
from host.sim.devices.signal_sources import SyntheticSource
from host.sim.hardware import RobotHardware
from host.sim.kernel import Scheduler
from host.sim.swarm import Swarm

PAPER_F1_HZ, PAPER_F2_HZ = 16.56, 89.75  # DESIGN.md, measured on the 100 x 100 model


@pytest.fixture(scope="module")
def default_run():
    return run_mission(Config(firmware=FirmwareConfig(mission="listen")), show_progress=False)


def test_default_mission_finishes_with_every_robot_done(default_run):
    assert default_run.robots == 5
    assert [r["state"] for r in default_run.robot_reports] == ["done"] * 5
    # Three rounds of 15 s records at 3, 19 and 35 s of swarm time; the last ends at 50 s, and
    # the robots are done once everyone's last record has reached them: the robots share in
    # turn, robot 4's slot begins 0.2 s + 4 x listen.share_slot_ms (0.5 s) after the record.
    assert 52.2 < default_run.sim_time_s < 53.0


def test_the_mpu6050_runs_at_the_rate_the_datasheet_allows(default_run):
    # 400 Hz requested with the DLPF on: 1 kHz / (1 + SMPLRT_DIV), the nearest is divider 2.
    for result in default_run.robot_results:
        assert result["sample_rate_hz"] == pytest.approx(1000.0 / 3.0, abs=1e-3)
        assert result["samples"] == 5000  # 15 s at 3 ms
        assert result["nfft"] == 8192


def test_band_peaks_sit_at_the_plates_modal_frequencies(default_run):
    f1, f2 = default_run.plate["dominant_modes_hz"]
    assert f1 == pytest.approx(PAPER_F1_HZ, rel=5e-3)
    assert f2 == pytest.approx(PAPER_F2_HZ, rel=5e-3)
    for result in default_run.robot_results:
        peak1, peak2 = result["band_peaks_hz"]
        # A 15 s periodogram of a lightly damped mode peaks within a few half-power widths.
        assert abs(peak1 - f1) < 0.5
        assert abs(peak2 - f2) < 1.0


def test_onboard_band_records_match_the_float64_reference(default_run):
    for result, trace in zip(default_run.robot_results, default_run.traces):
        assert min(result["band_snr_db"]) >= 60.0
        assert result["band_peaks_hz"] == result["reference_peaks_hz"]
        for onboard, reference in zip(trace.onboard.bins, trace.reference.bins):
            assert len(onboard) == len(reference) > 200


def test_the_record_is_what_the_sensor_felt(default_run):
    trace = default_run.traces[0]
    counts = trace.samples.astype(np.float64)
    # Gravity on z: +1 g is 16384 LSB at +-2 g; the plate's vibration rides on it.
    assert np.mean(counts) == pytest.approx(16384, abs=50)
    assert 50 < np.std(counts) < 5000
    assert np.all(np.diff(trace.times_us) == 3000)


def test_metrics_carry_robot_results(tmp_path):
    assert main(["run", "--mission", "listen", "--robots", "2", "--seed", "3", "--quiet", "--out", str(tmp_path)]) == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert (metrics["robots"], metrics["seed"]) == (2, 3)
    assert metrics["plate"]["time_model"] == "continuous"
    results = metrics["robot_results"]
    assert [r["position_m"] for r in results] == [[0.5, 0.02], [0.25, 0.3]]
    for result in results:
        assert set(result) >= {"position_m", "sample_rate_hz", "band_peaks_hz", "band_snr_db"}
        assert len(result["band_peaks_hz"]) == len(result["band_snr_db"]) == 2
        assert 0 < result["data_reduction"] < 0.2


def test_same_seed_same_records():
    config = Config(mission=MissionConfig(robots=2, seed=5), firmware=FirmwareConfig(mission="listen"))
    first = run_mission(config, show_progress=False)
    second = run_mission(config, show_progress=False)
    for a, b in zip(first.traces, second.traces):
        assert np.array_equal(a.samples, b.samples)
        for x, y in zip(a.onboard.bins, b.onboard.bins):
            assert np.array_equal(x, y)
    other = run_mission(dataclasses.replace(config, mission=MissionConfig(robots=2, seed=6)),
                        show_progress=False)
    assert not np.array_equal(first.traces[0].samples, other.traces[0].samples)


def test_robots_beyond_the_position_list_stand_on_the_plate():
    config = Config(mission=MissionConfig(robots=7, duration_s=1.0),
                    firmware=updated(FirmwareConfig(mission="listen"), imu={"record_duration_ms": 200}))
    result = run_mission(config, show_progress=False)
    positions = [r["position_m"] for r in result.robot_results]
    assert positions[:5] == [[0.5, 0.02], [0.25, 0.3], [0.75, 0.3], [0.3, 0.75], [0.7, 0.7]]
    for x, y in positions[5:]:
        assert 0.05 <= x <= 0.95 and 0.05 <= y <= 0.95


def test_random_positions_keep_their_margin_in_metres_on_any_plate():
    from host.mission import robot_positions

    config = Config(mission=MissionConfig(robots=12), firmware=FirmwareConfig(mission="listen"))
    for size in ((3.0, 0.4), (0.5, 0.5)):
        xy = np.array(robot_positions(config, size))[5:]
        assert np.all(xy >= 0.05) and np.all(xy <= np.array(size) - 0.05)


def test_frozen_records_read_the_segment_from_their_start():
    """Under the paper's frozen time model a record reads the one segment from its beginning,
    whenever it starts: the record follows the segment, not absolute time."""
    from host.sim.plate import ExcitationConfig, PlateField, Scenario, solve_modes

    config = Config(mission=MissionConfig(robots=1, seed=4),
                    plate=dataclasses.replace(Config().plate, time_model="frozen"),
                    sensors=dataclasses.replace(Config().sensors, accel_noise_density_ug_rthz=0.0),
                    firmware=updated(FirmwareConfig(mission="listen"), imu={"record_duration_ms": 3000}))
    trace = run_mission(config, show_progress=False).traces[0]
    field = PlateField(solve_modes(Scenario.default(), 12), ExcitationConfig(time_model="frozen"), seed=4)
    point = np.array([[0.5, 0.02]])  # robot 0's default point
    t0_s, n = trace.times_us[0] / 1e6, len(trace.samples)
    recorded = trace.samples - trace.samples.mean()
    period_s = 0.003

    def correlation(record_start_s: float) -> float:
        segment = field.acceleration(point, t0_s, n, 1 / period_s, record_start_s=record_start_s)[:, 0]
        return float(np.corrcoef(recorded, segment)[0, 1])

    start_s = trace.record_start_us / 1e6
    assert t0_s - period_s <= start_s < t0_s
    # The segment from where the firmware started its FIFO, seen through the low-pass filter:
    # the datasheet gives the accelerometer a 2.0 ms delay at DLPF_CFG 1.
    dlpf_delay_s = 0.002
    assert correlation(start_s + dlpf_delay_s) > 0.99
    assert correlation(start_s + dlpf_delay_s + 0.001) < 0.97  # 1 ms off already shows
    assert abs(correlation(0.0)) < 0.5  # not the segment read on absolute time


def test_a_position_off_the_plate_is_refused(capsys, tmp_path):
    path = tmp_path / "m.toml"
    path.write_text("[mission]\npositions_m = [[0.5, 1.5]]\nrobots = 1\n[firmware]\nmission = \"listen\"\n")
    assert main(["run", "--config", str(path), "--quiet"]) == 2
    assert "mission.positions_m[0]: [0.5, 1.5] is off the" in capsys.readouterr().err


def test_a_bad_scenario_is_refused_with_its_key(capsys, tmp_path):
    path = tmp_path / "s.json"
    path.write_text('{"plate": {"thickness_m": -0.003}}')
    assert main(["run", "--scenario", str(path), "--quiet"]) == 2
    assert "plate.thickness_m" in capsys.readouterr().err


@pytest.mark.parametrize("faults, expected", [
    (I2cFaults(wrong_id=0x72), "FW_ERR_DEVICE_ID"),
    (I2cFaults(dead=True), "FW_ERR_NACK"),
    (I2cFaults(bus_hold=True), "FW_ERR_TIMEOUT"),
    (I2cFaults(stuck=True), "FW_ERR_DEVICE"),
])
def test_a_faulty_imu_puts_the_robot_in_its_fault_state(faults, expected):
    scheduler = Scheduler()
    swarm = Swarm(scheduler)
    hardware = RobotHardware(clock=lambda: scheduler.now_us, seed=0)
    attach_mpu6050(hardware, SyntheticSource(), np.random.default_rng(0),
                   faults=faults)
    robot = swarm.add(hardware, updated(FirmwareConfig(mission="listen"), imu={"record_duration_ms": 2000}))
    swarm.run(until_us=5_000_000)
    report = robot.firmware.report()
    assert (report.state, report.fault) == ("fault", expected)
    assert status_name(robot.status) == expected
    assert any("fault" in line.text for line in hardware.log)


def test_an_imu_that_resets_mid_record_ends_in_the_fault_state_not_a_hang():
    # A brown-out at 4 s, during the first record (3-5 s): the chip comes back asleep with its
    # FIFO off (its reset values, [RM 3]); the driver sees it at its next FIFO count.
    scheduler = Scheduler()
    swarm = Swarm(scheduler)
    hardware = RobotHardware(clock=lambda: scheduler.now_us, seed=0)
    model = attach_mpu6050(hardware, SyntheticSource(), np.random.default_rng(0))
    robot = swarm.add(hardware, updated(FirmwareConfig(mission="listen"), imu={"record_duration_ms": 2000}))
    swarm.run(until_us=4_000_000)
    assert (robot.firmware.report().state, robot.firmware.report().phase) == ("running", "record")
    model._power_on_reset(scheduler.now_us)
    swarm.run(until_us=6_000_000)  # before the record's deadline: 3 s + 2.5 s + 0.1 s
    report = robot.firmware.report()
    assert (report.state, report.fault) == ("fault", "FW_ERR_DEVICE")
    assert any("the chip reset during the record" in line.text for line in hardware.log)


def test_two_processes_give_the_same_metrics_bit_for_bit(tmp_path):
    """Same seed, same result, across interpreters too (hash randomization differs per process)."""
    import os
    import subprocess
    import sys

    outputs = []
    for run, hash_seed in enumerate(("1", "2")):
        out = tmp_path / f"run{run}"
        env = dict(os.environ, PYTHONHASHSEED=hash_seed)
        subprocess.run([sys.executable, "-m", "host.cli", "run", "--mission", "listen", "--robots", "3", "--seed", "9",
                        "--quiet", "--out", str(out)], check=True, env=env, capture_output=True)
        metrics = json.loads((out / "metrics.json").read_text())
        for key in ("wall_time_s", "wall_total_s", "realtime_factor"):
            metrics.pop(key)
        outputs.append(metrics)
    assert outputs[0] == outputs[1]
    assert len(outputs[0]["robot_results"]) == 3
