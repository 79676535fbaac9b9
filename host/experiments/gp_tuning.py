"""Stage II (§V-B, Table I): the estimation GP's hyperparameters per mode, from undamaged runs.

The paper runs ten missions on the intact plate with ``theta_Sigma = 0.025``, estimates the
mode values at the samples by FDD, and fits ``sigma_v``, ``sigma_n`` and ``l`` of each mode by
maximum marginal likelihood with scikit-learn (bounds ``[1e-10, 1e10]``, "run for 20
iterations", read here as 20 optimizer starts). The runs are independent draws that share the
hyperparameters, so the fit maximizes the *sum* of the runs' log marginal likelihoods.

Ours is host.estimation's fit (:func:`host.estimation.fit_stage2`: its own likelihood and
analytic gradient, every run also fitted alone for the spread); the cross-check maximizes the
same sum with scikit-learn's ``GaussianProcessRegressor.log_marginal_likelihood`` (kernel
``sigma_v^2 RBF(l) + sigma_n^2 white noise``, ``alpha = 0``) from the same number of starts
(:func:`fit_joint_sklearn`). The table says how far the two are apart.

A run (:func:`run_undamaged`, the seam to the inspect mission) gives back its sample
positions and mode values; the fits and the table are made here from runs.jsonl:
``table_i.md`` and ``table_i.csv`` (ours and scikit-learn's beside the paper's Table I) and
``gp_tuning.json`` (the fitted kernels, which ``experiment detection --kernels`` takes).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from host.estimation import (PAPER_TABLE_I, TABLE_I_BOUNDS, HyperparameterFit, RbfKernel,
                             Stage2Result, fit_stage2)
from host.experiments.gp_variance import one_blas_thread
from host.experiments.plans import InspectPlan, recorded
from host.experiments.runs_log import RunRecord
from host.experiments.tables import csv_text, markdown_table, mean_std, number

UNDAMAGED_RUN = "host.experiments.gp_tuning:run_undamaged"
"""The run function of the real sweep: one inspect mission on the intact plate."""

TABLE_MD, TABLE_CSV, FITS_JSON = "table_i.md", "table_i.csv", "gp_tuning.json"
OUTPUT_NAMES = (TABLE_MD, TABLE_CSV, FITS_JSON)


@dataclass(frozen=True)
class GpTuningPlan(InspectPlan):
    """The runs of Stage II: ``runs`` (the paper: 10) undamaged inspect missions, exploring
    down to ``theta_sigma`` (the paper: 0.025), as :class:`host.experiments.plans.InspectPlan`
    says; ``run`` is the run function (default: the inspect mission, :data:`UNDAMAGED_RUN`)."""

    run: str = UNDAMAGED_RUN

    def specs(self) -> list[dict[str, Any]]:
        """One run specification per undamaged mission."""
        return [{"key": f"undamaged-{self.excitation}-{self.estimator}-seed{seed}",
                 "experiment": "gp-tuning", "run": self.run, "scenario": None,
                 **self.mission_spec(seed)} for seed in self.seeds]


# ---- one run: the seam to the mission -----------------------------------------------------

ESTIMATION_MARGIN_S = 600.0
"""Simulated time an inspect run is given beyond its exploration, for the maps on board."""


def inspect_config(spec: Mapping[str, Any]):
    """The mission configuration of an inspect run (Stage II and III): exploration as Stage
    I's keys, then estimation with the spec's excitation and estimator.

    Raises
    ------
    host.config.ConfigError
        When this build's configuration has no such keys (no inspect mission).
    """
    from host.config import config_from_mapping

    from host.experiments.exploration import navigation_keys

    # the robots explore for the spec's duration, then estimate (the run ends when all are done)
    firmware: dict[str, Any] = {"mission": "inspect", "navigation": navigation_keys(spec),
                                "inspect": {"estimator": spec["estimator"],
                                            "explore_ms": round(float(spec["duration_s"]) * 1000)}}
    if "kernels" in spec:
        firmware["inspect"]["kernels"] = spec["kernels"]
    if "theta_z" in spec:
        firmware["inspect"]["theta_z"] = float(spec["theta_z"])
    return config_from_mapping({
        "mission": {"robots": spec["robots"],
                    "duration_s": float(spec["duration_s"]) + ESTIMATION_MARGIN_S,
                    "seed": spec["seed"]},
        "plate": {"time_model": spec["excitation"]},
        "firmware": firmware})


def run_undamaged(spec: dict[str, Any]) -> dict[str, Any]:
    """One inspect mission on the intact plate: its sample positions and mode values.

    The one place that knows the mission's result for Stage II: it runs the mission and
    hands the result to :func:`mode_samples`.
    """
    from host.mission import run_mission

    result = run_mission(inspect_config(spec), None, show_progress=False)
    points, values = mode_samples(result)
    return samples_outcome(points, values)


def mode_samples(result: Any) -> tuple[np.ndarray, np.ndarray]:
    """The sample positions ``(N, 2)`` and mode values ``(N, M)`` of an inspect run.

    Reads ``result.mode_samples``: per sample ``(x_m, y_m, phi_1, ..., phi_M)``, the values
    the swarm's estimator gave (unit norm per mode over the samples).
    """
    rows = np.asarray(result.mode_samples, dtype=np.float64)
    return rows[:, :2], rows[:, 2:]


def samples_outcome(points: np.ndarray, values: np.ndarray) -> dict[str, Any]:
    """What runs.jsonl keeps of one Stage II run."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    v = np.asarray(values, dtype=np.float64).reshape(len(p), -1)
    return {"points_m": p.tolist(), "mode_values": v.tolist()}


# ---- the cross-check: the same joint fit with scikit-learn's likelihood -------------------

def _sklearn_kernel(kernel: RbfKernel, bounds: tuple[float, float]):
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    low, high = bounds
    return (ConstantKernel(kernel.sigma_v**2, (low**2, high**2))
            * RBF(kernel.length_m, (low, high))
            + WhiteKernel(kernel.sigma_n**2, (low**2, high**2)))


def _kernel_of_theta(theta: np.ndarray) -> RbfKernel:
    """scikit-learn's log-parameters ``(log sigma_v^2, log l, log sigma_n^2)`` as a kernel."""
    return RbfKernel(math.exp(theta[0] / 2), math.exp(theta[1]), math.exp(theta[2] / 2))


def fit_joint_sklearn(points: Sequence[np.ndarray], values: Sequence[np.ndarray], *,
                      restarts: int = 20, seed: int = 0,
                      bounds: tuple[float, float] = TABLE_I_BOUNDS) -> HyperparameterFit:
    """The maximum of the summed log marginal likelihood of the runs of one mode, each run's
    likelihood and gradient from scikit-learn's ``GaussianProcessRegressor``.

    L-BFGS-B over scikit-learn's log-parameters within ``bounds``, from a start at the
    values' scale (``sigma_v`` their RMS, ``l`` = 0.2 m, ``sigma_n`` 1 % of ``sigma_v``) and
    ``restarts - 1`` seeded draws around it (``sigma_v`` within 1e-1..1e1 of the RMS, ``l``
    0.02..1 m, ``sigma_n`` 1e-6..0.3 of the RMS); the best start wins.
    """
    from scipy.optimize import minimize
    from sklearn.gaussian_process import GaussianProcessRegressor

    rms = float(np.sqrt(np.mean(np.concatenate([np.asarray(v) ** 2 for v in values])))) or 1.0
    kernel = _sklearn_kernel(RbfKernel(rms, 0.2, 0.01 * rms), bounds)
    models = [GaussianProcessRegressor(kernel, alpha=0.0, optimizer=None).fit(
        np.asarray(p, dtype=np.float64), np.asarray(v, dtype=np.float64))
        for p, v in zip(points, values, strict=True)]

    def objective(theta: np.ndarray) -> tuple[float, np.ndarray]:
        total, grad = 0.0, np.zeros(3)
        for model in models:
            value, g = model.log_marginal_likelihood(theta, eval_gradient=True,
                                                     clone_kernel=False)
            if not np.isfinite(value):
                return 1e300, np.zeros(3)
            total += value
            grad += g
        return -total, -grad

    rng = np.random.default_rng(seed)
    box = np.log([[(0.1 * rms) ** 2, (10 * rms) ** 2], [0.02, 1.0],
                  [(1e-6 * rms) ** 2, (0.3 * rms) ** 2]])
    starts = [kernel.theta] + [rng.uniform(box[:, 0], box[:, 1])
                               for _ in range(max(0, restarts - 1))]
    best = None
    with one_blas_thread():
        for start in starts:
            result = minimize(objective, np.clip(start, kernel.bounds[:, 0], kernel.bounds[:, 1]),
                              jac=True, method="L-BFGS-B", bounds=kernel.bounds)
            if best is None or result.fun < best.fun:
                best = result
    fitted = _kernel_of_theta(best.x)
    low, high = bounds
    at_bound = tuple(name for name in ("sigma_v", "length_m", "sigma_n")
                     if min(abs(math.log(getattr(fitted, name) / low)),
                            abs(math.log(getattr(fitted, name) / high))) < 1e-6)
    return HyperparameterFit(fitted, float(-best.fun), len(starts), bool(best.success), at_bound)


# ---- the analysis ---------------------------------------------------------------------------

PARAMETERS = (("sigma_v [unitless]", "sigma_v"), ("sigma_n [unitless]", "sigma_n"),
              ("l [m]", "length_m"), ("sigma_n / sigma_v", "noise_ratio"))


def _fit_json(fit: HyperparameterFit) -> dict[str, Any]:
    k = fit.kernel
    return {"sigma_v": k.sigma_v, "length_m": k.length_m, "sigma_n": k.sigma_n,
            "log_likelihood": fit.log_likelihood, "starts": fit.starts,
            "converged": fit.converged, "at_bound": list(fit.at_bound)}


@dataclass(frozen=True, eq=False)
class GpTuningResults:
    """Per mode our fit (joint and per run) and scikit-learn's joint fit; the runs used."""

    ours: Stage2Result
    sklearn: list[HyperparameterFit]
    samples: list[int]
    used: list[str]
    failed: list[str]
    missing: list[str]

    def kernels(self) -> list[list[float]]:
        """``[sigma_v, l, sigma_n]`` per mode: our joint fits (what the robots would use)."""
        return [[k.sigma_v, k.length_m, k.sigma_n] for k in self.ours.kernels]

    def disagreement(self) -> list[float]:
        """Per mode the largest relative difference of scikit-learn's hyperparameters from
        ours."""
        return [max(abs(getattr(s.kernel, a) / getattr(o.kernel, a) - 1)
                    for a in ("sigma_v", "length_m", "sigma_n"))
                for o, s in zip(self.ours.joint, self.sklearn)]

    def fits_json(self, plan: GpTuningPlan) -> str:
        data = {"kernels": self.kernels(),
                "joint": [_fit_json(f) for f in self.ours.joint],
                "per_run": [[_fit_json(f) for f in fits] for fits in self.ours.per_run],
                "scikit_learn": [_fit_json(f) for f in self.sklearn],
                "runs": self.used, "samples": self.samples, "failed": self.failed,
                "excitation": plan.excitation, "estimator": plan.estimator,
                "theta_sigma": plan.theta_sigma, "bounds": list(TABLE_I_BOUNDS)}
        return json.dumps(data, indent=2, allow_nan=False) + "\n"

    def _rows(self) -> list[tuple[str, list[tuple[float, float, float, float]], list[float]]]:
        rows = []
        for label, attr in PARAMETERS:
            per_mode = []
            for joint, runs, sk in zip(self.ours.joint, self.ours.per_run, self.sklearn):
                spread = mean_std([getattr(f.kernel, attr) for f in runs])
                per_mode.append((getattr(joint.kernel, attr), *spread,
                                 getattr(sk.kernel, attr)))
            paper = [getattr(k, attr) for k in PAPER_TABLE_I[:len(self.ours.joint)]]
            rows.append((label, per_mode, paper))
        return rows

    def markdown(self, plan: GpTuningPlan) -> str:
        """Our fit and scikit-learn's beside the paper's Table I."""
        modes = len(self.ours.joint)
        header = ["Parameter"]
        for i in range(modes):
            header += [f"ours phi_{i + 1}", f"ours phi_{i + 1}, runs alone",
                       f"scikit-learn phi_{i + 1}"]
        header += [f"paper phi_{i + 1}" for i in range(min(modes, len(PAPER_TABLE_I)))]
        header.append("bounds [min, max]")
        body = []
        for label, per_mode, paper in self._rows():
            row = [label]
            for joint, mean, std, sk in per_mode:
                row += [number(joint), f"{number(mean)} ± {number(std, 2)}", number(sk)]
            row += [number(p) for p in paper]
            row.append("" if label.startswith("sigma_n /") else
                       f"[{TABLE_I_BOUNDS[0]:g}, {TABLE_I_BOUNDS[1]:g}]")
            body.append(row)
        body.append(["log marginal likelihood (sum)"]
                    + [v for o, s in zip(self.ours.joint, self.sklearn)
                       for v in (f"{o.log_likelihood:.6g}", "", f"{s.log_likelihood:.6g}")]
                    + [""] * (min(modes, len(PAPER_TABLE_I)) + 1))
        at_bound = sorted({n for f in self.ours.joint for n in f.at_bound})
        apart = ", ".join(f"phi_{i + 1} {100 * d:.2g} %" for i, d in enumerate(self.disagreement()))
        notes = [f"Stage II: {len(self.used)} undamaged runs ({plan.excitation} excitation, "
                 f"{plan.estimator} mode values, theta_Sigma = {plan.theta_sigma:g}), "
                 f"{sum(self.samples)} samples ({min(self.samples)} to {max(self.samples)} "
                 "per run).",
                 "ours: host.estimation's maximum of the summed log marginal likelihood of the "
                 "runs (runs alone: each run fitted by itself, mean ± std); scikit-learn: the "
                 "same sum from GaussianProcessRegressor's likelihood. Largest relative "
                 f"difference of scikit-learn's hyperparameters from ours: {apart}."]
        if at_bound:
            notes.append(f"At a bound: {', '.join(at_bound)}.")
        if self.failed:
            notes.append(f"Left out: {len(self.failed)} failed runs.")
        return (f"# GP hyperparameters per mode (Table I)\n\n"
                f"{markdown_table(header, body)}\n" + "\n".join(notes) + "\n")

    def csv(self) -> str:
        header = ["parameter", "mode", "ours", "runs_mean", "runs_std", "scikit_learn",
                  "paper"]
        rows = []
        for label, per_mode, paper in self._rows():
            for i, values in enumerate(per_mode):
                rows.append([label, i + 1, *values, paper[i] if i < len(paper) else ""])
        return csv_text(header, rows)


def analyse(plan: GpTuningPlan, records: Mapping[str, RunRecord], *, restarts: int = 20,
            seed: int = 0) -> GpTuningResults:
    """Fits every mode on the plan's recorded runs (failed runs left out), ours and
    scikit-learn's, each from ``restarts`` starts.

    Raises
    ------
    ValueError
        When no run finished, or the runs disagree on the number of modes.
    """
    done, failed, missing = recorded(plan.specs(), records)
    points, values, used = [], [], []
    for spec, record in done:
        result = record.result or {}
        points.append(np.asarray(result["points_m"], dtype=np.float64).reshape(-1, 2))
        values.append(np.asarray(result["mode_values"], dtype=np.float64)
                      .reshape(len(points[-1]), -1))
        used.append(spec["key"])
    if not used:
        raise ValueError("no run of the sweep finished: nothing to fit")
    modes = {v.shape[1] for v in values}
    if len(modes) != 1:
        raise ValueError(f"the runs have different numbers of modes: {sorted(modes)}")
    with one_blas_thread():
        ours = fit_stage2(points, values, restarts=max(0, restarts - 1), seed=seed)
    sklearn = [fit_joint_sklearn(points, [v[:, i] for v in values], restarts=restarts,
                                 seed=seed) for i in range(modes.pop())]
    return GpTuningResults(ours, sklearn, [len(p) for p in points], used, failed, missing)


def write_outputs(out_dir: Path, plan: GpTuningPlan, records: Mapping[str, RunRecord], *,
                  restarts: int = 20, seed: int = 0) -> tuple[GpTuningResults, list[Path]]:
    """Fits and writes table_i.md, table_i.csv and gp_tuning.json, each whole."""
    from host.outputs import whole_file

    results = analyse(plan, records, restarts=restarts, seed=seed)
    paths = []
    for name, text in ((TABLE_MD, results.markdown(plan)), (TABLE_CSV, results.csv()),
                       (FITS_JSON, results.fits_json(plan))):
        path = Path(out_dir) / name
        with whole_file(path) as handle:
            handle.write(text)
        paths.append(path)
    return results, paths


def check_run(plan: GpTuningPlan) -> None:
    """Refuses, before any run, a sweep on the inspect mission when this build has none."""
    if plan.run == UNDAMAGED_RUN:
        from host.experiments.exploration import check_configs

        check_inspect_mission("gp-tuning")
        check_configs(inspect_config, plan.specs()[:1])


SYNTHETIC_RUNS = {"gp-tuning": "gp_tuning_draws", "detection": "detection_scores"}


def check_inspect_mission(experiment: str) -> None:
    """Refuses the inspect mission's experiments in a build without it."""
    from host.binding.robot import MISSIONS

    if "inspect" not in MISSIONS:
        raise ValueError(
            f"experiment {experiment} runs the inspect mission (issue 11), which this build "
            f"does not have (its missions: {', '.join(MISSIONS)}); --run-function "
            f"host.experiments.synthetic:{SYNTHETIC_RUNS[experiment]} runs synthetic results "
            "instead (for tests)")


def load_kernels(path: Path) -> tuple[RbfKernel, ...]:
    """The ``kernels`` of a gp_tuning.json (``[[sigma_v, l, sigma_n], ...]``), checked.

    Raises
    ------
    ValueError
        Naming the file and what is wrong with it.
    """
    from host.config import read_text_file

    text = read_text_file(Path(path), "gp-tuning result", ValueError)
    try:
        kernels = json.loads(text)["kernels"]
    except (ValueError, KeyError, TypeError):
        raise ValueError(f"{path}: not a gp_tuning.json (no \"kernels\")") from None
    if not (isinstance(kernels, list) and kernels and all(
            isinstance(k, list) and len(k) == 3 and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                and v > 0 for v in k) for k in kernels)):
        raise ValueError(f"{path}: \"kernels\" must be [[sigma_v, l, sigma_n], ...] of "
                         "positive numbers")
    return tuple(RbfKernel(*(float(v) for v in k)) for k in kernels)
