"""Stage I: the exploration GP's variance history against scikit-learn, the sweep's specs,
its analysis and outputs (on synthetic runs), and the paper's finding (on the explore mission,
when the build has it)."""

from __future__ import annotations

import csv
import io
import json
import math

import numpy as np
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel

from host.binding.robot import MISSIONS
from host.estimation import STAGE_I_KERNEL, RbfKernel
from host.experiments import Sweep, load_runs, run_sweep
from host.experiments.exploration import (AnalysisSettings, ExplorationPlan, analyse,
                                          candidate_offsets, observed_decisions,
                                          observed_history, run_outcome, thin_track,
                                          write_outputs)
from host.experiments.gp_variance import plate_grid, variance_history
from host.experiments.synthetic import exploration_random_walk

SYNTHETIC = "host.experiments.synthetic:exploration_random_walk"


def sklearn_variance(kernel: RbfKernel, xy: np.ndarray, query: np.ndarray) -> np.ndarray:
    """The posterior variance of scikit-learn's GP with the kernel fixed (no optimizer):
    sigma_v^2 RBF(l), observation noise sigma_n^2 as ``alpha`` (so it is not added at the
    query points, as in the paper's eq. 4b)."""
    if len(xy) == 0:
        return np.full(len(query), kernel.sigma_v**2)
    gp = GaussianProcessRegressor(
        ConstantKernel(kernel.sigma_v**2, "fixed") * RBF(kernel.length_m, "fixed"),
        alpha=kernel.sigma_n**2, optimizer=None, normalize_y=False)
    gp.fit(xy, np.zeros(len(xy)))
    _, std = gp.predict(query, return_std=True)
    return std**2


def grid_query(x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
    gx, gy = np.meshgrid(x_m, y_m, indexing="ij")
    return np.column_stack([gx.ravel(), gy.ravel()])


@pytest.mark.parametrize("kernel", [STAGE_I_KERNEL, RbfKernel(2.0, 0.05, 0.003),
                                    RbfKernel(1.0, 0.004, 0.01)],
                         ids=["stage-I", "short-l", "below-the-grid"])
def test_variance_history_is_scikit_learns_posterior_variance_at_every_time(kernel):
    rng = np.random.default_rng(3)
    xy = rng.uniform(0.0, 1.0, (70, 2))
    xy[5] = xy[4] + 1e-4                     # nearly one sample twice
    t = rng.uniform(0.0, 600.0, 70)
    x_m, y_m = plate_grid((1.0, 0.8), 0.04)
    times = np.array([0.0, 100.0, 250.0, 250.0, 599.0, 700.0])
    history = variance_history(xy, t, x_m, y_m, times, kernel, keep_maps=True)
    query = grid_query(x_m, y_m)
    for k, when in enumerate(times):
        seen = xy[t <= when]
        expected = sklearn_variance(kernel, seen, query).reshape(len(x_m), len(y_m))
        np.testing.assert_allclose(history.maps[k], expected, rtol=0, atol=1e-9 * kernel.sigma_v**2)
        assert history.samples[k] == len(seen)
        assert history.max_variance[k] == pytest.approx(expected.max(), abs=1e-9)
        assert history.mean_variance[k] == pytest.approx(expected.mean(), abs=1e-9)
        i, j = np.unravel_index(np.argmax(history.maps[k]), history.maps[k].shape)
        assert tuple(history.argmax_m[k]) == (x_m[i], y_m[j])


def test_variance_history_on_the_10mm_grid_with_a_swarms_worth_of_samples():
    """The separable basis on the paper's 101 x 101 grid, 400 samples: as scikit-learn."""
    rng = np.random.default_rng(8)
    xy = rng.uniform(0.0, 1.0, (400, 2))
    x_m, y_m = plate_grid((1.0, 1.0), 0.01)
    history = variance_history(xy, np.arange(400.0), x_m, y_m, np.array([150.0, 399.0]),
                               keep_maps=True)
    query = grid_query(x_m, y_m)
    for k, n in enumerate((151, 400)):
        expected = sklearn_variance(STAGE_I_KERNEL, xy[:n], query).reshape(101, 101)
        np.testing.assert_allclose(history.maps[k], expected, rtol=0, atol=1e-9)


def test_the_order_of_the_samples_does_not_matter_and_later_samples_play_no_part():
    rng = np.random.default_rng(1)
    xy = rng.uniform(0, 1, (40, 2))
    t = rng.uniform(0, 100, 40)
    x_m, y_m = plate_grid((1.0, 1.0), 0.05)
    times = np.array([20.0, 60.0])
    a = variance_history(xy, t, x_m, y_m, times, keep_maps=True)
    perm = rng.permutation(40)
    b = variance_history(xy[perm], t[perm], x_m, y_m, times, keep_maps=True)
    np.testing.assert_allclose(a.maps, b.maps, atol=1e-12)
    late = variance_history(np.vstack([xy, [[0.5, 0.5]]]), np.append(t, 1e6), x_m, y_m, times)
    np.testing.assert_array_equal(late.max_variance, a.max_variance)


def test_without_samples_the_variance_is_the_prior_everywhere():
    x_m, y_m = plate_grid((1.0, 1.0), 0.1)
    history = variance_history(np.zeros((0, 2)), np.zeros(0), x_m, y_m, np.array([0.0, 5.0]),
                               RbfKernel(1.5, 0.1, 0.01))
    assert list(history.max_variance) == [2.25, 2.25]
    assert list(history.samples) == [0, 0]


@pytest.mark.parametrize("call, message", [
    (lambda g: variance_history(np.zeros((2, 3)), np.zeros(2), *g, [0.0]), "sample_xy"),
    (lambda g: variance_history(np.zeros((2, 2)), np.zeros(3), *g, [0.0]), "sample times"),
    (lambda g: variance_history(np.zeros((2, 2)), np.zeros(2), *g, [5.0, 1.0]), "non-decreasing"),
    (lambda g: variance_history(np.full((1, 2), np.nan), np.zeros(1), *g, [0.0]), "finite"),
    (lambda g: plate_grid((1.0, 1.0), 0.0), "spacing"),
])
def test_malformed_input_is_refused_by_name(call, message):
    with pytest.raises(ValueError, match=message):
        call(plate_grid((1.0, 1.0), 0.1))


def test_what_a_robot_observes_is_the_largest_candidate_variance_by_scikit_learn():
    """At each of its samples a robot sees the variance at its candidate targets given the
    samples within r_e heard by then (Algorithm 1, eq. 6): checked by scikit-learn."""
    spec = {"robots": 2, "r_t_m": 0.1, "r_e_m": 0.2, "s_t": 4, "sigma_v": 1.0,
            "length_m": 0.1, "sigma_n": 0.01}
    samples = [[10.0, 0, 0.05, 0.05], [12.0, 1, 0.6, 0.6], [30.0, 0, 0.12, 0.08],
               [31.0, 1, 0.62, 0.75], [45.0, 0, 0.2, 0.1], [46.0, 1, 0.95, 0.95]]
    result = {"samples": samples, "plate_size_m": [1.0, 1.0]}
    decisions = observed_decisions(result, spec)
    offsets = candidate_offsets(0.1, 4)
    assert len(offsets) == 16 and np.allclose(np.hypot(*offsets.T).max(), 0.1)
    xy = np.array(samples)[:, 2:]
    for k, (t, robot, seen) in enumerate(decisions):
        assert (t, robot) == (samples[k][0], samples[k][1])
        known = xy[: k + 1]
        local = known[np.hypot(*(known - xy[k]).T) < 0.2]
        targets = xy[k] + offsets
        targets = targets[np.all((targets >= 0) & (targets <= 1), axis=1)]
        assert seen == pytest.approx(sklearn_variance(STAGE_I_KERNEL, local, targets).max(),
                                     abs=1e-12)
    # The first robot's first sample (a corner: most candidates off the plate) sees its
    # own sample only; the second's last stands by the corner (1, 1).
    history = observed_history(result, spec, np.array([0.0, 11.0, 30.5, 100.0]))
    assert history[0] == 1.0
    assert history[1] == pytest.approx((decisions[0, 2] + 1.0) / 2)
    assert history[2] == pytest.approx((decisions[2, 2] + decisions[1, 2]) / 2)
    assert history[3] == pytest.approx((decisions[4, 2] + decisions[5, 2]) / 2)


# ---- the sweep ----------------------------------------------------------------------------

def test_the_plan_has_a_run_per_size_radius_and_seed_with_the_papers_settings():
    plan = ExplorationPlan()
    specs = plan.specs()
    assert len(specs) == 10 * 3 * 3
    assert len({s["key"] for s in specs}) == len(specs)
    first = specs[0]
    assert first["key"] == "robots001-rt50mm-seed0"
    assert (first["robots"], first["r_t_m"], first["r_e_m"], first["s_t"], first["theta_x_m"],
            first["sigma_v"], first["length_m"], first["sigma_n"], first["duration_s"]) == \
        (1, 0.05, 0.15, 10, 0.01, 1.0, 0.1, 0.01, 1800.0)
    assert {(s["r_t_m"], s["r_e_m"]) for s in specs} == {(0.05, 0.15), (0.1, 0.2), (0.15, 0.25)}
    assert sorted({s["seed"] for s in specs}) == [0, 1, 2]
    reduced = ExplorationPlan(robots=(2, 5), r_t_m=(0.15,), seeds=1, first_seed=7).specs()
    assert [(s["robots"], s["seed"]) for s in reduced] == [(2, 7), (5, 7)]


@pytest.mark.parametrize("change, message", [
    ({"robots": ()}, "--robots"), ({"robots": (0,)}, "--robots"), ({"robots": (2, 2)}, "twice"),
    ({"r_t_m": (0.0,)}, "--r-t"), ({"r_t_m": (0.1, 0.1)}, "twice"), ({"seeds": 0}, "--seeds"),
    ({"s_t": 0}, "--s-t"), ({"duration_s": -1.0}, "--duration"),
    ({"duration_s": math.nan}, "--duration"), ({"theta_x_m": -0.1}, "--theta-x"),
])
def test_a_bad_plan_is_refused_naming_its_flag(change, message):
    with pytest.raises(ValueError, match=message):
        ExplorationPlan(**change)


def test_analysis_settings_times_and_refusals():
    assert list(AnalysisSettings(time_step_s=300).times(1800.0)) == [0, 300, 600, 900, 1200,
                                                                     1500, 1800]
    # the run's end closes the list off the step grid, even for a run shorter than a step
    assert list(AnalysisSettings(time_step_s=700).times(1800.0)) == [0, 700, 1400, 1800]
    assert list(AnalysisSettings(time_step_s=30).times(20.0)) == [0, 20]
    with pytest.raises(ValueError, match="--grid"):
        AnalysisSettings(grid_m=0.5)
    with pytest.raises(ValueError, match="--time-step"):
        AnalysisSettings(time_step_s=0)


def test_a_track_keeps_points_5mm_apart_and_its_last():
    track = [(0.0, 0.1, 0.1), (1.0, 0.101, 0.1), (2.0, 0.2, 0.1), (3.0, 0.2, 0.1),
             (4.0, 0.2, 0.102)]
    assert thin_track(track) == [(0.0, 0.1, 0.1), (2.0, 0.2, 0.1), (4.0, 0.2, 0.102)]


def test_a_run_outcome_is_json_with_samples_in_time_order():
    out = run_outcome(samples=[(20.0, 1, 0.3, 0.4), (15.0, 0, np.float64(0.1), 0.2)],
                      trajectories=[[(0.0, 0.1, 0.2)], [(0.0, 0.3, 0.4)]], plate_size_m=(1, 1),
                      sim_time_s=30.0, exploration={"samples_total": 2})
    assert json.loads(json.dumps(out)) == out
    assert out["samples"] == [[15.0, 0, 0.1, 0.2], [20.0, 1, 0.3, 0.4]]


def synthetic_plan(**change) -> ExplorationPlan:
    values = dict(robots=(1, 4), r_t_m=(0.05, 0.15), seeds=2, duration_s=300.0, run=SYNTHETIC)
    values.update(change)
    return ExplorationPlan(**values)


def test_a_synthetic_run_is_deterministic_and_keeps_to_the_plate_and_theta_x():
    spec = synthetic_plan(robots=(6,), seeds=1, duration_s=900.0).specs()[0]
    a, b = exploration_random_walk(dict(spec)), exploration_random_walk(dict(spec))
    assert a == b and a["exploration"]["synthetic"] is True
    xy = np.array(a["samples"])[:, 2:]
    assert len(xy) > 6 * 900 / 20 * 0.8
    assert np.all((xy >= 0) & (xy <= 1))
    d = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
    np.fill_diagonal(d, np.inf)
    assert d.min() >= spec["theta_x_m"] - 1e-6
    other = exploration_random_walk({**spec, "seed": spec["seed"] + 1})
    assert other["samples"] != a["samples"]


def test_the_analysis_of_a_sweep_writes_the_csv_and_figures_whole(tmp_path):
    plan = synthetic_plan()
    summary = run_sweep(Sweep(plan.specs(), plan.run, tmp_path, "exploration"), progress=False,
                        stream=io.StringIO())
    assert summary.complete and summary.failed == 0
    settings = AnalysisSettings(time_step_s=60.0, grid_m=0.02, map_time_s=120.0, map_robots=5)
    results, paths = write_outputs(tmp_path, plan, load_runs(tmp_path), settings)
    assert [p.name for p in paths] == ["exploration.csv", "exploration_heatmaps.png",
                                      "exploration_maps.png"]
    for path in paths[1:]:
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = list(csv.DictReader(io.StringIO(paths[0].read_text())))
    assert len(rows) == len(plan.specs()) * 6
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["runs.jsonl"] + [p.name for p in paths])           # no temporary file left
    # Each row is the history of its run, recomputed here from runs.jsonl's samples.
    records = load_runs(tmp_path)
    row = next(r for r in rows if r["key"] == "robots004-rt150mm-seed1" and r["t_s"] == "240.0")
    samples = np.array(records["robots004-rt150mm-seed1"].result["samples"])
    seen = samples[samples[:, 0] <= 240.0][:, 2:]
    x_m, y_m = plate_grid((1.0, 1.0), 0.02)
    expected = sklearn_variance(STAGE_I_KERNEL, seen, grid_query(x_m, y_m))
    assert int(row["samples"]) == len(seen)
    assert float(row["max_variance"]) == pytest.approx(expected.max(), abs=1e-9)
    assert float(row["mean_variance"]) == pytest.approx(expected.mean(), abs=1e-9)
    spec = records["robots004-rt150mm-seed1"].spec
    assert float(row["observed_variance"]) == observed_history(
        records["robots004-rt150mm-seed1"].result, spec, np.array([240.0]))[0]
    # The heatmap is the mean over seeds.
    grid, times = results.heatmap(0.15, [1, 4])
    k = list(times).index(240.0)
    both = [c.max_variance[k] for c in results.curves if c.spec["robots"] == 4
            and c.spec["r_t_m"] == 0.15]
    assert grid[1, k] == pytest.approx(np.mean(both)) and len(both) == 2
    # The same records give the same bytes.
    again = tmp_path / "again"
    again.mkdir()
    _, paths_again = write_outputs(again, plan, load_runs(tmp_path), settings)
    assert paths_again[0].read_bytes() == paths[0].read_bytes()


def test_failed_and_missing_runs_are_left_out_of_the_analysis_and_named(tmp_path):
    plan = synthetic_plan(robots=(2,), r_t_m=(0.1,), seeds=3)
    specs = plan.specs()
    run_sweep(Sweep(specs[:2], plan.run, tmp_path, "x"), progress=False, stream=io.StringIO())
    records = dict(load_runs(tmp_path))
    failed = records[specs[1]["key"]]
    records[specs[1]["key"]] = type(failed)(failed.key, failed.spec, None,
                                            {"type": "ValueError", "message": "x"}, 0.0)
    results = analyse(plan, records, AnalysisSettings(time_step_s=100.0, grid_m=0.05))
    assert [c.key for c in results.curves] == [specs[0]["key"]]
    assert results.failed == [specs[1]["key"]] and results.missing == [specs[2]["key"]]


# ---- the paper's finding, on the explore mission ------------------------------------------

@pytest.mark.skipif("explore" not in MISSIONS, reason="this build has no explore mission")
def test_small_r_t_lowers_the_variance_faster_early_and_large_r_t_more_later(tmp_path):
    """§V-A: "lower observed uncertainty at early times for smaller radii, while larger radii
    become more effective at reducing uncertainty as time progresses"; Fig. 4a: "smaller r_t
    values lead to faster local variance reduction", larger ones "more effectively reduce
    global uncertainty over time". A reduced sweep: 2 robots, 8 minutes, r_t 0.05 and 0.15 m
    (two missions, about a minute each on this machine). Measured: what the robots observe at
    120 s 0.12 against 0.67; the mean variance over the plate at 480 s 0.59 against 0.35."""
    plan = ExplorationPlan(robots=(2,), r_t_m=(0.05, 0.15), seeds=1, duration_s=480.0)
    run_sweep(Sweep(plan.specs(), plan.run, tmp_path, "exploration"), progress=False,
              stream=io.StringIO())
    results = analyse(plan, load_runs(tmp_path), AnalysisSettings(time_step_s=60.0))
    assert not results.failed and len(results.curves) == 2
    small, large = results.curves
    early = list(small.times_s).index(120.0)
    assert small.observed_variance[early] < large.observed_variance[early]       # locally
    assert large.mean_variance[-1] < small.mean_variance[-1]                     # globally


def test_a_run_without_samples_observes_the_prior_at_every_time():
    # A run too short for a first sample (or whose robots faulted first) is analysed, not a crash.
    seen = observed_history({"samples": []}, {"robots": 2, "sigma_v": 0.5}, np.array([0.0, 30.0]))
    assert seen.tolist() == [0.25, 0.25]
