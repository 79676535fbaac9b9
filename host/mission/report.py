"""What ``swarm-emu run --out DIR`` writes beside metrics.json for the inspect mission.

- ``damage_map.png``: (a) the host's float64 reference: the z-score of its damage index, the
  cells it flags outlined in black; (b) the robots' on-board maps: the fraction of the robots
  that flag each cell; both with the true damages outlined in green, the nodal lines of the
  intact plate's dominant modes dotted (the paper's "zero-mode lines": damage there changes
  little and is hard to see) and the sample positions.
- ``report.md``: the configuration, what each robot did, and the result beside the truth.

Both are written whole (host.outputs).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from host.outputs import whole_file
from host.sim.plate.figures import _draw_damage_outline, _draw_edges, _save


def _nodal_lines(ax, intact, size_m: tuple[float, float]) -> None:
    """The intact dominant modes' zero lines (dotted black)."""
    lx, ly = size_m
    x = np.linspace(0, lx, 121)
    y = np.linspace(0, ly, max(2, int(round(121 * ly / lx))))
    gx, gy = np.meshgrid(x, y, indexing="ij")
    values = intact.values(np.column_stack([gx.ravel(), gy.ravel()]))
    for m in range(values.shape[1]):
        ax.contour(gx, gy, values[:, m].reshape(gx.shape), levels=[0.0], colors="black",
                   linestyles=":", linewidths=1.0, zorder=3)


def _flag_outline(ax, flags: np.ndarray, size_m, color: str) -> None:
    if not flags.any():
        return
    nx, ny = flags.shape
    padded = np.pad(flags.astype(float), 1)
    xc = (np.arange(nx + 2) - 0.5) * size_m[0] / nx
    yc = (np.arange(ny + 2) - 0.5) * size_m[1] / ny
    ax.contour(xc, yc, padded.T, levels=[0.5], colors=color, linewidths=1.0, zorder=4)


def damage_map_figure(detection, scenario, intact, path: Path, title: str = "") -> Path:
    """damage_map.png of a run (``detection``: host.mission.detection.DetectionResult)."""
    size = tuple(float(s) for s in scenario.plate.size_m)
    extent = (0, size[0], 0, size[1])
    fig = Figure(figsize=(11.5, 5.4))
    axes = fig.subplots(1, 2)
    pts = detection.samples.points_m
    host = detection.host
    ax = axes[0]
    if host is not None:
        top = max(3.0, float(np.max(host.z)))
        image = ax.imshow(host.z.T, origin="lower", extent=extent, cmap="magma", vmin=-1.0,
                          vmax=top, interpolation="nearest")
        fig.colorbar(image, ax=ax, label="z-score of D (host, float64)", shrink=0.85)
        _flag_outline(ax, host.flags, size, "white")
        m = host.metrics
        ax.set_title(f"host reference (global GP, float64): {int(host.flags.sum())} cells flagged\n"
                     f"precision {100 * m.precision:.0f} %, recall {100 * m.recall:.0f} %, "
                     f"{m.detected} of {m.damages} damages", fontsize=9)
    else:
        ax.set_title("host reference: too few samples", fontsize=9)
    ax = axes[1]
    maps = list(detection.robot_maps.values())
    if maps:
        share = np.mean(np.stack(maps).astype(float), axis=0)
        image = ax.imshow(share.T, origin="lower", extent=extent, cmap="Reds", vmin=0.0, vmax=1.0,
                          interpolation="nearest")
        fig.colorbar(image, ax=ax, label="robots flagging the cell (fraction)", shrink=0.85)
        d = detection.detection()
        ax.set_title(f"on board: {len(maps)} robots' maps (by radio)\nmean precision "
                     f"{100 * d['precision']:.0f} %, recall {100 * d['recall']:.0f} %, "
                     f"{d['detected']:.1f} of {d['damages']} damages", fontsize=9)
    else:
        ax.set_title("on board: no robot's map was received", fontsize=9)
    for ax in axes:
        _draw_damage_outline(ax, scenario, color="lime")
        _nodal_lines(ax, intact, size)
        _draw_edges(ax, scenario)
        if len(pts):
            ax.plot(pts[:, 0], pts[:, 1], ".", color="cyan", markersize=3, zorder=6)
        ax.set_xlim(0, size[0])
        ax.set_ylim(0, size[1])
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_aspect("equal")
    fig.suptitle((title + "\n" if title else "") + "green: true damages; dotted: nodal lines of "
                 "the intact modes; dots: samples; white: cells the host flags", fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def _pct(v: Any) -> str:
    return "-" if v is None else f"{100 * v:.1f} %"


def _num(v: Any, fmt: str = "{:.2f}") -> str:
    return "-" if v is None else fmt.format(v)


def report_markdown(metrics: dict[str, Any], detection, scenario) -> str:
    """report.md of a run from its metrics.json content and its DetectionResult."""
    cfg = metrics.get("config", {})
    est = cfg.get("firmware", {}).get("inspect", {})
    plate = metrics.get("plate", {})
    lines = ["# swarm-emu inspect run", ""]
    lines += ["## Configuration", "",
              f"- robots {metrics['robots']}, seed {metrics['seed']}, simulated {metrics['sim_time_s']:.1f} s "
              f"in {metrics['wall_time_s']:.1f} s of wall time ("
              f"{'-' if metrics.get('realtime_factor') is None else format(metrics['realtime_factor'], '.0f')}x "
              "real time)",
              f"- excitation (time model) **{plate.get('time_model', '?')}**, estimator "
              f"**{est.get('estimator', '?')}**, sensor noise "
              f"{cfg.get('sensors', {}).get('accel_noise_density_ug_rthz', '?')} µg/√Hz",
              f"- GP kernels [σv, l, σn] {est.get('kernels')}, l × {est.get('length_factor')}, "
              f"σn/σv ≥ {est.get('noise_floor')}; θZ = {est.get('theta_z')}, combination "
              f"{est.get('combine')}; tiles of {est.get('tile_cells')} cells, reach "
              f"{est.get('tile_reach_mm')} mm, at most {est.get('tile_points')} points; exploration "
              f"until {est.get('explore_ms', 0) / 1000:g} s",
              f"- radio loss model {cfg.get('radio', {}).get('loss_model', '?')}", ""]
    if "calibration" in metrics:
        c = metrics["calibration"]
        lines += [f"- calibration table in each robot's NVM: {c['bytes']} B, {c['spacing_mm']:g} mm "
                  f"{'quadrant' if c['quadrant'] else 'whole plate'}, modes {c['modes']} at "
                  f"{', '.join(f'{f:.2f}' for f in c['frequencies_hz'])} Hz, weights "
                  f"{', '.join(f'{w:.3f}' for w in c['weights'])}", ""]
    lines += ["## What each robot did", "",
              "| robot | role | state | samples taken | map received | cells flagged | precision | recall | "
              "detected | cells equal to host |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in metrics.get("robot_results", []):
        d = r.get("detection") or {}
        agree = r.get("map_agreement") or {}
        lines.append(f"| {r['robot_id']} | {r.get('role', '?')} | {r.get('state', '?')} "
                     f"{r.get('fault', '') if r.get('state') == 'fault' else ''} | "
                     f"{r.get('samples_taken', '-')} | {'yes' if r.get('map_received') else 'no'} | "
                     f"{_num(d.get('cells_flagged'), '{:.0f}')} | {_pct(d.get('precision'))} | "
                     f"{_pct(d.get('recall'))} | {_num(d.get('detected'), '{:.0f}')} | "
                     f"{_pct(agree.get('cells_equal'))} |")
    lines.append("")
    det, host = metrics.get("detection") or {}, metrics.get("detection_host") or {}
    lines += ["## Result beside the truth", "",
              f"{scenario_summary(scenario)}; the samples: {metrics.get('samples_shared', 0)} shared.", "",
              "| map | accuracy (no-detection) | precision | recall | detected | cells flagged |",
              "|---|---|---|---|---|---|"]
    for name, m in (("on board (mean over robots)", det), ("host reference (float64, global GP)", host)):
        if not m or m.get("accuracy") is None:
            lines.append(f"| {name} | - | - | - | - | - |")
            continue
        lines.append(f"| {name} | {_pct(m['accuracy'])} ({_pct(m['baseline_accuracy'])}) | "
                     f"{_pct(m['precision'])} | {_pct(m['recall'])} | {m['detected']:.1f} of "
                     f"{m['damages']} | {m['cells_flagged']:.0f} |")
    mac = metrics.get("mode_mac")
    if mac:
        lines += ["", "Mode MAC of the shared values against the damaged plate's FE modes: "
                  + ", ".join(f"φ{i + 1} {v:.5f}" for i, v in enumerate(mac)) + "."]
    if detection is not None and detection.host is not None and scenario.damages:
        lines += ["", "| damage | cells | detected by the host | robots detecting it |", "|---|---|---|---|"]
        for k, dmg in enumerate(scenario.damages):
            c = np.asarray(dmg.cells)
            by_host = bool(detection.host.flags[c[:, 0], c[:, 1]].any())
            robots = sum(bool(f[c[:, 0], c[:, 1]].any()) for f in detection.robot_maps.values())
            lines.append(f"| {k + 1} | {len(c)} | {'yes' if by_host else 'no'} | "
                         f"{robots} of {len(detection.robot_maps)} |")
    lines.append("")
    return "\n".join(lines)


def scenario_summary(scenario) -> str:
    n = len(scenario.damages)
    cells = int(scenario.damage_mask().sum()) if n else 0
    total = scenario.plate.elements[0] * scenario.plate.elements[1]
    return f"{n} damage{'s' if n != 1 else ''} over {cells} of {total} cells"


def write_report(metrics: dict[str, Any], detection, scenario, intact, out_dir: Path) -> list[Path]:
    """damage_map.png and report.md into ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    title = (f"{metrics['robots']} robots, {metrics.get('plate', {}).get('time_model', '')} + "
             f"{metrics.get('config', {}).get('firmware', {}).get('inspect', {}).get('estimator', '')}, "
             f"seed {metrics['seed']}: {scenario_summary(scenario)}")
    figure = damage_map_figure(detection, scenario, intact, out_dir / "damage_map.png", title)
    report = out_dir / "report.md"
    with whole_file(report) as handle:
        handle.write(report_markdown(metrics, detection, scenario))
    return [figure, report]
