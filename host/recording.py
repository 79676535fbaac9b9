"""Rerun recordings of a mission: the plate, the robots, their signals and spectra.

Entity layout (what a user sees in the Rerun viewer, and what tests read back):

- ``plate/mode_<k>``: image of mode shape k on the node grid (diverging colours, blue < 0 < red),
  one pixel per node, x to the right, y down; ``plate/robots``: robot positions in that pixel
  space, labelled with their ids;
- ``robots/<id>/acceleration``: the raw normal acceleration the MPU6050 delivered, m/s², on the
  ``sim_time`` timeline;
- ``robots/<id>/band_<k>/onboard`` and ``.../reference``: bar charts of the band spectrum's
  magnitude in dB (abscissa: frequency in Hz), from the firmware's fixed-point pipeline and from
  the float64 reference on the same samples;
- ``radio/frames``: every radio frame the medium traced, as an event at its start on
  ``sim_time``: a text log line ("robot 3 -> broadcast band_record 3:48 12/78, 32 B:
  delivered 0 1 2, collided 4, lost base"; level INFO when every listening receiver got it,
  WARN when some lost it, ERROR when none did) and its fields (``sender``, ``kind``,
  ``end_us``, ``bytes``, and the radio indices that listened for it: ``delivered``,
  ``collided`` (lost to an overlapping frame), ``lost`` (lost to the loss model));
  ``radio/trace``: how many frames the run sent and how many the bounded trace kept;
- ``plate/radio``: the same frames as arrows from the sender to each listening receiver in
  the plate's pixel space (green delivered, red collided, orange lost).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr


@dataclass(frozen=True)
class PlateView:
    size_m: tuple[float, float]
    mode_shapes: np.ndarray  # (K, ny + 1, nx + 1) on the node grid
    frequencies_hz: Sequence[float]


@dataclass(frozen=True)
class RobotTrace:
    robot_id: int
    position_m: tuple[float, float]
    times_us: np.ndarray  # (n,) sample instants, integer µs of simulated time
    acceleration_m_s2: np.ndarray  # (n,)
    band_frequencies_hz: Sequence[np.ndarray]
    band_onboard: Sequence[np.ndarray]  # complex bins per band
    band_reference: Sequence[np.ndarray]


@dataclass(frozen=True)
class RadioTrace:
    """The radio frames of a run (host.radio.medium.FrameRecord.to_event() dicts, each with a
    ``kind`` added), the radios' names and positions by medium index, and how many frames the
    run sent in all (the trace keeps only the latest)."""

    names: Sequence[str]
    positions_m: Sequence[tuple[float, float]]
    events: Sequence[dict]
    frames_sent: int


_OUTCOME_RGB = {"delivered": (40, 180, 60), "collided": (220, 40, 40), "lost": (240, 150, 20)}


def _frame_line(event: dict, names: Sequence[str]) -> tuple[str, str]:
    def who(indices: Sequence[int]) -> str:
        return " ".join(names[i] if i < len(names) else str(i) for i in indices)

    parts = [f"{name} {who(event[name])}" for name in ("delivered", "collided", "lost") if event[name]]
    listening = sum(len(event[name]) for name in ("delivered", "collided", "lost"))
    level = "INFO" if len(event["delivered"]) == listening else "WARN" if event["delivered"] else "ERROR"
    text = (f"{names[event['sender']]} -> {event['kind']}, {event['payload_bytes']} B: "
            + (", ".join(parts) if parts else "nobody listening"))
    return text, level


def _log_radio(rec: rr.RecordingStream, radio: RadioTrace, to_px) -> None:  # type: ignore[no-untyped-def]
    events = list(radio.events)
    rec.log("radio/trace", rr.TextDocument(
        f"{len(events)} of the run's {radio.frames_sent} frames recorded (the latest)"), static=True)
    if not events:
        return
    times = np.array([e["start_us"] for e in events], dtype=np.int64).astype("timedelta64[us]")
    index = [rr.TimeColumn("sim_time", duration=times)]
    lines = [_frame_line(e, radio.names) for e in events]
    receivers = [rr.AnyValues.columns(**{name: np.array([i for e in events for i in e[name]], dtype=np.int64)})
                 .partition([len(e[name]) for e in events]) for name in ("delivered", "collided", "lost")]
    rec.send_columns(
        "radio/frames", indexes=index,
        columns=[*rr.TextLog.columns(text=[t for t, _ in lines], level=[lv for _, lv in lines]),
                 *rr.AnyValues.columns(sender=np.array([e["sender"] for e in events], dtype=np.int64),
                                       kind=[e["kind"] for e in events],
                                       end_us=np.array([e["end_us"] for e in events], dtype=np.int64),
                                       bytes=np.array([e["payload_bytes"] for e in events], dtype=np.int64)),
                 *[column for columns in receivers for column in columns]])
    px = np.array([to_px(p) for p in radio.positions_m], dtype=np.float64)
    origins, vectors, colors, lengths = [], [], [], []
    for e in events:
        n = 0
        for name in ("delivered", "collided", "lost"):
            for i in e[name]:
                origins.append(px[e["sender"]])
                vectors.append(px[i] - px[e["sender"]])
                colors.append(_OUTCOME_RGB[name])
                n += 1
        lengths.append(n)
    if origins:
        rec.send_columns("plate/radio", indexes=index,
                         columns=rr.Arrows2D.columns(origins=np.array(origins), vectors=np.array(vectors),
                                                     colors=np.array(colors, dtype=np.uint8)).partition(lengths))


def _diverging_rgb(values: np.ndarray) -> np.ndarray:
    scale = float(np.max(np.abs(values))) or 1.0
    v = np.clip(values / scale, -1.0, 1.0)
    rgb = np.empty(values.shape + (3,), dtype=np.uint8)
    rgb[..., 0] = np.where(v > 0, 255, 255 * (1 + v)).astype(np.uint8)
    rgb[..., 1] = (255 * (1 - np.abs(v))).astype(np.uint8)
    rgb[..., 2] = np.where(v < 0, 255, 255 * (1 - v)).astype(np.uint8)
    return rgb


def _db(bins: np.ndarray) -> np.ndarray:
    return 20.0 * np.log10(np.maximum(np.abs(bins), 1e-12))


def write_recording(path: Path, plate: PlateView, robots: Sequence[RobotTrace],
                    recording_id: str, radio: RadioTrace | None = None) -> Path:
    """Write the recording to ``path`` (an .rrd file) and return the path."""
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream("swarm-emu", recording_id=recording_id)
    rec.save(str(path))

    ny, nx = plate.mode_shapes.shape[1:]
    for k, shape in enumerate(plate.mode_shapes):
        rec.log(f"plate/mode_{k + 1}", rr.Image(_diverging_rgb(shape)), static=True)
        rec.log(f"plate/mode_{k + 1}/frequency", rr.TextDocument(f"{plate.frequencies_hz[k]:.2f} Hz"),
                static=True)
    def to_px(position_m: tuple[float, float]) -> tuple[float, float]:
        return ((position_m[0] / plate.size_m[0]) * (nx - 1), (position_m[1] / plate.size_m[1]) * (ny - 1))

    px = [to_px(r.position_m) for r in robots]
    rec.log("plate/robots", rr.Points2D(px, labels=[str(r.robot_id) for r in robots], radii=2.0),
            static=True)

    for robot in robots:
        rec.send_columns(
            f"robots/{robot.robot_id}/acceleration",
            indexes=[rr.TimeColumn("sim_time",
                                   duration=np.asarray(robot.times_us, dtype=np.int64).astype("timedelta64[us]"))],
            columns=rr.Scalars.columns(scalars=np.asarray(robot.acceleration_m_s2, dtype=np.float64)),
        )
        for k, freqs in enumerate(robot.band_frequencies_hz):
            base = f"robots/{robot.robot_id}/band_{k + 1}"
            rec.log(f"{base}/onboard", rr.BarChart(_db(robot.band_onboard[k]), abscissa=freqs), static=True)
            rec.log(f"{base}/reference", rr.BarChart(_db(robot.band_reference[k]), abscissa=freqs),
                    static=True)
    if radio is not None:
        _log_radio(rec, radio, to_px)
    rec.flush()
    rec.disconnect()
    return path
