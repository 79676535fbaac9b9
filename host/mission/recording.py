"""A run as a Rerun recording (see host.recording for the entity layout)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from host.binding import lib
from host.mission.results import RunResult
from host.outputs import whole_file_path
from host.sim.devices.mpu6050 import STANDARD_GRAVITY_M_S2

# The radio frames a recording holds at most (the medium's trace keeps the latest): about
# 30 MB of recording. A 5-robot listen mission sends 1,500 to 15,000 frames (loss 0 to 0.5).
RECORDING_FRAMES_MAX = 100_000
BASE_STATION_NODE = 0xFE  # the base station's node id (core/comms.h FW_BASE_STATION_ID)

_MESSAGE_NAMES = {lib.MSG_TYPE_HEARTBEAT: "heartbeat", lib.MSG_TYPE_POSITION_REQUEST: "position_request",
                  lib.MSG_TYPE_POSITION_REPLY: "position_reply", lib.MSG_TYPE_TIME_BEACON: "time_beacon",
                  lib.MSG_TYPE_BAND_RECORD: "band_record", lib.MSG_TYPE_SAMPLE: "sample",
                  lib.MSG_TYPE_NACK: "nack", lib.MSG_TYPE_DETECTION_MAP: "detection_map"}


def frame_kind(frame: Any, robots: int) -> str:
    """What a frame carries, read from its address and fragment header (swarmfw/frag.h):
    "band_record 3:48 12/78 broadcast" (the message's sender node and id, the fragment and the
    count, the destination), "nack 2:17 1/1 to robot 3", or "ack" for an auto-acknowledgement."""
    if frame.is_ack:
        return "ack"
    p = frame.payload
    if len(p) < lib.FRAG_HEADER_BYTES:
        return f"{len(p)}-byte packet"
    dest = frame.address[0] if frame.address else None
    to = ("broadcast" if dest == lib.LINK_DEST_BROADCAST else "to base station" if dest == BASE_STATION_NODE
          else f"to robot {dest}" if dest is not None and dest < robots else f"to node {dest}")
    name = _MESSAGE_NAMES.get(p[0], f"type {p[0]}")
    return f"{name} {p[1]}:{p[2]} {p[3] + 1}/{p[4]} {to}"


def write_run_recording(result: RunResult, path: Path) -> Path:
    """The listen mission as a Rerun recording (explore: host.mission.exploration's)."""
    from host.recording import PlateView, RadioTrace, RobotTrace, write_recording

    if result.exploration:
        from host.mission.exploration import write_exploration_recording

        with whole_file_path(path) as tmp:
            write_exploration_recording(result.traces[0], tmp, recording_id=f"run-seed-{result.seed}")
        return path

    modes = result.modes
    nodal = modes.nodal_values()  # (nx + 1, ny + 1, K), indexed [i, j]
    dominant = result.plate["dominant_modes"]
    plate = PlateView(size_m=(modes.mesh.lx_m, modes.mesh.ly_m),
                      mode_shapes=np.stack([nodal[:, :, k].T for k in dominant]),
                      frequencies_hz=[float(modes.frequencies_hz[k]) for k in dominant])
    traces = []
    for robot, trace in zip(result.robot_results, result.traces):
        if trace is None:
            continue
        traces.append(RobotTrace(
            robot_id=robot["robot_id"], position_m=tuple(robot["position_m"]),
            times_us=trace.times_us,
            acceleration_m_s2=trace.samples.astype(np.float64) / trace.lsb_per_g * STANDARD_GRAVITY_M_S2,
            band_frequencies_hz=trace.onboard.frequencies_hz, band_onboard=trace.onboard.bins,
            band_reference=trace.reference.bins))
    names = [f"robot {i}" for i in range(result.robots)] + ["base station"]
    positions = [tuple(r["position_m"]) for r in result.robot_results] + [tuple(result.station_xy)]
    radio = RadioTrace(names=names, positions_m=positions,
                       events=[{**f.to_event(), "kind": frame_kind(f.frame, result.robots)}
                               for f in result.frames],
                       frames_sent=int(result.radio.get("frames_sent", 0)))
    with whole_file_path(path) as tmp:
        write_recording(tmp, plate, traces, recording_id=f"run-seed-{result.seed}", radio=radio)
    return path
