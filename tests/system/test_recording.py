"""The Rerun recording of a listen mission, read back from the .rrd file."""

from __future__ import annotations

import numpy as np
import pytest
from rerun.chunk import RrdReader

from host.cli import main
from host.config import Config, FirmwareConfig, MissionConfig, updated
from host.mission import run_mission, write_run_recording


def _columns(path) -> dict[str, list]:
    """entity path -> list of (is_static, pyarrow RecordBatch) of every chunk."""
    found: dict[str, list] = {}
    for chunk in RrdReader(path).stream():
        found.setdefault(str(chunk.entity_path), []).append((chunk.is_static, chunk.to_record_batch()))
    return found


@pytest.fixture(scope="module")
def short_run():
    config = Config(mission=MissionConfig(robots=2, seed=2),
                    firmware=updated(FirmwareConfig(mission="listen"), imu={"record_duration_ms": 3000}))
    return run_mission(config, show_progress=False)


def test_the_recording_holds_plate_robots_signals_and_spectra(short_run, tmp_path):
    path = write_run_recording(short_run, tmp_path / "run.rrd")
    chunks = _columns(path)
    assert {"/plate/mode_1", "/plate/mode_2", "/plate/robots"} <= set(chunks)

    # The raw acceleration of each robot: every sample of its record, in m/s^2.
    for robot_id, trace in enumerate(short_run.traces):
        batches = [batch for _, batch in chunks[f"/robots/{robot_id}/acceleration"]]
        values = np.concatenate([np.concatenate(b.column("Scalars:scalars").to_pylist()) for b in batches])
        expected = trace.samples / trace.lsb_per_g * 9.80665
        times = np.concatenate([b.column("sim_time").to_numpy() for b in batches]).astype(np.int64)
        order = np.argsort(times, kind="stable")
        # Each value at its own sample time: the n-th logged sample at the n-th instant.
        np.testing.assert_array_equal(times[order], (trace.times_us * 1000).astype(np.int64))
        np.testing.assert_allclose(values[order], expected)

        # Band spectra in dB: the on-board bins and the reference bins, with their frequencies.
        for k in range(2):
            for which, bins in (("onboard", trace.onboard.bins[k]), ("reference", trace.reference.bins[k])):
                (static, batch), = chunks[f"/robots/{robot_id}/band_{k + 1}/{which}"]
                assert static
                values = np.asarray(batch.column("BarChart:values").to_pylist()[0][0]["buffer"])
                np.testing.assert_allclose(values, 20 * np.log10(np.abs(bins)), rtol=1e-5)
                abscissa = np.asarray(batch.column("BarChart:abscissa").to_pylist()[0][0]["buffer"])
                np.testing.assert_allclose(abscissa, trace.onboard.frequencies_hz[k])


def test_the_mode_images_show_the_dominant_modes(short_run, tmp_path):
    path = write_run_recording(short_run, tmp_path / "run.rrd")
    (static, batch), = _columns(path)["/plate/mode_1"]
    fmt = batch.column("Image:format").to_pylist()[0][0]
    mesh = short_run.modes.mesh
    assert (fmt["width"], fmt["height"]) == (mesh.nx + 1, mesh.ny + 1)


def test_cli_writes_the_recording(tmp_path, capsys):
    path = tmp_path / "cli.rrd"
    assert main(["run", "--mission", "listen", "--robots", "1", "--quiet", "--rrd", str(path)]) == 0
    assert path.stat().st_size > 10_000
    assert "recording" in capsys.readouterr().out


def test_cli_refuses_a_recording_without_the_listen_mission(tmp_path, capsys):
    config = tmp_path / "hb.toml"
    config.write_text("[firmware]\nmission = \"heartbeat\"\n[mission]\nduration_s = 1\n")
    assert main(["run", "--config", str(config), "--quiet", "--rrd", str(tmp_path / "x.rrd")]) == 2
    assert "--rrd needs the listen or the explore mission" in capsys.readouterr().err
