"""`swarm-emu run` as a user meets it: the progress display, Ctrl-C, a damaged plate, the
metrics file's keys."""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from host.cli import main
from host.progress import Progress

README = (Path(__file__).resolve().parents[2] / "README.md").read_text()


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_in_a_log_reaches_its_end_when_the_mission_ends_early():
    out = io.StringIO()
    progress = Progress(60_000_000, "5 robots", stream=out)
    for t in range(0, 51_000_001, 1_000_000):
        progress.update(t)
    progress.finish(50_400_000)
    lines = out.getvalue().splitlines()
    assert lines[0] == "5 robots: 0% (sim 0.0 s)"
    assert lines[-2] == "5 robots: 80% (sim 48.0 s)"  # the last tenth reached
    assert lines[-1] == "5 robots: 100% (done at sim 50.4 s)"
    assert len(lines) == 10  # tenths 0 .. 8, then the end


def test_progress_on_a_terminal_redraws_one_line_and_ends_it():
    out = _Tty()
    progress = Progress(10_000_000, "2 robots", stream=out)
    progress.update(5_000_000)
    progress.finish(10_000_000)
    text = out.getvalue()
    assert text.count("\r") == 2 and text.endswith("\n") and "\n" not in text[:-1]
    assert text.rstrip("\n").split("\r")[-1].startswith("2 robots [" + "#" * 30 + "] 100.0%  sim 10.0 s")


def test_ctrl_c_exits_130_with_one_line_and_leaves_no_output(tmp_path):
    """Interrupted wherever it is (inside a HAL callback, most likely), the run says one line."""
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "host.cli", "run", "--mission", "heartbeat", "--duration",
         "600000", "--robots", "5", "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env=dict(os.environ, PYTHONUNBUFFERED="1"))
    assert proc.stderr is not None
    for line in proc.stderr:  # wait until the run is under way: its first progress line
        if line.startswith("5 robots: "):
            break
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert stderr.strip().splitlines()[-1:] == ["swarm-emu: interrupted"]
    assert "Traceback" not in stderr and len(stderr.strip().splitlines()) <= 2
    assert not (out / "metrics.json").exists()
    assert stdout == ""


def test_a_run_on_a_shipped_damaged_case_says_what_it_ran(tmp_path, capsys):
    assert main(["run", "--scenario", "case03", "--robots", "1", "--quiet", "--out",
                 str(tmp_path)]) == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert len(metrics["scenario"]["damages"]) == 3
    shipped = json.loads((Path(__file__).resolve().parents[2] / "host" / "scenarios" / "case03.json").read_text())
    assert metrics["scenario"] == shipped  # the case as its file holds it
    intact_f1 = 16.56  # DESIGN.md: the intact plate's first dominant mode
    f1 = metrics["plate"]["dominant_modes_hz"][0]
    assert f1 < intact_f1  # thinned elements lower the stiffness more than the mass
    assert f"{f1:.2f} Hz" in capsys.readouterr().out


LISTEN_TOML = """[mission]
robots = 1
duration_s = 20
seed = 3
clock_ppm = 20.0
[firmware.imu]
record_duration_ms = 1500
[firmware.listen]
rounds = 1
"""


@pytest.fixture(scope="module")
def listen_run(tmp_path_factory):
    """One short listen run of one robot, from a configuration file of non-default values, into
    a directory that holds an earlier metrics.json and recording: (out dir, metrics)."""
    config = tmp_path_factory.mktemp("listen-config") / "m.toml"
    config.write_text(LISTEN_TOML)
    out = tmp_path_factory.mktemp("listen-out")
    (out / "metrics.json").write_text('{"an": "earlier run"}\n')
    (out / "run.rrd").write_bytes(b"an earlier recording")
    assert main(["run", "--config", str(config), "--quiet", "--out", str(out), "--rrd",
                 str(out / "run.rrd")]) == 0
    return out, json.loads((out / "metrics.json").read_text())


def test_every_top_level_metrics_key_is_documented_in_the_readme(listen_run):
    _, metrics = listen_run
    for key in metrics:
        assert f"`{key}`" in README, key
    for key in metrics["robot_results"][0]:
        assert f"`{key}`" in README, f"robot_results.{key}"
    for key in metrics["robot_reports"][0]:
        assert f"`{key}`" in README, f"robot_reports.{key}"
    for key in metrics["radio"]:
        assert f"`{key}`" in README, f"radio.{key}"


def test_metrics_and_the_recording_replace_earlier_ones_whole(listen_run):
    """The earlier files are replaced, no temporary file is left beside them, and each new one
    is whole: the JSON parses, the recording reads to its end with the plate and the robot in."""
    from rerun.chunk import RrdReader

    out, metrics = listen_run
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "run.rrd"]
    assert "an" not in metrics and metrics["robots"] == 1
    entities = {str(chunk.entity_path) for chunk in RrdReader(out / "run.rrd").stream()}
    assert {"/plate/robots", "/robots/0/acceleration"} <= entities


def test_metrics_record_the_version_configuration_and_scenario_that_ran(listen_run):
    """The configuration reloads into the Config the file gave (written out here, not read
    through the loader); the scenario is the default plate's, as a scenario file holds it."""
    from host import __version__
    from host.config import Config, FirmwareConfig, MissionConfig, config_from_mapping, updated
    from host.sim.plate import Scenario

    _, metrics = listen_run
    assert metrics["version"] == __version__
    ran = Config(mission=MissionConfig(robots=1, duration_s=20.0, seed=3, clock_ppm=20.0),
                 firmware=updated(FirmwareConfig(), imu={"record_duration_ms": 1500},
                                  listen={"rounds": 1}))
    assert config_from_mapping(metrics["config"]) == ran
    assert metrics["scenario"] == json.loads(json.dumps(Scenario.default().to_dict()))
    assert Scenario.from_dict(metrics["scenario"]) == Scenario.default()


def test_clipped_samples_are_counted_and_reported(capsys):
    """A plate shaken harder than the accelerometer's +-2 g: the record's clipped samples (at
    the int16 ends, [RM] 4.17) are counted against the samples themselves and named."""
    import dataclasses

    import numpy as np

    from host.config import Config, FirmwareConfig, MissionConfig, PlateConfig, updated
    from host.mission import format_summary, run_mission

    config = Config(mission=MissionConfig(robots=1, duration_s=30.0),
                    plate=PlateConfig(excitation_psd_m2_s3=0.3),
                    firmware=updated(FirmwareConfig(), listen={"rounds": 1},
                                     imu={"record_duration_ms": 3000}))
    result = run_mission(config, show_progress=False)
    (r,), (trace,) = result.robot_results, result.traces
    expected = int(np.count_nonzero(np.abs(trace.samples.astype(int) + 0.5) > 32767))
    assert r["clipped_samples"] == expected > 0
    assert (f"robot 0: {expected} of {r['samples']} samples clipped at the accelerometer's full "
            "scale") in format_summary(result)
    calm = run_mission(dataclasses.replace(config, plate=PlateConfig()), show_progress=False)
    assert calm.robot_results[0]["clipped_samples"] == 0
    assert "clipped" not in format_summary(calm)


def test_a_faulted_robot_shows_its_last_log_lines():
    from host.config import Config, MissionConfig
    from host.mission.runner import FAULT_LOG_LINES, robot_report
    from host.mission.setup import build_mission
    from host.mission import format_summary, run_mission
    from host.sim.devices.faults import I2cFaults

    setup = build_mission(Config(mission=MissionConfig(robots=1, duration_s=1.0)), progress=False)
    setup.devices[0].imu.faults = I2cFaults(dead=True)
    setup.swarm.run(1_000_000)
    report = robot_report(0, setup)
    log = setup.devices[0].hardware.log
    assert report["state"] == "fault" and 0 < len(report["last_log"]) <= FAULT_LOG_LINES
    assert report["last_log"] == [f"[{line.time_us / 1e6:.6f} s] {line.text}"
                                  for line in log[-FAULT_LOG_LINES:]]
    assert report["last_log"][-1].endswith("robot 0: fault -4 in phase imu_boot, stopped")
    result = run_mission(Config(mission=MissionConfig(robots=1, duration_s=1.0)), show_progress=False)
    result.robot_reports[0] = report
    text = format_summary(result).splitlines()
    at = text.index("robot 0: fault FW_ERR_NACK in phase imu_boot; its last log lines:")
    assert text[at + 1:at + 1 + len(log)] == [f"    {line}" for line in report["last_log"]]
