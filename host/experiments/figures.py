"""The experiments' figures: Fig. 4 (exploration) and Fig. 5 (mean damage scores).

Drawn with matplotlib's object API on an Agg canvas (no pyplot, no display), each written
whole (host.outputs.whole_file): a reader never sees half a PNG, an interrupted write leaves
the earlier figure or none.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from host.outputs import whole_file

if TYPE_CHECKING:
    from host.experiments.exploration import (AnalysisSettings, ExplorationPlan,
                                              ExplorationResults)
    from host.experiments.runs_log import RunRecord

VARIANCE_FLOOR = 1e-4
"""The colour scale's lower end for variances (they reach sigma_n^2 = 1e-4 at a sample)."""


def save(fig: Figure, path: Path, dpi: int = 110) -> Path:
    """Renders ``fig`` to ``path`` as a PNG, whole."""
    FigureCanvasAgg(fig)
    with whole_file(Path(path), "wb") as handle:
        fig.savefig(handle, dpi=dpi, format="png")
    return Path(path)


def _variance_norm(top: float) -> LogNorm:
    return LogNorm(vmin=VARIANCE_FLOOR * top, vmax=top)


def exploration_heatmaps(results: ExplorationResults, plan: ExplorationPlan, path: Path) -> Path:
    """Fig. 4a: per ``r_t`` (a column) heatmaps by swarm size and time of the maximum GP
    variance over the plate (top row) and of the variance the robots observe at their
    candidate targets (bottom row), means over seeds, with contours at
    :data:`host.experiments.exploration.CONTOURS`."""
    from host.experiments.exploration import CONTOURS, METRICS

    robots = sorted(plan.robots)
    norm = _variance_norm(plan.kernel.sigma_v**2)
    panels = len(plan.r_t_m)
    fig = Figure(figsize=(4.2 * panels + 1.4, 6.6), layout="constrained")
    axes = fig.subplots(len(METRICS), panels, squeeze=False, sharex=True, sharey=True)
    labels = {"max_variance": "max over the plate", "observed_variance": "observed by robots"}
    image = None
    for row, metric in enumerate(METRICS):
        for ax, r_t in zip(axes[row], plan.r_t_m):
            grid, times = results.heatmap(r_t, robots, metric)
            ax.set_title(f"{labels[metric]}, $r_t$ = {r_t:g} m", fontsize=9)
            if not len(times):
                continue
            image = ax.pcolormesh(_edges(times), _edges(np.asarray(robots, dtype=float)),
                                  np.clip(grid, norm.vmin, norm.vmax), norm=norm,
                                  cmap="viridis", shading="flat")
            if len(times) > 1 and len(robots) > 1 and np.isfinite(grid).all():
                levels = [v for v in CONTOURS if grid.min() < v < grid.max()]
                if levels:
                    lines = ax.contour(times, robots, grid, levels=levels, colors="white",
                                       linewidths=1.0)
                    ax.clabel(lines, fmt=lambda v: f"{v:g}", fontsize=7)
        axes[row][0].set_ylabel("robots")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    axes[0][0].set_yticks(robots if len(robots) <= 12 else robots[::max(1, len(robots) // 10)])
    if image is not None:
        fig.colorbar(image, ax=list(axes.ravel()), label="GP variance")
    fig.suptitle("GP variance over time (mean over seeds)")
    return save(fig, path)


def _edges(centres: np.ndarray) -> np.ndarray:
    """Cell edges around ``centres`` (for pcolormesh): midpoints, the ends extended."""
    c = np.asarray(centres, dtype=float)
    if len(c) == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = (c[1:] + c[:-1]) / 2
    return np.concatenate([[c[0] - (mid[0] - c[0])], mid, [c[-1] + (c[-1] - mid[-1])]])


def position_at(track: Sequence[Sequence[float]], t_s: float) -> tuple[float, float] | None:
    """Where a track of ``(t, x, y)`` points is at ``t_s`` (linear between its points; its
    last point after its end; None before its start)."""
    if not track or t_s < track[0][0]:
        return None
    times = [p[0] for p in track]
    k = int(np.searchsorted(times, t_s, side="right")) - 1
    if k >= len(track) - 1:
        return float(track[-1][1]), float(track[-1][2])
    (t0, x0, y0), (t1, x1, y1) = track[k][:3], track[k + 1][:3]
    w = 0.0 if t1 <= t0 else (t_s - t0) / (t1 - t0)
    return x0 + w * (x1 - x0), y0 + w * (y1 - y0)


def exploration_maps(examples: Sequence[RunRecord], settings: AnalysisSettings,
                     path: Path) -> Path:
    """Fig. 4b: per example run the variance map at ``settings.map_time_s``, the robots'
    trajectories up to then (white), their samples (white dots) and a circle of radius
    ``r_t`` (red) around each robot."""
    from host.experiments.exploration import run_history

    panels = max(1, len(examples))
    fig = Figure(figsize=(3.9 * panels + 1.0, 3.8), layout="constrained")
    axes = fig.subplots(1, panels, squeeze=False)[0]
    # A map time beyond the runs shows their end, titled with the time it really is.
    t_map = min([settings.map_time_s] + [float(r.spec["duration_s"]) for r in examples])
    image = None
    for ax, record in zip(axes, examples):
        spec, result = record.spec, record.result or {}
        lx, ly = result["plate_size_m"]
        history = run_history(result, spec, np.array([t_map]), settings.grid_m, keep_maps=True)
        top = spec["sigma_v"] ** 2
        norm = _variance_norm(top)
        image = ax.imshow(np.clip(history.maps[0].T, norm.vmin, norm.vmax), origin="lower",
                          extent=(0, lx, 0, ly), norm=norm, cmap="viridis",
                          interpolation="nearest")
        for track in result.get("trajectories", []):
            seen = [p for p in track if p[0] <= t_map]
            here = position_at(track, t_map)
            if here is None:
                continue
            xs = [p[1] for p in seen] + [here[0]]
            ys = [p[2] for p in seen] + [here[1]]
            ax.plot(xs, ys, color="white", linewidth=0.8)
            ax.add_patch(Circle(here, spec["r_t_m"], fill=False, color="red", linewidth=1.0))
        points = np.asarray([s for s in result.get("samples", []) if s[0] <= t_map]).reshape(-1, 4)
        ax.plot(points[:, 2], points[:, 3], ".", color="white", markersize=2.5)
        ax.set_xlim(0, lx)
        ax.set_ylim(0, ly)
        ax.set_aspect("equal")
        ax.set_title(f"{spec['robots']} robots, $r_t$ = {spec['r_t_m']:g} m, "
                     f"{int(history.samples[0])} samples", fontsize=9)
        ax.set_xlabel("x (m)")
    axes[0].set_ylabel("y (m)")
    if image is not None:
        fig.colorbar(image, ax=list(axes), label="GP variance")
    else:
        axes[0].text(0.5, 0.5, "no finished run to show", ha="center", va="center",
                     transform=axes[0].transAxes)
    fig.suptitle(f"GP variance at t = {t_map:g} s; trajectories (white), r_t (red)")
    return save(fig, path)


def score_maps(maps: Mapping[str, np.ndarray], damages: Mapping[str, Sequence[Any]],
               plate_size_m: Mapping[str, Sequence[float]], titles: Mapping[str, str],
               path: Path, nodal_lines: Mapping[str, Any] | None = None,
               theta_z: float = 2.0) -> Path:
    """Fig. 5: per case the mean damage score (z) map, its true damages outlined in green,
    the intact plate's zero-mode lines dotted (light grey on the dark map) where given.

    Parameters
    ----------
    maps
        Case -> ``(n_x, n_y)`` mean z-score per cell.
    damages
        Case -> its damages' cell lists (``[[(i, j), ...], ...]``).
    plate_size_m
        Case -> ``(lx, ly)``.
    titles
        Case -> the panel's title.
    nodal_lines
        Case -> ``(x_m, y_m, values)`` with ``values`` ``(len(x_m), len(y_m), M)``: the
        intact dominant mode shapes, whose zero lines are drawn.
    theta_z
        The detection threshold, marked on the colour bar.
    """
    cases = list(maps)
    columns = min(5, max(1, len(cases)))
    rows = max(1, math.ceil(len(cases) / columns))
    fig = Figure(figsize=(2.9 * columns + 1.0, 2.9 * rows + 0.4), layout="constrained")
    axes = fig.subplots(rows, columns, squeeze=False)
    finite = [m[np.isfinite(m)] for m in maps.values() if np.isfinite(m).any()]
    top = max([float(np.max(f)) for f in finite] + [theta_z + 1.0])
    bottom = min([float(np.min(f)) for f in finite] + [-1.0])
    image = None
    for ax in axes.ravel()[len(cases):]:
        ax.set_axis_off()
    for ax, case in zip(axes.ravel(), cases):
        z = np.asarray(maps[case], dtype=float)
        lx, ly = plate_size_m[case]
        nx, ny = z.shape
        image = ax.imshow(z.T, origin="lower", extent=(0, lx, 0, ly), cmap="magma",
                          vmin=bottom, vmax=top, interpolation="nearest")
        mask = np.zeros((nx, ny))
        for cells in damages.get(case, []):
            c = np.asarray(cells, dtype=int).reshape(-1, 2)
            mask[c[:, 0], c[:, 1]] = 1.0
        if mask.any():
            padded = np.pad(mask, 1)
            xc = (np.arange(nx + 2) - 0.5) * lx / nx
            yc = (np.arange(ny + 2) - 0.5) * ly / ny
            ax.contour(xc, yc, padded.T, levels=[0.5], colors="limegreen", linewidths=1.2)
        if nodal_lines and case in nodal_lines:
            gx, gy, values = nodal_lines[case]
            for k in range(values.shape[2]):
                ax.contour(gx, gy, values[:, :, k].T, levels=[0.0], colors="0.85",
                           linewidths=0.9, linestyles="dotted")
        ax.set_title(titles.get(case, case), fontsize=8)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_aspect("equal")
    if image is not None:
        bar = fig.colorbar(image, ax=list(axes.ravel()), label="mean damage score z")
        bar.ax.axhline(theta_z, color="cyan", linewidth=1.0)
    fig.suptitle("Mean damage scores per case: true damage in green, zero-mode lines dotted")
    return save(fig, path)
