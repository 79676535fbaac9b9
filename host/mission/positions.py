"""Where a mission's robots start: the configured points, the default ones, seeded random ones.

The default points follow the plate: the midpoint of the edge y = 0, 2 cm in (on the paper's
plate a free edge, an antinode of both dominant modes: DESIGN.md), and four points at fixed
fractions of the plate, away from the clamped edges x = 0 and x = Lx. On the paper's 1 m x 1 m
plate they are (0.5, 0.02), (0.25, 0.3), (0.75, 0.3), (0.3, 0.75), (0.7, 0.7) m.

Every point is checked: off the plate is an error, two configured robots closer than a body
width (they overlap whatever their headings) are an error, random points are drawn apart by
their bodies' circumcircles and a clearance (so that any headings fit), and a robot on a
clamped edge (the plate does not move there: it records only noise) is warned about.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np

from host.config import Config, ConfigError

# The default points: x as a fraction of Lx; y as a fraction of Ly, or metres from y = 0.
_EDGE_POINT = (0.5, 0.02)  # (fraction of Lx, metres from the edge y = 0)
_INTERIOR_FRACTIONS = ((0.25, 0.3), (0.75, 0.3), (0.3, 0.75), (0.7, 0.7))

# Random points for robots beyond the list keep this far from the edges.
RANDOM_MARGIN_M = 0.05

# Two robot bodies (host/robot_params.toml: 60 x 40 mm) overlap for any headings when their
# centres are closer than the body's width.
BODY_WIDTH_M = 0.040
# Random points keep two bodies' circumcircles (radius 36 mm) and 10 mm apart: any headings fit.
RANDOM_SPACING_M = 2 * math.hypot(0.030, 0.020) + 0.010


class PositionWarning(UserWarning):
    """A robot stands where it can hardly do its work (e.g. on a clamped edge)."""


def default_positions(size_m: tuple[float, float]) -> list[tuple[float, float]]:
    """The five default points on a plate of ``size_m`` (see the module docstring)."""
    lx, ly = size_m
    points = [(_EDGE_POINT[0] * lx, min(_EDGE_POINT[1], ly / 2))]
    points += [(fx * lx, fy * ly) for fx, fy in _INTERIOR_FRACTIONS]
    return [(float(x), float(y)) for x, y in points]


def robot_positions(config: Config, size_m: tuple[float, float], edges: Any = None,
                    spacing_m: float = RANDOM_SPACING_M) -> list[tuple[float, float]]:
    """The start point of each robot: ``mission.positions_m`` (or the default points when it is
    empty), then seeded random points ``spacing_m`` from every other; each checked (module
    docstring).

    ``edges`` is the scenario's edge conditions (``.x0``, ``.x1``, ``.y0``, ``.y1``: "clamped",
    ...) for the clamped-edge warning; None skips it.
    """
    mission = config.mission
    given = mission.positions_m if mission.positions_m else default_positions(size_m)
    positions = [(float(x), float(y)) for x, y in given[: mission.robots]]
    for i, (x, y) in enumerate(positions):
        if not (0.0 <= x <= size_m[0] and 0.0 <= y <= size_m[1]):
            raise ConfigError(f"mission.positions_m[{i}]: [{x}, {y}] is off the "
                              f"{size_m[0]} m x {size_m[1]} m plate")
    _check_overlaps(positions)
    rng = np.random.default_rng([mission.seed, 0x505])
    margin = np.minimum(RANDOM_MARGIN_M, np.asarray(size_m) / 4)
    positions += random_points(rng, mission.robots - len(positions), margin,
                               np.asarray(size_m) - margin, positions, spacing_m)
    if edges is not None:
        _warn_on_clamps(positions, size_m, edges)
    return positions


# Draws per random robot before the plate counts as too crowded.
_PLACEMENT_ATTEMPTS = 10_000


def random_points(rng: np.random.Generator, count: int, low: Any, high: Any,
                  taken: list[tuple[float, float]], spacing_m: float) -> list[tuple[float, float]]:
    """``count`` seeded random points in the box [low, high], each at least ``spacing_m`` from
    every point of ``taken`` and from the ones drawn before it."""
    xy = [np.asarray(p, dtype=np.float64) for p in taken]
    points: list[tuple[float, float]] = []
    for _ in range(count):
        for _ in range(_PLACEMENT_ATTEMPTS):
            p = rng.uniform(low, high)
            if not xy or np.min(np.hypot(*(np.asarray(xy) - p).T)) >= spacing_m:
                break
        else:
            raise ConfigError(f"mission.robots: no room for robot {len(xy)} on the plate: "
                              f"{_PLACEMENT_ATTEMPTS} random points all closer than "
                              f"{spacing_m * 1e3:.0f} mm to another robot")
        xy.append(p)
        points.append((float(p[0]), float(p[1])))
    return points


def _check_overlaps(positions: list[tuple[float, float]]) -> None:
    xy = np.asarray(positions)
    d = np.hypot(xy[:, None, 0] - xy[None, :, 0], xy[:, None, 1] - xy[None, :, 1])
    i, j = np.nonzero(np.triu(d < BODY_WIDTH_M, k=1))
    if len(i) == 0:
        return
    a, b = int(i[0]), int(j[0])
    raise ConfigError(f"mission.positions_m[{a}] and mission.positions_m[{b}]: the robots stand "
                      f"{d[a, b] * 1e3:.0f} mm apart, their {BODY_WIDTH_M * 1e3:.0f} mm wide bodies "
                      "overlap")


def _warn_on_clamps(positions: list[tuple[float, float]], size_m: tuple[float, float],
                    edges: Any) -> None:
    half = BODY_WIDTH_M / 2
    for k, (x, y) in enumerate(positions):
        near = {"x0": x, "x1": size_m[0] - x, "y0": y, "y1": size_m[1] - y}
        for edge, distance in near.items():
            if getattr(edges, edge) == "clamped" and distance < half:
                warnings.warn(f"robot {k} at ({x:.3f}, {y:.3f}) m stands on the clamped edge "
                              f"{edge}: the plate does not move there", PositionWarning,
                              stacklevel=3)
