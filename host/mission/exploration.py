"""The explore mission's results: samples, trajectories, and the float64 GP variance reference.

What the robots did is read from three places that do not depend on each other: the firmware's
own counters (``fw_explore_report``: samples, avoidances, replans, stuck events), the base
station's log of the messages it heard (each broadcast sample: who, when, where), and the
world (trajectories, distances, closest approach to the edge, body overlaps, final poses) with
each robot's battery.

The variance reference is the paper's GP (§IV-C, eq. 4-5) in float64: an RBF kernel of the
navigation configuration's sigma_v and l, observations with noise sigma_n, the posterior
variance of every point of a grid over the plate (10 mm, the paper's delta_phi) given all
sample positions known at a time. Up to :data:`GLOBAL_GP_MAX` samples it is the exact global
GP; beyond, each block of the grid is conditioned on the samples within
:data:`LOCAL_CUTOFF_LENGTHS` length scales of it (a farther sample's kernel value is below
exp(-cutoff^2 / 2) = 1.4e-11 of sigma_v^2 and changes no variance by more than that).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from host.binding import lib

GRID_SPACING_M = 0.01
GLOBAL_GP_MAX = 3000
LOCAL_CUTOFF_LENGTHS = 7.0
_BLOCK_M = 0.25  # side of a grid block of the local GP


@dataclass(frozen=True)
class GpKernel:
    """The paper's RBF kernel: k(x, x') = sigma_v^2 exp(-|x - x'|^2 / (2 l^2)), noise sigma_n."""

    sigma_v: float = 1.0
    length_m: float = 0.1
    sigma_n: float = 0.01

    @classmethod
    def of(cls, navigation: Any) -> "GpKernel":
        """The kernel of a ``NavigationConfig`` (host.config)."""
        return cls(float(navigation.sigma_v), float(navigation.length_m), float(navigation.sigma_n))

    def matrix(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        d2 = ((a[:, None, :] - b[None, :, :]) ** 2).sum(axis=2)
        return self.sigma_v**2 * np.exp(-d2 / (2.0 * self.length_m**2))


def gp_variance(samples_m: np.ndarray, query_m: np.ndarray, kernel: GpKernel) -> np.ndarray:
    """Posterior variance at ``query_m`` ``(Q, 2)`` given samples at ``samples_m`` ``(N, 2)``:
    k(x*, x*) - k*^T (K + sigma_n^2 I)^-1 k*, float64 (Cholesky)."""
    samples_m = np.asarray(samples_m, dtype=np.float64).reshape(-1, 2)
    query_m = np.asarray(query_m, dtype=np.float64).reshape(-1, 2)
    prior = np.full(len(query_m), kernel.sigma_v**2)
    if len(samples_m) == 0:
        return prior
    k = kernel.matrix(samples_m, samples_m) + kernel.sigma_n**2 * np.eye(len(samples_m))
    chol = np.linalg.cholesky(k)
    w = np.linalg.solve(chol, kernel.matrix(samples_m, query_m))
    return np.maximum(prior - (w * w).sum(axis=0), 0.0)


def plate_grid(size_m: tuple[float, float], spacing_m: float = GRID_SPACING_M) -> tuple[np.ndarray, np.ndarray]:
    """Grid coordinates over the plate, edges included: ``(xs, ys)``."""
    nx = int(round(size_m[0] / spacing_m)) + 1
    ny = int(round(size_m[1] / spacing_m)) + 1
    return np.linspace(0.0, size_m[0], nx), np.linspace(0.0, size_m[1], ny)


def variance_map(samples_m: np.ndarray, size_m: tuple[float, float], kernel: GpKernel,
                 spacing_m: float = GRID_SPACING_M) -> np.ndarray:
    """The posterior variance on the plate grid, ``(ny, nx)`` (row j is y = ys[j]); module
    docstring for the exact and the local form."""
    xs, ys = plate_grid(size_m, spacing_m)
    samples_m = np.asarray(samples_m, dtype=np.float64).reshape(-1, 2)
    gx, gy = np.meshgrid(xs, ys)
    query = np.column_stack([gx.ravel(), gy.ravel()])
    if len(samples_m) <= GLOBAL_GP_MAX:
        return gp_variance(samples_m, query, kernel).reshape(gy.shape)
    out = np.empty(len(query))
    cut = LOCAL_CUTOFF_LENGTHS * kernel.length_m
    bx = np.floor(query[:, 0] / _BLOCK_M).astype(np.int64)
    by = np.floor(query[:, 1] / _BLOCK_M).astype(np.int64)
    for key in np.unique(bx * 100_000 + by):
        sel = (bx * 100_000 + by) == key
        block = query[sel]
        lo, hi = block.min(axis=0) - cut, block.max(axis=0) + cut
        near = np.all((samples_m >= lo) & (samples_m <= hi), axis=1)
        out[sel] = gp_variance(samples_m[near], block, kernel)
    return out.reshape(gy.shape)


def max_variance(samples_m: np.ndarray, size_m: tuple[float, float], kernel: GpKernel,
                 spacing_m: float = GRID_SPACING_M) -> float:
    """The largest posterior variance over the plate grid."""
    return float(variance_map(samples_m, size_m, kernel, spacing_m).max())


@dataclass
class Exploration:
    """What an explore run gives back.

    ``metrics`` is the ``exploration`` object of metrics.json; ``samples`` (t_s, robot, x_m,
    y_m) are the samples as the base station heard them broadcast (t_s: when it heard them),
    ``trajectories`` each robot's path from the world (t_us, x_m, y_m, heading_rad), thinned.
    """

    metrics: dict[str, Any]
    samples: list[tuple[float, int, float, float]] = field(default_factory=list)
    trajectories: list[list[tuple[int, float, float, float]]] = field(default_factory=list)


def heard_samples(station: Any) -> list[tuple[float, int, float, float]]:
    """The samples the base station heard: (t_s, robot, x_m, y_m), in the order heard."""
    out = []
    for m in station.messages:
        if m.fields.get("type") == lib.MSG_TYPE_SAMPLE:
            out.append((m.time_us / 1e6, int(m.sender), m.fields["x_mm"] / 1000.0,
                        m.fields["y_mm"] / 1000.0))
    return out


def variance_over_time(samples: list[tuple[float, int, float, float]], times_s: np.ndarray,
                       size_m: tuple[float, float], kernel: GpKernel,
                       spacing_m: float = 0.02) -> np.ndarray:
    """The largest posterior variance over the plate at each of ``times_s``, given the samples
    heard by then (the paper's Fig. 4a, for one run)."""
    t = np.array([s[0] for s in samples])
    xy = np.array([(s[2], s[3]) for s in samples]).reshape(-1, 2)
    return np.array([max_variance(xy[t <= when], size_m, kernel, spacing_m) for when in times_s])


# (per robot key, fw_explore_report field): a robot on another mission counts 0 of each.
_COUNTERS = (("samples", "samples_taken"), ("samples_received", "samples_received"),
             ("samples_held", "samples_held"), ("samples_dropped", "samples_dropped"),
             ("avoidance_manoeuvres", "avoidances"), ("replans", "replans"),
             ("stuck_events", "stuck_events"), ("legs", "legs"), ("fixes", "fixes"),
             ("fix_timeouts", "fix_timeouts"))


def exploration_result(setup: Any, end_us: int) -> Exploration:
    """The explore mission's results at the end of a run (module docstring)."""
    config = setup.config
    size = tuple(setup.scenario.plate.size_m)
    world = setup.world
    stats = world.stats
    kernel = GpKernel.of(config.firmware.navigation)
    robots = []
    for index, sim in enumerate(setup.robots):
        rep = sim.firmware.explore_report()
        report = sim.firmware.report()
        power = setup.devices[index].power
        pose = world.pose_at(index, end_us)
        brownout = None if power is None or power.brownout_us is None else power.brownout_us / 1e6
        counters = {name: 0 if rep is None else int(getattr(rep, field_name))
                    for name, field_name in _COUNTERS}
        robots.append({
            "robot_id": index, "mission": report.mission,
            "state": report.state, "fault": report.fault, "phase": report.phase,
            **counters,
            "exploration_done": rep is not None and bool(rep.done),
            "distance_m": float(stats.distance_m[index]),
            "battery_end_fraction": None if power is None else float(power.remaining_fraction(end_us)),
            "brownout_s": brownout,
            "final_pose": {"x_m": pose.x_m, "y_m": pose.y_m, "heading_rad": pose.heading_rad},
        })
    samples = heard_samples(setup.station)
    xy = np.array([(s[2], s[3]) for s in samples]).reshape(-1, 2)
    metrics = {
        "samples_total": sum(r["samples"] for r in robots),
        "samples_per_robot": [r["samples"] for r in robots],
        "samples_heard": len(samples),
        "max_variance_final": max_variance(xy, size, kernel),
        "avoidance_manoeuvres": sum(r["avoidance_manoeuvres"] for r in robots),
        "replans": sum(r["replans"] for r in robots),
        "stuck_events": sum(r["stuck_events"] for r in robots),
        "min_edge_distance_m": float(stats.min_edge_distance_m),
        "body_overlaps": int(stats.body_overlaps),
        "max_penetration_m": float(stats.max_penetration_m),
        "distance_m": [r["distance_m"] for r in robots],
        "battery_end_fraction": [r["battery_end_fraction"] for r in robots],
        "brownouts": sum(1 for r in robots if r["brownout_s"] is not None),
        "physics_steps": int(stats.steps),
        "kernel": {"sigma_v": kernel.sigma_v, "length_m": kernel.length_m, "sigma_n": kernel.sigma_n},
        "robots": robots,
    }
    for key in ("min_edge_distance_m", "max_penetration_m"):
        if not math.isfinite(metrics[key]):
            metrics[key] = None
    return Exploration(metrics, samples, [list(t) for t in stats.trajectories])


# ---- recordings ------------------------------------------------------------------------------

# The variance map of a recording is drawn this often (simulated time) and this fine.
RECORDING_VARIANCE_PERIOD_S = 20.0
RECORDING_VARIANCE_SPACING_M = 0.01


@dataclass
class ExplorationTrace:
    """What a recording of an explore run draws (kept on the run result, not in metrics.json).

    ``snapshots`` are the world every second: (t_us, poses (N, 3), ToF ranging (N, 3));
    ``caster`` casts the robots' cones (host.sim.world.tof.ConeCaster) on those poses.
    """

    size_m: tuple[float, float]
    kernel: GpKernel
    samples: list[tuple[float, int, float, float]]
    trajectories: list[list[tuple[int, float, float, float]]]
    snapshots: list[tuple[int, np.ndarray, np.ndarray]]
    caster: Any
    body_m: tuple[float, float]  # length, width


def exploration_trace(setup: Any, explored: Exploration) -> ExplorationTrace:
    world = setup.world
    body = world.params.body
    return ExplorationTrace(tuple(world.plate_size_m), GpKernel.of(setup.config.firmware.navigation),
                            explored.samples, explored.trajectories, list(setup.snapshots or []),
                            world._caster, (body.length_m, body.width_m))


def _outline(pose: np.ndarray, length: float, width: float) -> np.ndarray:
    c, s = math.cos(pose[2]), math.sin(pose[2])
    local = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1], [1, 1]]) * (length / 2, width / 2)
    return pose[:2] + local @ np.array([[c, s], [-s, c]])


def write_exploration_recording(trace: ExplorationTrace, path: Any, recording_id: str) -> Any:
    """The explore run as a Rerun recording, on the ``sim_time`` timeline, in one 2D view of
    the plate (pixels of RECORDING_VARIANCE_SPACING_M, x right, y up turned down as images are):

    - ``map/variance``: the GP variance over the plate given the samples heard so far, every
      RECORDING_VARIANCE_PERIOD_S;
    - ``map/samples``: the sample positions heard so far;
    - ``map/robots/<id>/body``: the robot's outline every second; ``.../trajectory``: its path
      so far; ``.../tof``: the ray to what each ranging ToF sensor sees (its nearest hit).
    """
    import rerun as rr

    spacing = RECORDING_VARIANCE_SPACING_M
    lx, ly = trace.size_m

    def px(xy: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        return np.column_stack([xy[:, 0] / spacing, (ly - xy[:, 1]) / spacing])

    rec = rr.RecordingStream("swarm-emu", recording_id=recording_id)
    rec.save(str(path))
    rec.log("map/plate", rr.LineStrips2D([px([(0, 0), (lx, 0), (lx, ly), (0, ly), (0, 0)])]), static=True)
    times = [s[0] for s in trace.samples]  # in the order heard: ascending
    # The maps reach the last sample heard even when no outline snapshot follows it.
    end_s = max([t / 1e6 for t, _, _ in trace.snapshots] + times + [0.0])
    for t_s in np.arange(0.0, end_s + RECORDING_VARIANCE_PERIOD_S, RECORDING_VARIANCE_PERIOD_S):
        heard = trace.samples[:bisect.bisect_right(times, t_s)]
        xy = np.array([(s[2], s[3]) for s in heard]).reshape(-1, 2)
        grid = variance_map(xy, trace.size_m, trace.kernel, spacing)[::-1]  # y up -> image rows down
        rgb = (np.clip(grid / trace.kernel.sigma_v**2, 0.0, 1.0)[..., None] * np.array([255, 200, 60])).astype(np.uint8)
        rec.set_time("sim_time", duration=float(t_s))
        rec.log("map/variance", rr.Image(rgb))
    for k, (t_s, robot, x, y) in enumerate(trace.samples):
        rec.set_time("sim_time", duration=float(t_s))
        rec.log("map/samples", rr.Points2D(px([(s[2], s[3]) for s in trace.samples[:k + 1]]), radii=1.5))
    caster = trace.caster
    for t_us, poses, ranging in trace.snapshots:
        rec.set_time("sim_time", duration=t_us / 1e6)
        for robot, pose in enumerate(poses):
            base = f"map/robots/{robot}"
            rec.log(f"{base}/body", rr.LineStrips2D([px(_outline(pose, *trace.body_m))], labels=[str(robot)]))
            path_xy = [(p[1], p[2]) for p in trace.trajectories[robot] if p[0] <= t_us]
            if len(path_xy) >= 2:
                rec.log(f"{base}/trajectory", rr.LineStrips2D([px(path_xy)]))
            rays = []
            for sensor in range(len(caster.mounts)):
                if not ranging[robot, sensor]:
                    continue
                ox, oy, axis = caster.origin_and_axis(pose, sensor)
                hit = caster.hit(poses, robot, sensor)
                reach = hit.range_m if hit is not None else caster.max_range_m
                rays.append(px([(ox, oy), (ox + reach * math.cos(axis), oy + reach * math.sin(axis))]))
            rec.log(f"{base}/tof", rr.LineStrips2D(rays) if rays else rr.Clear(recursive=False))
    rec.flush()
    rec.disconnect()
    return path
