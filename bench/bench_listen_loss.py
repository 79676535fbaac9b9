"""The listen mission's sharing under radio loss, end to end: the firmware's link (its repair
strategy), the chip models, the swarm medium, the base station.

Stationary 5-robot listen runs (3 rounds, the default configuration) at Bernoulli loss 0, 0.1,
0.3 and 0.5, with the log-distance and the Gilbert-Elliott models, a few seeds each. Prints per
case: completeness (least and mean over robots and seeds), the worst sync error, frames,
collisions and losses, bytes on air per record (everything on air, beacons, NACKs and ACKs
included, divided by the records the swarm produced: rounds x robots) and per delivery (divided
by the records that reached another robot), and the time the last robot was done.

    python bench/bench_listen_loss.py [--seeds 3] [--repair "none,repeat x2,repeat x4,nack"]
                                      [--cases "none,bernoulli 0.1"] [--robots 5]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from host.config import Config, MissionConfig, updated  # noqa: E402
from host.mission import run_mission  # noqa: E402

# A harsh link budget for the log-distance case (the defaults, free space at 0 dBm, lose
# nothing on a 1 m plate: -43 dBm against a -85 dBm sensitivity): robots low on a steel plate,
# antennas near metal: 80 dB at 1 m, exponent 3, 4 dB of shadowing per link.
LOG_DISTANCE = {"loss_model": "log_distance", "path_loss_at_1m_db": 80.0,
                "path_loss_exponent": 3.0, "shadowing_sigma_db": 4.0}
CASES: dict[str, dict[str, Any]] = {
    "none": {"loss_model": "none"},
    "bernoulli 0.1": {"loss_model": "bernoulli", "loss_probability": 0.1},
    "bernoulli 0.3": {"loss_model": "bernoulli", "loss_probability": 0.3},
    "bernoulli 0.5": {"loss_model": "bernoulli", "loss_probability": 0.5},
    "log_distance": LOG_DISTANCE,
    "gilbert_elliott": {"loss_model": "gilbert_elliott"},  # defaults: 400 ms good, 20 ms bad
}
# firmware.radio.repair (0 none, 1 repeat every fragment repeat_count times, 2 NACK)
REPAIRS: dict[str, dict[str, int]] = {
    "none": {"repair": 0}, "repeat x2": {"repair": 1, "repeat_count": 2},
    "repeat x4": {"repair": 1, "repeat_count": 4}, "nack": {"repair": 2},
}


def listen_config(radio: dict[str, Any], seed: int, robots: int = 5, repair: str = "nack",
                  **firmware: Any) -> Config:
    config = Config(mission=MissionConfig(robots=robots, seed=seed, duration_s=90.0))
    return updated(config, radio=radio, firmware={"radio": REPAIRS[repair], **firmware})


def measure(config: Config) -> dict[str, Any]:
    """One run's figures."""
    started = time.perf_counter()
    result = run_mission(config, show_progress=False)
    radio = result.radio
    records = config.firmware.listen.rounds * config.mission.robots
    held = [r["records_held"] for r in result.robot_results]
    own = [len(r["sync_errors_us"]) for r in result.robot_results]
    deliveries = sum(held) - sum(own)
    return {
        "completeness_min": result.completeness_min,
        "completeness_mean": result.completeness_mean,
        "sync_error_us": result.sync_error_us,
        "frames": radio["frames_sent"], "collided": radio["frames_collided"],
        "lost": radio["frames_lost"], "receptions": radio["frames_delivered"]
        + radio["frames_collided"] + radio["frames_lost"],
        "bytes_per_record": radio["bytes_on_air"] / records,
        "bytes_per_delivery": radio["bytes_on_air"] / deliveries if deliveries else float("inf"),
        "done_s": result.sim_time_s, "wall_s": time.perf_counter() - started,
        "all_done": all(r["state"] == "done" for r in result.robot_reports),
    }


def row(name: str, runs: list[dict[str, Any]]) -> str:
    cmin = min(r["completeness_min"] for r in runs)
    cmean = statistics.fmean(r["completeness_mean"] for r in runs)
    sync = max(r["sync_error_us"] or 0 for r in runs)
    collided = sum(r["collided"] for r in runs) / max(1, sum(r["receptions"] for r in runs))
    return (f"| {name} | {cmin:.3f} | {cmean:.3f} | {sync} | {statistics.fmean(r['frames'] for r in runs):.0f} "
            f"| {100 * collided:.1f} % | {statistics.fmean(r['bytes_per_record'] for r in runs):,.0f} "
            f"| {statistics.fmean(r['bytes_per_delivery'] for r in runs):,.0f} "
            f"| {max(r['done_s'] for r in runs):.1f} | {statistics.fmean(r['wall_s'] for r in runs):.1f} |")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--robots", type=int, default=5)
    parser.add_argument("--repair", default="nack",
                        help=f"repair strategies, comma-separated: {', '.join(REPAIRS)}")
    parser.add_argument("--cases", default=",".join(CASES), help="comma-separated case names")
    args = parser.parse_args(argv)
    print(f"{args.robots} robots, 3 rounds of 15 s records, seeds 0..{args.seeds - 1}")
    print("| case | complete min | complete mean | sync (us) | frames | collided | B / record "
          "| B / delivery | last done (s) | wall (s) |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for repair in args.repair.split(","):
        for name in args.cases.split(","):
            runs = [measure(listen_config(CASES[name], seed, args.robots, repair))
                    for seed in range(args.seeds)]
            label = name if args.repair == "nack" else f"{repair}, {name}"
            print(row(label, runs), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
