"""`swarm-emu budget`: build the SAMD21 image and report what it costs the chip.

The build's log goes to stderr; stdout carries the report only: the flash and RAM tables of
tools/budget.py and the kernel table, or with ``as_json`` one JSON object::

    {"flash": {"used": B, "budget": B}, "ram": {"used": B, "budget": B},
     "kernels": [{"name", "case", "cycles", "longest_step_cycles", "model_cycles"}, ...]}

(bytes and cycles as integers; "kernels" is empty when the cycles are skipped). The exit code
is the budget check's: 0 within budget, 1 over it (the kernels are not run then), 2 when the
map cannot be read.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path
from typing import TextIO

TOOLCHAIN_HINT = ("the arm-none-eabi toolchain is not installed; on Debian or Ubuntu: "
                  "sudo apt-get install gcc-arm-none-eabi binutils-arm-none-eabi libnewlib-arm-none-eabi")

KERNEL_KEYS = ("name", "case", "cycles", "longest_step_cycles", "model_cycles")


class BudgetError(RuntimeError):
    """The budget cannot be computed (no toolchain, no source checkout, build failure)."""


def source_root() -> Path:
    """The checkout this package runs from; the target is built from its sources."""
    root = Path(__file__).resolve().parents[1]
    if not (root / "CMakeLists.txt").is_file() or not (root / "firmware").is_dir():
        raise BudgetError("the budget needs the firmware sources: run it from a source checkout "
                          "(pip install -e .)")
    return root


def _run(cmd: list[str], what: str, out: TextIO) -> int:
    """Runs cmd with its output on `out` (streamed when `out` is a real file); returns its exit
    code."""
    try:
        fd = out.fileno()
    except (AttributeError, OSError, ValueError):
        fd = None
    if fd is not None:
        out.flush()
        return subprocess.run(cmd, stdout=fd, stderr=subprocess.STDOUT).returncode
    done = subprocess.run(cmd, capture_output=True, text=True)
    out.write(done.stdout + done.stderr)
    return done.returncode


def _check(code: int, cmd: list[str], what: str) -> None:
    if code != 0:
        raise BudgetError(f"{what} failed (exit {code}): {' '.join(cmd)}")


def build_target(build_dir: Path | None = None, jobs: int = 2, log: TextIO | None = None) -> Path:
    """Configure and build the target image (its log on `log`, stderr by default); returns the
    build directory."""
    log = log or sys.stderr
    if shutil.which("arm-none-eabi-gcc") is None:
        raise BudgetError(TOOLCHAIN_HINT)
    root = source_root()
    build = build_dir or root / "build" / "target"
    for cmd, what in (
            (["cmake", "-S", str(root), "-B", str(build),
              f"-DCMAKE_TOOLCHAIN_FILE={root / 'cmake' / 'arm-none-eabi.cmake'}",
              "-DCMAKE_BUILD_TYPE=MinSizeRel"], "configuring the target build"),
            (["cmake", "--build", str(build), "-j", str(jobs)], "building the target")):
        _check(_run(cmd, what, log), cmd, what)
    return build


def check_budget(build: Path, out: TextIO) -> tuple[int, dict]:
    """tools/budget.py on the image's map: its tables on `out`, (exit code, its JSON report)."""
    root = source_root()
    report = build / "budget.json"
    cmd = [sys.executable, str(root / "tools" / "budget.py"), "--map", str(build / "swarmfw.map"),
           "--config", str(root / "firmware" / "include" / "swarmfw" / "config.h"),
           "--json-out", str(report)]
    code = _run(cmd, "the budget check", out)
    if code not in (0, 1) or not report.is_file():
        raise BudgetError(f"the budget check failed (exit {code}): {' '.join(cmd)}")
    return code, json.loads(report.read_text(encoding="utf-8"))


def kernel_rows(build: Path, log: TextIO) -> list[dict] | None:
    """The kernel table (host.target_cost), or None when unicorn is not installed."""
    from host.target_cost import TargetCostError, measure_costs

    try:
        import unicorn  # noqa: F401
    except ImportError:
        print("kernel cycles: skipped, the unicorn package is not installed (pip install unicorn)",
              file=log)
        return None
    elf = build / "kernels.elf"
    if not elf.is_file():
        raise BudgetError(f"the target build made no {elf}")
    try:
        return measure_costs(elf)
    except TargetCostError as exc:
        raise BudgetError(str(exc)) from None


def budget_json(report: dict, rows: list[dict] | None) -> dict:
    """The --json object from tools/budget.py's report and the kernel rows."""
    return {
        "flash": {"used": int(report["used"]["flash_bytes"]), "budget": int(report["budget"]["flash_bytes"])},
        "ram": {"used": int(report["used"]["ram_bytes"]), "budget": int(report["budget"]["ram_bytes"])},
        "kernels": [{k: (r[k] if k in ("name", "case") else int(r[k])) for k in KERNEL_KEYS}
                    for r in rows or []],
    }


def run_budget(build_dir: Path | None = None, jobs: int = 2, costs: bool = True,
               as_json: bool = False, out: TextIO | None = None, log: TextIO | None = None) -> int:
    """Build, print the budget tables and the kernel table (or, with as_json, one JSON object)
    on `out` (stdout), the build's log on `log` (stderr); returns the budget check's exit
    code."""
    from host.target_cost import CPU_HZ, WORK_STEP_KERNEL_CYCLES, format_costs

    out = out or sys.stdout
    log = log or sys.stderr
    build = build_target(build_dir, jobs, log)
    code, report = check_budget(build, log if as_json else out)
    rows = kernel_rows(build, log) if code == 0 and costs else None
    from host.mission.inspect import per_sample_figures

    sample = per_sample_figures()
    if as_json:
        data = budget_json(report, rows)
        data["per_sample"] = sample
        print(json.dumps(data, indent=2), file=out)
        return code
    print(f"\nPer sample (the inspect mission, two modes): {sample['ram_bytes']} B in RAM in each "
          f"robot's store of the swarm's samples (x, y, phi_1, phi_2 as int16; {sample['store_capacity']} "
          f"samples at most) and {sample['explore_store_bytes']} B of its position in the explore "
          f"store; on air one {sample['message_bytes']} B message in {sample['packets']} packet "
          f"({sample['air_bytes']} B with the fragment header and CRC); per slot the reference "
          f"robot's band record, {sample['reference_record_bytes']} B in {sample['reference_packets']} "
          f"packets, shared by every rover of the slot", file=out)
    if rows is not None:
        print(f"\nOn-target cost of the pipeline kernels, run as resumable jobs in steps of "
              f"{WORK_STEP_KERNEL_CYCLES:,} modelled cycles (Cortex-M0+ at {CPU_HZ // 1_000_000} MHz, "
              "1 flash wait state: host/target_cost.py; the models: swarmfw/cost_model.h)", file=out)
        print(format_costs(rows), file=out)
    return code


def main(argv: list[str] | None = None) -> int:
    """`python -m host.budget [--json]`: the same as `swarm-emu budget`."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m host.budget", description=__doc__.split("\n\n")[0])
    parser.add_argument("--build-dir", type=Path, default=None)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--no-cycles", action="store_true")
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    args = parser.parse_args(argv)
    try:
        return run_budget(args.build_dir, args.jobs, not args.no_cycles, args.json)
    except BudgetError as exc:
        print(f"swarm-emu budget: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
