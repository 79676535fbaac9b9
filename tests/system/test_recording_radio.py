"""The radio frames of a run in its Rerun recording: sender, receivers, delivered or lost and why,
read back from the .rrd file and compared with the medium's own trace."""

from __future__ import annotations

import json

import numpy as np
import pytest
from rerun.chunk import RrdReader

from host.cli import main
from host.config import Config, FirmwareConfig, MissionConfig, updated
from host.mission import run_mission, write_run_recording
from host.mission.recording import frame_kind


def _rows(path, entity: str) -> dict[str, list]:
    """Every column of ``entity``, its chunks in file order (the columns of a chunk are its rows'
    components, aligned)."""
    columns: dict[str, list] = {}
    for chunk in RrdReader(path).stream():
        if str(chunk.entity_path) != entity:
            continue
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if not name.startswith("rerun.controls"):
                columns.setdefault(name, []).extend(batch.column(name).to_pylist())
    return columns


def small(**radio) -> Config:
    config = Config(mission=MissionConfig(robots=3, seed=3, duration_s=20),
                    firmware=updated(FirmwareConfig(mission="listen"), imu={"record_duration_ms": 1500},
                                     listen={"rounds": 2, "period_ms": 2500, "timeout_ms": 3000}))
    return updated(config, radio=radio) if radio else config


@pytest.fixture(scope="module")
def lossy_run():
    return run_mission(small(loss_model="bernoulli", loss_probability=0.3), show_progress=False,
                       frame_trace=100_000)


def _by_frame(rows: dict[str, list]) -> dict[tuple[int, int], dict]:
    """The rows keyed by (start µs, sender): a radio sends one frame at a time."""
    out = {}
    for k, t in enumerate(rows["sim_time"]):
        start_us = t // np.timedelta64(1, "us") if isinstance(t, np.timedelta64) else int(t.total_seconds() * 1e6 + 0.5)
        out[(start_us, rows["sender"][k][0])] = {name: rows[name][k] for name in rows}
    return out


def test_every_frame_is_an_event_with_its_sender_receivers_and_outcomes(lossy_run, tmp_path):
    frames = lossy_run.frames
    assert len(frames) == lossy_run.radio["frames_sent"] > 100  # the whole run fits the bound
    path = write_run_recording(lossy_run, tmp_path / "run.rrd")
    rows = _by_frame(_rows(path, "/radio/frames"))
    assert len(rows) == len(frames)
    # All three outcomes occur at loss 0.3 with collisions, and each line says so.
    assert any(f.collided for f in frames) and any(f.lost for f in frames)
    for f in frames:
        row = rows[(f.start_us, f.sender)]
        for name in ("delivered", "collided", "lost"):
            assert list(row[name]) == list(getattr(f, name))
        assert row["end_us"] == [f.end_us]
        (text,), (level,) = row["TextLog:text"], row["TextLog:level"]
        sender = "base station" if f.sender == lossy_run.robots else f"robot {f.sender}"
        assert text.startswith(f"{sender} -> {frame_kind(f.frame, lossy_run.robots)}")
        if f.collided:
            assert "collided" in text
        if f.lost:
            assert "lost" in text
        listening = len(f.delivered) + len(f.collided) + len(f.lost)
        assert level == ("INFO" if len(f.delivered) == listening else "WARN" if f.delivered else "ERROR")


def test_frames_are_arrows_from_the_sender_to_each_receiver_on_the_plate(lossy_run, tmp_path):
    path = write_run_recording(lossy_run, tmp_path / "run.rrd")
    rows = _rows(path, "/plate/radio")
    counts = [len(v) for v in rows["Arrows2D:origins"]]
    receivers = [len(f.delivered) + len(f.collided) + len(f.lost) for f in lossy_run.frames]
    assert sorted(counts) == sorted(receivers)  # one arrow per listening receiver of each frame
    colours = {c for v in rows["Arrows2D:colors"] for c in v}
    assert len(colours) == 3  # delivered, collided, lost


def test_band_record_fragments_are_named_by_message_and_index(lossy_run):
    kinds = [frame_kind(f.frame, lossy_run.robots) for f in lossy_run.frames]
    band = [k for k in kinds if k.startswith("band_record")]
    assert band and all(k.endswith("broadcast") for k in band)
    assert any(k == "ack" for k in kinds)
    assert any(k.startswith("nack") and " to robot " in k for k in kinds)
    assert any(k.startswith("position_request") and k.endswith("to base station") for k in kinds)


def test_the_trace_is_bounded_and_keeps_the_latest_frames(tmp_path):
    whole = run_mission(small(), show_progress=False, frame_trace=100_000)
    bounded = run_mission(small(), show_progress=False, frame_trace=50)
    assert len(bounded.frames) == 50
    assert [f.to_event() for f in bounded.frames] == [f.to_event() for f in whole.frames[-50:]]
    path = write_run_recording(bounded, tmp_path / "b.rrd")
    (text,), = _rows(path, "/radio/trace")["TextDocument:text"]
    assert text.startswith(f"50 of the run's {whole.radio['frames_sent']} frames")
    with pytest.raises(ValueError, match="frame_trace"):
        run_mission(small(), show_progress=False, frame_trace=-1)


def test_the_cli_recording_holds_the_radio_frames(tmp_path):
    path = tmp_path / "cli.rrd"
    toml = tmp_path / "m.toml"
    toml.write_text("[mission]\nrobots = 2\nduration_s = 20\n[firmware]\nmission = \"listen\"\n[firmware.imu]\nrecord_duration_ms = 1500\n"
                    "[firmware.listen]\nrounds = 1\n")
    assert main(["run", "--config", str(toml), "--quiet", "--rrd", str(path), "--loss", "0.1",
                 "--out", str(tmp_path)]) == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    rows = _rows(path, "/radio/frames")
    assert len(rows["TextLog:text"]) == metrics["radio"]["frames_sent"] > 20  # every frame
    assert all(end[0] > 0 for end in rows["end_us"])
