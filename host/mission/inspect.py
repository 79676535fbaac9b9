"""The inspect mission on the host: what a run needs before it starts, what its result adds.

Before the run (:func:`prepare`): the intact plate's calibration table goes into every robot's
storage (host/mission/calibration.py, as a calibration would be flashed with the robot), the
estimation's arena need is checked against the robot's arena for the scenario's grid, and each
rover gets a buffer for the D of its cells (a debug probe: the robots send their flags, not
their scores; the score map is what the experiments average).

After it (:func:`results`): host/mission/detection.py turns what the base station heard (every
sample, every map) into the float64 reference and the metrics; each rover's result gets its
map (the one the base station received; else, marked, the one in its RAM), its detection
metrics, its agreement with the host's map and its score map (z of its own D).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from host.binding import ffi, lib, status_name
from host.config import ConfigError
from host.estimation import CellGrid, detection_metrics, map_agreement, normalize_columns
from host.estimation.prior import match_modes
from host.mission.calibration import Calibration, build_calibration, intact, write_calibration
from host.mission.detection import DetectionResult, evaluate, metrics_dict, mean_metrics

REFERENCE_ROBOT = 0  # INSPECT_REFERENCE_ID


@dataclass
class InspectRun:
    """What a run of the inspect mission keeps between its start and its result."""

    calibration: Calibration
    damaged: Any  # host.estimation.ModeSet of the damaged plate's matching modes
    grid: CellGrid
    damages: list[list[tuple[int, int]]]
    d_buffers: dict[int, Any] = field(default_factory=dict)


def arena_check(firmware_config: Any, cells: int) -> None:
    """The estimation's arena need (fw_inspect_arena_bytes) against the robot's arena."""
    from host.binding.robot import c_config

    need = lib.fw_inspect_arena_bytes(c_config(firmware_config), cells)
    if need > lib.PIPELINE_ARENA_BYTES:
        raise ConfigError(
            f"firmware.inspect.tile_points: {firmware_config.inspect.tile_points} training points "
            f"per tile take {need} B of the robot's {lib.PIPELINE_ARENA_BYTES} B arena on this "
            f"{cells}-cell grid (fewer points, or a noise_floor of 2^-5 or more: the Q30 GP)")


def prepare(setup: Any, cache_dir: Any = None, progress: bool = False) -> InspectRun:
    """Calibration tables into the robots' storage, the arena check, the score-map buffers."""
    from host.mission.setup import robot_firmware_config
    from host.sim.plate import solve_modes

    config = setup.config
    scenario = setup.scenario
    intact_modes = solve_modes(intact(scenario), n_modes=config.plate.modes, cache_dir=cache_dir)
    calibration = build_calibration(intact_modes, scenario.plate, count=config.firmware.bands.count)
    grid = CellGrid.of_plate(scenario.plate)
    cells = grid.cells[0] * grid.cells[1]
    arena_check(robot_firmware_config(config, 1), cells)
    run = InspectRun(calibration, match_modes(setup.plate.modes, calibration.modes), grid,
                     [list(map(tuple, d.cells)) for d in scenario.damages])
    for index, device in enumerate(setup.devices):
        write_calibration(device.hardware, calibration)
        if index != REFERENCE_ROBOT:
            run.d_buffers[index] = setup.robots[index].firmware.inspect_d_out(cells)
    return run


def _flags_of_bitmap(bitmap: bytes, shape: tuple[int, int]) -> np.ndarray:
    nx, ny = shape
    bits = np.unpackbits(np.frombuffer(bitmap, dtype=np.uint8), bitorder="little")[:nx * ny]
    return bits.astype(bool).reshape(ny, nx).T  # cell j nx + i -> [i, j]


def _score_map(d_buffer: Any, report: dict[str, Any], shape: tuple[int, int]) -> np.ndarray | None:
    """z of the robot's own D (its pass 1, float32), as its threshold test reads it."""
    if report["passes_done"] < 1 or not report["std_d"] > 0:
        return None
    d = np.frombuffer(ffi.buffer(d_buffer), dtype=np.float32).reshape(shape)
    return (d.astype(np.float64) - report["mean_d"]) / report["std_d"]


def _rounded(a: np.ndarray) -> list:
    return np.round(a, 4).tolist()


def results(setup: Any, run: InspectRun) -> tuple[DetectionResult, dict[str, Any], list[dict[str, Any]]]:
    """The detection of a finished run: the DetectionResult (from the base station's log),
    the run's metrics to add and each robot's result."""
    config = setup.config
    settings = config.firmware.inspect
    shape = run.grid.cells
    detection = evaluate(setup.station.messages, run.calibration.modes, run.damaged, run.grid,
                         settings, run.damages)
    per_robot, robot_metrics = [], []
    for index, robot in enumerate(setup.robots):
        report = robot.firmware.inspect_report() or {}
        state = robot.firmware.report()
        entry: dict[str, Any] = {"robot_id": index,
                                 "role": "reference" if index == REFERENCE_ROBOT else "rover",
                                 "state": state.state, "fault": state.fault, "phase": state.phase}
        if index == REFERENCE_ROBOT:
            entry.update(reference_records=report.get("reference_records", 0),
                         reference_broadcasts=report.get("reference_broadcasts", 0))
            per_robot.append(entry)
            continue
        entry.update({k: report[k] for k in (
            "samples_valued", "samples_unvalued", "samples_held", "samples_dropped",
            "samples_late", "samples_used", "reference_records_heard", "tiles", "points_min",
            "points_max", "cells_flagged", "map_sent")})
        entry["samples_taken"] = report["samples_valued"] + report["samples_unvalued"]
        entry["estimation"] = status_name(report["est_status"])
        entry["estimation_s"] = ((report["est_end_us"] - report["est_start_us"]) / 1e6
                                 if report["est_end_us"] else None)
        flags = detection.robot_maps.get(index)
        entry["map_received"] = flags is not None
        if flags is None:
            bitmap = robot.firmware.inspect_flags(shape[0] * shape[1])
            flags = None if bitmap is None else _flags_of_bitmap(bitmap, shape)
        entry["map_source"] = "radio" if entry["map_received"] else ("ram" if flags is not None else None)
        if flags is not None:
            metrics = detection_metrics(flags, run.damages, shape)
            robot_metrics.append(metrics)
            entry["detection"] = metrics_dict(metrics)
            detection.robot_maps[index] = flags
            if detection.host is not None:
                entry["map_agreement"] = map_agreement(flags, detection.host.flags)
            z = _score_map(run.d_buffers[index], report, shape)
            entry["score_map"] = None if z is None else _rounded(z)
        per_robot.append(entry)
    detection.robot_metrics = {e["robot_id"]: m for e, m in
                               zip([e for e in per_robot if "detection" in e], robot_metrics)}
    added = {"detection": mean_metrics(robot_metrics, len(run.damages), detection.baseline_accuracy),
             "detection_host": detection.detection_host(),
             "mode_mac": detection.mode_mac,
             "samples_shared": len(detection.samples),
             "calibration": run.calibration.describe()}
    agreements = [e["map_agreement"]["cells_equal"] for e in per_robot if "map_agreement" in e]
    added["map_agreement_min"] = min(agreements) if agreements else None
    return detection, added, per_robot


def mode_samples(detection: DetectionResult, run: InspectRun) -> list[list[float]]:
    """Per sample heard (x_m, y_m, phi_1..phi_M): the values unit norm per mode over the
    samples, their signs those of the intact prior (what host/experiments' gp_tuning reads)."""
    s = detection.samples
    if len(s) == 0:
        return []
    pts = s.points_m
    values = normalize_columns(s.values, run.calibration.modes.values(pts))
    return np.column_stack([pts, values]).tolist()


def per_sample_figures(modes: int = 2, rate_mhz: int = 333_333, record_ms: int = 15_000,
                       centres_mhz: tuple[int, ...] = (17_000, 90_000),
                       widths_mhz: tuple[int, ...] = (10_000, 10_000)) -> dict[str, int]:
    """What a robot keeps and sends per sample (the firmware's own sizes): bytes in RAM (its
    store of the swarm's samples, struct mode_samples; the explore store's position beside
    it), the store's capacity, the sample's message and radio packets, and per slot the
    reference robot's band record (message bytes and packets)."""
    ram = 2 * (2 + modes)
    msg = lib.MSG_SAMPLE_PREFIX_BYTES + 2 * modes
    cfg = ffi.new("struct bands_config *")
    cfg.count, cfg.sample_rate_mhz = modes, rate_mhz
    for i in range(modes):
        cfg.centre_mhz[i], cfg.width_mhz[i] = centres_mhz[i], widths_mhz[i]
    samples = -(-record_ms * rate_mhz // 1_000_000)
    nfft = 1 << max(0, (samples - 1).bit_length())
    plan = ffi.new("struct bands_plan *")
    if lib.bands_plan_init(plan, cfg, nfft) != lib.FW_OK:
        raise ValueError("no band plan for these bands")
    sizes = [ffi.new("uint32_t *") for _ in range(3)]
    lib.bands_record_size(plan, *sizes)
    packed = int(sizes[0][0])  # the packed band record, as it goes on air
    band_msg = lib.MSG_BAND_RECORD_PREFIX_BYTES + packed

    def packets(n: int) -> int:
        return -(-(n + lib.FRAG_CRC_BYTES) // lib.FRAG_DATA_MAX_BYTES)

    return {"ram_bytes": ram, "explore_store_bytes": 4,
            "store_capacity": lib.MODE_SAMPLES_WORDS // (2 + modes),
            "message_bytes": msg, "packets": packets(msg),
            "air_bytes": msg + packets(msg) * (lib.FRAG_HEADER_BYTES) + lib.FRAG_CRC_BYTES,
            "reference_record_bytes": band_msg, "reference_packets": packets(band_msg)}
