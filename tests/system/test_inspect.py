"""The inspect mission end to end: exploration, mode values on board, damage maps on board.

Short runs (records of 2 s instead of the paper's 15) on shipped damage cases, checked against
independent references: the host's float64 pipeline (host/estimation: the global GP of the
paper on the same samples, the exact intact FE modes as the prior) for every robot's map, the
damaged plate's FE modes for the shared mode values (MAC), the scenario's true damages for the
detection, and the firmware's own judgement of wrong configurations.
"""

from __future__ import annotations

import numpy as np
import pytest

from host import cli_plate
from host.binding import lib
from host.config import ConfigError, config_from_mapping
from host.estimation import detection_metrics
from host.mission import check_config, run_mission
from host.mission import inspect as inspect_mission
from host.mission.setup import build_mission

SHORT_RECORD_MS = 2000


def _config(robots=3, estimator="fdd", excitation="frozen", explore_s=60, seed=0, inspect=None,
            **sections):
    data = {"mission": {"robots": robots, "duration_s": explore_s + 120.0, "seed": seed},
            "plate": {"time_model": excitation},
            "firmware": {"mission": "inspect", "imu": {"record_duration_ms": SHORT_RECORD_MS},
                         "inspect": {"estimator": estimator, "explore_ms": explore_s * 1000,
                                     "slot_ms": SHORT_RECORD_MS + 1000, **(inspect or {})}}}
    data.update(sections)
    return config_from_mapping(data)


ROVERS = 4


@pytest.fixture(scope="module")
def frozen_fdd():
    """Frozen excitation, fdd, case 1 (two damages), a reference and four rovers for 120 s."""
    return run_mission(_config(robots=ROVERS + 1, explore_s=120), cli_plate.resolve_scenario("case01"),
                       show_progress=False)


def test_every_rover_makes_its_map_and_the_base_station_gets_it(frozen_fdd):
    r = frozen_fdd
    assert [x["role"] for x in r.robot_results] == ["reference"] + ["rover"] * ROVERS
    assert r.robot_results[0]["reference_records"] == 1  # fdd: its one record, broadcast again
    assert r.robot_results[0]["reference_broadcasts"] > 10
    for x in r.robot_results[1:]:
        assert x["state"] == "done" and x["estimation"] == "FW_OK"
        assert x["map_received"] and x["map_source"] == "radio" and x["map_sent"] == 1
        assert x["samples_unvalued"] == 0 and x["samples_taken"] >= 3
        # every robot holds the swarm's samples: the base station heard the same ones
        assert x["samples_used"] == x["samples_held"] == r.samples_shared
        assert x["tiles"] == 100
    # no step of a robot's kernels is longer than the step budget (2 ms at 48 MHz)
    assert all(rep["longest_step_cycles"] <= lib.WORK_STEP_CYCLES_MAX for rep in r.robot_reports)


def test_the_on_board_maps_agree_with_the_host_float64_reference(frozen_fdd):
    r = frozen_fdd
    assert r.detection_host is not None and r.score_map_host is not None
    assert r.map_agreement_min >= 0.99
    for x in r.robot_results[1:]:
        assert x["map_agreement"]["cells_equal"] >= 0.99
        # the robot's score map says what its flags say: z > theta_Z (the same float32 sums)
        z = np.asarray(x["score_map"])
        flags = r.detection_result.robot_maps[x["robot_id"]]
        assert z.shape == flags.shape == (100, 100)
        assert np.mean((z > 2.0) == flags) >= 0.999
        assert abs(int(flags.sum()) - r.detection_host["cells_flagged"]) <= 0.05 * flags.size


def test_frozen_fdd_mode_values_match_the_damaged_plates_modes(frozen_fdd):
    r = frozen_fdd
    assert len(r.mode_mac) == 2 and min(r.mode_mac) > 0.99
    rows = np.asarray(r.mode_samples)
    assert rows.shape == (r.samples_shared, 4)
    # unit norm per mode over the samples, positions on the plate
    np.testing.assert_allclose(np.linalg.norm(rows[:, 2:], axis=0), 1.0, rtol=1e-12)
    assert np.all((rows[:, :2] > 0) & (rows[:, :2] < 1))


def test_metrics_json_of_an_inspect_run(frozen_fdd):
    m = frozen_fdd.metrics()
    for key in ("detection", "detection_host", "mode_mac", "mode_samples", "calibration",
                "samples_shared", "map_agreement_min", "exploration"):
        assert key in m
    for key in ("accuracy", "precision", "recall", "detected", "damages", "cells_flagged",
                "baseline_accuracy"):
        assert key in m["detection"] and key in m["detection_host"]
    assert m["detection"]["robots"] == ROVERS
    assert m["detection"]["damages"] == len(frozen_fdd.scenario_spec.damages) >= 1
    # the mean over the robots is the mean of their own metrics
    per = [x["detection"]["cells_flagged"] for x in m["robot_results"][1:]]
    assert m["detection"]["cells_flagged"] == pytest.approx(np.mean(per))
    assert m["calibration"]["bytes"] <= lib.FW_NVM_STORAGE_BYTES


def test_continuous_fdd_fails_where_continuous_reference_does_not():
    """Records taken at different times under a continuous excitation are incoherent: the
    projection on the reference's one record gives no mode shape; the reference robot's record
    of the same slot does."""
    case = cli_plate.resolve_scenario("case01")
    fdd = run_mission(_config(robots=ROVERS + 1, estimator="fdd", excitation="continuous",
                              explore_s=120), case, show_progress=False)
    ref = run_mission(_config(robots=ROVERS + 1, estimator="reference", excitation="continuous",
                              explore_s=120), case, show_progress=False)
    assert fdd.samples_shared >= 20 and ref.samples_shared >= 10
    assert max(fdd.mode_mac) < 0.2
    assert min(ref.mode_mac) > 0.99
    assert ref.robot_results[0]["reference_records"] >= 10  # one per slot
    assert ref.map_agreement_min >= 0.99


def test_frozen_fdd_detects_the_damage_of_a_shipped_case(frozen_fdd):
    """The paper's settings (Table I's l halved, sigma_n / sigma_v 0.2, theta_Z = 2) find the
    damages, far better than chance."""
    r = frozen_fdd
    d = r.detection
    damaged_fraction = 1.0 - d["baseline_accuracy"]
    assert d["detected"] >= 1 and r.detection_host["detected"] >= 1
    assert d["precision"] > 4 * damaged_fraction  # 4x better than flagging at random
    assert d["recall"] > 0.3
    # the robots' metrics are their maps' against the truth
    flags = r.detection_result.robot_maps[1]
    again = detection_metrics(flags, [list(map(tuple, dm.cells)) for dm in r.scenario_spec.damages])
    assert again.precision == pytest.approx(r.robot_results[1]["detection"]["precision"])
    assert again.recall == pytest.approx(r.robot_results[1]["detection"]["recall"])


# ---- what is refused, and how -------------------------------------------------------------

def test_a_bad_estimator_name_is_refused_by_name():
    with pytest.raises(ConfigError, match="firmware.inspect.estimator"):
        _config(estimator="svd")


def test_the_inspect_mission_needs_a_reference_robot_and_a_rover():
    with pytest.raises(ConfigError, match="mission.robots: the inspect mission needs 2 robots"):
        check_config(_config(robots=1))


@pytest.mark.parametrize("inspect, field", [
    ({"kernels": [[104.4, 0.245, 4.8e-5], [40.5, -0.149, 4.6e-5]]}, "firmware.inspect.kernels"),
    ({"kernels": [[104.4, 0.245]]}, "firmware.inspect.kernels"),
    ({"kernels": [[1.0, 0.1, 0.2]] * 3}, r"firmware.inspect.kernels: one .* per band \(firmware.bands.count = 2\), got 3"),
    ({"combine": "max"}, "firmware.inspect.combine"),
    ({"slot_ms": 2200}, "firmware.inspect.slot_ms"),  # shorter than the record and 0.5 s
    ({"tile_cells": 25}, "firmware.inspect.tile_cells"),
    ({"noise_floor": 0.0}, "firmware.inspect.tile_points"),  # Q62 takes 60 points at most
])
def test_inspect_keys_out_of_range_are_refused_by_name(inspect, field):
    with pytest.raises(ConfigError, match=field):
        check_config(_config(inspect=inspect))


def test_a_run_that_ends_before_the_exploration_is_refused_naming_both_keys():
    config = config_from_mapping({"mission": {"duration_s": 30.0}, "firmware": {"mission": "inspect"}})
    with pytest.raises(ConfigError, match=r"mission.duration_s: 30 s ends before .*firmware.inspect.explore_ms = 300000"):
        check_config(config)


def test_a_gp_that_does_not_fit_the_arena_is_refused_before_the_run():
    # Table I's own noise ratio (no floor): the Q62 factor of 60 points and the map's flags and
    # scratch take more than the 16 KB arena
    config = _config(inspect={"noise_floor": 0.0, "tile_points": 60})
    with pytest.raises(ConfigError, match="firmware.inspect.tile_points: 60 training points"):
        run_mission(config, show_progress=False)
    setup = build_mission(_config(inspect={"noise_floor": 0.0, "tile_points": 48}), progress=False)
    inspect_mission.prepare(setup)  # 48 fit


def test_a_robot_without_its_calibration_table_stops_in_its_fault_state():
    config = _config(explore_s=30)
    setup = build_mission(config, progress=False)
    run = inspect_mission.prepare(setup)
    blank = b"\xff" * lib.FW_NVM_STORAGE_BYTES
    setup.devices[1].hardware.nvm_write(0, blank)  # robot 1's storage erased
    setup.swarm.run(round(config.mission.duration_s * 1e6))
    bad = setup.robots[1].firmware.report()
    assert (bad.state, bad.fault, bad.phase) == ("fault", "FW_ERR_NOT_FOUND", "estimate")
    good = setup.robots[2].firmware.report()
    assert good.state == "done" and good.fault == "FW_OK"
    assert len(run.d_buffers) == 2


def test_every_metrics_key_of_an_inspect_run_is_documented_in_the_readme(frozen_fdd):
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    m = frozen_fdd.metrics()
    for key in m:
        assert f"`{key}`" in readme, key
    for r in m["robot_results"]:
        for key in r:
            assert f"`{key}`" in readme, f"robot_results.{key}"


def test_the_cli_runs_inspect_and_writes_the_map_and_the_report(tmp_path, capsys):
    from host.cli import main

    toml = tmp_path / "short.toml"
    toml.write_text(f"[mission]\nrobots = 3\n[firmware.imu]\nrecord_duration_ms = {SHORT_RECORD_MS}\n"
                    f"[firmware.inspect]\nexplore_ms = 40000\nslot_ms = {SHORT_RECORD_MS + 1000}\n")
    out = tmp_path / "out"
    assert main(["run", "--config", str(toml), "--excitation", "frozen", "--estimator", "fdd",
                 "--scenario", "case01", "--quiet", "--out", str(out), "--rrd",
                 str(out / "run.rrd")]) == 0
    assert (out / "run.rrd").stat().st_size > 0  # the exploration's recording, as explore's
    text = capsys.readouterr().out
    assert "detection       accuracy" in text and "host reference  accuracy" in text
    for name in ("metrics.json", "damage_map.png", "report.md"):
        assert (out / name).stat().st_size > 0
    assert (out / "damage_map.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    report = (out / "report.md").read_text()
    assert "**frozen**, estimator **fdd**" in report and "| 2 | rover | done" in report
    import json

    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["config"]["firmware"]["inspect"]["estimator"] == "fdd"
    assert metrics["config"]["plate"]["time_model"] == "frozen"


def test_the_cli_refuses_an_estimator_for_another_mission(capsys):
    from host.cli import main

    assert main(["run", "--mission", "listen", "--estimator", "fdd", "--quiet"]) == 2
    assert "--estimator is the inspect mission's" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["run", "--estimator", "svd", "--quiet"])


def test_stage_iii_runs_the_inspect_mission_through_its_seam(frozen_fdd, monkeypatch):
    """host/experiments' detection plan builds an inspect configuration this build takes, and
    its run function reads every name it needs from the mission's result."""
    import host.mission
    from host.experiments.detection import DetectionPlan, run_inspect
    from host.experiments.gp_tuning import check_inspect_mission, inspect_config

    check_inspect_mission("detection")
    spec = DetectionPlan(runs=1, cases=("case01",), duration_s=120.0).specs()[0]
    config = inspect_config(spec)
    check_config(config)
    assert config.firmware.mission == "inspect" and config.firmware.inspect.estimator == "fdd"
    assert config.firmware.inspect.explore_ms == 120_000 and config.plate.time_model == "frozen"
    assert config.firmware.inspect.kernels == tuple(tuple(k) for k in spec["kernels"])
    monkeypatch.setattr(host.mission, "run_mission", lambda *a, **k: frozen_fdd)
    outcome = run_inspect(spec)
    assert len(outcome["robots"]) == ROVERS  # the reference robot makes no map
    assert outcome["host"]["detected"] == frozen_fdd.detection_host["detected"]
    assert [e["precision"] for e in outcome["robots"]] == [
        r["detection"]["precision"] for r in frozen_fdd.robot_results[1:]]


def test_what_a_robot_keeps_and_sends_per_sample_is_what_the_run_shows(frozen_fdd):
    from host.mission.inspect import per_sample_figures
    from host.radio.base_station import pack_message

    fig = per_sample_figures(record_ms=SHORT_RECORD_MS)
    sample = pack_message(lib.MSG_TYPE_SAMPLE, sample_index=1, start_us=2, x_mm=3, y_mm=4, exp=-3,
                          modes=2, mant=[1000, -2000])
    assert fig["message_bytes"] == len(sample) and fig["packets"] == 1
    assert fig["air_bytes"] <= lib.FRAG_PACKET_MAX_BYTES
    assert fig["ram_bytes"] * fig["store_capacity"] <= lib.MODE_SAMPLES_WORDS * 2
    # the reference's band records the base station heard in the run are that long
    heard = [len(m.fields["bands"]) + lib.MSG_BAND_RECORD_PREFIX_BYTES
             for m in frozen_fdd.station_messages if m.fields.get("type") == lib.MSG_TYPE_BAND_RECORD]
    assert heard and set(heard) == {fig["reference_record_bytes"]}
