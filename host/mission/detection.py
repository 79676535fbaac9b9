"""The inspect mission's detection, on the host: the float64 reference and the metrics.

The robots' results leave them by radio, as they would on the real swarm: every sample as a
MSG_TYPE_SAMPLE (position, one value per mode) and, at the end, each robot's on-board damage map
as a MSG_TYPE_DETECTION_MAP bitmap. The base station hears both (host/radio/base_station.py logs
every message it completes); this module turns what it heard into:

- ``detection_host``: the paper's pipeline in float64 (host/estimation) on the same samples:
  the global GP of the paper (no tiles), the intact plate's exact FE modes as the prior, the same
  length scales, noise ratio, combination and theta_Z as the robots;
- ``detection``: the mean over the robots of the metrics of their own maps, each robot's in its
  result, and how each map agrees with the host's (cells equal, Jaccard of the flagged cells);
- ``mode_mac``: per mode, the MAC of the sampled values against the damaged plate's FE mode at
  the same positions (host/estimation/prior.py's match_modes picks the damaged plate's modes).

Every metric's meaning is host/estimation/detection.py's: accuracy (beside
``baseline_accuracy``, the accuracy of a map that flags nothing), precision, recall, detected
(damages with at least one flagged cell), damages, cells_flagged.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from host.estimation import (CellGrid, DetectionMetrics, EstimationConfig, RbfKernel,
                             detection_metrics, estimate_damage, map_agreement, mode_mac,
                             normalize_columns)

# The keys of a detection dict in metrics.json (stable: host/experiments reads them).
DETECTION_KEYS = ("accuracy", "precision", "recall", "detected", "damages", "cells_flagged",
                  "baseline_accuracy")

NO_VALUE = -32768  # INSPECT_NO_VALUE: the mantissas of a sample without values
MAP_ENCODING_BITMAP = 0
MAP_ENCODING_RUNS = 1


@dataclass(frozen=True)
class Samples:
    """The samples the swarm shared: positions (mm, as the packets carry them) and values."""

    sender: np.ndarray       # (N,) robot id
    index: np.ndarray        # (N,) the sender's sample index
    start_us: np.ndarray     # (N,) swarm time of the record's start
    points_mm: np.ndarray    # (N, 2) int
    values: np.ndarray       # (N, M) float64

    @property
    def points_m(self) -> np.ndarray:
        return self.points_mm.astype(np.float64) / 1000.0

    def __len__(self) -> int:
        return len(self.sender)


def samples_heard(messages: Sequence[Any], modes: int) -> Samples:
    """The distinct samples among the base station's logged messages (``LoggedMessage`` with
    the parsed fields of ``host.radio.base_station.parse_message``): one per (sender, index),
    the first copy heard; samples with another mode count are left out."""
    seen: dict[tuple[int, int], tuple] = {}
    for m in messages:
        f = m.fields
        if f.get("type") != _MSG_SAMPLE or f["modes"] != modes or f["mant"][0] == NO_VALUE:
            continue  # another mode count, or a sample without values (its reference missed)
        key = (int(m.sender), int(f["sample_index"]))
        if key in seen:
            continue
        values = np.array(f["mant"][:modes], dtype=np.float64) * 2.0 ** f["exp"]
        seen[key] = (key[0], key[1], int(f["start_us"]), (int(f["x_mm"]), int(f["y_mm"])), values)
    rows = sorted(seen.values(), key=lambda r: (r[2], r[0], r[1]))
    if not rows:
        empty = np.zeros(0, dtype=np.int64)
        return Samples(empty, empty, empty, np.zeros((0, 2), dtype=np.int64), np.zeros((0, modes)))
    return Samples(np.array([r[0] for r in rows]), np.array([r[1] for r in rows]),
                   np.array([r[2] for r in rows]), np.array([r[3] for r in rows], dtype=np.int64),
                   np.stack([r[4] for r in rows]))


def maps_heard(messages: Sequence[Any], cells: tuple[int, int]) -> dict[int, np.ndarray]:
    """Each robot's detection map from its MSG_TYPE_DETECTION_MAP messages: {robot: flags (nx,
    ny) bool}. A map is taken only when its messages cover every cell of the grid (a robot may
    send it in parts); the last complete one heard wins."""
    nx, ny = cells
    parts: dict[int, dict[int, np.ndarray]] = {}
    for m in messages:
        f = m.fields
        if f.get("type") != _MSG_MAP or (f["cells_x"], f["cells_y"]) != (nx, ny):
            continue
        bits = _map_bits(f)
        if bits is None:
            continue
        parts.setdefault(int(m.sender), {})[int(f["first_cell"])] = bits
    maps = {}
    for robot, chunks in parts.items():
        flat = np.zeros(nx * ny, dtype=bool)
        covered = np.zeros(nx * ny, dtype=bool)
        for first, bits in chunks.items():
            flat[first:first + len(bits)] = bits
            covered[first:first + len(bits)] = True
        if covered.all():
            maps[robot] = flat.reshape(ny, nx).T  # cell j * nx + i -> [i, j]
    return maps


def _map_bits(fields: dict) -> np.ndarray | None:
    count = int(fields["cell_count"])
    data = fields["data"]
    if fields["encoding"] == MAP_ENCODING_BITMAP:
        bits = np.unpackbits(np.frombuffer(data, dtype=np.uint8), bitorder="little")
        return bits[:count].astype(bool)
    runs = np.frombuffer(data, dtype="<u2")
    out = np.zeros(count, dtype=bool)
    pos, flagged = 0, False
    for r in runs:
        out[pos:pos + int(r)] = flagged
        pos += int(r)
        flagged = not flagged
    return out if pos == count else None


def map_bitmap(flags: np.ndarray) -> bytes:
    """A flag map (nx, ny) as the firmware's bitmap: bit (j nx + i) % 8 of byte / 8."""
    f = np.asarray(flags, dtype=bool)
    return np.packbits(f.T.reshape(-1), bitorder="little").tobytes()


@dataclass(frozen=True)
class HostReference:
    """detection_host: the float64 map of the samples and its metrics."""

    samples: int
    index: np.ndarray   # (nx, ny) D
    z: np.ndarray
    flags: np.ndarray
    metrics: DetectionMetrics


def detection_config(settings) -> EstimationConfig:
    """host/estimation's configuration of the robots' GP (host.config's InspectConfig): l =
    length_factor l, sigma_v 1 (the mean depends only on the noise ratio), sigma_n the ratio
    sigma_n / sigma_v floored at noise_floor, as the robots take them (float32)."""
    kernels = []
    for sigma_v, length, sigma_n in settings.kernels:
        ratio = max(float(np.float32(sigma_n) / np.float32(sigma_v)), float(np.float32(settings.noise_floor)))
        l_m = round(float(np.float32(length) * np.float32(settings.length_factor)) * 1e6) / 1e6
        kernels.append(RbfKernel(1.0, l_m, float(np.float32(ratio))))
    return EstimationConfig(kernels=tuple(kernels), length_factor=1.0, noise_floor=0.0,
                            combine=settings.combine, theta_z=settings.theta_z)


def host_reference(samples: Samples, intact, grid: CellGrid, settings,
                   damages: Sequence[Sequence[tuple[int, int]]]) -> HostReference | None:
    """The global float64 GP map of ``samples`` with the intact ModeSet ``intact`` as the prior
    (None with fewer than 3 samples, as the robots)."""
    if len(samples) < 3:
        return None
    pts = samples.points_m
    prior = normalize_columns(intact.values(pts))
    values = normalize_columns(samples.values, prior)
    result = estimate_damage(pts, values, prior, intact.weights, grid, detection_config(settings))
    return HostReference(len(samples), result.index, result.z, result.flags,
                         detection_metrics(result.flags, damages, grid.cells))


def metrics_dict(m: DetectionMetrics | None) -> dict[str, Any] | None:
    return None if m is None else {k: getattr(m, k) for k in DETECTION_KEYS}


def mean_metrics(per_robot: Sequence[DetectionMetrics], damages: int,
                 baseline: float) -> dict[str, Any]:
    """The mean over the robots' maps (``robots``: how many maps it averages; 0: none came)."""
    if not per_robot:
        return {"accuracy": None, "precision": None, "recall": None, "detected": None,
                "damages": damages, "cells_flagged": None, "baseline_accuracy": baseline,
                "robots": 0}
    out: dict[str, Any] = {k: float(np.mean([getattr(m, k) for m in per_robot]))
                           for k in ("accuracy", "precision", "recall", "detected", "cells_flagged")}
    out.update(damages=damages, baseline_accuracy=baseline, robots=len(per_robot))
    return out


@dataclass
class DetectionResult:
    """What run_mission adds to a run's metrics for the inspect mission."""

    samples: Samples
    host: HostReference | None
    robot_maps: dict[int, np.ndarray]
    robot_metrics: dict[int, DetectionMetrics]
    agreement: dict[int, dict[str, float]]
    mode_mac: list[float] | None
    baseline_accuracy: float
    damages: int
    extra: dict[str, Any] = field(default_factory=dict)

    def detection(self) -> dict[str, Any]:
        return mean_metrics(list(self.robot_metrics.values()), self.damages, self.baseline_accuracy)

    def detection_host(self) -> dict[str, Any] | None:
        return metrics_dict(self.host.metrics) if self.host is not None else None


def evaluate(messages: Sequence[Any], intact, damaged, grid: CellGrid, settings,
             damages: Sequence[Sequence[tuple[int, int]]]) -> DetectionResult:
    """Everything the run's metrics say about detection, from the base station's log."""
    modes = len(intact.indices)
    samples = samples_heard(messages, modes)
    host = host_reference(samples, intact, grid, settings, damages)
    maps = maps_heard(messages, grid.cells)
    robot_metrics = {r: detection_metrics(f, damages, grid.cells) for r, f in sorted(maps.items())}
    agreement = ({r: map_agreement(f, host.flags) for r, f in sorted(maps.items())}
                 if host is not None else {})
    mac = None
    if len(samples) >= 2:
        prior = intact.values(samples.points_m)
        mac = [float(v) for v in mode_mac(normalize_columns(samples.values, prior), damaged,
                                          samples.points_m)]
    baseline = detection_metrics(np.zeros(grid.cells, dtype=bool), damages, grid.cells).baseline_accuracy
    return DetectionResult(samples, host, maps, robot_metrics, agreement, mac, baseline, len(damages))


def _msg_types() -> tuple[int, int]:
    from host.binding import lib
    return lib.MSG_TYPE_SAMPLE, lib.MSG_TYPE_DETECTION_MAP


_MSG_SAMPLE, _MSG_MAP = _msg_types()
