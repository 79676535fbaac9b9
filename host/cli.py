"""The `swarm-emu` command. Each subcommand turns its flags into typed configuration here and
passes that inward; nothing below this module sees argparse."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from host import __version__, cli_experiment, cli_plate
from host.binding.robot import MISSIONS
from host.config import ConfigError, config_to_toml, load_config, with_overrides
from host.progress import print_warning


def _error(message: str) -> int:
    print(f"swarm-emu: error: {message}", file=sys.stderr)
    return 2


def _run_outputs_checked(args: argparse.Namespace) -> None:
    """Refuse output paths that cannot be written before the run, not after it."""
    from host.outputs import check_output_dir, check_output_file

    if args.out is not None:
        check_output_dir(args.out, "--out")
    if args.rrd is not None:
        check_output_file(args.rrd, "--rrd")


def _log_printer(robot: int, line) -> None:  # type: ignore[no-untyped-def]
    print(f"[{line.time_us / 1e6:12.6f} s] robot {robot} {line.text}", file=sys.stderr)


def _cmd_run(args: argparse.Namespace) -> int:
    import warnings

    from host.mission import format_summary, run_mission, write_metrics, write_run_recording
    from host.mission.positions import PositionWarning
    from host.mission.recording import RECORDING_FRAMES_MAX
    from host.sim.plate import CacheWarning, ScenarioError

    try:
        config = load_config(args.config)
        config = with_overrides(config, "mission", robots=args.robots, duration_s=args.duration,
                                seed=args.seed)
        config = with_overrides(config, "firmware", mission=args.mission)
        if args.loss is not None:
            config = with_overrides(config, "radio", loss_model="bernoulli", loss_probability=args.loss)
        if args.rrd is not None and config.firmware.mission not in ("listen", "explore"):
            return _error("--rrd needs the listen or the explore mission (--mission listen|explore)")
        _run_outputs_checked(args)
        scenario = cli_plate.resolve_scenario(args.scenario) if args.scenario is not None else None
        with warnings.catch_warnings():
            # One line each, under --quiet too: --quiet silences the progress, not warnings.
            warnings.simplefilter("always", CacheWarning)
            warnings.simplefilter("always", PositionWarning)
            warnings.showwarning = print_warning
            result = run_mission(config, scenario, show_progress=not args.quiet,
                                 cache_dir=args.cache_dir,
                                 log_sink=_log_printer if args.log else None,
                                 frame_trace=RECORDING_FRAMES_MAX if args.rrd is not None else 0)
    except (ConfigError, ScenarioError, ValueError) as exc:
        return _error(str(exc))
    print(format_summary(result))
    try:
        if args.out is not None:
            print(f"metrics         {write_metrics(result, args.out)}")
        if args.rrd is not None:
            path = write_run_recording(result, args.rrd)
            print(f"recording       {path} (open with: rerun {path})")
    except OSError as exc:
        return _error(f"cannot write the results: {exc}")
    if not result.any_result():
        print(f"swarm-emu: no robot produced a result: {result.why_no_result()}", file=sys.stderr)
        return 1
    return 0


def _cmd_config_show(args: argparse.Namespace) -> int:
    import warnings

    from host.mission import check_config
    from host.mission.positions import PositionWarning
    from host.sim.plate import ScenarioError

    try:
        config = load_config(args.config)
        scenario = cli_plate.resolve_scenario(args.scenario) if args.scenario is not None else None
        with warnings.catch_warnings():
            warnings.simplefilter("always", PositionWarning)
            warnings.showwarning = print_warning
            check_config(config, scenario)
    except (ConfigError, ScenarioError, ValueError) as exc:
        return _error(str(exc))
    print(config_to_toml(config), end="")
    return 0


def _cmd_budget(args: argparse.Namespace) -> int:
    from host.budget import BudgetError, run_budget

    try:
        return run_budget(build_dir=args.build_dir, jobs=args.jobs, costs=not args.no_cycles,
                          as_json=args.json)
    except BudgetError as exc:
        return _error(str(exc))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="swarm-emu",
        description="Firmware-in-the-loop emulator for a swarm of vibration-sensing robots.")
    parser.add_argument("--version", action="version", version=f"swarm-emu {__version__}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    run = commands.add_parser(
        "run", help="run a mission of N robots in simulated time",
        description="Run N firmware instances in one co-simulation and print a summary. The "
        "default (listen) mission: each robot stands at its point of the plate, records T s "
        "through its MPU6050 driver and computes its band record on board; the summary shows "
        "each robot's band peaks and the SNR of its record against a float64 reference. With "
        "--out, write DIR/metrics.json; with --rrd, a Rerun recording.")
    run.add_argument("--mission", metavar="NAME",
                     help=f"what the robots do: {', '.join(MISSIONS)} (default listen)")
    run.add_argument("--robots", type=int, metavar="N", help="number of robots (default 5)")
    run.add_argument("--duration", type=float, metavar="SECONDS",
                     help="simulated time limit in seconds (default 60)")
    run.add_argument("--seed", type=int, metavar="S", help="seed of every random process (default 0)")
    run.add_argument("--config", type=Path, metavar="FILE.toml", help="mission configuration file")
    run.add_argument("--scenario", metavar="FILE",
                     help="plate and damage scenario: a JSON file or a shipped case such as case03 "
                     "(default: the paper's intact plate)")
    run.add_argument("--loss", type=float, metavar="P",
                     help="lose each radio frame at each receiver with probability P "
                     "(radio.loss_model = bernoulli, radio.loss_probability = P)")
    run.add_argument("--out", type=Path, metavar="DIR",
                     help="write metrics.json here (files are written whole, replacing earlier ones)")
    run.add_argument("--cache-dir", type=Path, metavar="DIR",
                     help="where solved plate modes are cached (default $SWARM_EMU_CACHE or "
                     "~/.cache/swarm-emu)")
    run.add_argument("--log", action="store_true",
                     help="print every firmware log line, with its simulated time, on stderr")
    run.add_argument("--rrd", type=Path, metavar="FILE",
                     help="write a Rerun recording: plate, robots, raw signals, band spectra, "
                          "radio frames (sender, receivers, delivered or lost and why)")
    run.add_argument("--quiet", action="store_true",
                     help="no progress display (warnings and errors are still printed)")
    run.set_defaults(func=_cmd_run)

    config = commands.add_parser("config", help="show the mission configuration")
    config_commands = config.add_subparsers(dest="config_command", metavar="ACTION", required=True)
    show = config_commands.add_parser(
        "show", help="print the configuration (defaults, or FILE applied on them) as documented "
        "TOML, after checking it as `run` would",
        description="Check the configuration as `run` does before it starts (every key's range, "
        "the firmware's own judgement, the robots' start points on the plate) and print it as "
        "documented TOML. Exits 2 with the offending key named when it is refused.")
    show.add_argument("--config", type=Path, metavar="FILE.toml", help="mission configuration file")
    show.add_argument("--scenario", metavar="FILE", help="check the start points on this plate "
                      "(a JSON file or a shipped case; default: the paper's plate)")
    show.set_defaults(func=_cmd_config_show)

    budget = commands.add_parser(
        "budget", help="build the SAMD21 image and report its flash and RAM budget",
        description="Configure and build the target with the arm-none-eabi toolchain, then print "
        "flash and RAM per module against the budgets of firmware/include/swarmfw/config.h, "
        "and the cycles and milliseconds at 48 MHz of the pipeline kernels (mean removal, window, "
        "FFT, bands, GP fit, prediction and target selection) run as resumable jobs in the "
        "unicorn Cortex-M0 emulator, with each one's longest step and cost model. Exits non-zero "
        "when a budget is exceeded.")
    budget.add_argument("--build-dir", type=Path, default=None, metavar="DIR",
                        help="target build directory (default build/target in the checkout)")
    budget.add_argument("--jobs", type=int, default=2, metavar="N", help="parallel build jobs")
    budget.add_argument("--no-cycles", action="store_true",
                        help="skip running the pipeline kernels in the CPU emulator")
    budget.add_argument("--json", action="store_true",
                        help="print one JSON object (flash, ram, kernels) on stdout, the build log "
                        "and the tables on stderr")
    budget.set_defaults(func=_cmd_budget)

    cli_plate.add_parser(commands)
    cli_experiment.add_parser(commands)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except KeyboardInterrupt:
        # Outputs are written whole or not at all: an interrupted run leaves none behind.
        print("swarm-emu: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader went away (`swarm-emu plate modes | head`): stop quietly.
        sys.stderr.close()
        return 141


if __name__ == "__main__":
    raise SystemExit(main())
