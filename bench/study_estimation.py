"""The estimation study: what detects damage, with which sensor, and what fits on the robot.

    python bench/study_estimation.py [--sections all] [--seeds 3] [--floor 0.2] [--out FILE]

Sections (``--sections a,b,...``; results are markdown tables, docs/estimation.md quotes them):

``estimators``  mode MAC and value error of fdd / projection / reference under both time models
``smoother``    detection against the GP's sigma_n / sigma_v and the length factor
``detection``   the headline table: time model x estimator x noise x layout, per case
``index``       how the x and y curvatures combine
``takes``       what it takes at the datasheet's noise: density, records per site, record
                length, excitation, samples, reference bins kept, timing
``target``      settings that reach the paper's precision and recall
``firmware``    tiles against the global GP (float64 and the firmware's own Q30 GP), the
                arithmetic, the prior table, the word size of the kept mode values
``stage2``      Table I from ten undamaged runs, and what it changes in detection

Every survey is simulated once and its mode values cached (``$SWARM_EMU_CACHE/study-estimation``),
so sections can be rerun cheaply. It uses one thread per process (the machine is shared).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import hashlib  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from dataclasses import asdict, dataclass  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from host.estimation import (PAPER_TABLE_I, CellGrid, EstimationConfig, GaussianProcess,  # noqa: E402
                             RbfKernel, TiledGp, TileLayout, build_prior_table, damage_index,
                             detection_metrics, dominant_modes, estimate_damage, fit_stage2,
                             map_agreement, match_modes, mode_mac, normalize_columns, table_i,
                             z_scores)
from host.estimation.modal import transmissibility_mode_values  # noqa: E402
from host.estimation.records import SensorChain, delay_spectra  # noqa: E402
from host.estimation.sampling import (ExplorationConfig, explore_positions,  # noqa: E402
                                      random_positions)
from host.estimation.survey import SurveyConfig, mode_values, simulate_survey  # noqa: E402
from host.sim.plate import (ExcitationConfig, PlateField, Scenario, default_cache_dir,  # noqa: E402
                            load_scenario, solve_modes)

STUDY_VERSION = 3
ROOT = Path(__file__).resolve().parents[1]
CASES = tuple(range(1, 11))
NOISES = (0.0, 30.0, 60.0, 100.0, 200.0, 400.0)
HEADLINE_NOISES = (60.0, 400.0)
ESTIMATORS = ("fdd", "projection", "reference")
SYNC_S = (1e-5, 1e-4, 1.5e-3)
BIN_FRACTIONS = (0.5, 0.25, 0.1)
PAPER_RATIO = PAPER_TABLE_I[0].noise_ratio
GRID = CellGrid()


@dataclass(frozen=True)
class Variant:
    """How a survey is taken (defaults: the paper's settings on this project's chain)."""

    layout: str = "random"       # random | explore
    samples: int = 300           # random layout only
    records_per_site: int = 1
    record_s: float = 15.0
    psd_scale: float = 1.0       # excitation PSD over the default 1e-4 (m/s^2)^2/Hz
    afs_sel: int = 0             # accelerometer range (0: +-2 g)

    @property
    def nfft(self) -> int:
        n = int(round(self.record_s * 1000.0 / 3.0))
        return 1 << (n - 1).bit_length() if n > 8192 else 8192

    def label(self) -> str:
        parts = [f"{self.layout}" + (f" {self.samples}" if self.layout == "random" else "")]
        if self.records_per_site != 1:
            parts.append(f"{self.records_per_site} records/site")
        if self.record_s != 15.0:
            parts.append(f"T = {self.record_s:g} s")
        if self.psd_scale != 1.0:
            parts.append(f"excitation x{self.psd_scale:g}")
        if self.afs_sel:
            parts.append(f"+-{2 << self.afs_sel} g")
        return ", ".join(parts)


class Plates:
    """The intact modes, the damaged cases and their matched dominant modes (solved once)."""

    def __init__(self) -> None:
        self.intact = dominant_modes(solve_modes(Scenario.default()))
        self.scenarios = {}
        self.damaged = {}

    def case(self, k: int):
        if k not in self.scenarios:
            sc = Scenario.default() if k == 0 else load_scenario(
                ROOT / "host" / "scenarios" / f"case{k:02d}.json")
            self.scenarios[k] = sc
            self.damaged[k] = match_modes(solve_modes(sc), self.intact)
        return self.scenarios[k], self.damaged[k]


def cache_dir() -> Path:
    path = default_cache_dir() / "study-estimation"
    path.mkdir(parents=True, exist_ok=True)
    return path


def positions(variant: Variant, case: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(case, 7)))
    if variant.layout == "random":
        return random_positions(variant.samples, rng)
    return explore_positions(rng, ExplorationConfig())[0]


def survey(plates: Plates, case: int, time_model: str, variant: Variant, seed: int) -> dict:
    """Mode values of one survey: every estimator at every noise level, plus variants.

    Keys: ``points``, ``prior``, ``truth``, ``{est}@{noise}``, and for ``reference``
    ``sync{dt}@{noise}`` (reference records offset by a random delay within +-dt) and
    ``bins{fraction}@{noise}`` (only the strongest bins of the reference kept).
    """
    key = json.dumps({"v": STUDY_VERSION, "case": case, "tm": time_model, "seed": seed,
                      "variant": asdict(variant)}, sort_keys=True)
    path = cache_dir() / f"{hashlib.sha256(key.encode()).hexdigest()[:24]}.npz"
    if path.exists():
        with np.load(path) as data:
            return {k: data[k] for k in data.files}
    scenario, damaged = plates.case(case)
    pts = positions(variant, case, seed)
    prior = plates.intact.sampled(pts)
    out = {"points": pts, "prior": prior, "truth": normalize_columns(damaged.values(pts), prior)}
    excitation = ExcitationConfig(time_model=time_model,
                                  uniform_psd_m2_s3=1e-4 * variant.psd_scale)
    field_seed = int(np.random.SeedSequence(seed, spawn_key=(case, 1)).generate_state(1)[0])
    field = PlateField(damaged.modes, excitation, seed=field_seed)
    cfg = SurveyConfig(sensor=SensorChain(afs_sel=variant.afs_sel), record_s=variant.record_s,
                       nfft=variant.nfft, records_per_site=variant.records_per_site,
                       slot_s=max(25.0, variant.records_per_site * variant.record_s + 10.0))
    chains = [SensorChain(n, afs_sel=variant.afs_sel) for n in NOISES]
    datas = simulate_survey(field, pts, cfg, seed=seed * 100 + case, sensors=chains)
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(case, 3)))
    delays = {dt: rng.uniform(-dt, dt, len(pts)) for dt in SYNC_S}
    for noise, data in zip(NOISES, datas):
        for est in ESTIMATORS:
            out[f"{est}@{noise:g}"] = mode_values(data, est, prior)
        if noise not in HEADLINE_NOISES:
            continue
        for dt, d in delays.items():
            cols = []
            for b in range(data.plan.count):
                ref = delay_spectra(data.reference[b], data.plan.frequencies_hz(b), d)
                cols.append(transmissibility_mode_values(data.roving[b], ref, prior[:, b]))
            out[f"sync{dt:g}@{noise:g}"] = np.stack(cols, axis=1)
        for fraction in BIN_FRACTIONS:
            cols = []
            for b in range(data.plan.count):
                power = np.sum(np.abs(data.reference[b]) ** 2, axis=(0, 1))
                keep = np.argsort(power)[::-1][:max(1, int(round(fraction * len(power))))]
                cols.append(transmissibility_mode_values(data.roving[b][..., keep],
                                                         data.reference[b][..., keep], prior[:, b]))
            out[f"bins{fraction:g}@{noise:g}"] = np.stack(cols, axis=1)
    np.savez(path, **out)
    return out


def config(floor: float, **kw) -> EstimationConfig:
    return EstimationConfig(noise_floor=floor, **kw)


def detect(plates: Plates, case: int, s: dict, values: np.ndarray, cfg: EstimationConfig,
           smoother=None, prior: np.ndarray | None = None):
    scenario, _ = plates.case(case)
    result = estimate_damage(s["points"], values, s["prior"] if prior is None else prior,
                             plates.intact.weights, GRID, cfg, smoother)
    return detection_metrics(result.flags, [d.cells for d in scenario.damages]), result


# ---- aggregation and tables ---------------------------------------------------------------

def summarize(runs: dict[int, list]) -> dict:
    """Per case and overall statistics of DetectionMetrics lists keyed by case."""
    per_case = {}
    for case, ms in runs.items():
        per_case[case] = {k: (float(np.mean([getattr(m, k) for m in ms])),
                              float(np.std([getattr(m, k) for m in ms])))
                          for k in ("accuracy", "precision", "recall", "detected",
                                    "cells_flagged", "baseline_accuracy")}
        per_case[case]["damages"] = ms[0].damages
    means = {k: [v[k][0] for v in per_case.values()] for k in
             ("accuracy", "precision", "recall", "baseline_accuracy", "cells_flagged")}
    overall = {k: (float(np.mean(v)), float(np.std(v))) for k, v in means.items()}
    overall["detected"] = float(sum(v["detected"][0] for v in per_case.values()))
    overall["damages"] = int(sum(v["damages"] for v in per_case.values()))
    return {"cases": per_case, "overall": overall}


def pct(pair) -> str:
    return f"{100 * pair[0]:.0f} ± {100 * pair[1]:.0f}"


def overall_row(label: str, summary: dict) -> str:
    o = summary["overall"]
    return (f"| {label} | {pct(o['accuracy'])} ({100 * o['baseline_accuracy'][0]:.0f}) | "
            f"{pct(o['precision'])} | {pct(o['recall'])} | {o['detected']:.1f}/{o['damages']} | "
            f"{o['cells_flagged'][0]:.0f} |")


OVERALL_HEAD = ("| configuration | acc. % (no-detection) | prec. % | rec. % | detected | "
                "cells flagged |\n|---|---|---|---|---|---|")


def case_table(summary: dict) -> str:
    lines = ["| case | acc. % | prec. % | rec. % | detected |", "|---|---|---|---|---|"]
    for case, v in summary["cases"].items():
        lines.append(f"| {case} | {pct(v['accuracy'])} | {pct(v['precision'])} | "
                     f"{pct(v['recall'])} | {v['detected'][0]:.1f}/{v['damages']} |")
    o = summary["overall"]
    lines.append(f"| overall | {pct(o['accuracy'])} | {pct(o['precision'])} | "
                 f"{pct(o['recall'])} | {o['detected']:.1f}/{o['damages']} |")
    return "\n".join(lines)


# ---- sections -----------------------------------------------------------------------------

def section_estimators(plates: Plates, args) -> str:
    lines = ["### Mode values against the damaged plate's FE modes (random 300, seed 0, ten cases)",
             "",
             "| time model | estimator | noise µg/√Hz | MAC φ1 | MAC φ2 | rms error φ1 % | rms error φ2 % |",
             "|---|---|---|---|---|---|---|"]
    for tm in ("frozen", "continuous"):
        for est in ESTIMATORS:
            for noise in (0.0, 60.0, 400.0):
                macs, errs = [], []
                for case in CASES:
                    s = survey(plates, case, tm, Variant(), 0)
                    v = s[f"{est}@{noise:g}"]
                    _, damaged = plates.case(case)
                    macs.append(mode_mac(v, damaged, s["points"]))
                    rel = (v - s["truth"]) / np.ptp(s["truth"], axis=0)
                    errs.append(np.sqrt(np.mean(rel**2, axis=0)))
                m, e = np.mean(macs, axis=0), 100 * np.mean(errs, axis=0)
                lines.append(f"| {tm} | {est} | {noise:g} | {m[0]:.5f} | {m[1]:.5f} | "
                             f"{e[0]:.3f} | {e[1]:.3f} |")
    return "\n".join(lines)


def section_smoother(plates: Plates, args) -> str:
    ratios = (PAPER_RATIO, 1e-3, 1e-2, 3e-2, 0.1, 0.2, 0.3, 0.5, 1.0)
    factors = (0.35, 0.5, 0.7, 1.0)
    out = []
    for source, tm, est in (("exact FE values", "continuous", "truth"),
                            ("60 µg/√Hz", "continuous", "reference@60"),
                            ("400 µg/√Hz", "continuous", "reference@400")):
        lines = [f"### Smoother: {source} (continuous + reference, random 300, seed 0); "
                 "cells: precision / recall % / detected of 20", "",
                 "| σn/σv \\ l factor | " + " | ".join(f"{f:g}" for f in factors) + " |",
                 "|---|" + "---|" * len(factors)]
        for r in ratios:
            row = [f"{r:.2g}" + (" (Table I)" if r == PAPER_RATIO else "")]
            for f in factors:
                runs = {}
                for case in CASES:
                    s = survey(plates, case, tm, Variant(), 0)
                    m, _ = detect(plates, case, s, s[est], config(r if r > PAPER_RATIO else 0.0,
                                                                    length_factor=f))
                    runs[case] = [m]
                o = summarize(runs)["overall"]
                row.append(f"{100 * o['precision'][0]:.0f} / {100 * o['recall'][0]:.0f} / "
                           f"{o['detected']:.0f}")
            lines.append("| " + " | ".join(row) + " |")
        out.append("\n".join(lines))
    return "\n\n".join(out)


def headline_runs(plates: Plates, args, tm: str, key: str, variant: Variant,
                  cfg: EstimationConfig) -> dict:
    runs = {}
    for case in CASES:
        runs[case] = []
        for seed in range(1, args.seeds + 1):
            s = survey(plates, case, tm, variant, seed)
            m, _ = detect(plates, case, s, s[key], cfg)
            runs[case].append(m)
    return summarize(runs)


def section_detection(plates: Plates, args) -> str:
    lines = [f"### Detection, {args.seeds} runs per case (seeds 1..{args.seeds}), ten cases",
             "", OVERALL_HEAD]
    keep = {}
    for variant in (Variant(), Variant(layout="explore")):
        for tm, est in (("frozen", "fdd"), ("frozen", "projection"), ("continuous", "fdd"),
                        ("continuous", "reference")):
            for noise in (0.0,) + HEADLINE_NOISES:
                for label, cfg in ((f"σn/σv = {args.floor:g}", config(args.floor)),
                                   ("Table I", config(0.0))):
                    if label == "Table I" and noise != 60.0:
                        continue
                    summary = headline_runs(plates, args, tm, f"{est}@{noise:g}", variant, cfg)
                    name = f"{tm} + {est}, {noise:g} µg/√Hz, {variant.label()}, {label}"
                    lines.append(overall_row(name, summary))
                    keep[(variant.layout, tm, est, noise, label)] = summary
    lines.append("")
    lines.append("The no-detection accuracy (a map that flags nothing) is in parentheses.")
    for (layout, tm, est, noise, label), summary in keep.items():
        if layout == "random" and label != "Table I" and noise in HEADLINE_NOISES and \
                (tm, est) in (("frozen", "fdd"), ("continuous", "reference")):
            lines += ["", f"#### Per case: {tm} + {est}, {noise:g} µg/√Hz, random 300, {label}", "",
                      case_table(summary)]
    lines += ["", "#### Damages missed in some run (continuous + reference, 60 µg/√Hz, random 300, "
              f"σn/σv = {args.floor:g})", ""]
    for i, xs in enumerate(zero_curvature_lines(plates)):
        lines.append(f"- intact φ{i + 1}: κxx = 0 at x = {', '.join(f'{v:.3f}' for v in xs)} m")
    lines += ["", "| case | damage | cells | x range m | y range m | detected in runs |",
              "|---|---|---|---|---|---|"]
    for case in CASES:
        scenario, _ = plates.case(case)
        hits = np.zeros(len(scenario.damages), dtype=int)
        for seed in range(1, args.seeds + 1):
            s = survey(plates, case, "continuous", Variant(), seed)
            _, result = detect(plates, case, s, s["reference@60"], config(args.floor))
            for j, d in enumerate(scenario.damages):
                c = np.array(d.cells)
                hits[j] += bool(result.flags[c[:, 0], c[:, 1]].any())
        for j, d in enumerate(scenario.damages):
            if hits[j] < args.seeds:
                c = np.array(d.cells)
                dx, dy = GRID.spacing_m
                lines.append(f"| {case} | {j + 1} | {len(c)} | {c[:, 0].min() * dx:.2f}-"
                             f"{(c[:, 0].max() + 1) * dx:.2f} | {c[:, 1].min() * dy:.2f}-"
                             f"{(c[:, 1].max() + 1) * dy:.2f} | {hits[j]} of {args.seeds} |")
    return "\n".join(lines)


def oracle_metrics(plates: Plates, case: int, how: str):
    """D from the damaged and intact FE curvatures at the cell centres (no sampling, no GP);
    each mode unit norm over the centres, the damaged one sign-aligned with the intact one."""
    scenario, damaged = plates.case(case)
    c = GRID.centres().reshape(-1, 2)
    intact = plates.intact
    v0, v1 = intact.values(c), damaged.values(c)
    s0 = 1.0 / np.linalg.norm(v0, axis=0)
    s1 = np.sign(np.sum(v0 * v1, axis=0)) / np.linalg.norm(v1, axis=0)
    change = np.zeros((len(intact.indices), 3) + GRID.cells)
    for i in range(len(intact.indices)):
        for row, (dx, dy) in enumerate(((2, 0), (0, 2), (1, 1))):
            k1 = damaged.modes.values(c, dx=dx, dy=dy)[:, damaged.indices[i]] * s1[i]
            k0 = intact.modes.values(c, dx=dx, dy=dy)[:, intact.indices[i]] * s0[i]
            change[i, row] = (k1 - k0).reshape(GRID.cells)
    flags = z_scores(damage_index(change, intact.weights, how)) > 2.0
    return detection_metrics(flags, [d.cells for d in scenario.damages])


def zero_curvature_lines(plates: Plates) -> list[np.ndarray]:
    """x where each intact mode's kappa_xx changes sign along y = 0.5."""
    x = np.linspace(0.0025, 0.9975, 400)
    pts = np.stack([x, np.full_like(x, 0.5)], axis=1)
    k = plates.intact.modes.values(pts, dx=2)[:, list(plates.intact.indices)]
    out = []
    for i in range(k.shape[1]):
        s = np.sign(k[:, i])
        out.append(0.5 * (x[1:] + x[:-1])[s[1:] != s[:-1]])
    return out


def section_index(plates: Plates, args) -> str:
    lines = ["### Combining the x and y curvatures (continuous + reference, random 300, seed 0, "
             f"σn/σv = {args.floor:g}; exact values with σn/σv = 0.01; oracle: the FE curvatures "
             "on the cells, no sampling, no GP)", "", OVERALL_HEAD]
    for how in ("sum", "x", "laplacian"):
        runs = {case: [oracle_metrics(plates, case, how)] for case in CASES}
        lines.append(overall_row(f"oracle, {how}", summarize(runs)))
    for source in ("truth", "reference@60", "reference@400"):
        for how in ("sum", "x", "y", "laplacian", "frobenius"):
            runs = {}
            for case in CASES:
                s = survey(plates, case, "continuous", Variant(), 0)
                m, _ = detect(plates, case, s, s[source],
                              config(args.floor if source != "truth" else 1e-2, combine=how))
                runs[case] = [m]
            lines.append(overall_row(f"{source}, {how}", summarize(runs)))
    return "\n".join(lines)


def section_takes(plates: Plates, args) -> str:
    cfg = config(args.floor)
    lines = [f"### What it takes (continuous + reference, σn/σv = {args.floor:g}, "
             f"{args.seeds} runs per case)", "", OVERALL_HEAD]
    for noise in NOISES[::-1]:
        lines.append(overall_row(f"noise {noise:g} µg/√Hz",
                                 headline_runs(plates, args, "continuous", f"reference@{noise:g}",
                                               Variant(), cfg)))
    variants = [Variant(records_per_site=2), Variant(records_per_site=4), Variant(record_s=30.0),
                Variant(psd_scale=10.0), Variant(psd_scale=100.0, afs_sel=2),
                Variant(samples=150), Variant(samples=600), Variant(samples=1000)]
    for variant in variants:
        for noise in HEADLINE_NOISES:
            lines.append(overall_row(f"{variant.label()}, {noise:g} µg/√Hz",
                                     headline_runs(plates, args, "continuous",
                                                   f"reference@{noise:g}", variant, cfg)))
    for noise in HEADLINE_NOISES:
        for dt in SYNC_S:
            lines.append(overall_row(f"reference timing error U(±{dt * 1e6:g} µs), {noise:g} µg/√Hz",
                                     headline_runs(plates, args, "continuous",
                                                   f"sync{dt:g}@{noise:g}", Variant(), cfg)))
        for fraction in BIN_FRACTIONS:
            lines.append(overall_row(f"strongest {100 * fraction:g} % of the reference's bins, "
                                     f"{noise:g} µg/√Hz",
                                     headline_runs(plates, args, "continuous",
                                                   f"bins{fraction:g}@{noise:g}", Variant(), cfg)))
    return "\n".join(lines)


def section_target(plates: Plates, args) -> str:
    """Settings that reach the paper's precision and recall (searched on seeds 1, 2)."""
    lines = [f"### Towards the paper's 45 % / 73 % (continuous + reference, {args.seeds} runs per case)",
             "", OVERALL_HEAD]
    for samples in (300, 1000):
        for noise in HEADLINE_NOISES:
            for ratio, how in ((0.2, "sum"), (0.1, "sum"), (0.2, "laplacian"), (0.1, "frobenius"),
                               (0.2, "x")):
                summary = headline_runs(plates, args, "continuous", f"reference@{noise:g}",
                                        Variant(samples=samples), config(ratio, combine=how))
                lines.append(overall_row(f"random {samples}, {noise:g} µg/√Hz, σn/σv = {ratio:g}, "
                                         f"{how}", summary))
    return "\n".join(lines)


# ---- firmware: tiles, arithmetic, prior table, word size ----------------------------------

class FirmwareTiledGp(TiledGp):
    """Tiles solved by the firmware's own fixed-point GP (gp_fit_f32 / gp_predict_f32)."""

    def fit_tile(self, points_m, values, centre_m):
        from host.binding import ffi, lib

        return _FirmwareTile(ffi, lib, self.kernel, points_m, values, centre_m)


class _FirmwareTile:
    def __init__(self, ffi, lib, kernel: RbfKernel, pts, y, centre) -> None:
        self.ffi, self.lib = ffi, lib
        self.mem = ffi.new("uint64_t[]", lib.PIPELINE_ARENA_BYTES // 8)
        self.arena = ffi.new("struct arena *")
        if lib.arena_init(self.arena, self.mem, lib.PIPELINE_ARENA_BYTES) != lib.FW_OK:
            raise RuntimeError("arena_init failed")
        self.model = ffi.new("struct gp_model *")
        k = ffi.new("struct gp_kernel *", dict(sigma_v=kernel.sigma_v, length_m=kernel.length_m,
                                               sigma_n=kernel.sigma_n))
        self.x32 = np.ascontiguousarray(pts, dtype=np.float32).reshape(-1)
        self.y32 = np.ascontiguousarray(y, dtype=np.float32)
        st = lib.gp_fit_f32(self.model, self.arena, k, ffi.from_buffer("float[]", self.x32),
                            ffi.from_buffer("float[]", self.y32), len(self.y32),
                            float(centre[0]), float(centre[1]))
        if st != lib.FW_OK:
            raise RuntimeError(f"gp_fit_f32: status {st}")

    def mean(self, q):
        q32 = np.ascontiguousarray(q, dtype=np.float32).reshape(-1)
        out = np.zeros(len(q32) // 2, dtype=np.float32)
        st = self.lib.gp_predict_f32(self.model, self.ffi.from_buffer("float[]", q32),
                                     len(out), self.ffi.from_buffer("float[]", out), self.ffi.NULL)
        if st != self.lib.FW_OK:
            raise RuntimeError(f"gp_predict_f32: status {st}")
        return out.astype(np.float64)


def seam_excess(tiled_index: np.ndarray, global_index: np.ndarray, tile_cells: int) -> tuple:
    """rms |D_tiled - D_global| / rms D_global on the cells next to a tile edge and inside."""
    i = np.arange(GRID.cells[0]) % tile_cells
    j = np.arange(GRID.cells[1]) % tile_cells
    edge_i = (i == 0) | (i == tile_cells - 1)
    edge_j = (j == 0) | (j == tile_cells - 1)
    edge = edge_i[:, None] | edge_j[None, :]
    ref = np.sqrt(np.mean(global_index**2))
    diff = tiled_index - global_index
    return (float(np.sqrt(np.mean(diff[edge] ** 2)) / ref),
            float(np.sqrt(np.mean(diff[~edge] ** 2)) / ref))


def section_firmware(plates: Plates, args) -> str:
    cfg = config(args.floor)
    out = []
    layouts = [TileLayout(10, 0.3, 64, "hard"), TileLayout(10, 0.3, 64, "bilinear"),
               TileLayout(10, 0.3, 32, "hard"), TileLayout(5, 0.3, 64, "hard"),
               TileLayout(20, 0.3, 64, "hard"), TileLayout(20, 0.05, 64, "hard"),
               TileLayout(20, 0.1, 64, "hard"), TileLayout(20, 0.15, 64, "bilinear"),
               TileLayout(25, 0.1, 64, "hard"), TileLayout(10, 0.3, 80, "hard"),
               TileLayout(10, 0.3, 128, "hard")]
    for variant in (Variant(), Variant(layout="explore")):
        lines = [f"### Tiles against the global GP ({variant.label()}, continuous + reference, "
                 f"σn/σv = {args.floor:g}, seeds 0..{args.seeds - 1}, ten cases)", "",
                 "| tiles (cells) | overlap m | points ≤ | blend | GP | cells equal % (mean / min) "
                 "| Jaccard of flags | seam: D error at tile edges / inside % | points per tile |",
                 "|---|---|---|---|---|---|---|---|---|"]
        rows = [(lay, "float64") for lay in layouts] + [(layouts[0], "firmware Q30"),
                                                          (layouts[1], "firmware Q30")]
        for lay, arith in rows:
            for noise in HEADLINE_NOISES:
                equal, jac, edge, inner, pts_min, pts_max = [], [], [], [], [], []
                for case in CASES:
                    for seed in range(args.seeds):
                        s = survey(plates, case, "continuous", variant, seed)
                        v = s[f"reference@{noise:g}"]
                        _, g = detect(plates, case, s, v, cfg)
                        cls = FirmwareTiledGp if arith != "float64" else TiledGp
                        stats = []

                        def smoother(kernel, cls=cls, lay=lay, stats=stats):
                            tg = cls(kernel, lay, GRID)
                            fit = tg.fit

                            def wrapped(p, y):
                                post = fit(p, y)
                                stats.append(post.stats)
                                return post
                            tg.fit = wrapped
                            return tg
                        _, t = detect(plates, case, s, v, cfg, smoother)
                        a = map_agreement(t.flags, g.flags)
                        equal.append(a["cells_equal"])
                        jac.append(a["jaccard"])
                        e, i = seam_excess(t.index, g.index, lay.tile_cells)
                        edge.append(e)
                        inner.append(i)
                        pts_min.append(min(st.min_points for st in stats))
                        pts_max.append(max(st.max_points for st in stats))
                lines.append(f"| {lay.tile_cells} | {lay.margin_m:g} | {lay.max_points} | {lay.blend} "
                             f"| {arith}, {noise:g} µg | {100 * np.mean(equal):.2f} / "
                             f"{100 * np.min(equal):.2f} | {np.mean(jac):.3f} | "
                             f"{100 * np.mean(edge):.1f} / {100 * np.mean(inner):.1f} | "
                             f"{min(pts_min)}..{max(pts_max)} |")
        out.append("\n".join(lines))

    # The firmware's Q30 GP against float64 on the same tiles.
    lines = ["### The firmware's fixed-point GP (gp_fit_f32 / gp_predict_f32, Q30) against float64 "
             f"on the same tiles (random 300, continuous + reference, σn/σv = {args.floor:g}, "
             f"seeds 0..{args.seeds - 1})", "",
             "| tiles | noise | max abs(D_Q30 - D_f64) / max D | max curvature error / max curvature "
             "| cells equal % (min) |", "|---|---|---|---|---|"]
    for lay in layouts[:2]:
        for noise in HEADLINE_NOISES:
            d_err, k_err, equal = [], [], []
            for case in CASES:
                for seed in range(args.seeds):
                    s = survey(plates, case, "continuous", Variant(), seed)
                    v = s[f"reference@{noise:g}"]
                    _, a = detect(plates, case, s, v, cfg, lambda k, lay=lay: TiledGp(k, lay, GRID))
                    _, b = detect(plates, case, s, v, cfg,
                                  lambda k, lay=lay: FirmwareTiledGp(k, lay, GRID))
                    d_err.append(np.max(np.abs(a.index - b.index)) / a.index.max())
                    k_err.append(np.max(np.abs(a.curvature_change - b.curvature_change))
                                 / np.abs(a.curvature_change).max())
                    equal.append(map_agreement(a.flags, b.flags)["cells_equal"])
            lines.append(f"| {lay.tile_cells} cells, {lay.margin_m:g} m, {lay.max_points}, {lay.blend} "
                         f"| {noise:g} µg | {np.max(d_err):.1e} | {np.max(k_err):.1e} | "
                         f"{100 * np.min(equal):.2f} |")
    out.append("\n".join(lines))

    # Arithmetic of the global solve.
    lines = ["### Arithmetic of the GP solve (continuous + reference at 60 µg/√Hz, random 300, seed 0)",
             "", "| σn/σv | solve | max φ2 mean error vs longdouble (% of the mean's spread) | "
             "cells equal % (mean / min) | Jaccard |", "|---|---|---|---|---|"]
    for ratio in (PAPER_RATIO, 2.0**-10, args.floor):
        for dtype in ("float64", "float32"):
            errs, equal, jac = [], [], []
            for case in CASES:
                s = survey(plates, case, "continuous", Variant(), 0)
                v = s["reference@60"]
                floor = ratio if ratio > PAPER_RATIO else 0.0
                try:
                    _, ref = detect(plates, case, s, v, config(floor, dtype="longdouble"))
                    _, got = detect(plates, case, s, v, config(floor, dtype=dtype))
                except np.linalg.LinAlgError:
                    errs.append(np.inf)
                    continue
                kernel = config(floor).detection_kernels()[1]
                d = v[:, 1] - s["prior"][:, 1]
                q = GRID.centres().reshape(-1, 2)
                m_ref = GaussianProcess(kernel, "longdouble").fit(s["points"], d).mean(q)
                m_got = GaussianProcess(kernel, dtype).fit(s["points"], d).mean(q)
                errs.append(np.max(np.abs(m_got - m_ref)) / np.ptp(m_ref))
                a = map_agreement(got.flags, ref.flags)
                equal.append(a["cells_equal"])
                jac.append(a["jaccard"])
            if np.isinf(errs).any():
                lines.append(f"| {ratio:.3g} | {dtype} | Cholesky fails in {int(np.isinf(errs).sum())} "
                             "of 10 cases | | |")
            else:
                lines.append(f"| {ratio:.3g} | {dtype} | {100 * np.max(errs):.2g} | "
                             f"{100 * np.mean(equal):.2f} / {100 * np.min(equal):.2f} | "
                             f"{np.mean(jac):.3f} |")
    lay = layouts[0]
    for ratio in (2.0**-10, args.floor):
        equal, fails = [], 0
        for case in CASES:
            s = survey(plates, case, "continuous", Variant(), 0)
            v = s["reference@60"]
            try:
                _, ref = detect(plates, case, s, v, config(ratio),
                                lambda k: TiledGp(k, lay, GRID, "longdouble"))
                _, got = detect(plates, case, s, v, config(ratio),
                                lambda k: TiledGp(k, lay, GRID, "float32"))
            except np.linalg.LinAlgError:
                fails += 1
                continue
            equal.append(map_agreement(got.flags, ref.flags)["cells_equal"])
        text = (f"Cholesky fails in {fails} of 10 cases" if fails else
                f"{100 * np.mean(equal):.2f} / {100 * np.min(equal):.2f}")
        lines.append(f"| {ratio:.3g} | float32, tiles of 10 cells, ≤ 64 points (vs longdouble tiles) "
                     f"| | {text} | |")
    out.append("\n".join(lines))

    # Prior table.
    lines = ["### Prior table (the intact shapes on board): value error and detection against the "
             "exact prior (continuous + reference at 60 µg/√Hz, random 300, seed 0)", "",
             "| spacing mm | interpolation | int16 bytes (quadrant) | max error % of spread φ1 / φ2 "
             "| rms error % | cells equal % (mean / min) | Jaccard |",
             "|---|---|---|---|---|---|---|"]
    probe = random_positions(20000, np.random.default_rng(0), margin_m=0.0)
    exact = plates.intact.values(probe)
    spread = np.ptp(exact, axis=0)
    for spacing in (0.01, 0.02, 0.025, 0.05):
        for method in ("bilinear", "cubic"):
            table = build_prior_table(plates.intact, spacing, method, 16, quadrant=True)
            err = (table.values(probe) - exact) / spread
            equal, jac = [], []
            for case in CASES:
                s = survey(plates, case, "continuous", Variant(), 0)
                prior_t = normalize_columns(table.values(s["points"]), s["prior"])
                v = s["reference@60"]
                _, ref = detect(plates, case, s, v, cfg)
                _, got = detect(plates, case, s, normalize_columns(v, prior_t), cfg, prior=prior_t)
                a = map_agreement(got.flags, ref.flags)
                equal.append(a["cells_equal"])
                jac.append(a["jaccard"])
            mx, rms = 100 * np.abs(err).max(axis=0), 100 * np.sqrt(np.mean(err**2, axis=0))
            lines.append(f"| {spacing * 1e3:g} | {method} | {table.nbytes} | {mx[0]:.3f} / {mx[1]:.3f} "
                         f"| {rms[0]:.4f} / {rms[1]:.4f} | {100 * np.mean(equal):.2f} / "
                         f"{100 * np.min(equal):.2f} | {np.mean(jac):.3f} |")
    out.append("\n".join(lines))

    # Word size of the kept mode values.
    lines = ["### Word size of a kept sample's mode values (continuous + reference at 60 µg/√Hz, "
             "random 300, seed 0)", "", "| mode values kept as | cells equal % (mean / min) | Jaccard |",
             "|---|---|---|"]
    for bits in (8, 12, 16, 24):
        equal, jac = [], []
        for case in CASES:
            s = survey(plates, case, "continuous", Variant(), 0)
            v = s["reference@60"]
            scale = np.max(np.abs(v), axis=0) / (2 ** (bits - 1) - 1)
            vq = np.rint(v / scale) * scale
            _, ref = detect(plates, case, s, v, cfg)
            _, got = detect(plates, case, s, vq, cfg)
            a = map_agreement(got.flags, ref.flags)
            equal.append(a["cells_equal"])
            jac.append(a["jaccard"])
        lines.append(f"| int{bits} with one scale per mode | {100 * np.mean(equal):.2f} / "
                     f"{100 * np.min(equal):.2f} | {np.mean(jac):.3f} |")
    out.append("\n".join(lines))
    return "\n\n".join(out)


def section_stage2(plates: Plates, args) -> str:
    out = []
    explore = Variant(layout="explore")
    fits = {}
    for tm, est in (("frozen", "fdd"), ("continuous", "reference")):
        points, values = [], []
        for seed in range(10):
            s = survey(plates, 0, tm, explore, seed)
            points.append(s["points"])
            values.append(s[f"{est}@60"])
        result = fit_stage2(points, values, restarts=4, seed=0)
        fits[(tm, est)] = result
        out.append(f"### Stage II: {tm} + {est}, 60 µg/√Hz, ten undamaged runs explored with "
                   f"θΣ = 0.025 ({np.mean([len(p) for p in points]):.0f} samples per run)\n\n"
                   + table_i(result))
    lines = ["### What the Stage II values change in detection (continuous + reference, random 300, "
             f"{args.seeds} runs per case; l halved)", "", OVERALL_HEAD]
    kernels = {"Table I": PAPER_TABLE_I, "Stage II (frozen + fdd)": fits[("frozen", "fdd")].kernels,
               "Stage II (continuous + reference)": fits[("continuous", "reference")].kernels}
    for noise in HEADLINE_NOISES:
        for name, ks in kernels.items():
            for floor in (0.0, args.floor):
                summary = headline_runs(plates, args, "continuous", f"reference@{noise:g}", Variant(),
                                        config(floor, kernels=tuple(ks)))
                label = f"{name}, σn/σv ≥ {floor:g}" if floor else f"{name} as fitted"
                lines.append(overall_row(f"{label}, {noise:g} µg/√Hz", summary))
    out.append("\n".join(lines))
    return "\n\n".join(out)


SECTIONS = {"estimators": section_estimators, "smoother": section_smoother,
            "detection": section_detection, "index": section_index, "takes": section_takes,
            "target": section_target,
            "firmware": section_firmware, "stage2": section_stage2}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sections", default="all",
                        help=f"comma-separated, of: {', '.join(SECTIONS)} (default all)")
    parser.add_argument("--seeds", type=int, default=3, help="runs per case (default 3)")
    parser.add_argument("--floor", type=float, default=0.2,
                        help="sigma_n / sigma_v of the detection GP (default 0.2)")
    parser.add_argument("--out", type=Path, help="also write the tables to this file")
    args = parser.parse_args(argv)
    names = list(SECTIONS) if args.sections == "all" else args.sections.split(",")
    unknown = [n for n in names if n not in SECTIONS]
    if unknown:
        parser.error(f"unknown sections: {', '.join(unknown)}")
    plates = Plates()
    texts = []
    for name in names:
        start = time.perf_counter()
        text = SECTIONS[name](plates, args)
        text += f"\n\n(section {name}: {time.perf_counter() - start:.0f} s)"
        print(text + "\n", flush=True)
        texts.append(text)
    if args.out:
        args.out.write_text("\n\n".join(texts) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
