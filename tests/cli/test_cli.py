"""The `swarm-emu` command line: help, version, run, config, and errors."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from host import __version__
from host.cli import main


def test_help_lists_every_subcommand(capsys):
    from host.cli import build_parser

    with pytest.raises(SystemExit) as info:
        main(["--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    commands = next(a for a in build_parser()._actions if a.dest == "command").choices
    assert set(commands) == {"run", "config", "budget", "plate", "experiment"}
    for command in commands:
        assert command in out


def test_version(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == f"swarm-emu {__version__}"


def test_a_run_that_ends_before_any_result_exits_1_and_says_why(tmp_path, capsys):
    assert main(["run", "--robots", "2", "--duration", "1", "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "no robot produced a result: robots 0-1 were still in phase sync after 1 s of simulated time" in err


def test_why_no_result_names_robots_in_the_same_state_together():
    from host.mission.results import RunResult
    reports = [{"robot_id": i, "state": "running", "phase": "record"} for i in (0, 1, 2, 5)]
    reports.insert(3, {"robot_id": 3, "state": "fault", "fault": "FW_ERR_NACK", "phase": "boot"})
    result = RunResult(robots=5, seed=0, sim_time_s=2.5, wall_time_s=1.0, realtime_factor=2.5,
                       firmware_steps=0, events=0, robot_reports=reports)
    assert result.why_no_result() == ("robots 0-2, 5 were still in phase record; robot 3 stopped on "
                                      "FW_ERR_NACK in phase boot after 2.5 s of simulated time")


def test_run_writes_metrics(tmp_path, capsys):
    assert main(["run", "--mission", "heartbeat", "--robots", "3", "--duration", "2.5", "--seed",
                 "4", "--out", str(tmp_path), "--quiet"]) == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["robots"] == 3
    assert metrics["seed"] == 4
    assert metrics["sim_time_s"] == 2.5
    assert metrics["wall_time_s"] > 0
    assert metrics["realtime_factor"] > 0
    assert "simulated time  2.500 s" in capsys.readouterr().out


def test_run_refuses_bad_values_with_the_key_named(tmp_path, capsys):
    assert main(["run", "--robots", "0", "--quiet"]) == 2
    assert "mission.robots: must be 1..100" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text("[firmware.heartbeat]\nperiod_us = 10\n")
    assert main(["run", "--config", str(bad), "--quiet"]) == 2
    assert "firmware.heartbeat.period_us: 10 is out of range" in capsys.readouterr().err


def test_config_show_prints_loadable_toml(tmp_path, capsys):
    assert main(["config", "show"]) == 0
    text = capsys.readouterr().out
    path = tmp_path / "defaults.toml"
    path.write_text(text)
    assert main(["config", "show", "--config", str(path)]) == 0
    assert capsys.readouterr().out == text


def test_console_script_runs_as_a_module():
    out = subprocess.run([sys.executable, "-m", "host.cli", "--version"], capture_output=True,
                         text=True, check=True)
    assert out.stdout.strip() == f"swarm-emu {__version__}"


def _a_directory(path):
    path.mkdir()


def _not_utf8(path):
    path.write_bytes(b'{"plate": {}}\n# caf\xe9\n')  # Latin-1, on line 2


@pytest.mark.parametrize("command", [["run", "--quiet"], ["config", "show"]])
@pytest.mark.parametrize("flag, name", [("--config", "m.toml"), ("--scenario", "s.json")])
@pytest.mark.parametrize("make, reason", [(_a_directory, "directory"), (_not_utf8, "not UTF-8")])
def test_a_file_that_cannot_be_read_is_one_line_naming_it_and_exit_2(tmp_path, capsys, command, flag,
                                                                     name, make, reason):
    path = tmp_path / name
    make(path)
    assert main([*command, flag, str(path)]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    (line,) = err.splitlines()
    assert line.startswith(f"swarm-emu: error: {path}: ") and reason in line
    if reason == "not UTF-8":
        assert "0xe9" in line and "line 2" in line


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="permissions do not bind root")
@pytest.mark.parametrize("command", [["run", "--quiet"], ["config", "show"]])
@pytest.mark.parametrize("flag, name", [("--config", "m.toml"), ("--scenario", "s.json")])
def test_an_unreadable_file_is_one_line_naming_it_and_exit_2(tmp_path, capsys, command, flag, name):
    path = tmp_path / name
    path.write_text("")
    path.chmod(0)
    assert main([*command, flag, str(path)]) == 2
    out, err = capsys.readouterr()
    (line,) = err.splitlines()
    assert out == "" and line.startswith(f"swarm-emu: error: {path}: ")
    assert "permission denied" in line.lower()


@pytest.mark.parametrize("bands, message", [
    ("count = 3", "firmware.bands.centre_mhz: 2 values for count = 3"),
    ("count = 1\ncentre_mhz = [17000]", "firmware.bands.width_mhz: 2 values for count = 1"),
    ("centre_mhz = [17000, 90000, 120000]", "firmware.bands.centre_mhz: 3 values for count = 2"),
    ("width_mhz = [10000]", "firmware.bands.width_mhz: 1 values for count = 2"),
])
def test_a_band_list_that_disagrees_with_the_count_blames_the_list(tmp_path, capsys, bands, message):
    """The list whose length is wrong is named (the first one when both are), not the count."""
    path = tmp_path / "bands.toml"
    path.write_text(f"[firmware.bands]\n{bands}\n")
    for command in (["config", "show"], ["run", "--quiet"]):
        assert main([*command, "--config", str(path)]) == 2
        out, err = capsys.readouterr()
        assert out == "" and err.splitlines() == [f"swarm-emu: error: {message}"]
