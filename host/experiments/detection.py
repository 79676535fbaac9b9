"""Stage III (§V-C, Table II, Fig. 5): damage detection over the damage cases.

The sweep: for each case and run, one inspect mission (explore, estimate the mode values,
their GP, the curvature change against the intact prior, the damage score z, the cells over
``theta_Z``) with the paper's settings (5 robots, ``r_t = 0.15`` m, Table I's kernels with
their length scales halved on board, ``theta_Z = 2``) under the chosen excitation time model
and estimator. A run (:func:`run_inspect`, the seam to the mission) gives back each robot's
detection metrics, which of the case's damages it detected, and the mean z map over the
robots; with the host's float64 estimate on the same samples when the mission makes one.

The tables are made here from runs.jsonl (``source``: the robots' own estimates, each robot of
each run an entry, or the host's, one per run): ``table.md`` and ``table.csv`` like Table II
(per case accuracy, precision and recall as mean ± std over the entries, in percent, and
detected / damages; then the overall row: the mean ± std of the case means, as the paper's
numbers show it was made, and the detected damages summed) and ``fig5.png`` (per case the mean
z map over its entries, true damages outlined in green, the intact plate's zero-mode lines
dotted). A damage counts as detected in a case when at least half of the case's entries
detected it; ``detected_mean`` in table.csv is the mean count.
"""

from __future__ import annotations

import base64
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from host.estimation import PAPER_TABLE_I, PAPER_THETA_Z, DetectionMetrics, RbfKernel
from host.experiments.gp_tuning import check_inspect_mission, inspect_config
from host.experiments.plans import InspectPlan, check_between, recorded
from host.experiments.runs_log import RunRecord
from host.experiments.tables import csv_text, markdown_table, mean_std, percent

INSPECT_RUN = "host.experiments.detection:run_inspect"
"""The run function of the real sweep: one inspect mission on a damage case."""

PAPER_CASES = tuple(f"case{i:02d}" for i in range(1, 11))
METRICS = tuple(DetectionMetrics.__dataclass_fields__)
"""The metrics of a detection (host.estimation.DetectionMetrics's, metrics.json's)."""
SOURCES = ("robots", "host")
PAPER_OVERALL = {"accuracy": (0.97, 0.01), "precision": (0.45, 0.20), "recall": (0.73, 0.19),
                 "detected": (15, 22)}
"""Table II's overall row."""

TABLE_MD, TABLE_CSV, FIG5 = "table.md", "table.csv", "fig5.png"
OUTPUT_NAMES = (TABLE_MD, TABLE_CSV, FIG5)


@dataclass(frozen=True)
class DetectionPlan(InspectPlan):
    """The runs of Stage III: ``runs`` inspect missions (the paper: 100) on each case, as
    :class:`host.experiments.plans.InspectPlan` says (each field is the CLI flag of the same
    name).

    Attributes
    ----------
    cases : tuple of str
        Scenario names (shipped cases ``case01`` .. ``case10``, or files); every case runs the
        same seeds.
    kernels : tuple of host.estimation.RbfKernel
        The estimation GP's kernel per mode before the on-board halving of ``l`` (default:
        Table I; ``--kernels gp_tuning.json`` for Stage II's fit).
    theta_z : float
        The z-score threshold.
    run : str
        The run function (default: the inspect mission, :data:`INSPECT_RUN`).
    """

    cases: tuple[str, ...] = PAPER_CASES
    kernels: tuple[RbfKernel, ...] = PAPER_TABLE_I
    theta_z: float = PAPER_THETA_Z
    run: str = INSPECT_RUN

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "cases", tuple(self.cases))
        object.__setattr__(self, "kernels", tuple(self.kernels))
        if not self.cases:
            raise ValueError("--cases: at least one case")
        if len(set(self.cases)) != len(self.cases):
            raise ValueError(f"--cases: a case is listed twice in {list(self.cases)}")
        check_between("--theta-z", self.theta_z, 0.0, math.inf, above=True)

    @property
    def label(self) -> str:
        return f"{self.excitation}-{self.estimator}"

    def specs(self) -> list[dict[str, Any]]:
        """One run specification per case and seed (cases outermost)."""
        return [{"key": f"{Path(case).stem}-{self.label}-seed{seed}", "experiment": "detection",
                 "run": self.run, "scenario": case,
                 "kernels": [[k.sigma_v, k.length_m, k.sigma_n] for k in self.kernels],
                 "theta_z": self.theta_z, **self.mission_spec(seed)}
                for case in self.cases for seed in self.seeds]


# ---- z maps in JSON -------------------------------------------------------------------------

def encode_map(values: np.ndarray) -> dict[str, Any]:
    """A ``(n_x, n_y)`` map as JSON: float32 little-endian, base64 (40 KB of z per 100 x 100
    cells become 53 KB of text instead of about 200 KB of decimals)."""
    v = np.asarray(values, dtype="<f4")
    if v.ndim != 2:
        raise ValueError(f"a map is (n_x, n_y), got shape {v.shape}")
    return {"shape": list(v.shape), "dtype": "float32-le",
            "data": base64.b64encode(np.ascontiguousarray(v).tobytes()).decode("ascii")}


def decode_map(data: Mapping[str, Any]) -> np.ndarray:
    """The map :func:`encode_map` made (float64).

    Raises
    ------
    ValueError
        When ``data`` is not such a map.
    """
    try:
        shape = tuple(int(n) for n in data["shape"])
        raw = base64.b64decode(data["data"], validate=True)
        if data["dtype"] != "float32-le" or len(shape) != 2 or len(raw) != 4 * shape[0] * shape[1]:
            raise ValueError
    except (KeyError, TypeError, ValueError):
        raise ValueError("not a map encoded by host.experiments.detection.encode_map") from None
    return np.frombuffer(raw, dtype="<f4").reshape(shape).astype(np.float64)


# ---- one run: the seam to the mission -----------------------------------------------------

def run_inspect(spec: dict[str, Any]) -> dict[str, Any]:
    """One inspect mission on the spec's case: its detection, per robot and on the host.

    The one place that knows the mission's result for Stage III: it runs the mission and
    hands the result to :func:`detection_outcome`.
    """
    from host.cli_plate import resolve_scenario
    from host.mission import run_mission

    scenario = resolve_scenario(spec["scenario"])
    config = inspect_config(spec)
    result = run_mission(config, scenario, show_progress=False)
    damages = [list(d.cells) for d in scenario.damages]
    # the rovers that made a map (robot 0 is the mission's stationary reference: no map)
    robots = [(r["detection"], np.asarray(r["score_map"])) for r in result.robot_results
              if r.get("detection") is not None and r.get("score_map") is not None]
    host = result.detection_host if getattr(result, "detection_host", None) else None
    return detection_outcome(robots, damages,
                             None if host is None else (host, np.asarray(result.score_map_host)),
                             theta_z=spec.get("theta_z", PAPER_THETA_Z))


def damage_detected(flags: np.ndarray, damages: Sequence[Sequence[Sequence[int]]]) -> list[bool]:
    """Per damage: whether one of its cells is flagged (§V-C: detected)."""
    f = np.asarray(flags, dtype=bool)
    out = []
    for cells in damages:
        c = np.asarray(cells, dtype=int).reshape(-1, 2)
        out.append(bool(np.any(f[c[:, 0], c[:, 1]])))
    return out


def detection_outcome(robots: Sequence[tuple[Mapping[str, Any], np.ndarray]],
                      damages: Sequence[Sequence[Sequence[int]]],
                      host: tuple[Mapping[str, Any], np.ndarray] | None = None,
                      theta_z: float = PAPER_THETA_Z) -> dict[str, Any]:
    """What runs.jsonl keeps of one Stage III run (a JSON object).

    Parameters
    ----------
    robots
        Per robot that estimated: its detection metrics (the keys of :data:`METRICS`) and its
        ``(n_x, n_y)`` z map.
    damages
        The case's damages, each its ``(i, j)`` cells.
    host
        The host's float64 estimate on the same samples, when there is one.
    theta_z
        The threshold the flags of the per-damage detection come from.
    """
    def entry(metrics: Mapping[str, Any], z: np.ndarray) -> dict[str, Any]:
        missing = [k for k in METRICS if k not in metrics]
        if missing:
            raise ValueError(f"the detection metrics lack {', '.join(missing)}")
        out = {k: metrics[k] for k in METRICS}
        out["damage_detected"] = damage_detected(np.asarray(z) > theta_z, damages)
        return out

    result: dict[str, Any] = {"robots": [entry(m, z) for m, z in robots]}
    if robots:
        result["score_map"] = encode_map(np.mean([np.asarray(z) for _, z in robots], axis=0))
    if host is not None:
        result["host"] = entry(*host)
        result["host_score_map"] = encode_map(host[1])
    return result


# ---- the analysis ---------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class CaseSummary:
    """One case's row of Table II and its Fig. 5 panel."""

    case: str
    entries: int
    runs: int
    mean: dict[str, float]
    std: dict[str, float]
    damage_rates: list[float]
    score_map: np.ndarray | None

    @property
    def detected(self) -> int:
        """Damages detected by at least half of the case's entries."""
        return sum(rate >= 0.5 for rate in self.damage_rates)

    @property
    def damages(self) -> int:
        return len(self.damage_rates)


@dataclass(frozen=True, eq=False)
class DetectionResults:
    cases: list[CaseSummary]
    source: str
    failed: list[str]
    missing: list[str]

    def overall(self) -> dict[str, tuple[float, float]]:
        """Mean ± std (population) of the case means, per metric."""
        return {k: mean_std([c.mean[k] for c in self.cases if c.entries]) for k in METRICS}

    def markdown(self, plan: DetectionPlan) -> str:
        header = ["Case", "Acc. (%)", "Prec. (%)", "Rec. (%)", "Detected",
                  "No-detection acc. (%)", "Cells flagged", "Entries"]
        rows = []
        for c in self.cases:
            if not c.entries:
                rows.append([c.case, "-", "-", "-", f"-/{c.damages}", "-", "-", 0])
                continue
            rows.append([c.case] + [percent(c.mean[k], c.std[k])
                                    for k in ("accuracy", "precision", "recall")]
                        + [f"{c.detected}/{c.damages}",
                           f"{100 * c.mean['baseline_accuracy']:.1f}",
                           f"{c.mean['cells_flagged']:.0f}", c.entries])
        total = self.overall()
        detected = sum(c.detected for c in self.cases)
        damages = sum(c.damages for c in self.cases)
        rows.append(["**Overall**"] + [f"**{percent(*total[k])}**"
                                       for k in ("accuracy", "precision", "recall")]
                    + [f"**{detected}/{damages}**",
                       f"**{100 * total['baseline_accuracy'][0]:.1f}**",
                       f"**{total['cells_flagged'][0]:.0f}**",
                       f"**{sum(c.entries for c in self.cases)}**"])
        paper = PAPER_OVERALL
        rows.append(["paper (Table II)"] + [percent(*paper[k]) for k in
                                            ("accuracy", "precision", "recall")]
                    + [f"{paper['detected'][0]}/{paper['detected'][1]}", "", "",
                       "100 runs per case"])
        who = ("each robot's own estimate (an entry per robot and run)" if self.source == "robots"
               else "the host's float64 estimate on the swarm's samples (an entry per run)")
        notes = [f"Stage III: {plan.excitation} excitation, {plan.estimator} estimator, "
                 f"{plan.robots} robots, theta_Z = {plan.theta_z:g}; {who}.",
                 "Per case: mean ± std over its entries. Overall: mean ± std of the case "
                 "means (population std, as Table II's overall row). Detected: damages that "
                 "at least half of a case's entries detected (a flagged cell of the damage). "
                 "No-detection acc.: the accuracy of a map that flags nothing."]
        if self.failed:
            notes.append(f"Left out: {len(self.failed)} failed runs.")
        if self.missing:
            notes.append(f"Not recorded: {len(self.missing)} runs of the sweep.")
        return (f"# Detection per damage case (Table II)\n\n{markdown_table(header, rows)}\n"
                + "\n".join(notes) + "\n")

    def csv(self) -> str:
        header = ["case", "entries", "runs"]
        for k in METRICS:
            header += [f"{k}_mean", f"{k}_std"]
        header += ["damages_detected", "damages_total", "damage_rates"]
        rows = []
        for c in self.cases:
            row: list[Any] = [c.case, c.entries, c.runs]
            for k in METRICS:
                row += [c.mean.get(k, float("nan")), c.std.get(k, float("nan"))]
            row += [c.detected, c.damages, " ".join(f"{r:.4g}" for r in c.damage_rates)]
            rows.append(row)
        total = self.overall()
        row = ["overall", sum(c.entries for c in self.cases), sum(c.runs for c in self.cases)]
        for k in METRICS:
            row += list(total[k])
        row += [sum(c.detected for c in self.cases), sum(c.damages for c in self.cases), ""]
        rows.append(row)
        return csv_text(header, rows)


def _case_damages(case: str) -> list[list[list[int]]]:
    from host.cli_plate import resolve_scenario

    return [[list(c) for c in d.cells] for d in resolve_scenario(case).damages]


def analyse(plan: DetectionPlan, records: Mapping[str, RunRecord],
            source: str = "robots") -> DetectionResults:
    """Table II's numbers and Fig. 5's maps from the plan's recorded runs.

    Raises
    ------
    ValueError
        An unknown ``source``, or a run recorded without it.
    """
    if source not in SOURCES:
        raise ValueError(f"--source: {source!r} is not one of {', '.join(SOURCES)}")
    done, failed, missing = recorded(plan.specs(), records)
    by_case: dict[str, list[RunRecord]] = {case: [] for case in plan.cases}
    for spec, record in done:
        by_case[spec["scenario"]].append(record)
    cases = []
    for case, runs in by_case.items():
        entries: list[Mapping[str, Any]] = []
        maps = []
        for record in runs:
            result = record.result or {}
            if source == "robots":
                entries += result.get("robots", [])
                if "score_map" in result:
                    maps.append(decode_map(result["score_map"]))
            else:
                if "host" not in result:
                    raise ValueError(f"run {record.key} has no host estimate (--source robots)")
                entries.append(result["host"])
                maps.append(decode_map(result["host_score_map"]))
        damages = len(_case_damages(case)) if not entries else len(entries[0]["damage_detected"])
        mean, std = {}, {}
        for k in METRICS:
            mean[k], std[k] = mean_std([float(e[k]) for e in entries])
        rates = (list(np.mean([e["damage_detected"] for e in entries], axis=0))
                 if entries and damages else [float("nan")] * damages)
        cases.append(CaseSummary(case, len(entries), len(runs), mean, std,
                                 [float(r) for r in rates],
                                 np.mean(maps, axis=0) if maps else None))
    return DetectionResults(cases, source, failed, missing)


def nodal_lines(case: str, grid: int = 101, modes: int = 2):
    """The intact plate's dominant mode shapes on a grid, for their zero lines in Fig. 5:
    ``(x_m, y_m, values (grid, grid, modes))``."""
    from host.cli_plate import resolve_scenario
    from host.sim.plate import ExcitationConfig, Scenario, energy_shares, solve_modes
    from host.sim.plate.figures import dominant_modes

    intact = Scenario(plate=resolve_scenario(case).plate)
    solved = solve_modes(intact)
    chosen = dominant_modes(energy_shares(solved, ExcitationConfig()), limit=modes)
    lx, ly = intact.plate.size_m
    x, y = np.linspace(0, lx, grid), np.linspace(0, ly, grid)
    gx, gy = np.meshgrid(x, y, indexing="ij")
    values = solved.values(np.column_stack([gx.ravel(), gy.ravel()]))[:, chosen]
    return x, y, values.reshape(grid, grid, len(chosen))


def write_outputs(out_dir: Path, plan: DetectionPlan, records: Mapping[str, RunRecord],
                  source: str = "robots", zero_mode_lines: bool = True
                  ) -> tuple[DetectionResults, list[Path]]:
    """Writes table.md, table.csv and fig5.png, each whole."""
    from host.cli_plate import resolve_scenario
    from host.experiments import figures
    from host.outputs import whole_file

    results = analyse(plan, records, source)
    paths = []
    for name, text in ((TABLE_MD, results.markdown(plan)), (TABLE_CSV, results.csv())):
        path = Path(out_dir) / name
        with whole_file(path) as handle:
            handle.write(text)
        paths.append(path)
    shown = [c for c in results.cases if c.score_map is not None]
    scenarios = {c.case: resolve_scenario(c.case) for c in shown}
    lines = {}
    if zero_mode_lines:
        plates: dict[Any, Any] = {}
        for c in shown:
            plate = scenarios[c.case].plate
            if plate not in plates:
                plates[plate] = nodal_lines(c.case)
            lines[c.case] = plates[plate]
    paths.append(figures.score_maps(
        {c.case: c.score_map for c in shown}, {c.case: _case_damages(c.case) for c in shown},
        {c.case: scenarios[c.case].plate.size_m for c in shown},
        {c.case: f"{c.case}: {c.detected}/{c.damages} detected" for c in shown},
        Path(out_dir) / FIG5, lines, plan.theta_z))
    return results, paths


def check_run(plan: DetectionPlan) -> None:
    """Refuses, before any run, a sweep on the inspect mission when this build has none, and
    cases that are no scenario."""
    from host.cli_plate import resolve_scenario

    for case in plan.cases:
        resolve_scenario(case)
    if plan.run == INSPECT_RUN:
        from host.experiments.exploration import check_configs

        check_inspect_mission("detection")
        check_configs(inspect_config, plan.specs()[:1])
