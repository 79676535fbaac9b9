"""Stage I (§V-A, Fig. 4): exploration over swarm size and r_t, and the GP variance it leaves.

The sweep: for each swarm size, target radius ``r_t`` and seed, one explore mission (the
robots sample, broadcast their samples, choose GP targets and drive: Algorithm 1 in the
firmware) with the paper's Stage I settings (``s_t = 10``, ``r_e = r_t + 0.1`` m,
``theta_x = 0.01`` m, ``l = 0.1`` m, ``sigma_v = 1``, ``sigma_n = 0.01``, 30 minutes). A run
gives back where and when the swarm sampled and the robots' trajectories
(:func:`run_explore`, the one function that knows the mission).

The analysis runs here, after the sweep, on what runs.jsonl holds (so it can be redone
with other times or another grid without running a mission again): the GP posterior variance
over the plate given the samples observed up to each time (:mod:`.gp_variance`), its maximum
and mean over the plate's 10 mm grid, at every ``time_step_s`` from 0 to the duration. It
writes ``exploration.csv`` (a row per run and time) and, like Fig. 4,
``exploration_heatmaps.png`` (the maximum variance over time and swarm size, averaged over
seeds, one panel per ``r_t``, contours at 0.005, 0.01, 0.02 and 0.1) and
``exploration_maps.png`` (the variance map of one swarm per ``r_t`` at ``map_time_s``, with
the robots' trajectories in white and their target radii in red).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg as sla

from host.estimation.gp import STAGE_I_KERNEL, RbfKernel
from host.experiments.gp_variance import one_blas_thread, plate_grid, variance_history
from host.experiments.plans import (MAX_SEED, check_between, check_duration, check_whole,
                                    finite, recorded)
from host.experiments.runs_log import RunRecord

EXPLORE_RUN = "host.experiments.exploration:run_explore"
"""The run function of the real sweep: one explore mission per spec."""

PAPER_ROBOTS = tuple(range(1, 11))
PAPER_R_T_M = (0.05, 0.10, 0.15)
CONTOURS = (0.005, 0.01, 0.02, 0.1)
"""Fig. 4a's contour levels of the maximum variance."""

CSV_NAME = "exploration.csv"
HEATMAPS_NAME = "exploration_heatmaps.png"
MAPS_NAME = "exploration_maps.png"
OUTPUT_NAMES = (CSV_NAME, HEATMAPS_NAME, MAPS_NAME)
CSV_COLUMNS = ("key", "robots", "r_t_m", "seed", "t_s", "samples", "max_variance",
               "mean_variance", "observed_variance")
METRICS = ("max_variance", "observed_variance")
"""What the heatmaps show: the maximum over the plate, and what the robots observe."""

TRACK_STEP_M = 0.005
"""Trajectories are kept as points at least this far apart (and each robot's last point)."""


@dataclass(frozen=True)
class ExplorationPlan:
    """The runs of a Stage I sweep (each field is the CLI flag of the same name).

    Attributes
    ----------
    robots : tuple of int
        Swarm sizes (the paper: 1 to 10).
    r_t_m : tuple of float
        Target radii ``r_t``, m (the paper: 0.05, 0.10, 0.15).
    seeds : int
        Runs per swarm size and radius; run ``k`` has seed ``first_seed + k`` (the same seeds
        for every size and radius).
    first_seed : int
    s_t : int
        Radial and angular steps of the target candidates.
    r_e_offset_m : float
        ``r_e = r_t + r_e_offset_m`` (the paper: 0.1 m).
    theta_x_m : float
        Least distance of a target from every sample, m.
    theta_sigma : float
        A target's variance must exceed this; with none left (radii doubled once) a robot's
        exploration ends. The paper gives none for Stage I, whose contours go down to 0.005;
        0.001 keeps the robots going below that (Stage II and III use 0.025).
    kernel : host.estimation.RbfKernel
        The exploration GP's fixed hyperparameters (the paper: 1, 0.1 m, 0.01).
    duration_s : float
        Simulated time of each mission, s (the paper: 30 minutes, the battery's life).
    scenario : str or None
        The plate: a scenario file or a shipped case (None: the paper's intact plate).
    run : str
        The run function (default: the explore mission, :data:`EXPLORE_RUN`).
    """

    robots: tuple[int, ...] = PAPER_ROBOTS
    r_t_m: tuple[float, ...] = PAPER_R_T_M
    seeds: int = 3
    first_seed: int = 0
    s_t: int = 10
    r_e_offset_m: float = 0.1
    theta_x_m: float = 0.01
    theta_sigma: float = 0.001
    kernel: RbfKernel = STAGE_I_KERNEL
    duration_s: float = 1800.0
    scenario: str | None = None
    run: str = EXPLORE_RUN

    def __post_init__(self) -> None:
        object.__setattr__(self, "robots", tuple(self.robots))
        object.__setattr__(self, "r_t_m", tuple(float(r) for r in self.r_t_m))
        if not self.robots or any(isinstance(n, bool) or not isinstance(n, int)
                                  or not 1 <= n <= 100 for n in self.robots):
            raise ValueError(f"--robots: swarm sizes are whole numbers 1..100, got "
                             f"{list(self.robots)}")
        if len(set(self.robots)) != len(self.robots):
            raise ValueError(f"--robots: a swarm size is listed twice in {list(self.robots)}")
        if not self.r_t_m or any(not (finite(r) and 0 < r <= 1.0) for r in self.r_t_m):
            raise ValueError(f"--r-t: radii are > 0 and at most 1 m, got {list(self.r_t_m)}")
        if len({round(r * 1e6) for r in self.r_t_m}) != len(self.r_t_m):
            raise ValueError(f"--r-t: a radius is listed twice in {list(self.r_t_m)}")
        check_whole("--seeds", self.seeds, 1, 10_000)
        check_whole("--seed", self.first_seed, 0, MAX_SEED)
        check_whole("--s-t", self.s_t, 1, 100)
        check_between("--r-e-offset", self.r_e_offset_m, 0.0, 1.0, unit=" m")
        check_between("--theta-x", self.theta_x_m, 0.0, 0.5, unit=" m")
        check_between("--theta-sigma", self.theta_sigma, 0.0, 1.0, above=True, below=True)
        check_duration(self.duration_s)

    def specs(self) -> list[dict[str, Any]]:
        """One run specification per swarm size, radius and seed (sizes outermost)."""
        runs = []
        for n in self.robots:
            for r_t in self.r_t_m:
                for k in range(self.seeds):
                    seed = self.first_seed + k
                    runs.append({
                        "key": f"robots{n:03d}-rt{r_t * 1e3:g}mm-seed{seed}",
                        "experiment": "exploration", "run": self.run, "robots": n,
                        "r_t_m": r_t, "r_e_m": round(r_t + self.r_e_offset_m, 12),
                        "s_t": self.s_t, "theta_x_m": self.theta_x_m,
                        "theta_sigma": self.theta_sigma,
                        "sigma_v": self.kernel.sigma_v, "length_m": self.kernel.length_m,
                        "sigma_n": self.kernel.sigma_n, "duration_s": self.duration_s,
                        "seed": seed, "scenario": self.scenario})
        return runs


@dataclass(frozen=True)
class AnalysisSettings:
    """How the recorded runs are analysed (each field is the CLI flag of the same name).

    Attributes
    ----------
    time_step_s : float
        The variance is evaluated every ``time_step_s`` from 0 to the duration.
    grid_m : float
        Spacing of the plate grid the variance is evaluated on (the paper's 10 mm).
    map_time_s : float
        Time of the example variance maps (Fig. 4b: 100 s).
    map_robots : int
        Swarm size of the example maps (Fig. 4b: 5; the nearest size in the sweep).
    """

    time_step_s: float = 30.0
    grid_m: float = 0.01
    map_time_s: float = 100.0
    map_robots: int = 5

    def __post_init__(self) -> None:
        if not (finite(self.time_step_s) and self.time_step_s > 0):
            raise ValueError(f"--time-step: must be > 0 s, got {self.time_step_s}")
        if not (finite(self.grid_m) and 0.001 <= self.grid_m <= 0.1):
            raise ValueError(f"--grid: the grid spacing is 0.001..0.1 m, got {self.grid_m}")
        if not (finite(self.map_time_s) and self.map_time_s >= 0):
            raise ValueError(f"--map-time: must be >= 0 s, got {self.map_time_s}")
        if not 1 <= self.map_robots <= 100:
            raise ValueError(f"--map-robots: must be 1..100, got {self.map_robots}")

    def times(self, duration_s: float) -> np.ndarray:
        """``0, step, 2 step, ...`` up to ``duration_s``, which ends the list whether or not it
        falls on a step (a run shorter than a step still shows its end)."""
        count = int(math.floor(duration_s / self.time_step_s + 1e-9))
        steps = np.arange(count + 1) * self.time_step_s
        if duration_s - steps[-1] > 1e-9 * max(duration_s, 1.0):
            steps = np.append(steps, duration_s)
        return steps


# ---- one run: the seam to the mission -----------------------------------------------------

def explore_config(spec: Mapping[str, Any]):
    """The mission configuration of one run: the explore mission with the spec's parameters.

    Raises
    ------
    host.config.ConfigError
        When this build's configuration has no such keys (no explore mission).
    """
    from host.config import config_from_mapping

    return config_from_mapping({
        "mission": {"robots": spec["robots"], "duration_s": float(spec["duration_s"]),
                    "seed": spec["seed"]},
        "firmware": {"mission": "explore", "navigation": navigation_keys(spec)}})


def navigation_keys(spec: Mapping[str, Any]) -> dict[str, Any]:
    """The ``[firmware.navigation]`` keys of an exploring run's spec (Stage I, II and III)."""
    return {"r_t_m": spec["r_t_m"], "r_e_margin_m": round(spec["r_e_m"] - spec["r_t_m"], 12),
            "s_t": spec["s_t"], "theta_x_m": spec["theta_x_m"],
            "theta_var": spec["theta_sigma"], "sigma_v": spec.get("sigma_v", 1.0),
            "length_m": spec.get("length_m", 0.1), "sigma_n": spec.get("sigma_n", 0.01)}


def run_explore(spec: dict[str, Any]) -> dict[str, Any]:
    """One explore mission from its spec: where and when the swarm sampled, and its tracks.

    The one place that knows the mission: it builds the configuration
    (:func:`explore_config`), runs the mission without a progress bar, and turns the run's
    result into :func:`run_outcome`'s dict.
    """
    from host.cli_plate import resolve_scenario
    from host.mission import run_mission

    scenario = resolve_scenario(spec["scenario"]) if spec.get("scenario") else None
    result = run_mission(explore_config(spec), scenario, show_progress=False)
    # result.samples: (t_s, robot, x_m, y_m) as the base station heard them broadcast;
    # result.trajectories: per robot (t_us, x_m, y_m, heading_rad) from the world.
    tracks = [[(t_us / 1e6, x, y) for t_us, x, y, *_ in track] for track in result.trajectories]
    return run_outcome(samples=result.samples, trajectories=tracks,
                       plate_size_m=result.scenario["plate"]["size_m"],
                       sim_time_s=result.sim_time_s, exploration=result.exploration)


def run_outcome(samples: Iterable[Sequence[float]],
                trajectories: Iterable[Iterable[Sequence[float]]],
                plate_size_m: Sequence[float], sim_time_s: float,
                exploration: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """What runs.jsonl keeps of one exploration run (a JSON object).

    Parameters
    ----------
    samples
        ``(t_s, robot, x_m, y_m)`` of each sample: when it was taken (its record complete)
        and where.
    trajectories
        Per robot, its ``(t_s, x_m, y_m)`` poses in time order; kept at least
        :data:`TRACK_STEP_M` apart (:func:`thin_track`).
    plate_size_m, sim_time_s
        The plate's size and the simulated time the run lasted.
    exploration
        The run's ``exploration`` metrics (metrics.json), kept as they are.
    """
    rows = [[round(float(t), 6), int(robot), round(float(x), 6), round(float(y), 6)]
            for t, robot, x, y in samples]
    rows.sort(key=lambda row: (row[0], row[1]))
    tracks = [[[round(float(t), 3), round(float(x), 5), round(float(y), 5)]
               for t, x, y in thin_track(track)] for track in trajectories]
    return {"samples": rows, "trajectories": tracks,
            "plate_size_m": [float(v) for v in plate_size_m], "sim_time_s": float(sim_time_s),
            "exploration": dict(exploration or {})}


def thin_track(track: Iterable[Sequence[float]],
               step_m: float = TRACK_STEP_M) -> list[tuple[float, float, float]]:
    """The poses of a track at least ``step_m`` from the previous one kept, and the last."""
    kept: list[tuple[float, float, float]] = []
    last = None
    for t, x, y in track:
        point = (float(t), float(x), float(y))
        if not kept or math.hypot(x - kept[-1][1], y - kept[-1][2]) >= step_m:
            kept.append(point)
            last = None
        else:
            last = point
    if last is not None:
        kept.append(last)
    return kept


# ---- the analysis -------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class RunCurve:
    """The variance history of one recorded run."""

    key: str
    spec: dict[str, Any]
    times_s: np.ndarray
    samples: np.ndarray
    max_variance: np.ndarray
    mean_variance: np.ndarray
    observed_variance: np.ndarray


@dataclass(frozen=True, eq=False)
class ExplorationResults:
    """The sweep's analysis: a curve per recorded run, and the runs that failed."""

    curves: list[RunCurve]
    failed: list[str]
    missing: list[str]

    def csv_text(self) -> str:
        """``exploration.csv``: a row per run and time, runs in sweep order."""
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow(CSV_COLUMNS)
        for c in self.curves:
            for t, n, vmax, vmean, vseen in zip(c.times_s, c.samples, c.max_variance,
                                                c.mean_variance, c.observed_variance):
                writer.writerow([c.key, c.spec["robots"], repr(c.spec["r_t_m"]),
                                 c.spec["seed"], repr(float(t)), int(n), repr(float(vmax)),
                                 repr(float(vmean)), repr(float(vseen))])
        return buffer.getvalue()

    def heatmap(self, r_t_m: float, robots: Sequence[int],
                metric: str = "max_variance") -> tuple[np.ndarray, np.ndarray]:
        """The mean over seeds of ``metric`` (:data:`METRICS`), ``(len(robots), T)`` (NaN
        where no run of that size finished), and the times."""
        times = self.curves[0].times_s if self.curves else np.zeros(0)
        grid = np.full((len(robots), len(times)), np.nan)
        for row, n in enumerate(robots):
            chosen = [getattr(c, metric) for c in self.curves
                      if c.spec["robots"] == n and math.isclose(c.spec["r_t_m"], r_t_m)]
            if chosen:
                grid[row] = np.mean(chosen, axis=0)
        return grid, times


def analyse(plan: ExplorationPlan, records: Mapping[str, RunRecord],
            settings: AnalysisSettings | None = None) -> ExplorationResults:
    """The variance history of every run of ``plan`` that ``records`` holds, in the plan's
    order (failed and missing runs named, not analysed)."""
    settings = settings or AnalysisSettings()
    times = settings.times(plan.duration_s)
    done, failed, missing = recorded(plan.specs(), records)
    curves = []
    with one_blas_thread():
        for _, record in done:
            result = record.result or {}
            history = run_history(result, record.spec, times, settings.grid_m)
            curves.append(RunCurve(record.key, record.spec, times, history.samples,
                                   history.max_variance, history.mean_variance,
                                   observed_history(result, record.spec, times)))
    return ExplorationResults(curves, failed, missing)


def _kernel_of(spec: Mapping[str, Any]) -> RbfKernel:
    return RbfKernel(spec["sigma_v"], spec["length_m"], spec["sigma_n"])


def _samples_of(result: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    rows = np.asarray(result.get("samples", []), dtype=np.float64).reshape(-1, 4)
    return rows[:, 2:4], rows[:, 0]


def run_history(result: Mapping[str, Any], spec: Mapping[str, Any], times_s: np.ndarray,
                grid_m: float, keep_maps: bool = False):
    """The variance history of one run's result on the plate's grid."""
    xy, t = _samples_of(result)
    x_m, y_m = plate_grid(tuple(result["plate_size_m"]), grid_m)
    return variance_history(xy, t, x_m, y_m, times_s, _kernel_of(spec), keep_maps=keep_maps)


def candidate_offsets(r_t_m: float, s_t: int) -> np.ndarray:
    """Algorithm 1's targets around a sample, ``(s_t^2, 2)``: radii ``m r_t / s_t`` and
    angles ``2 pi n / s_t``, ``m, n = 1..s_t``."""
    radii = np.arange(1, s_t + 1) / s_t * r_t_m
    angles = 2 * math.pi * np.arange(1, s_t + 1) / s_t
    return np.stack([np.outer(radii, np.cos(angles)).ravel(),
                     np.outer(radii, np.sin(angles)).ravel()], axis=1)


def observed_decisions(result: Mapping[str, Any], spec: Mapping[str, Any],
                       only: np.ndarray | None = None) -> np.ndarray:
    """What each robot saw when it chose its next target after each of its samples:
    ``(N, 3)`` rows ``(t_s, robot, variance)`` (variance NaN for samples not in ``only``,
    when given: indices into the samples in time order).

    The variance is the largest GP posterior variance over the sample's candidate targets
    (:func:`candidate_offsets`, those on the plate; 0 when none is) given the samples within
    ``r_e`` of it that had been heard by then (the swarm's, its own included): Algorithm 1's
    eq. 6 before its thresholds, in float64 with the spec's kernel (a Cholesky factor and a
    triangular solve per decision: 0.2 ms for 60 local samples and 100 targets).
    """
    from host.estimation.gp import correlation

    rows = np.asarray(result.get("samples", []), dtype=np.float64).reshape(-1, 4)
    lx, ly = result["plate_size_m"]
    kernel = _kernel_of(spec)
    offsets = candidate_offsets(spec["r_t_m"], spec["s_t"])
    heard = np.searchsorted(rows[:, 0], rows[:, 0], side="right")  # rows are in time order
    prior, noise, length = kernel.sigma_v**2, kernel.sigma_n**2, kernel.length_m
    out = np.zeros((len(rows), 3))
    out[:, :2] = rows[:, :2]
    if only is not None:
        out[:, 2] = np.nan
    for k in range(len(rows)) if only is None else np.unique(only):
        x, y = rows[k, 2:4]
        out[k, 2] = 0.0
        known = rows[:heard[k], 2:4]
        local = known[np.hypot(known[:, 0] - x, known[:, 1] - y) < spec["r_e_m"]]
        targets = rows[k, 2:4] + offsets
        targets = targets[(targets[:, 0] >= 0) & (targets[:, 0] <= lx)
                          & (targets[:, 1] >= 0) & (targets[:, 1] <= ly)]
        if not len(targets):
            continue
        a = prior * correlation(local, local, length)
        a[np.diag_indices_from(a)] += noise
        low = sla.cholesky(a, lower=True, check_finite=False)
        v = sla.solve_triangular(low, prior * correlation(local, targets, length), lower=True,
                                 check_finite=False)
        out[k, 2] = max(float(np.max(prior - np.einsum("ij,ij->j", v, v))), 0.0)
    return out


def observed_history(result: Mapping[str, Any], spec: Mapping[str, Any],
                     times_s: np.ndarray) -> np.ndarray:
    """The GP variance the robots observe at each time (Fig. 4a's "average GP variance
    observed by robots"): the mean over the robots of what each saw at its latest decision
    (:func:`observed_decisions`, made for those decisions only); a robot before its first
    decision sees the prior, ``sigma_v^2``."""
    rows = np.asarray(result.get("samples", []), dtype=np.float64).reshape(-1, 4)
    n = int(spec["robots"])
    latest = np.full((len(times_s), n), -1)         # per time and robot: its latest sample
    for robot in range(n):
        mine = np.flatnonzero(rows[:, 1] == robot)
        count = np.searchsorted(rows[mine, 0], times_s, side="right")
        latest[count > 0, robot] = mine[count[count > 0] - 1]
    prior = spec["sigma_v"] ** 2
    if not np.any(latest >= 0):  # no robot sampled (a short run, robots that faulted first)
        return np.full(len(times_s), prior)
    decisions = observed_decisions(result, spec, only=latest[latest >= 0])
    seen = np.where(latest >= 0, decisions[np.maximum(latest, 0), 2], prior)
    return seen.mean(axis=1)


def example_runs(plan: ExplorationPlan, records: Mapping[str, RunRecord],
                 settings: AnalysisSettings) -> list[RunRecord]:
    """Per radius, the first successful run of the swarm size nearest ``map_robots``."""
    size = min(plan.robots, key=lambda n: (abs(n - settings.map_robots), n))
    chosen = []
    for r_t in plan.r_t_m:
        for spec in plan.specs():
            if spec["robots"] == size and spec["r_t_m"] == r_t:
                record = records.get(spec["key"])
                if record is not None and record.ok:
                    chosen.append(record)
                    break
    return chosen


def write_outputs(out_dir: Path, plan: ExplorationPlan, records: Mapping[str, RunRecord],
                  settings: AnalysisSettings | None = None
                  ) -> tuple[ExplorationResults, list[Path]]:
    """Analyses the runs and writes exploration.csv and the two figures, each whole."""
    from host.experiments import figures
    from host.outputs import whole_file

    settings = settings or AnalysisSettings()
    results = analyse(plan, records, settings)
    out_dir = Path(out_dir)
    written = []
    path = out_dir / CSV_NAME
    with whole_file(path) as handle:
        handle.write(results.csv_text())
    written.append(path)
    written.append(figures.exploration_heatmaps(results, plan, out_dir / HEATMAPS_NAME))
    examples = example_runs(plan, records, settings)
    with one_blas_thread():
        written.append(figures.exploration_maps(examples, settings, out_dir / MAPS_NAME))
    return results, written


def check_run(plan: ExplorationPlan) -> None:
    """Refuses, before any run, a sweep on the explore mission when this build has none, and
    parameters the firmware refuses (each configuration judged as ``swarm-emu run`` does).

    Raises
    ------
    ValueError
        In one line, naming the mission or the key.
    """
    if plan.run != EXPLORE_RUN:
        return
    from host.binding.robot import MISSIONS

    if "explore" not in MISSIONS:
        raise ValueError(
            "experiment exploration runs the explore mission, which this build does not have "
            f"(its missions: {', '.join(MISSIONS)}); --run-function "
            "host.experiments.synthetic:exploration_random_walk runs synthetic walks instead "
            "(for tests)")
    check_configs(explore_config, [s for s in plan.specs() if s["seed"] == plan.first_seed])


def check_configs(config_of: Any, specs: Sequence[Mapping[str, Any]]) -> None:
    """Builds each spec's mission configuration and lets the firmware judge it."""
    from host.mission import check_firmware_config

    for spec in specs:
        check_firmware_config(config_of(spec))


def summary_table(results: ExplorationResults, plan: ExplorationPlan) -> str:
    """Text table: per radius and swarm size, at a few times, the maximum variance over the
    plate and the variance the robots observe (means over seeds)."""
    if not results.curves:
        return "no finished run to analyse"
    times = results.curves[0].times_s
    picks = sorted({int(k) for k in np.linspace(0, len(times) - 1, 5).round()})[1:]
    lines = ["maximum GP variance over the plate / observed by the robots (mean over seeds)",
             f"{'r_t (m)':>8} {'robots':>6} {'runs':>4} "
             + " ".join(f"{f'@ {times[k]:g} s':>19}" for k in picks)]
    robots = sorted(plan.robots)
    for r_t in plan.r_t_m:
        grid, _ = results.heatmap(r_t, robots)
        seen, _ = results.heatmap(r_t, robots, "observed_variance")
        for row, n in enumerate(robots):
            runs = sum(1 for c in results.curves
                       if c.spec["robots"] == n and math.isclose(c.spec["r_t_m"], r_t))
            cells = " ".join(f"{f'{grid[row, k]:.4g} / {seen[row, k]:.4g}':>19}" for k in picks)
            lines.append(f"{r_t:>8g} {n:>6d} {runs:>4d} {cells}")
    if results.failed:
        lines.append(f"({len(results.failed)} failed runs left out)")
    return "\n".join(lines)
