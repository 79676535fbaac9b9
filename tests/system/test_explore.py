"""The explore mission in the swarm world: robots that sample, share, choose and drive.

A short exploration (records of 1 s instead of the paper's 15, a couple of minutes) is run
once and checked against independent references: the world's own statistics and the robots'
outlines recomputed from their trajectories (on the plate, never through each other), the base
station's log of what was broadcast (the samples reach the others), a float64 GP (the targets
the firmware chose), and a second run (same seed, same bits).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from host.binding import lib
from host.config import Config, FirmwareConfig, MissionConfig, updated
from host.mission import run_mission
from host.mission import setup as mission_setup
from host.mission.exploration import GpKernel, gp_variance, max_variance
from host.mission.setup import build_mission

SHORT = {"imu": {"record_duration_ms": 1000}}


def _config(robots=5, duration_s=150.0, seed=5, **mission):
    return Config(mission=MissionConfig(robots=robots, duration_s=duration_s, seed=seed, **mission),
                  firmware=updated(FirmwareConfig(), mission="explore", **SHORT))


@pytest.fixture(scope="module")
def swarm_run():
    return run_mission(_config(), show_progress=False)


def _corners(pose, length=0.060, width=0.040):
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    return [(x + c * dx - s * dy, y + s * dx + c * dy)
            for dx, dy in ((length / 2, width / 2), (-length / 2, width / 2),
                           (-length / 2, -width / 2), (length / 2, -width / 2))]


def test_the_robots_explore_sample_and_share(swarm_run):
    e = swarm_run.exploration
    assert e["samples_total"] >= 5 * 3
    assert all(n >= 2 for n in e["samples_per_robot"])
    # Every sample broadcast reached the base station, with the position the robot took it at.
    assert e["samples_heard"] == e["samples_total"]
    assert len(swarm_run.samples) == e["samples_total"]
    assert sorted({robot for _, robot, _, _ in swarm_run.samples}) == list(range(5))
    for r in e["robots"]:
        assert r["state"] == "running" and r["fault"] == "FW_OK"
        # each robot heard (almost) every other robot's sample
        others = e["samples_total"] - r["samples"]
        assert others - 2 <= r["samples_received"] <= others
        assert r["samples_held"] == r["samples"] + r["samples_received"]
        assert 0.5 < r["battery_end_fraction"] < 1.0
        assert r["distance_m"] > 0.3


def test_the_robots_never_leave_the_plate(swarm_run):
    e = swarm_run.exploration
    assert e["min_edge_distance_m"] > 0.0
    # Independently of the world's statistic: every recorded pose's body lies on the plate.
    for track in swarm_run.trajectories:
        for _, x, y, th in track:
            for cx, cy in _corners((x, y, th)):
                assert 0.0 <= cx <= 1.0 and 0.0 <= cy <= 1.0
    # The samples, and so the targets, keep the navigation margin (50 mm) give or take a leg's
    # last few millimetres.
    xy = np.array([(s[2], s[3]) for s in swarm_run.samples])
    assert np.all(xy >= 0.05 - 0.008) and np.all(xy <= 0.95 + 0.008)


def test_the_robots_never_pass_through_each_other(swarm_run):
    from host.sim.world.world import box_penetration_m

    e = swarm_run.exploration
    assert e["body_overlaps"] == 0
    assert e["max_penetration_m"] < 0.001
    # Independently: the snapshots of the world (every second), pairwise separating axes.
    trace = swarm_run.traces[0]
    for _, poses, _ in trace.snapshots:
        for i in range(len(poses)):
            for j in range(i + 1, len(poses)):
                assert box_penetration_m(poses[i], poses[j], (0.030, 0.020)) < 0.001


def test_robots_that_meet_avoid_each_other(swarm_run):
    assert swarm_run.exploration["avoidance_manoeuvres"] > 0


def test_the_samples_are_what_the_swarm_knows(swarm_run):
    """The float64 GP variance over the plate from every sample heard is below the prior where
    the robots sampled and the prior far from them."""
    xy = np.array([(s[2], s[3]) for s in swarm_run.samples])
    kernel = GpKernel()
    at_samples = gp_variance(xy, xy, kernel)
    assert np.all(at_samples < kernel.sigma_n**2 * 1.01)
    assert swarm_run.exploration["max_variance_final"] == pytest.approx(
        max_variance(xy, (1.0, 1.0), kernel), rel=1e-12)


def test_same_seed_same_exploration_bit_for_bit(swarm_run):
    again = run_mission(_config(), show_progress=False)
    assert again.samples == swarm_run.samples
    assert again.trajectories == swarm_run.trajectories
    assert again.exploration == swarm_run.exploration
    other = run_mission(_config(seed=6, duration_s=40.0), show_progress=False)
    assert other.samples[:3] != swarm_run.samples[:3]


# ---- a standing obstacle, a jammed wheel, selections --------------------------------------------

def _with_missions(monkeypatch, missions: dict[int, str]):
    """Robots of the given indices run another mission (the rest explore)."""
    original = mission_setup.robot_firmware_config

    def per_robot(config, index, plate_size_m=(1.0, 1.0)):
        fw = original(config, index, plate_size_m)
        return updated(fw, mission=missions[index]) if index in missions else fw

    monkeypatch.setattr(mission_setup, "robot_firmware_config", per_robot)


def test_a_robot_in_the_way_is_avoided(monkeypatch):
    """Robot 0 alone on its sample chooses the first spoke of the outer ring (36 degrees, all
    ring candidates tie); a heartbeat robot stands 0.1 m along that leg. Robot 0 sees it
    within 1.5 body lengths, turns and drives a random amount, and never touches it."""
    _with_missions(monkeypatch, {1: "heartbeat"})
    start = (0.40, 0.40)
    on_leg = (start[0] + 0.1 * math.cos(math.radians(36)), start[1] + 0.1 * math.sin(math.radians(36)))
    config = _config(robots=2, duration_s=40.0, positions_m=(start, on_leg))
    result = run_mission(config, show_progress=False)
    robot = result.exploration["robots"][0]
    assert robot["avoidance_manoeuvres"] >= 1
    assert result.exploration["body_overlaps"] == 0
    standing = result.exploration["robots"][1]
    assert standing["distance_m"] == 0.0  # never pushed


def test_a_jammed_wheel_is_a_stuck_robot_reported(monkeypatch):
    config = _config(robots=1, duration_s=60.0)
    config = Config(mission=config.mission,
                    firmware=updated(config.firmware, navigation={"stuck_max": 3}))
    setup = build_mission(config, progress=False)
    setup.world.robots[0].drive.block_wheel(0)
    setup.swarm.run(60_000_000)
    sim = setup.robots[0]
    rep = sim.firmware.explore_report()
    report = sim.firmware.report()
    assert rep.stuck_events == 3
    assert (report.state, report.fault, report.phase) == ("fault", "FW_ERR_TIMEOUT", "backoff")
    log = [line.text for line in setup.devices[0].hardware.log]
    assert sum("stuck at" in line for line in log) == 3
    assert "robot 0: stuck 3 times in a row, giving up" in log
    assert sum(line == "motion: a wheel stalled, stuck" for line in log) >= 3


def test_a_robot_whose_battery_runs_out_stops_and_is_reported():
    from host.sim.world import load_robot_params

    params = load_robot_params({"battery": {"initial_fraction": 0.0502}})
    config = _config(robots=1, duration_s=60.0)
    setup = build_mission(config, progress=False, robot_params=params)
    setup.swarm.run(60_000_000)
    power = setup.devices[0].power
    assert power.brownout_us is not None and power.brownout_us < 60_000_000
    assert setup.robots[0].stopped
    log = [line.text for line in setup.devices[0].hardware.log]
    assert any(line.startswith("brown-out at") for line in log)
    # stopped for good: no duty on the wheels, and the world comes to rest
    assert setup.world.robots[0].drive.duty(0) == 0 and setup.world.robots[0].drive.duty(1) == 0
    steps = setup.robots[0].cpu.steps
    setup.scheduler.run(60_000_000)
    assert not setup.world.moving
    assert setup.robots[0].cpu.steps == steps


def test_the_firmware_chooses_the_float64_argmax_over_what_it_holds():
    """At the end of a selection (the robot in its aim phase), the target and its variance are
    those of a float64 GP over the robot's own store (Algorithm 1, eq. 6): the training points
    within r_e of x_k, the candidates on the polar grid inside the plate less the margin, theta_x
    from every sample; the first attempt that finds one."""
    config = _config(robots=3, duration_s=80.0, seed=8)
    setup = build_mission(config, progress=False)
    nav = config.firmware.navigation
    kernel = GpKernel(nav.sigma_v, nav.length_m, nav.sigma_n)
    checked = 0
    with_others = 0
    seen = set()
    t = 0
    while t < 80_000_000 and (checked < 4 or with_others < 2):
        t += 50_000
        setup.swarm.run(t)
        for index, sim in enumerate(setup.robots):
            rep = sim.firmware.explore_report()
            key = (index, rep.selections)
            if sim.firmware.report().phase != "aim" or key in seen or rep.last_status != 0:
                continue
            seen.add(key)
            store = np.array(sim.firmware.explore_store()[:rep.last_store_count], dtype=np.float64) / 1000.0
            # x_k as the firmware handed it to the GP: float32 metres of its micrometres
            xk = np.array([np.float32(rep.last_xk_x_um) * np.float32(1e-6),
                           np.float32(rep.last_xk_y_um) * np.float32(1e-6)], dtype=np.float64)
            target = np.array([rep.target_x_mm, rep.target_y_mm]) / 1000.0
            best = _reference_selection(store, xk, nav, kernel)
            assert best is not None
            ref_target, ref_var, cands, var = best
            assert rep.last_variance == pytest.approx(ref_var, abs=2e-5)
            # the firmware's target (rounded to the mm) is a candidate of the largest variance
            # (a tie within the firmware's band of 2^-20 may choose an earlier one of them)
            nearest = int(np.argmin(np.linalg.norm(cands - target, axis=1)))
            assert np.linalg.norm(cands[nearest] - target) < 1e-3
            assert var[nearest] == pytest.approx(ref_var, abs=2e-5)
            # the others' samples are in the store, and so in the selection
            with_others += len(store) > rep.samples_taken
            checked += 1
    assert checked >= 4 and with_others >= 2


def _training(store, xk, r_e, attempt):
    d = np.linalg.norm(store - xk, axis=1)
    near = np.argsort(d, kind="stable")
    near = near[d[near] < attempt * r_e][:64]
    return store[np.sort(near)]


def _reference_selection(store, xk, nav, kernel):
    steps = nav.s_t
    margin = nav.edge_margin_mm / 1000.0
    lo, hi = margin, 1.0 - margin
    for attempt in (1, 2):
        train = _training(store, xk, nav.r_t_m + nav.r_e_margin_m, attempt)
        cands = []
        for m in range(1, steps + 1):
            for n in range(1, steps + 1):
                r = attempt * m * nav.r_t_m / steps
                a = 2 * math.pi * n / steps
                cands.append((xk[0] + r * math.cos(a), xk[1] + r * math.sin(a)))
        cands = np.array(cands)
        inside = np.all((cands >= lo) & (cands <= hi), axis=1)
        far = np.min(np.linalg.norm(cands[:, None, :] - store[None, :, :], axis=2), axis=1) >= nav.theta_x_m
        ok = inside & far
        if not ok.any():
            continue
        var = gp_variance(train, cands, kernel)
        var[~ok] = -np.inf
        k = int(np.argmax(var))
        if var[k] > nav.theta_var:
            return cands[k], float(var[k]), cands, var
    return None


def test_the_recording_shows_robots_trajectories_rays_and_the_variance_map(swarm_run, tmp_path):
    from rerun.chunk import RrdReader

    from host.mission import write_run_recording

    path = write_run_recording(swarm_run, tmp_path / "explore.rrd")
    entities: dict[str, int] = {}
    for chunk in RrdReader(path).stream():
        entities[str(chunk.entity_path)] = entities.get(str(chunk.entity_path), 0) + 1
    for robot in range(5):
        for part in ("body", "trajectory", "tof"):
            assert f"/map/robots/{robot}/{part}" in entities
    assert {"/map/variance", "/map/samples", "/map/plate"} <= set(entities)


def test_the_cli_runs_an_exploration_and_writes_its_metrics(tmp_path, capsys):
    import json

    from host.cli import main

    config = tmp_path / "explore.toml"
    config.write_text("[firmware]\nmission = \"explore\"\n[firmware.imu]\nrecord_duration_ms = 1000\n")
    assert main(["run", "--config", str(config), "--robots", "2", "--duration", "20", "--quiet",
                 "--out", str(tmp_path / "out")]) == 0
    assert "exploration" in capsys.readouterr().out
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())["exploration"]
    for key in ("samples_total", "samples_per_robot", "max_variance_final", "avoidance_manoeuvres",
                "replans", "stuck_events", "min_edge_distance_m", "body_overlaps", "distance_m",
                "battery_end_fraction"):
        assert key in metrics
    assert [set(r["final_pose"]) for r in metrics["robots"]] == [{"x_m", "y_m", "heading_rad"}] * 2


def test_a_robot_held_in_place_with_its_wheels_turning_is_stuck_reported():
    """Held in place, the wheels slip: the encoders count, no wheel stalls. A leg the fixes
    show did not move the robot (it is held once its first drive begins), and then each turn
    whose heading comes no nearer (the gyro says so), are stuck events."""
    config = _config(robots=1, duration_s=120.0)
    config = Config(mission=config.mission,
                    firmware=updated(config.firmware, navigation={"stuck_max": 3}))
    setup = build_mission(config, progress=False)
    sim = setup.robots[0]
    t = 0
    while sim.firmware.report().phase != "drive":
        t += 10_000
        setup.swarm.run(t)
    setup.world.robots[0].drive.pin_body()
    held_from = len(setup.devices[0].hardware.log)
    setup.swarm.run(120_000_000)
    rep = sim.firmware.explore_report()
    report = sim.firmware.report()
    assert rep.stuck_events == 3
    assert (report.state, report.fault) == ("fault", "FW_ERR_TIMEOUT")
    log = [line.text for line in setup.devices[0].hardware.log[held_from:]]
    assert not any("wheel stalled" in line for line in log)
    first = next(i for i, line in enumerate(log) if "stuck at" in line)
    assert not any(line.startswith("motion:") for line in log[:first])  # the fix found it
    assert any(line == "motion: the turn comes no nearer, stuck" for line in log[first:])
    assert sum("stuck at" in line for line in log) == 3


def test_the_rim_ahead_is_no_obstacle():
    """A robot at (0.2, 0.84) first heads for (0.321, 0.928): along 36 degrees toward the edge
    y = 1, which its left sensor sees 60 mm away when it gets there (within 1.5 body lengths).
    That is the rim where the robot knows it is, not an obstacle: it drives there and samples."""
    config = _config(robots=1, duration_s=30.0, positions_m=((0.2, 0.84),))
    setup = build_mission(config, progress=False)
    sim = setup.robots[0]
    setup.swarm.run(30_000_000)
    rep = sim.firmware.explore_report()
    assert rep.samples_taken >= 2
    heard = [m.fields for m in setup.station.messages if m.fields["type"] == lib.MSG_TYPE_SAMPLE]
    second = np.array([heard[1]["x_mm"], heard[1]["y_mm"]]) / 1000.0
    target = np.array([0.2 + 0.15 * math.cos(math.radians(36)), 0.84 + 0.15 * math.sin(math.radians(36))])
    assert np.linalg.norm(second - target) < 0.006
    assert rep.avoidances == 0
