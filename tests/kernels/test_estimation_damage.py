"""The on-board damage map (swarmfw/damage_map.h) and its sample store (mode_samples.h).

References, all host/estimation float64:
- the same tiles: TiledGp with the firmware's layout (10-cell tiles, 0.3 m reach, at most 64
  points) and its selection rule in exact integers, on the same differences d the firmware
  stored (read back from its store): D to 1e-4 of its largest value (float32 curvature and
  sums), every flag equal;
- the paper's global GP on the plate's exact intact prior and the values as the sample packets
  carry them: at least 99 % of the cells (issue 11's goal for the robots' maps), the study's
  99.72 % mean for 300 random samples (docs/estimation.md §4.7).
Also: the store's scales, a budget of one step or unlimited gives the same bits, samples
without values are skipped, the estimate's sign does not matter, too few samples leave an empty
map with a status of its own.
"""

from __future__ import annotations

import numpy as np
import pytest

from helpers.estimation import (NO_VALUE, UNLIMITED, Storage, make_arena, run_job, sample_mantissas,
                                store_arrays, store_of)
from host.binding import ffi, lib
from host.estimation import (CellGrid, EstimationConfig, RbfKernel, TiledGp, TileLayout,
                             estimate_damage, map_agreement, match_modes, normalize_columns)
from host.estimation.tiled import TiledPosterior, TileStats
from host.mission.calibration import build_calibration
from host.sim.plate import Scenario, load_scenario, solve_modes

ROOT_CASES = "host/scenarios"
LENGTHS_UM = (122_500, 74_500)  # Table I's l, halved
RATIO = float(np.float32(0.2))
GRID = CellGrid()


@pytest.fixture(scope="module")
def plates():
    from pathlib import Path
    root = Path(__file__).resolve().parents[2] / ROOT_CASES
    intact = Scenario.default()
    cal = build_calibration(solve_modes(intact, n_modes=12), intact.plate)
    case = load_scenario(root / "case01.json")
    damaged = match_modes(solve_modes(case, n_modes=12), cal.modes)
    return cal, case, damaged


def survey(plates, n=250, seed=3):
    _, _, damaged = plates
    rng = np.random.default_rng(seed)
    pts_mm = np.round(rng.uniform(0.02, 0.98, (n, 2)) * 1000).astype(int)
    values = damaged.values(pts_mm / 1000.0)
    return pts_mm, values / np.max(np.abs(values))


class Map:
    """damage_job over a store, with the calibration in storage."""

    def __init__(self, cal, store, combine=0, theta=2.0, points=64, reach_um=300_000, cells=10,
                 ratio=RATIO):
        self.storage = Storage(cal.image)
        st, self.table = self.storage.open()
        assert st == lib.FW_OK
        self.store = store
        self.cfg = ffi.new("struct damage_config *")
        self.cfg.modes = 2
        self.cfg.length_um = list(LENGTHS_UM) + [0, 0]
        self.cfg.noise_ratio = [ratio, ratio, 0.0, 0.0]
        self.cfg.combine = combine
        self.cfg.theta_z = theta
        self.cfg.tile_cells = cells
        self.cfg.tile_reach_um = reach_um
        self.cfg.tile_points = points
        self.arena, self._mem = make_arena()
        self.flags = ffi.new("uint8_t[]", 1250)
        self.d_tile = ffi.new("float[]", cells * cells)
        self.train = ffi.new("uint16_t[]", points)
        self.job = ffi.new("struct damage_job *")
        self.begin = lib.damage_job_begin(self.job, self.cfg, store, self.table, self.storage.hal,
                                          self.arena, self.flags, 1250, self.d_tile, self.train)
        self.d = ffi.new("float[]", 10_000)
        if self.begin == lib.FW_OK:
            assert lib.damage_job_d_out(self.job, self.d, 10_000) == lib.FW_OK

    def run(self, limit=UNLIMITED):
        assert self.begin == lib.FW_OK
        self.status, self.charged = run_job(lib.damage_job_step, self.job, limit)
        self.stats = ffi.new("struct damage_stats *")
        assert lib.damage_job_finish(self.job, self.stats) == self.status
        return self

    @property
    def flag_map(self) -> np.ndarray:
        bits = np.unpackbits(np.frombuffer(ffi.buffer(self.flags, 1250), dtype=np.uint8),
                             bitorder="little")[:10_000]
        return bits.reshape(100, 100).T.astype(bool)  # bit j * 100 + i -> [i, j]

    @property
    def d_map(self) -> np.ndarray:
        return np.frombuffer(ffi.buffer(self.d, 40_000), dtype=np.float32).reshape(100, 100)


class IntegerTiledGp(TiledGp):
    """host/estimation's TiledGp with the firmware's selection in exact integers (um): the
    float64 rule's ties and boundaries round differently on a few tiles."""

    def fit(self, points_m, values):
        pts = np.asarray(points_m, dtype=np.float64)
        p = np.round(pts * 1e6).astype(np.int64)
        reach = int(round(self.layout.margin_m * 1e6))
        fits, counts = [], []
        for i0, i1, j0, j1 in self.layout.tiles(self.grid):
            x0, x1, y0, y1 = i0 * 10_000, i1 * 10_000, j0 * 10_000, j1 * 10_000
            dx = np.maximum(np.maximum(x0 - p[:, 0], p[:, 0] - x1), 0)
            dy = np.maximum(np.maximum(y0 - p[:, 1], p[:, 1] - y1), 0)
            near = np.flatnonzero(np.maximum(dx, dy) <= reach)
            ko = dx[near] ** 2 + dy[near] ** 2
            kc = (2 * p[near, 0] - x0 - x1) ** 2 + (2 * p[near, 1] - y0 - y1) ** 2
            sel = near[np.lexsort((near, kc, ko))[:self.layout.max_points]]
            counts.append(len(sel))
            fits.append(self.gp.fit(pts[sel], values[sel]) if len(sel) else None)
        return TiledPosterior(self.layout, self.grid, fits,
                              TileStats(min(counts), max(counts), 0))


KERNELS = (RbfKernel(1.0, LENGTHS_UM[0] * 1e-6, RATIO), RbfKernel(1.0, LENGTHS_UM[1] * 1e-6, RATIO))
CONFIG = EstimationConfig(kernels=KERNELS, length_factor=1.0)
LAYOUT = TileLayout(tile_cells=10, margin_m=0.3, max_points=64)


def test_the_map_equals_float64_on_the_same_tiles_and_differences(plates):
    cal, _, _ = plates
    pts_mm, values = survey(plates)
    m = Map(cal, store_of(pts_mm, values)).run()
    assert m.status == lib.FW_OK
    _, d = store_arrays(m.store)  # the differences the firmware stored
    host = estimate_damage(pts_mm / 1000.0, d, np.zeros_like(d), cal.modes.weights, GRID, CONFIG,
                           smoother=lambda k: IntegerTiledGp(k, LAYOUT, GRID))
    assert np.max(np.abs(m.d_map - host.index)) < 1e-4 * np.max(host.index)
    assert np.array_equal(m.flag_map, host.flags)
    s = m.stats
    assert (s.samples, s.tiles, s.cells, s.passes_done) == (250, 100, 10_000, 2)
    assert s.points_max == 64 and 0 < s.points_min <= 64
    assert s.cells_flagged == int(host.flags.sum())
    # the compensated float32 sums: the mean and deviation of its own D to float32's last bits
    own = m.d_map.astype(np.float64)
    assert abs(s.mean_d - own.mean()) < 1e-6 * own.mean()
    assert abs(s.std_d - own.std()) < 1e-5 * own.std()
    assert abs(s.mean_d - host.index.mean()) < 1e-4 * host.index.mean()


def test_the_differences_are_the_normalized_values_less_the_prior(plates):
    cal, _, _ = plates
    pts_mm, values = survey(plates, n=120, seed=4)
    store = store_of(pts_mm, -values)  # the estimate's sign is arbitrary
    m = Map(cal, store).run()
    assert m.status == lib.FW_OK
    assert [m.stats.sign[k] for k in range(2)] == [-1, -1]
    _, d = store_arrays(store)
    exps, mants = sample_mantissas(-values)
    q = mants * 2.0 ** exps[:, None]
    prior = normalize_columns(cal.table.values(pts_mm / 1000.0))
    phi = normalize_columns(q, prior)
    want = phi - prior
    # the store's int16 with one scale per mode, twice: half a word of the largest |phi| when
    # the values came in (the scale grows in whole bits: a word may be 2^-15 of twice the
    # largest), half a word of the largest |d| when d went back
    tol = np.max(np.abs(phi), axis=0) * 2.0 ** -14 + np.max(np.abs(want), axis=0) * 2.0 ** -15
    assert np.all(np.max(np.abs(d - want), axis=0) <= tol)


def test_the_map_agrees_with_the_global_gp_on_99_percent_of_cells(plates):
    cal, case, _ = plates
    for seed in (3, 5):
        pts_mm, values = survey(plates, seed=seed)
        m = Map(cal, store_of(pts_mm, values)).run()
        exps, mants = sample_mantissas(values)
        q = mants * 2.0 ** exps[:, None]
        prior = normalize_columns(cal.modes.values(pts_mm / 1000.0))
        host = estimate_damage(pts_mm / 1000.0, normalize_columns(q, prior), prior,
                               cal.modes.weights, GRID, CONFIG)
        agreement = map_agreement(m.flag_map, host.flags)
        assert agreement["cells_equal"] >= 0.99, (seed, agreement)


@pytest.mark.parametrize("combine, how", [(1, "x"), (3, "laplacian"), (4, "frobenius")])
def test_other_combinations_match_float64(plates, combine, how):
    cal, _, _ = plates
    pts_mm, values = survey(plates, n=150, seed=6)
    m = Map(cal, store_of(pts_mm, values), combine=combine).run()
    _, d = store_arrays(m.store)
    cfg = EstimationConfig(kernels=KERNELS, length_factor=1.0, combine=how)
    host = estimate_damage(pts_mm / 1000.0, d, np.zeros_like(d), cal.modes.weights, GRID, cfg,
                           smoother=lambda k: IntegerTiledGp(k, LAYOUT, GRID))
    assert np.max(np.abs(m.d_map - host.index)) < 1e-4 * np.max(host.index)
    assert map_agreement(m.flag_map, host.flags)["cells_equal"] >= 0.9999


def test_a_step_budget_gives_the_same_bits_within_its_steps(plates):
    cal, _, _ = plates
    pts_mm, values = survey(plates, n=90, seed=7)
    a = Map(cal, store_of(pts_mm, values)).run()
    b = Map(cal, store_of(pts_mm, values)).run(lib.WORK_STEP_KERNEL_CYCLES)
    assert a.status == b.status == lib.FW_OK
    assert np.array_equal(a.flag_map, b.flag_map) and np.array_equal(a.d_map, b.d_map)
    assert max(b.charged) <= lib.WORK_STEP_KERNEL_CYCLES
    assert b.arena.used == 0 and b.arena.high_water <= lib.tgp_arena_bytes(64, RATIO)


def test_samples_without_values_are_skipped(plates):
    cal, _, _ = plates
    pts_mm, values = survey(plates, n=100, seed=8)
    with_gaps = store_of(pts_mm, values)
    for x, y in ((500, 500), (100, 900), (250, 250)):
        assert lib.mode_samples_add(with_gaps, x, y, 0, ffi.NULL, ffi.NULL) == lib.FW_OK
    a = Map(cal, store_of(pts_mm, values)).run()
    b = Map(cal, with_gaps).run()
    assert b.stats.samples == 100
    assert np.array_equal(a.flag_map, b.flag_map) and np.array_equal(a.d_map, b.d_map)


def test_too_few_samples_leave_an_empty_map(plates):
    cal, _, _ = plates
    pts_mm, values = survey(plates, n=2, seed=9)
    m = Map(cal, store_of(pts_mm, values)).run()
    assert m.status == lib.FW_ERR_NOT_FOUND and not m.flag_map.any() and m.arena.used == 0
    m = Map(cal, store_of(pts_mm, None)).run()  # positions only
    assert m.status == lib.FW_ERR_NOT_FOUND


def test_refusals(plates):
    cal, _, _ = plates
    assert lib.DAMAGE_TILE_CELLS_MAX == lib.TGP_GRID_MAX - 2  # a tile and its ghost ring
    pts_mm, values = survey(plates, n=10, seed=10)
    for field, value in (("tile_cells", 0), ("tile_cells", lib.DAMAGE_TILE_CELLS_MAX + 1),
                         ("tile_points", 65), ("combine", 5), ("theta_z", 0.0)):
        m = Map(cal, store_of(pts_mm, values))
        setattr(m.cfg, field, value)
        bad = ffi.new("char **")
        assert lib.damage_config_check(m.cfg, ffi.cast("const char **", bad)) == lib.FW_ERR_CONFIG
        assert ffi.string(bad[0]).decode() == field
    assert Map(cal, store_of(pts_mm, values), ratio=2.0 ** -25).begin == lib.FW_ERR_CONFIG
    one_mode = ffi.new("struct mode_samples *")
    lib.mode_samples_init(one_mode, 1)
    assert Map(cal, one_mode).begin == lib.FW_ERR_INVALID_ARG


# ---- the store ---------------------------------------------------------------------------

def test_store_scales_grow_and_keep_every_value_comparable():
    s = ffi.new("struct mode_samples *")
    assert lib.mode_samples_init(s, 2) == lib.FW_OK
    assert s.capacity == lib.MODE_SAMPLES_WORDS // 4 == 256
    vals = [(0.001, -0.002), (0.5, 0.25), (-1.6, 0.9), (3e-5, 1.0)]
    for k, v in enumerate(vals):
        e, m = sample_mantissas(np.array([v]))
        buf = ffi.new("int16_t[]", [int(x) for x in m[0]])
        assert lib.mode_samples_add(s, k, -k, int(e[0]), buf, ffi.NULL) == lib.FW_OK
    _, got = store_arrays(s)
    big = np.max(np.abs(vals), axis=0)
    assert np.all(np.abs(got - np.array(vals)) <= big * 2.0 ** -14)
    assert s.rescales >= 1
    out = ffi.new("float[2]")
    x, y = ffi.new("int16_t *"), ffi.new("int16_t *")
    assert lib.mode_samples_get(s, 2, x, y, out) == lib.FW_OK and (x[0], y[0]) == (2, -2)
    assert lib.mode_samples_get(s, 4, x, y, out) == lib.FW_ERR_INVALID_ARG


def test_a_sample_of_no_mode_value_is_refused_and_wipes_nothing():
    # A review's repro: five values at exponent -14, then one (1, 1) at exponent 100 grew the
    # scale by 114 bits and every stored value read 0.0. Mode values are of order 1.
    s = ffi.new("struct mode_samples *")
    lib.mode_samples_init(s, 2)
    e, m = sample_mantissas(np.array([(1.22, -0.92)]))
    good = ffi.new("int16_t[]", [int(x) for x in m[0]])
    for k in range(5):
        assert lib.mode_samples_add(s, k, k, int(e[0]), good, ffi.NULL) == lib.FW_OK
    forged = ffi.new("int16_t[]", [1, 1])
    assert lib.mode_samples_add(s, 9, 9, 100, forged, ffi.NULL) == lib.FW_ERR_INVALID_ARG
    assert lib.mode_samples_set(s, 0, 100, forged) == lib.FW_ERR_INVALID_ARG
    _, got = store_arrays(s)
    assert s.count == 5 and np.all(np.abs(got - np.array([1.22, -0.92])) <= 2.0 ** -12)
    # the bound: |value| < 2^MODE_SAMPLES_VALUE_LOG2_MAX (1024) is taken, 1024 is not
    big = ffi.new("int16_t[]", [16383, 1])
    assert lib.mode_samples_add(s, 7, 7, lib.MODE_SAMPLES_VALUE_LOG2_MAX - 14, big, ffi.NULL) == lib.FW_OK
    over = ffi.new("int16_t[]", [16384, 1])
    assert lib.mode_samples_add(s, 8, 8, lib.MODE_SAMPLES_VALUE_LOG2_MAX - 14, over, ffi.NULL) == lib.FW_ERR_INVALID_ARG
    assert s.count == 6


def test_store_positions_first_values_later_and_full():
    s = ffi.new("struct mode_samples *")
    lib.mode_samples_init(s, 2)
    i = ffi.new("uint32_t *")
    assert lib.mode_samples_add(s, 100, 200, 0, ffi.NULL, i) == lib.FW_OK and i[0] == 0
    out = ffi.new("float[2]")
    assert lib.mode_samples_get(s, 0, ffi.NULL, ffi.NULL, out) == lib.FW_ERR_NOT_FOUND
    m = ffi.new("int16_t[2]", [16384, -8192])
    assert lib.mode_samples_set(s, 0, -14, m) == lib.FW_OK
    assert lib.mode_samples_get(s, 0, ffi.NULL, ffi.NULL, out) == lib.FW_OK
    assert (out[0], out[1]) == (1.0, -0.5)
    bad = ffi.new("int16_t[2]", [NO_VALUE, 1])
    assert lib.mode_samples_set(s, 0, 0, bad) == lib.FW_ERR_INVALID_ARG
    assert lib.mode_samples_find(s, 101, 199, 1, i) == lib.FW_OK and i[0] == 0
    assert lib.mode_samples_find(s, 103, 199, 1, i) == lib.FW_ERR_NOT_FOUND
    for k in range(1, s.capacity):
        assert lib.mode_samples_add(s, k, k, 0, ffi.NULL, ffi.NULL) == lib.FW_OK
    assert lib.mode_samples_add(s, 0, 0, 0, ffi.NULL, ffi.NULL) == lib.FW_ERR_NO_MEMORY
    assert s.dropped == 1 and s.count == s.capacity


def test_the_papers_ratio_runs_on_board_and_matches_float64(plates):
    """Table I's sigma_n / sigma_v (4.6e-7, 1.1e-6) through the Q62 path: the same map as float64
    on the same tiles (the GP then interpolates; the study shows it detects nothing)."""
    cal, _, _ = plates
    pts_mm, values = survey(plates, n=120, seed=11)
    ratios = (float(np.float32(4.62e-7)), float(np.float32(1.13e-6)))
    m = Map(cal, store_of(pts_mm, values), ratio=ratios[0])
    m.cfg.noise_ratio = [ratios[0], ratios[1], 0.0, 0.0]
    m.run()
    assert m.status == lib.FW_OK and m.stats.points_max <= lib.TGP_POINTS_MAX_Q62
    _, d = store_arrays(m.store)
    kernels = tuple(RbfKernel(1.0, l * 1e-6, r) for l, r in zip(LENGTHS_UM, ratios))
    cfg = EstimationConfig(kernels=kernels, length_factor=1.0)
    layout = TileLayout(tile_cells=10, margin_m=0.3, max_points=lib.TGP_POINTS_MAX_Q62)
    host = estimate_damage(pts_mm / 1000.0, d, np.zeros_like(d), cal.modes.weights, GRID, cfg,
                           smoother=lambda k: IntegerTiledGp(k, layout, GRID))
    assert np.max(np.abs(m.d_map - host.index)) < 1e-3 * np.max(host.index)
    assert map_agreement(m.flag_map, host.flags)["cells_equal"] >= 0.999
