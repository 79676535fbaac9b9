"""Real-time factor of the explore mission: the paper's 30 minutes with 5 robots (goal >= 300x
on one core), with 10 robots, and with 100 robots on a 5 m x 5 m plate (goal >= 10x).

Every run is the whole co-simulation: the firmware of every robot (host library), the device
models, the swarm world (physics only while a robot moves), the medium, the base station. The
real-time factor is simulated time over the process's CPU time (a shared machine inflates wall
time, not CPU time); wall time is printed beside it. The plate's modes are solved (or read from
the cache) before the clock starts. With --profile, where the CPU time goes, by module.

    python bench/bench_explore.py [--cases 5 10 100] [--seconds 1800] [--seconds-100 120]
                                  [--seed 1] [--profile]

The 100-robot case runs --seconds-100 of simulated time by default (its 30 minutes take an hour
of CPU at the speed measured): its real-time factor is steady after the first minute.
"""

from __future__ import annotations

import argparse
import collections
import cProfile
import pstats
import sys
import time

from host.config import Config, FirmwareConfig, MissionConfig, updated
from host.mission.exploration import exploration_result
from host.mission.setup import build_mission
from host.sim.plate import Scenario

CASES = {5: (5, 1.0), 10: (10, 1.0), 100: (100, 5.0)}  # robots -> (robots, plate side in m)


def scenario_of(side_m: float) -> Scenario:
    """The paper's plate, or a square one of ``side_m`` (100 x 100 elements: its modes are
    solved in seconds; the exploration does not depend on the mesh)."""
    if side_m == 1.0:
        return Scenario.default()
    return Scenario.from_dict({"plate": {"size_m": [side_m, side_m], "elements": [100, 100]}})


def run(robots: int, side_m: float, seconds: float, seed: int, profile: bool) -> dict[str, float]:
    config = Config(mission=MissionConfig(robots=robots, duration_s=seconds, seed=seed),
                    firmware=updated(FirmwareConfig(), mission="explore"))
    setup = build_mission(config, scenario_of(side_m), progress=False)  # not timed
    until = int(seconds * 1e6)
    profiler = cProfile.Profile() if profile else None
    cpu0, wall0 = time.process_time(), time.perf_counter()
    if profiler is not None:
        profiler.enable()
    setup.swarm.run(until)
    if profiler is not None:
        profiler.disable()
    cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
    sim_s = setup.scheduler.now_us / 1e6
    e = exploration_result(setup, setup.scheduler.now_us).metrics
    done = sum(r["exploration_done"] for r in e["robots"])
    out = {"robots": robots, "plate_m": side_m, "sim_s": sim_s, "cpu_s": cpu, "wall_s": wall,
           "rtf_cpu": sim_s / cpu, "rtf_wall": sim_s / wall, "samples": e["samples_total"],
           "avoidances": e["avoidance_manoeuvres"], "replans": e["replans"], "stuck": e["stuck_events"],
           "overlaps": e["body_overlaps"], "done": done, "max_var": e["max_variance_final"],
           "battery_min": min(r["battery_end_fraction"] for r in e["robots"]),
           "steps": sum(r.cpu.steps for r in setup.robots), "physics": setup.world.stats.steps}
    if profiler is not None:
        print_profile(profiler, cpu)
    return out


def print_profile(profiler: cProfile.Profile, cpu_s: float) -> None:
    """Own time by source file (profiled time is inflated: shares, not seconds, matter)."""
    stats = pstats.Stats(profiler)
    by_file: collections.Counter[str] = collections.Counter()
    for (filename, _, name), (_, _, own, _, _) in stats.stats.items():  # type: ignore[attr-defined]
        key = filename.split("/host/")[-1] if "/host/" in filename else (
            "numpy/scipy" if "site-packages" in filename else name if filename == "~" else filename)
        by_file[key] += own
    total = sum(by_file.values())
    print(f"  where the CPU time goes ({cpu_s:.1f} s unprofiled):", file=sys.stderr)
    for key, own in by_file.most_common(15):
        print(f"    {100 * own / total:5.1f} %  {key}", file=sys.stderr)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", type=int, nargs="+", default=[5, 10, 100], choices=sorted(CASES))
    parser.add_argument("--seconds", type=float, default=1800.0, help="simulated time per run")
    parser.add_argument("--seconds-100", type=float, default=120.0,
                        help="simulated time of the 100-robot run")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--profile", action="store_true", help="where the time goes (slower)")
    args = parser.parse_args()
    print("robots  plate  sim s   cpu s  RTF cpu  RTF wall  samples  avoid  replan  stuck  overl  done"
          "  max var  battery min  fw steps  physics")
    for case in args.cases:
        robots, side = CASES[case]
        seconds = args.seconds_100 if robots == 100 else args.seconds
        r = run(robots, side, seconds, args.seed, args.profile)
        print(f"{r['robots']:6d}  {r['plate_m']:4.1f}m  {r['sim_s']:5.0f}  {r['cpu_s']:6.1f}  "
              f"{r['rtf_cpu']:6.1f}x  {r['rtf_wall']:7.1f}x  {r['samples']:7d}  {r['avoidances']:5d}  "
              f"{r['replans']:6d}  {r['stuck']:5d}  {r['overlaps']:5d}  {r['done']:4d}  "
              f"{r['max_var']:7.3f}  {r['battery_min']:11.2f}  {r['steps']:8d}  {r['physics']:7d}",
              flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
