"""The inspect mission's figures (docs/inspect.md): detection per case and configuration.

Runs the real mission (firmware in the loop, 5 robots: the reference and four rovers) with the
paper's 15 s records, and prints per run the samples shared, the mode MAC, the on-board maps'
mean precision / recall / damages detected beside the host's float64 reference, the least map
agreement and the wall time.

    python bench/bench_inspect.py                     # the note's table (about 10 minutes)
    python bench/bench_inspect.py --cases case01 --configs frozen-fdd --explore-s 300
"""

from __future__ import annotations

import argparse
import time

from host import cli_plate
from host.config import config_from_mapping
from host.mission import run_mission

CONFIGS = {  # name: (time model, estimator, sensor noise density ug/rtHz)
    "frozen-fdd": ("frozen", "fdd", 400.0),
    "continuous-fdd": ("continuous", "fdd", 400.0),
    "continuous-reference": ("continuous", "reference", 400.0),
    "continuous-reference-60ug": ("continuous", "reference", 60.0),
}


def run_one(case: str, name: str, explore_s: float, seed: int, robots: int) -> dict:
    time_model, estimator, noise = CONFIGS[name]
    config = config_from_mapping({
        "mission": {"robots": robots, "duration_s": explore_s + 300.0, "seed": seed},
        "plate": {"time_model": time_model},
        "sensors": {"accel_noise_density_ug_rthz": noise},
        "firmware": {"mission": "inspect",
                     "inspect": {"estimator": estimator, "explore_ms": int(explore_s * 1000)}}})
    started = time.perf_counter()
    r = run_mission(config, cli_plate.resolve_scenario(case), show_progress=False)
    return {"case": case, "config": name, "seed": seed, "samples": r.samples_shared,
            "mac": r.mode_mac, "detection": r.detection, "host": r.detection_host,
            "agreement": r.map_agreement_min, "wall_s": time.perf_counter() - started,
            "sim_s": r.sim_time_s}


def _fmt(d: dict | None) -> str:
    if not d or d.get("precision") is None:
        return "-"
    return f"{100 * d['precision']:.0f} / {100 * d['recall']:.0f} / {d['detected']:.1f} of {d['damages']}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default="case01,case03,case05,case08")
    parser.add_argument("--configs", default=",".join(CONFIGS))
    parser.add_argument("--explore-s", type=float, default=600.0)
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--robots", type=int, default=5)
    args = parser.parse_args()
    print("| case | configuration | seed | samples | mode MAC | on board: prec. % / rec. % / detected "
          "| host float64 | map agreement (least) | wall s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name in args.configs.split(","):
        cases = args.cases.split(",") if name == "frozen-fdd" else args.cases.split(",")[:1]
        for case in cases:
            for seed in range(args.first_seed, args.first_seed + args.seeds):
                r = run_one(case, name, args.explore_s, seed, args.robots)
                mac = " / ".join(f"{m:.4f}" for m in r["mac"] or [])
                agree = "-" if r["agreement"] is None else f"{100 * r['agreement']:.2f} %"
                print(f"| {case} | {name} | {seed} | {r['samples']} | {mac} | {_fmt(r['detection'])} | "
                      f"{_fmt(r['host'])} | {agree} | {r['wall_s']:.0f} |", flush=True)


if __name__ == "__main__":
    main()
