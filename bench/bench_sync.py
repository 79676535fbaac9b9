"""Time stamps of the records: the swarm time each robot puts on its band record (sample 0's
MPU6050 DATA_RDY edge on the beacon-disciplined clock) against the true time the MPU6050 model
took that sample, over seeds, crystal spreads (mission.clock_ppm) and beacon loss.

Also what the stamp would be off by had the robot stamped the round's nominal swarm instant
(as before): sample 0 lands on the chip's own sample grid, up to a period (3 ms) after it.

    python bench/bench_sync.py [--seeds 5] [--ppm 0,30,100] [--loss 0,0.3]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from host.config import Config, MissionConfig, updated  # noqa: E402
from host.mission.references import record_groups  # noqa: E402
from host.mission.setup import build_mission  # noqa: E402


def errors(seed: int, ppm: float, loss: float) -> tuple[list[int], list[int]]:
    """|stamp - true| and |nominal instant - true| of every record of every robot, in µs."""
    config = Config(mission=MissionConfig(seed=seed, clock_ppm=ppm, duration_s=90.0))
    if loss:
        config = updated(config, radio={"loss_model": "bernoulli", "loss_probability": loss})
    setup = build_mission(config, progress=False)
    setup.swarm.run(round(config.mission.duration_s * 1e6))
    listen = config.firmware.listen
    stamp_errors, nominal_errors = [], []
    for index, robot in enumerate(setup.robots):
        listened = robot.firmware.listen_result()
        if listened is None:
            continue
        report = listened[0]
        imu = setup.devices[index].imu
        starts = record_groups(setup.record_starts_us[index], report.samples * imu.sample_period_us)
        for r in range(min(int(report.rounds_recorded), len(starts))):
            true_us = imu.next_sample_us(starts[r])
            stamp_errors.append(abs(int(report.first_sample_swarm_us[r]) - true_us))
            nominal_errors.append(abs((listen.first_record_ms + r * listen.period_ms) * 1000 - true_us))
    return stamp_errors, nominal_errors


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--ppm", default="0,30,100")
    parser.add_argument("--loss", default="0,0.3")
    args = parser.parse_args(argv)
    print(f"5 robots, 3 rounds, seeds 0..{args.seeds - 1}: |stamp - true time of sample 0|, us")
    print("| clock_ppm | loss | records | median | 99th pct | max | nominal instant instead: median | max |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for ppm in (float(p) for p in args.ppm.split(",")):
        for loss in (float(p) for p in args.loss.split(",")):
            stamps, nominal = [], []
            for seed in range(args.seeds):
                s, n = errors(seed, ppm, loss)
                stamps += s
                nominal += n
            st, no = np.array(stamps), np.array(nominal)
            print(f"| {ppm:g} | {loss:g} | {len(st)} | {np.median(st):.0f} | {np.percentile(st, 99):.0f} "
                  f"| {st.max()} | {np.median(no):.0f} | {no.max()} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
