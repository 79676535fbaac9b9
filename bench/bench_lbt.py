"""Listen before talk, measured: many robots broadcasting their band records together.

N standing robots (the first five at the configured points, the others at seeded random points
of the 1 m plate: everyone hears everyone) run the listen mission. With
``firmware.listen.share_slot_ms = 0`` every robot queues its record at the same swarm instant
(the link still spreads the starts over start_spread_us and holds a start while it hears
another record: the floor); with the default slots (500 ms, at most period / robots) they take
turns. ``firmware.radio.listen_before_talk`` 1 (a send waits until the radio's RPD is valid and
while it says the channel is busy, or a packet was heard within 1 ms) against 0. Prints per case: collided receptions (lost to
an overlapping frame) over all receptions, frames on air, busy looks (sends put off), the
completeness, bytes on air per record, and the time the last robot was done.

    python bench/bench_lbt.py [--cases 20:0:nack,20:0:none,20:500:nack,40:500:nack] [--seeds 3]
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
from host.mission.setup import build_mission  # noqa: E402
from host.mission.runner import sharing_result  # noqa: E402


def lbt_config(robots: int, seed: int, lbt: int, rounds: int = 1, slot_ms: int = 0,
               record_ms: int = 15000, repair: int = 2) -> Config:
    config = Config(mission=MissionConfig(robots=robots, seed=seed, duration_s=60.0))
    return updated(config, firmware={
        "radio": {"listen_before_talk": lbt, "repair": repair},
        "imu": {"record_duration_ms": record_ms},
        "listen": {"rounds": rounds, "share_slot_ms": slot_ms, "timeout_ms": 10000,
                   "period_ms": max(record_ms + 1000, 2500)}})


def measure(config: Config) -> dict[str, Any]:
    started = time.perf_counter()
    setup = build_mission(config, progress=False)
    setup.swarm.run(round(config.mission.duration_s * 1e6))
    stats = setup.medium.stats
    receptions = stats.frames_delivered + stats.frames_collided + stats.frames_lost
    shares = [sharing_result(setup, i) for i in range(config.mission.robots)]
    looks = sum(r.firmware.comms_report().busy_looks for r in setup.robots)
    records = config.firmware.listen.rounds * config.mission.robots
    return {"collided": stats.frames_collided / receptions, "frames": stats.frames_sent,
            "collided_n": stats.frames_collided, "busy_looks": looks,
            "completeness_min": min(s["completeness"] for s in shares),
            "completeness_mean": statistics.fmean(s["completeness"] for s in shares),
            "bytes_per_record": stats.bytes_on_air / records, "done_s": setup.scheduler.now_us / 1e6,
            "wall_s": time.perf_counter() - started}


REPAIR = {"none": 0, "repeat": 1, "nack": 2}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default="20:0:nack,20:0:none,20:500:nack,40:500:nack",
                        help="robots:share_slot_ms:repair, comma-separated (share_slot_ms 0: every "
                             "robot broadcasts at once; repair none, repeat or nack)")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--rounds", type=int, default=1)
    args = parser.parse_args(argv)
    print(f"listen mission, {args.rounds} round(s) of 15 s records, seeds 0..{args.seeds - 1}")
    print("| robots | share slot (ms) | repair | LBT | collided receptions | frames | busy looks "
          "| complete min | complete mean | B / record | last done (s) | wall (s) |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for case in args.cases.split(","):
        robots_s, slot_s, repair = case.split(":")
        robots, slot_ms = int(robots_s), int(slot_s)
        rates = {}
        for lbt in (0, 1):
            runs = [measure(lbt_config(robots, seed, lbt, args.rounds, slot_ms, repair=REPAIR[repair]))
                    for seed in range(args.seeds)]
            rates[lbt] = statistics.fmean(r["collided"] for r in runs)
            print(f"| {robots} | {slot_ms} | {repair} | {lbt} | {100 * rates[lbt]:.1f} % "
                  f"| {statistics.fmean(r['frames'] for r in runs):,.0f} "
                  f"| {statistics.fmean(r['busy_looks'] for r in runs):,.0f} "
                  f"| {min(r['completeness_min'] for r in runs):.3f} "
                  f"| {statistics.fmean(r['completeness_mean'] for r in runs):.3f} "
                  f"| {statistics.fmean(r['bytes_per_record'] for r in runs):,.0f} "
                  f"| {max(r['done_s'] for r in runs):.1f} | {statistics.fmean(r['wall_s'] for r in runs):.1f} |",
                  flush=True)
        if rates[0] > 0:
            print(f"| {robots} | {slot_ms} | {repair} | LBT lowers collided receptions by "
                  f"{100 * (1 - rates[1] / rates[0]):.0f} % | | | | | | | | |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
