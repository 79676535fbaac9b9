"""Running a mission in simulated time and collecting what the robots did."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from host.binding import status_name
from host import __version__
from host.config import Config, config_to_dict
from host.mission.references import listen_result, record_stamps
from host.mission.results import RunResult
from host.mission.setup import MissionSetup, build_mission
from host.progress import Progress
from host.sim.hardware import LogLine


# Log lines of a faulted robot kept in its report: what it said last, for the summary.
FAULT_LOG_LINES = 5


def robot_report(index: int, setup: MissionSetup) -> dict[str, Any]:
    robot = setup.robots[index]
    report = robot.firmware.report()
    extra = {}
    if report.state == "fault":
        extra["last_log"] = [f"[{line.time_us / 1e6:.6f} s] {line.text}"
                             for line in setup.devices[index].hardware.log[-FAULT_LOG_LINES:]]
    return {"robot_id": index, "state": report.state, "fault": report.fault,
            "status": status_name(robot.status), "phase": report.phase,
            "degraded": list(report.degraded), "device_faults": report.device_faults,
            "heartbeats": report.heartbeats, "steps": report.steps,
            "cpu_busy_s": robot.cpu.busy_us / 1e6,
            "longest_step_ms": robot.cpu.longest_step_us / 1e3,
            "longest_step_cycles": report.longest_step_cycles, **extra}


def run_mission(config: Config, scenario: Any = None, show_progress: bool = True,
                cache_dir: Path | None = None,
                log_sink: Callable[[int, LogLine], None] | None = None,
                frame_trace: int = 0) -> RunResult:
    """Run the mission ``config`` describes on ``scenario`` (default: the paper's plate).

    Deterministic in the seed: the same configuration and scenario give the same result.
    ``cache_dir``: where plate modes are cached (default: host.sim.plate's). ``log_sink`` gets
    every firmware log line as it is written, with the robot's index. ``frame_trace``: keep
    the latest this many radio frames of the medium in ``RunResult.frames`` (recordings).
    """
    if not isinstance(frame_trace, int) or frame_trace < 0:
        raise ValueError(f"frame_trace must be an integer >= 0, got {frame_trace!r}")
    setup = build_mission(config, scenario, progress=show_progress, cache_dir=cache_dir,
                          log_sink=log_sink, frame_trace=frame_trace)
    mission = config.mission
    until_us = round(mission.duration_s * 1e6)
    progress = Progress(until_us, f"{mission.robots} robots", enabled=show_progress)
    wall_start = time.perf_counter()
    events = setup.swarm.run(until_us, progress=progress.update)
    wall_s = time.perf_counter() - wall_start
    progress.finish(setup.scheduler.now_us)

    reports = [robot_report(i, setup) for i in range(mission.robots)]
    wall_total_s = time.perf_counter() - setup.started_s
    sim_s = setup.scheduler.now_us / 1e6
    result = RunResult(
        robots=mission.robots, seed=mission.seed, sim_time_s=sim_s, wall_time_s=wall_s,
        realtime_factor=sim_s / wall_s if wall_s > 0 else None,
        wall_total_s=wall_total_s, version=__version__, config=config_to_dict(config),
        scenario=setup.scenario.to_dict(),
        firmware_steps=sum(r["steps"] for r in reports), events=events, robot_reports=reports,
        plate=setup.plate.summary(), radio=setup.medium.metrics(0, setup.scheduler.now_us),
        modes=setup.plate.modes, frames=list(setup.medium.frames or ()),
        station_xy=setup.station_xy)
    if config.firmware.mission == "listen":
        for index, robot in enumerate(setup.robots):
            robot_result, trace = listen_result(index, setup.positions[index], robot.firmware,
                                                setup.devices[index].imu,
                                                config.firmware.imu.accel_range,
                                                setup.devices[index].hardware.robot_clock)
            robot_result.update(sharing_result(setup, index))
            result.robot_results.append(robot_result)
            result.traces.append(trace)
        completeness = [r["completeness"] for r in result.robot_results]
        result.completeness_min = min(completeness)
        result.completeness_mean = sum(completeness) / len(completeness)
        errors = [abs(e) for r in result.robot_results for e in r["sync_errors_us"]]
        result.sync_error_us = max(errors) if errors else None
    if config.firmware.mission == "explore":
        from host.mission.exploration import exploration_result, exploration_trace

        explored = exploration_result(setup, setup.scheduler.now_us)
        result.exploration = explored.metrics
        result.samples = explored.samples
        result.trajectories = explored.trajectories
        result.traces.append(exploration_trace(setup, explored))
    return result


def sharing_result(setup: MissionSetup, index: int) -> dict[str, Any]:
    """What robot ``index`` holds of the swarm's records, and how well it stamped its own:
    ``records_held`` (its own included), ``completeness`` (records_held over rounds x robots),
    per record the error of its stamp (swarm time of sample 0) against the truth, in µs, and
    whether the stamp came from the DATA_RDY edge."""
    robot = setup.robots[index]
    held = robot.firmware.report().records_held
    expected = setup.config.firmware.listen.rounds * setup.config.mission.robots
    stamps = record_stamps(robot.firmware, setup.devices[index].imu, setup.record_starts_us[index])
    return {"records_held": held, "completeness": held / expected,
            "sync_errors_us": [s.error_us for s in stamps],
            "stamps_exact": [s.exact for s in stamps]}
