"""The explore mission's parts against independent references: the sample store (numpy), the
rim geometry of the ToF cones (float64 rays), the GP selection restricted to the plate (float64
GP), the band peaks a sample broadcasts (numpy FFT of the very samples), the configuration's
checks, and the constants shared with the host's robot (mounts, wheels, body)."""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from host.binding import ffi, lib
from host.config import Config, ConfigError, FirmwareConfig, MissionConfig, updated
from host.mission.exploration import GpKernel, gp_variance
from host.mission.setup import build_mission, check_firmware_config

ROOT = Path(__file__).resolve().parents[2]
TURN = 2**32
CAPACITY = lib.FW_SAMPLE_STORE_CAPACITY


# ---- the store ----------------------------------------------------------------------------------

def _store(points):
    s = ffi.new("struct sample_store *")
    lib.sample_store_init(s)
    for x, y in points:
        assert lib.sample_store_add(s, x, y, 0, 0) == lib.FW_OK
    return s


def _held(s):
    return [(s.xy_mm[i][0], s.xy_mm[i][1]) for i in range(s.count)]


def test_a_full_store_replaces_the_position_farthest_from_the_robot():
    rng = np.random.default_rng(3)
    pts = [tuple(map(int, p)) for p in rng.integers(-5000, 5000, (CAPACITY, 2))]
    s = _store(pts)
    assert (s.count, s.dropped) == (CAPACITY, 0)
    here = (1000, -2000)
    d = [math.hypot(x - here[0], y - here[1]) for x, y in pts]
    far = int(np.argmax(d))
    assert lib.sample_store_add(s, 1001, -2001, *here) == lib.FW_ERR_OVERFLOW
    held = _held(s)
    assert held[far] == (1001, -2001) and s.count == CAPACITY and s.dropped == 1
    assert held[:far] + held[far + 1:] == pts[:far] + pts[far + 1:]
    # a new position farther than every stored one is the one dropped
    before = _held(s)
    assert lib.sample_store_add(s, 32000, 32000, *here) == lib.FW_ERR_OVERFLOW
    assert _held(s) == before and s.dropped == 2


def _near(s, x, y, reach, max_n):
    a = ffi.new("struct arena *")
    mem = ffi.new("uint64_t[]", 16384 // 8)
    assert lib.arena_init(a, mem, 16384) == lib.FW_OK
    bound = ffi.new("uint32_t *")
    assert lib.sample_store_near_bound(s, a, x, y, reach, max_n, bound, ffi.NULL) == lib.FW_OK
    assert a.used == 0  # the scratch was given back
    out = ffi.new("float[]", 2 * max_n)
    n = ffi.new("uint32_t *")
    assert lib.sample_store_near_copy(s, x, y, reach, bound[0], max_n, out, n, ffi.NULL) == lib.FW_OK
    return np.array([(out[2 * i], out[2 * i + 1]) for i in range(n[0])]).reshape(-1, 2)


@pytest.mark.parametrize("max_n", [256, 40, 7])
def test_the_positions_near_a_point_are_the_nearest_within_the_square(max_n):
    rng = np.random.default_rng(max_n)
    pts = rng.integers(-900, 900, (300, 2))
    pts[:20] = pts[20]  # equal distances: all in or all out
    s = _store(map(tuple, pts))
    x, y, reach = 50, -30, 600
    got = _near(s, x, y, reach, max_n)
    d = pts - (x, y)
    inside = (np.abs(d) < reach).all(axis=1)
    d2 = (d ** 2).sum(axis=1)
    if inside.sum() > max_n:
        cut = np.sort(d2[inside])[max_n]  # the (max + 1)-th nearest
        keep = inside & (d2 < cut)
    else:
        keep = inside
    # metres as the firmware converts them: float32 mm times float32 0.001
    np.testing.assert_array_equal(got, pts[keep].astype(np.float32) * np.float32(0.001))
    assert len(got) <= max_n


def test_the_near_list_refuses_bad_arguments():
    s = _store([(0, 0)])
    a = ffi.new("struct arena *")
    mem = ffi.new("uint64_t[]", 8)
    lib.arena_init(a, mem, 64)
    bound = ffi.new("uint32_t *")
    assert lib.sample_store_near_bound(s, a, 0, 0, 0, 8, bound, ffi.NULL) == lib.FW_ERR_INVALID_ARG
    assert lib.sample_store_near_bound(s, a, 0, 0, 100, 0, bound, ffi.NULL) == lib.FW_ERR_INVALID_ARG
    assert lib.sample_store_near_bound(s, a, 0, 0, 100, 8, bound, ffi.NULL) == lib.FW_ERR_NO_MEMORY


# ---- where the cones meet the rim ---------------------------------------------------------------

def _rim_reference(x, y, axis, half, lx, ly, rays=20001):
    best = math.inf
    for a in np.linspace(axis - half, axis + half, rays):
        dx, dy = math.cos(a), math.sin(a)
        for t in ((lx - x) / dx if dx > 0 else -x / dx if dx < 0 else math.inf,
                  (ly - y) / dy if dy > 0 else -y / dy if dy < 0 else math.inf):
            best = min(best, max(t, 0.0))
    return best


def test_the_rim_is_where_float64_rays_of_the_cone_meet_it():
    rng = np.random.default_rng(11)
    half = math.radians(12.5)
    for _ in range(300):
        lx, ly = rng.uniform(0.3, 5.0, 2)
        x, y = rng.uniform(0.0, lx), rng.uniform(0.0, ly)
        axis = rng.uniform(-math.pi, math.pi)
        got = lib.nav_rim_range_um(int(x * 1e6), int(y * 1e6), int(axis / (2 * math.pi) * TURN) % TURN,
                                   int(half / (2 * math.pi) * TURN), int(lx * 1e6), int(ly * 1e6))
        expected = _rim_reference(int(x * 1e6) / 1e6, int(y * 1e6) / 1e6, axis, half, lx, ly)
        assert abs(got / 1e6 - expected) < 1e-5 + 1e-6 * expected


# ---- the selection keeps to the plate ---------------------------------------------------------

def test_a_selection_restricted_to_a_region_chooses_the_float64_argmax_inside_it():
    kernel = GpKernel()
    cfg = ffi.new("struct gp_select_config *")
    cfg.kernel.sigma_v, cfg.kernel.length_m, cfg.kernel.sigma_n = 1.0, 0.1, 0.01
    cfg.r_t_m, cfg.r_e_m, cfg.steps, cfg.theta_var, cfg.theta_x_m = 0.15, 0.25, 10, 0.025, 0.01
    rng = np.random.default_rng(5)
    for trial in range(20):
        xk = rng.uniform(0.05, 0.3, 2)  # near the corner: many candidates off the plate
        samples = np.vstack([xk, rng.uniform(0.0, 0.5, (rng.integers(0, 12), 2))]).astype(np.float32)
        arena = ffi.new("struct arena *")
        mem = ffi.new("uint64_t[]", 16384 // 8)
        lib.arena_init(arena, mem, 16384)
        job = ffi.new("struct gp_select_job *")
        flat = ffi.new("float[]", samples.ravel().tolist())
        assert lib.gp_select_job_begin(job, cfg, arena, float(xk[0]), float(xk[1]), flat, len(samples)) == lib.FW_OK
        lo, hi = 0.05, 0.95
        assert lib.gp_select_job_region(job, lo, lo, hi, hi) == lib.FW_OK
        budget = ffi.new("struct work_budget *")
        while True:
            lib.work_budget_init(budget, 80000)
            rc = lib.gp_select_job_step(job, budget)
            if rc != lib.FW_ERR_BUSY:
                break
        out = ffi.new("struct gp_target *")
        rc = lib.gp_select_job_finish(job, out)
        xk64 = np.float32(xk).astype(np.float64)
        ref = None
        for attempt in (1, 2):
            m, n = np.meshgrid(np.arange(1, 11), np.arange(1, 11), indexing="ij")
            r = attempt * m.ravel() * 0.15 / 10
            a = 2 * np.pi * n.ravel() / 10
            cands = xk64 + np.column_stack([r * np.cos(a), r * np.sin(a)])
            s64 = samples.astype(np.float64)
            train = s64[np.linalg.norm(s64 - xk64, axis=1) < attempt * 0.25]
            ok = np.all((cands >= lo) & (cands <= hi), axis=1) & \
                (np.min(np.linalg.norm(cands[:, None] - s64[None], axis=2), axis=1) >= 0.01)
            var = np.where(ok, gp_variance(train, cands, kernel), -np.inf)
            if ok.any() and var.max() > 0.025:
                ref = (cands, var)
                break
        if ref is None:
            assert rc == lib.FW_ERR_NOT_FOUND
            continue
        assert rc == lib.FW_OK, trial
        cands, var = ref
        target = np.array([out.x_m, out.y_m])
        assert lo - 1e-6 <= out.x_m <= hi + 1e-6 and lo - 1e-6 <= out.y_m <= hi + 1e-6
        k = int(np.argmin(np.linalg.norm(cands - target, axis=1)))
        assert np.linalg.norm(cands[k] - target) < 1e-5
        assert var[k] == pytest.approx(var.max(), abs=2e-5)
        assert out.variance == pytest.approx(var.max(), abs=2e-5)


def test_a_region_is_refused_when_it_is_empty_not_finite_or_late():
    cfg = ffi.new("struct gp_select_config *")
    cfg.kernel.sigma_v, cfg.kernel.length_m, cfg.kernel.sigma_n = 1.0, 0.1, 0.01
    cfg.r_t_m, cfg.r_e_m, cfg.steps, cfg.theta_var, cfg.theta_x_m = 0.15, 0.25, 10, 0.025, 0.01
    arena = ffi.new("struct arena *")
    mem = ffi.new("uint64_t[]", 16384 // 8)
    lib.arena_init(arena, mem, 16384)
    job = ffi.new("struct gp_select_job *")
    assert lib.gp_select_job_begin(job, cfg, arena, 0.5, 0.5, ffi.NULL, 0) == lib.FW_OK
    assert lib.gp_select_job_region(job, 0.6, 0.0, 0.5, 1.0) == lib.FW_ERR_INVALID_ARG
    assert lib.gp_select_job_region(job, 0.0, math.nan, 1.0, 1.0) == lib.FW_ERR_NUMERIC
    budget = ffi.new("struct work_budget *")
    lib.work_budget_init(budget, 80000)
    lib.gp_select_job_step(job, budget)
    assert lib.gp_select_job_region(job, 0.0, 0.0, 1.0, 1.0) == lib.FW_ERR_INVALID_ARG


# ---- what a sample says ---------------------------------------------------------------------

def test_a_sample_carries_the_largest_bin_magnitude_of_each_band_of_its_record():
    """The band peaks of the first sample of a robot, as the base station heard them, against
    numpy's FFT of the very samples the MPU6050 model put into the FIFO for that record."""
    from host import band_analysis

    config = Config(mission=MissionConfig(robots=1, duration_s=12.0, seed=2, clock_ppm=0),
                    firmware=updated(FirmwareConfig(), mission="explore",
                                     imu={"record_duration_ms": 3000}))
    setup = build_mission(config, progress=False)
    imu = setup.devices[0].imu
    imu.fifo_accel_log = []
    setup.swarm.run(12_000_000)
    heard = [m.fields for m in setup.station.messages if m.fields["type"] == lib.MSG_TYPE_SAMPLE]
    assert heard, "no sample was broadcast"
    sample = heard[0]
    rate_hz = 1000.0 / 3.0
    n = math.ceil(3000 * 1000 / 3000)
    nfft = 1024
    start = setup.record_starts_us[0][0]
    _, samples = band_analysis.record_from_fifo_log(imu.fifo_accel_log, start, n)
    mean = int(np.floor(samples.astype(np.int64).sum() / n + 0.5))
    plan = ffi.new("struct bands_plan *")
    bands = ffi.new("struct bands_config *", {"count": 2, "sample_rate_mhz": 333333,
                                              "centre_mhz": [17000, 90000, 0, 0],
                                              "width_mhz": [10000, 10000, 0, 0]})
    assert lib.bands_plan_init(plan, bands, nfft) == lib.FW_OK
    ref = band_analysis.reference_bands(samples, mean, nfft, list(plan.first_bin)[:2],
                                        list(plan.bin_count)[:2], rate_hz)
    peaks = np.array([np.abs(b).max() for b in ref.bins])
    got = np.array(sample["mant"][:2], dtype=np.float64) * 2.0 ** sample["exp"]
    assert sample["modes"] == 2
    np.testing.assert_allclose(got, peaks, rtol=5e-3)
    assert (sample["x_mm"], sample["y_mm"]) == tuple(
        round(v * 1000) for v in setup.world.position_at(0, start))


# ---- the configuration ------------------------------------------------------------------------

@pytest.mark.parametrize("key, value", [
    ("s_t", 11), ("r_t_m", 0.0), ("r_t_m", float("nan")), ("sigma_n", 1e-5), ("edge_margin_mm", 500),
    ("avoid_drive_min_mm", 300), ("duty_min", 30000), ("tof_budget_ms", 10), ("control_period_us", 500),
    ("stall_timeout_ms", 0), ("r_e_margin_m", 2.0),
])
def test_a_navigation_value_out_of_range_is_refused_by_name(key, value):
    config = Config(firmware=updated(FirmwareConfig(), mission="explore", navigation={key: value}))
    with pytest.raises(ConfigError, match=r"firmware\.navigation\.\w+"):
        check_firmware_config(config)


def test_a_navigation_value_too_wide_for_its_field_is_refused():
    config = Config(firmware=updated(FirmwareConfig(), navigation={"settle_ms": 70000}))
    with pytest.raises(ConfigError, match=r"firmware\.navigation\.settle_ms"):
        check_firmware_config(config)


def test_the_firmware_knows_the_host_robot():
    """The ToF mounts, the wheels and the body the firmware assumes are the world's."""
    from host.sim.devices.scene import DEFAULT_FOV_DEG, DEFAULT_MOUNTS
    from host.sim.world import load_robot_params

    header = (ROOT / "firmware/src/missions/explore.h").read_text()
    const = {k: int(v) for k, v in re.findall(r"#define (EXPLORE_TOF_\w+) (\d+)", header)}
    left, centre, right = DEFAULT_MOUNTS
    assert const["EXPLORE_TOF_AHEAD_UM"] == round(centre.x_m * 1e6) == round(left.x_m * 1e6)
    assert const["EXPLORE_TOF_SIDE_UM"] == round(left.y_m * 1e6) == round(-right.y_m * 1e6)
    assert centre.y_m == 0.0 and centre.angle_rad == 0.0
    assert const["EXPLORE_TOF_ANGLE_MDEG"] == round(math.degrees(left.angle_rad) * 1000)
    assert const["EXPLORE_TOF_ANGLE_MDEG"] == round(-math.degrees(right.angle_rad) * 1000)
    assert const["EXPLORE_TOF_HALF_FOV_MDEG"] == round(DEFAULT_FOV_DEG / 2 * 1000)
    params = load_robot_params()
    nav = FirmwareConfig().navigation
    assert nav.wheel_radius_um == round(params.wheels.radius_m * 1e6)
    assert nav.wheel_base_um == round(params.wheels.base_m * 1e6)
    assert nav.counts_per_rev == params.wheels.encoder_counts_per_rev
    assert nav.edge_margin_mm / 1000 > params.body.circumradius_m
    # 1.5 body lengths (paper §IV-D)
    assert nav.avoid_range_mm == round(1.5 * params.body.length_m * 1000)
    toml = tomllib.loads((ROOT / "host/robot_params.toml").read_text())
    assert toml["wheels"]["encoder_counts_per_rev"] == 12


# ---- a standing robot is not disturbed by the others' driving ---------------------------------

def test_a_standing_robot_hears_the_same_plate_whether_the_others_drive_or_not(monkeypatch):
    """Robot 1 listens (stands, records) next to robot 0; robot 0 explores in one run, stands
    (heartbeat) in the other. Robot 1's record is the same, bit for bit."""
    from host.mission import setup as mission_setup

    original = mission_setup.robot_firmware_config

    def run(first: str):
        def per_robot(config, index, plate_size_m=(1.0, 1.0)):
            fw = original(config, index, plate_size_m)
            return updated(fw, mission=first if index == 0 else "listen")

        monkeypatch.setattr(mission_setup, "robot_firmware_config", per_robot)
        config = Config(mission=MissionConfig(robots=2, duration_s=12.0, seed=4, cpu_time=False,
                                              positions_m=((0.3, 0.3), (0.7, 0.7))),
                        firmware=updated(FirmwareConfig(mission="listen"), imu={"record_duration_ms": 4000},
                                         listen={"rounds": 1, "first_record_ms": 6000}))
        setup = build_mission(config, progress=False)
        setup.swarm.run(12_000_000)
        return setup

    driving, standing = run("explore"), run("heartbeat")
    assert driving.world.stats.distance_m[0] > 0.05 and standing.world.stats.distance_m[0] == 0.0
    a = driving.robots[1].firmware.listen_result()
    b = standing.robots[1].firmware.listen_result()
    assert a is not None and b is not None
    assert a[0].record_start_us == b[0].record_start_us
    ta = np.concatenate([v[:, 2] for _, v in driving.devices[1].imu.fifo_accel_log])
    tb = np.concatenate([v[:, 2] for _, v in standing.devices[1].imu.fifo_accel_log])
    np.testing.assert_array_equal(ta, tb)
    assert bytes(ffi.buffer(a[1])) == bytes(ffi.buffer(b[1]))


def test_a_busy_base_station_leaves_a_position_request_unanswered():
    """A hundred robots ask at once: the station's outbox holds a few messages; a request it
    cannot queue goes unanswered (counted), the robot asks again."""
    from host.radio.base_station import OutboxFull, pack_message

    setup = build_mission(Config(mission=MissionConfig(robots=1, duration_s=1.0),
                                 firmware=updated(FirmwareConfig(), mission="explore")), progress=False)
    station = setup.station
    message = pack_message(lib.MSG_TYPE_POSITION_REQUEST, seq=1)
    with pytest.raises(OutboxFull):
        for _ in range(100):
            station.send(0, message)
    station._reply_position(0, 7, 0)
    assert (station.replies_dropped, station.replies_sent) == (1, 0)


def test_a_charge_drawn_at_once_comes_off_the_battery_and_brings_the_brownout_nearer():
    from host.sim.kernel import Scheduler
    from host.sim.world import Battery, load_robot_params

    params = load_robot_params()
    s = Scheduler()
    battery = Battery(s, params)
    current = battery.current_ma
    before = battery.charge_mah(1_000_000)
    battery.consume(2.5, 1_000_000)
    assert battery.charge_mah(1_000_000) == pytest.approx(before - 2.5, abs=1e-12)
    left = battery.charge_mah(1_000_000) - params.battery.capacity_mah * params.battery.brownout_fraction
    s.run(10**13)
    assert battery.brownout_us == pytest.approx(1_000_000 + left / current * 3.6e9, abs=1)
    with pytest.raises(ValueError, match="charge_mah"):
        battery.consume(-1.0, s.now_us)


def test_a_plate_beyond_the_navigation_s_range_is_refused_by_name():
    from host.mission.setup import check_config
    from host.sim.plate import Scenario

    big = Scenario.from_dict({"plate": {"size_m": [40.0, 1.0], "elements": [100, 10],
                                        "thickness_m": 0.05}})
    with pytest.raises(ConfigError, match=r"plate\.size_m: a 40\.0 m x 1\.0 m plate"):
        check_config(Config(firmware=updated(FirmwareConfig(), mission="explore")), big)


@pytest.mark.parametrize("pose_m, taken", [((0.5, 0.5), True), ((1.09, -0.09), True),
                                            ((1.2, 0.5), False), ((0.5, -30.0), False)])
def test_a_fix_off_the_plate_by_more_than_the_margin_is_refused(monkeypatch, pose_m, taken):
    """config.h FW_FIX_MARGIN_MM (100 mm): a position reply farther off the 1 m plate is no
    place the robot can stand; it is refused (logged) and the robot asks again."""
    setup = build_mission(Config(mission=MissionConfig(robots=1, duration_s=2.0, seed=3),
                                 firmware=updated(FirmwareConfig(), mission="explore")),
                          progress=False)
    monkeypatch.setattr(setup.station, "pose", lambda robot, now: (*pose_m, 0.0))
    setup.swarm.run(2_000_000)
    report = setup.robots[0].firmware.explore_report()
    refused = [line.text for line in setup.devices[0].hardware.log if "off the plate refused" in line.text]
    assert (report.fixes > 0) == taken
    assert bool(refused) == (not taken)
    if not taken:
        x_mm, y_mm = (round(v * 1000) for v in pose_m)
        assert refused[0] == f"robot 0: fix ({x_mm}, {y_mm}) mm off the plate refused"
        assert setup.station.replies_sent >= 2  # asked again


def test_a_position_reply_from_a_robot_id_is_no_fix(monkeypatch):
    """Only the base station (FW_BASE_STATION_ID) gives fixes: with its replies withheld, a
    node under robot id 3 answering every seq the robot used gives it none."""
    from helpers.radio import impostor_station, position_reply

    setup = build_mission(Config(mission=MissionConfig(robots=1, duration_s=3.0, seed=3),
                                 firmware=updated(FirmwareConfig(), mission="explore")),
                          progress=False)
    monkeypatch.setattr(setup.station, "_reply_position", lambda robot, seq, now: None)
    impostor = impostor_station(setup, node_id=3, beacon_period_us=0)
    setup.swarm.run(500_000)
    for seq in range(1, 6):
        impostor.send(0, position_reply(0, 500, 500, seq))
    setup.swarm.run(3_000_000)
    assert setup.robots[0].firmware.comms_report().link.messages_received >= 5
    assert setup.robots[0].firmware.explore_report().fixes == 0
