"""What a run gives back, and its ``metrics.json``."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from host.outputs import whole_file


@dataclass
class RunResult:
    robots: int
    seed: int
    sim_time_s: float
    wall_time_s: float  # the simulation itself: robots, devices, plate field
    realtime_factor: float | None  # None when the run took no measurable wall time
    firmware_steps: int
    events: int
    robot_reports: list[dict[str, Any]]
    wall_total_s: float = 0.0  # setup (the plate's modes, the swarm) included
    version: str = ""
    config: dict[str, Any] = field(default_factory=dict)
    scenario: dict[str, Any] = field(default_factory=dict)
    robot_results: list[dict[str, Any]] = field(default_factory=list)
    plate: dict[str, Any] = field(default_factory=dict)
    radio: dict[str, Any] = field(default_factory=dict)  # the medium's statistics
    exploration: dict[str, Any] = field(default_factory=dict)  # explore (host.mission.exploration)
    # The listen mission's sharing (None for other missions): the fraction of the swarm's
    # records (rounds x robots) each robot holds, its own included, least and mean; the
    # largest |stamp - true time| of a record's sample 0 over every record of every robot.
    completeness_min: float | None = None
    completeness_mean: float | None = None
    sync_error_us: int | None = None
    # The inspect mission (None for other missions; host.mission.inspect): the mean over the
    # rovers of their on-board maps' metrics, the float64 reference's on the same samples,
    # per mode the MAC of the shared values against the damaged plate's FE mode, the samples
    # the base station heard with values, the calibration table, the least agreement of a
    # rover's map with the host's, and per sample (x_m, y_m, phi_1..phi_M).
    detection: dict[str, Any] | None = None
    detection_host: dict[str, Any] | None = None
    mode_mac: list[float] | None = None
    samples_shared: int | None = None
    calibration: dict[str, Any] | None = None
    map_agreement_min: float | None = None
    mode_samples: list[list[float]] | None = None
    # For recordings and experiments, not for metrics.json:
    score_map_host: list[list[float]] | None = field(default=None, repr=False)
    detection_result: Any = field(default=None, repr=False)
    intact_modes: Any = field(default=None, repr=False)
    scenario_spec: Any = field(default=None, repr=False)  # the Scenario object (report.md)
    station_messages: list[Any] = field(default_factory=list, repr=False)  # the base station's log
    traces: list[Any] = field(default_factory=list, repr=False)
    modes: Any = field(default=None, repr=False)
    samples: list[tuple[float, int, float, float]] = field(default_factory=list, repr=False)
    trajectories: list[list[tuple[int, float, float, float]]] = field(default_factory=list, repr=False)
    frames: list[Any] = field(default_factory=list, repr=False)  # the medium's FrameRecords kept
    station_xy: tuple[float, float] = field(default=(0.5, 0.5), repr=False)

    def any_result(self) -> bool:
        """True when at least one robot did its mission (listen: its band record exists; any
        other mission: it is running or done, not faulted)."""
        if self.detection is not None:
            return any("detection" in r for r in self.robot_results)
        if self.robot_results:
            return any("band_peaks_hz" in r for r in self.robot_results)
        return any(r["state"] != "fault" for r in self.robot_reports)

    def why_no_result(self) -> str:
        """What the robots were doing when the run ended (for a run without any result), robots
        in the same state named together."""
        groups: dict[tuple[bool, str], list[int]] = {}  # (still running, what) -> robot ids
        for r in self.robot_reports:
            running = r["state"] != "fault"
            what = (f"still in phase {r['phase']}" if running
                    else f"stopped on {r['fault']} in phase {r['phase']}")
            groups.setdefault((running, what), []).append(r["robot_id"])
        parts = []
        for (running, what), ids in groups.items():
            verb = ("was " if len(ids) == 1 else "were ") if running else ""
            who = f"robot {ids[0]}" if len(ids) == 1 else f"robots {_id_ranges(ids)}"
            parts.append(f"{who} {verb}{what}")
        return "; ".join(parts) + f" after {self.sim_time_s:g} s of simulated time"

    def metrics(self) -> dict[str, Any]:
        data = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                if f.name not in ("traces", "modes", "samples", "trajectories", "frames", "station_xy",
                                  "score_map_host", "detection_result", "intact_modes",
                                  "scenario_spec", "station_messages")}
        if not self.robot_results:
            data.pop("robot_results")
        if not self.exploration:
            data.pop("exploration")
        if self.detection is None:  # not the inspect mission
            for name in ("detection", "detection_host", "mode_mac", "samples_shared",
                         "calibration", "map_agreement_min", "mode_samples"):
                data.pop(name)
        if self.completeness_min is None:  # not a mission that shares records
            for name in ("completeness_min", "completeness_mean", "sync_error_us"):
                data.pop(name)
        return data


def write_metrics(result: RunResult, out_dir: Path) -> Path:
    """``out_dir``/metrics.json, written whole (replacing an earlier one)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "metrics.json"
    text = json.dumps(result.metrics(), indent=2, allow_nan=False) + "\n"
    with whole_file(path) as handle:
        handle.write(text)
    return path


def _id_ranges(ids: list[int]) -> str:
    """Robot ids as ranges: [0, 1, 2, 5] -> "0-2, 5"."""
    runs: list[list[int]] = []
    for i in sorted(ids):
        if runs and i == runs[-1][1] + 1:
            runs[-1][1] = i
        else:
            runs.append([i, i])
    return ", ".join(str(a) if a == b else f"{a}-{b}" for a, b in runs)
