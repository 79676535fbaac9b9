"""tools/budget.py (map parser, config reader, gate) and the SAMD21 target build it gates."""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
CONFIG_H = REPO / "firmware" / "include" / "swarmfw" / "config.h"
TOOLCHAIN_HINT = ("arm-none-eabi-gcc is not on PATH; install it with: apt-get install "
                  "gcc-arm-none-eabi binutils-arm-none-eabi libnewlib-arm-none-eabi")


def _load_budget_module():
    spec = importlib.util.spec_from_file_location("swarmfw_budget_tool", REPO / "tools" / "budget.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look the module up by name
    spec.loader.exec_module(module)
    return module


budget = _load_budget_module()

# A small map with the shapes of real GNU ld output: discarded sections before the memory map,
# long input-section names wrapped onto a second line, symbol and assignment lines, *fill*,
# "(size before relaxing)", archive members, linker stubs, an empty output section, a .bss
# that ld prints with a (meaningless) flash load address, the reserved stack, and debug sections.
LIBC = "/usr/lib/gcc/arm-none-eabi/12.2.1/../../../arm-none-eabi/lib/thumb/v6-m/nofp/libc_nano.a"
SYNTHETIC_MAP = f"""\
Archive member included to satisfy reference by file (symbol)

{LIBC}(libc_a-memcpy.o)
                              CMakeFiles/swarmfw.elf.dir/main.c.obj (memcpy)

Discarded input sections

 .text          0x00000000        0x0 CMakeFiles/swarmfw.elf.dir/main.c.obj
 .text.unused   0x00000000       0x40 CMakeFiles/swarmfw.elf.dir/main.c.obj

Memory Configuration

Name             Origin             Length             Attributes
FLASH            0x00002000         0x0003dc00         xr
RAM              0x20000000         0x00008000         xrw
*default*        0x00000000         0xffffffff

Linker script and memory map

LOAD CMakeFiles/swarmfw.elf.dir/startup_samd21.c.obj
LOAD CMakeFiles/swarmfw.elf.dir/main.c.obj
START GROUP
LOAD {LIBC}
END GROUP
                0x00000400                __stack_min_bytes__ = 0x400

.vectors        0x00002000       0xb4
                0x00002000                __vectors_start__ = .
 *(.vectors)
 .vectors       0x00002000       0xb4 CMakeFiles/swarmfw.elf.dir/startup_samd21.c.obj
                0x00002000                samd21_vectors

.text           0x000020b4      0x130
 *(.text .text.*)
 .text.samd21_reset_handler
                0x000020b4       0x40 CMakeFiles/swarmfw.elf.dir/startup_samd21.c.obj
                0x000020b4                samd21_reset_handler
 .text.main     0x000020f4       0x3e CMakeFiles/swarmfw.elf.dir/main.c.obj
                0x000020f4                main
 *fill*         0x00002132        0x2 
 .text.fw_step  0x00002134       0x60 CMakeFiles/swarmfw.elf.dir/__/__/src/core/fw.c.obj
 .text          0x00002194       0x50 {LIBC}(libc_a-memcpy.o)
                0x00002194                memcpy
 *(.glue_7)
 .glue_7        0x000021e4        0x0 linker stubs

.rodata         0x000021e4       0x24
 *(.rodata .rodata.*)
 .rodata.board_outputs
                0x000021e4       0x14 CMakeFiles/swarmfw.elf.dir/board.c.obj
                0x000021e4                board_outputs
 .rodata.str1.1
                0x000021f8        0xd CMakeFiles/swarmfw.elf.dir/__/__/src/core/fw.c.obj
                                 0x10 (size before relaxing)

.ARM.extab
 *(.ARM.extab* .gnu.linkonce.armextab.*)

.data           0x20000000       0x10 load address 0x00002208
                0x20000000                __data_start__ = .
 *(.data .data.*)
 .data.robot_id
                0x20000000        0x4 CMakeFiles/swarmfw.elf.dir/main.c.obj
 .data          0x20000004        0xc {LIBC}(libc_a-impure.o)
                0x20000010                __data_end__ = .
                0x00002208                __data_load__ = LOADADDR (.data)

.bss            0x20000010      0x120 load address 0x00002218
 *(.bss .bss.*)
 .bss.robot     0x20000010       0x80 CMakeFiles/swarmfw.elf.dir/main.c.obj
 .bss.board_hal
                0x20000090       0x98 CMakeFiles/swarmfw.elf.dir/main.c.obj
 *fill*         0x20000128        0x4 
 *(COMMON)
 COMMON         0x2000012c        0x4 CMakeFiles/swarmfw.elf.dir/__/__/src/core/fw.c.obj
                0x2000012c                fw_common_thing

.stack          0x20000130      0x400
                0x20000130                __stack_limit__ = .
                0x20000530                . = (. + 0x400)
 *fill*         0x20000130      0x400 
                0x20008000                __StackTop = (ORIGIN (RAM) + LENGTH (RAM))
                [!provide]                        PROVIDE (end = __bss_end__)

.ARM.attributes
                0x00000000       0x2c
 *(.ARM.attributes)
 .ARM.attributes
                0x00000000       0x2c CMakeFiles/swarmfw.elf.dir/main.c.obj

.comment        0x00000000       0x26
 .comment       0x00000000       0x26 CMakeFiles/swarmfw.elf.dir/main.c.obj

.debug_info     0x00000000     0x820d
 .debug_info    0x00000000     0x820d CMakeFiles/swarmfw.elf.dir/main.c.obj
OUTPUT(swarmfw.elf elf32-littlearm)
LOAD linker stubs
"""

# Hand-computed from the map above.
EXPECTED_FLASH = 0xB4 + 0x130 + 0x24 + 0x10   # vectors + text + rodata + .data image = 536
EXPECTED_RAM = 0x10 + 0x120                    # .data + .bss = 304 (the stack is not counted)
EXPECTED_MODULES = {                           # name: (flash bytes, RAM bytes)
    "startup_samd21": (0xB4 + 0x40, 0),
    "main": (0x3E + 0x4, 0x4 + 0x80 + 0x98),
    "fw": (0x60 + 0xD, 0x4),
    "libc_nano.a(libc_a-memcpy)": (0x50, 0),
    "libc_nano.a(libc_a-impure)": (0xC, 0xC),
    "board": (0x14, 0),
    "(fill)": (0x2, 0x4),
    "(alignment)": (0x24 - 0x14 - 0xD, 0),    # . = ALIGN(4) at the end of .rodata
}

SYNTHETIC_CONFIG = """\
/* budgets */
#define FW_CHIP_FLASH_BYTES 262144u
#define FW_CHIP_BOOTLOADER_BYTES (8u * 1024u)
#define FW_CHIP_RAM_BYTES 32768 // 32 KB
#define FW_BUDGET_FLASH_BYTES (FW_CHIP_FLASH_BYTES - FW_CHIP_BOOTLOADER_BYTES)
#define FW_BUDGET_RAM_BYTES 28672
#define FW_STACK_MIN_BYTES 1024
#define FW_NOT_A_NUMBER "text"
"""


# ---------------------------------------------------------------------------------------------
# parse_map / analyse on the synthetic map
# ---------------------------------------------------------------------------------------------

def test_parse_map_reads_regions_and_sections():
    link_map = budget.parse_map(SYNTHETIC_MAP)

    assert [(r.name, r.origin, r.length, r.is_ram) for r in link_map.regions] == [
        ("FLASH", 0x2000, 0x3DC00, False), ("RAM", 0x20000000, 0x8000, True)]
    by_name = {s.name: s for s in link_map.sections}
    assert by_name[".text"].size == 0x130
    assert by_name[".ARM.extab"].size == 0
    assert by_name[".data"].load_address == 0x2208
    # Discarded input sections are not part of the image.
    assert all(i.name != ".text.unused" for s in link_map.sections for i in s.inputs)
    text_inputs = [(i.name, i.size) for i in by_name[".text"].inputs]
    assert text_inputs == [(".text.samd21_reset_handler", 0x40), (".text.main", 0x3E),
                           ("*fill*", 0x2), (".text.fw_step", 0x60), (".text", 0x50),
                           (".glue_7", 0)]
    assert sum(size for _, size in text_inputs) == by_name[".text"].size
    assert by_name[".text"].inputs[4].path.endswith("libc_nano.a(libc_a-memcpy.o)")


def test_analyse_sums_match_hand_computed_values():
    report = budget.analyse(budget.parse_map(SYNTHETIC_MAP),
                            budget.Budgets(flash_bytes=253952, ram_bytes=28672, stack_min_bytes=1024))

    assert report.flash_used_bytes == EXPECTED_FLASH == 536
    assert report.ram_used_bytes == EXPECTED_RAM == 304
    assert report.stack_reserved_bytes == 0x400
    assert report.stack_available_bytes == 0x8000 - EXPECTED_RAM
    assert report.ok
    kinds = {s.name: s.kind for s in report.sections}
    assert kinds == {".vectors": "flash", ".text": "flash", ".rodata": "flash",
                     ".data": "ram+flash", ".bss": "ram", ".stack": "stack"}
    modules = {m.name: (m.flash_bytes, m.ram_bytes) for m in report.modules}
    assert modules == EXPECTED_MODULES
    assert sum(f for f, _ in modules.values()) == EXPECTED_FLASH
    assert sum(r for _, r in modules.values()) == EXPECTED_RAM
    main = next(m for m in report.modules if m.name == "main")
    assert main.flash_percent == pytest.approx(100.0 * 0x42 / 253952)
    assert main.ram_percent == pytest.approx(100.0 * 0x11C / 28672)


def test_analyse_flags_each_exceeded_budget():
    link_map = budget.parse_map(SYNTHETIC_MAP)

    over_ram = budget.analyse(link_map, budget.Budgets(flash_bytes=536, ram_bytes=303))
    assert over_ram.flash_ok and not over_ram.ram_ok and not over_ram.ok
    over_flash = budget.analyse(link_map, budget.Budgets(flash_bytes=535, ram_bytes=304))
    assert not over_flash.flash_ok and over_flash.ram_ok and not over_flash.ok
    no_stack = budget.analyse(link_map, budget.Budgets(flash_bytes=536, ram_bytes=304,
                                                       stack_min_bytes=0x8000 - 303))
    assert not no_stack.stack_ok


def test_module_names_disambiguate_equal_stems():
    text = SYNTHETIC_MAP.replace(
        " .text.fw_step  0x00002134       0x60 CMakeFiles/swarmfw.elf.dir/__/__/src/core/fw.c.obj",
        " .text.fw_step  0x00002134       0x30 CMakeFiles/swarmfw.elf.dir/__/__/src/core/fw.c.obj\n"
        " .text.fw_abi   0x00002164       0x30 CMakeFiles/swarmfw.elf.dir/__/host/fw.c.obj")
    report = budget.analyse(budget.parse_map(text), budget.Budgets(flash_bytes=1 << 20, ram_bytes=1 << 20))
    names = {m.name for m in report.modules}
    assert {"core/fw", "host/fw"} <= names and "fw" not in names


def test_parse_map_rejects_other_text():
    with pytest.raises(ValueError, match="not a GNU ld map"):
        budget.parse_map("hello\n")


# ---------------------------------------------------------------------------------------------
# read_budgets
# ---------------------------------------------------------------------------------------------

def test_read_budgets_of_the_real_config_h():
    b = budget.read_budgets(CONFIG_H.read_text())
    # The SAMD21G18A's datasheet sizes, and the budgets: at least 4 KB of stack.
    assert (b.chip_flash_bytes, b.chip_ram_bytes, b.chip_bootloader_bytes) == (256 * 1024, 32 * 1024, 8 * 1024)
    assert b.ram_bytes == 28 * 1024
    assert b.chip_ram_bytes - b.ram_bytes >= 4096 and b.stack_min_bytes <= 4096
    # The flash budget is the application area: behind the bootloader, before the storage rows
    # (4 KB: the inspect mission's calibration table, swarmfw/prior_table.h).
    assert b.flash_bytes == b.chip_flash_bytes - b.chip_bootloader_bytes - 4 * 1024
    assert b.flash_bytes <= 248 * 1024


def test_read_budgets_evaluates_suffixes_macros_and_arithmetic():
    b = budget.read_budgets(SYNTHETIC_CONFIG)
    assert b.flash_bytes == 262144 - 8192
    assert b.ram_bytes == 28672 and b.chip_ram_bytes == 32768


def test_read_budgets_requires_both_budgets():
    with pytest.raises(ValueError, match="FW_BUDGET_RAM_BYTES"):
        budget.read_budgets("#define FW_BUDGET_FLASH_BYTES 100\n")


# ---------------------------------------------------------------------------------------------
# main()
# ---------------------------------------------------------------------------------------------

def test_main_prints_table_writes_json_and_gates(tmp_path, capsys):
    map_file = tmp_path / "swarmfw.map"
    map_file.write_text(SYNTHETIC_MAP)
    config = tmp_path / "config.h"
    config.write_text(SYNTHETIC_CONFIG)
    json_out = tmp_path / "out" / "budget.json"

    assert budget.main(["--map", str(map_file), "--config", str(config), "--json-out", str(json_out)]) == 0
    printed = capsys.readouterr().out
    assert "libc_nano.a(libc_a-memcpy)" in printed and "flash B" in printed and "RAM %" in printed
    report = json.loads(json_out.read_text())
    assert report["ok"] is True
    assert report["used"] == {"flash_bytes": 536, "ram_bytes": 304, "stack_reserved_bytes": 1024,
                              "stack_available_bytes": 0x8000 - 304}
    assert {m["name"] for m in report["modules"]} == set(EXPECTED_MODULES)

    config.write_text(SYNTHETIC_CONFIG.replace("FW_BUDGET_RAM_BYTES 28672", "FW_BUDGET_RAM_BYTES 300"))
    assert budget.main(["--map", str(map_file), "--config", str(config)]) == budget.EXIT_OVER_BUDGET
    assert "OVER BUDGET" in capsys.readouterr().out

    assert budget.main(["--map", str(tmp_path / "missing.map"), "--config", str(config)]) == budget.EXIT_ERROR


# ---------------------------------------------------------------------------------------------
# The SAMD21 target: build, vector table, budget gate (needs arm-none-eabi-gcc)
# ---------------------------------------------------------------------------------------------

def _tool_env() -> dict[str, str]:
    """The environment without the sanitizer runtime the test suite may run under."""
    env = dict(os.environ)
    for key in ("LD_PRELOAD", "ASAN_OPTIONS", "UBSAN_OPTIONS"):
        env.pop(key, None)
    return env


def _run(cmd: list[str], check: bool = True) -> subprocess.CompletedProcess:
    done = subprocess.run(cmd, env=_tool_env(), capture_output=True, text=True)
    if check and done.returncode != 0:
        pytest.fail(f"{' '.join(cmd)} failed ({done.returncode}):\n{done.stdout[-4000:]}\n{done.stderr[-4000:]}")
    return done


def _build_target(build_dir: Path, *defines: str) -> Path:
    _run(["cmake", "-S", str(REPO), "-B", str(build_dir),
          f"-DCMAKE_TOOLCHAIN_FILE={REPO / 'cmake' / 'arm-none-eabi.cmake'}", *defines])
    _run(["cmake", "--build", str(build_dir), "-j2", "--target", "swarmfw.elf"])
    return build_dir


@pytest.fixture(scope="module")
def target_build(tmp_path_factory) -> Path:
    if shutil.which("arm-none-eabi-gcc") is None:
        pytest.skip(TOOLCHAIN_HINT)
    if shutil.which("cmake") is None:
        pytest.skip("cmake is not on PATH")
    return _build_target(tmp_path_factory.mktemp("target"))


def _symbol_address(elf: Path, name: str) -> int:
    out = _run(["arm-none-eabi-nm", str(elf)]).stdout
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[2] == name:
            return int(parts[0], 16)
    raise AssertionError(f"{name} not in {elf}")


def test_target_image_files_exist(target_build):
    for name in ("swarmfw.elf", "swarmfw.bin", "swarmfw.hex", "swarmfw.map"):
        assert (target_build / name).is_file(), name
    assert (target_build / "swarmfw.bin").stat().st_size > 0


def test_target_vector_table_holds_stack_top_and_thumb_reset_handler(target_build):
    b = budget.read_budgets(CONFIG_H.read_text())
    elf = target_build / "swarmfw.elf"
    # The .bin starts at the image's lowest address: the vector table, behind the bootloader.
    assert _symbol_address(elf, "samd21_vectors") == b.chip_bootloader_bytes
    initial_sp, reset = struct.unpack("<II", (target_build / "swarmfw.bin").read_bytes()[:8])
    assert initial_sp == _symbol_address(elf, "__StackTop") == 0x20000000 + b.chip_ram_bytes
    assert reset & 1 == 1, "Cortex-M runs Thumb only: bit 0 of every vector must be set"
    assert reset == _symbol_address(elf, "samd21_reset_handler") | 1


def test_target_budget_passes_and_writes_json(target_build):
    done = _run(["cmake", "--build", str(target_build), "--target", "budget"], check=False)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "static RAM" in done.stdout and "hal_samd21" in done.stdout
    report = json.loads((target_build / "budget.json").read_text())
    assert report["ok"] is True
    assert 0 < report["used"]["flash_bytes"] <= report["budget"]["flash_bytes"]
    assert 0 < report["used"]["ram_bytes"] <= report["budget"]["ram_bytes"]


def test_target_budget_fails_when_static_ram_exceeds_the_budget(target_build, tmp_path_factory):
    _run(["cmake", "--build", str(target_build), "--target", "budget"])
    report = json.loads((target_build / "budget.json").read_text())
    b = budget.read_budgets(CONFIG_H.read_text())
    extra = b.ram_bytes - report["used"]["ram_bytes"] + 512
    # Over the budget by 512 bytes, yet under the chip minus the stack floor, so it still links
    # and it is the budget gate (not the linker) that refuses it.
    assert report["used"]["ram_bytes"] + extra + b.stack_min_bytes < b.chip_ram_bytes

    over = _build_target(tmp_path_factory.mktemp("target_over"), f"-DSWARMFW_TEST_EXTRA_BSS_BYTES={extra}")
    assert (over / "swarmfw.elf").is_file()
    done = _run(["cmake", "--build", str(over), "--target", "budget"], check=False)
    assert done.returncode != 0
    assert "OVER BUDGET" in done.stdout
    over_report = json.loads((over / "budget.json").read_text())
    assert over_report["ok"] is False and over_report["checks"]["ram"] is False
    # Exactly 512 over, give or take the alignment padding the probe may add.
    assert b.ram_bytes + 512 <= over_report["used"]["ram_bytes"] < b.ram_bytes + 512 + 16
    assert any(m["name"] == "budget_probe" and m["ram_bytes"] == extra for m in over_report["modules"])


# ---------------------------------------------------------------------------------------------
# host/budget.py: what `swarm-emu budget` prints (stdout: the report; stderr: the build log)
# ---------------------------------------------------------------------------------------------

import io  # noqa: E402

from host import budget as host_budget  # noqa: E402

FAKE_ROWS = [{"name": "window", "case": "5000 samples, nfft 8192", "cycles": 275934,
              "longest_step_cycles": 81560, "model_cycles": 272973, "steps": 4},
             {"name": "gp select", "case": "64 training points, 100 candidates", "cycles": 12634645,
              "longest_step_cycles": 86280, "model_cycles": 12508973, "steps": 160}]


@pytest.fixture
def fake_build(tmp_path, monkeypatch):
    """A build directory holding the synthetic map; the target build and the unicorn run are
    replaced, the real tools/budget.py and config.h are used."""
    build = tmp_path / "build"
    build.mkdir()
    (build / "swarmfw.map").write_text(SYNTHETIC_MAP)
    monkeypatch.setattr(host_budget, "build_target", lambda build_dir=None, jobs=2, log=None: build)
    calls = []
    monkeypatch.setattr(host_budget, "kernel_rows", lambda b, log: calls.append(b) or FAKE_ROWS)
    return build, calls


def test_budget_json_is_the_documented_object_of_integers(fake_build):
    out, log = io.StringIO(), io.StringIO()
    assert host_budget.run_budget(as_json=True, out=out, log=log) == 0
    report = json.loads(out.getvalue())  # stdout is nothing but the JSON
    b = budget.read_budgets(CONFIG_H.read_text())
    assert report["flash"] == {"used": EXPECTED_FLASH, "budget": b.flash_bytes}
    assert report["ram"] == {"used": EXPECTED_RAM, "budget": b.ram_bytes}
    assert [set(k) for k in report["kernels"]] == [{"name", "case", "cycles", "longest_step_cycles",
                                                    "model_cycles"}] * 2
    for k, want in zip(report["kernels"], FAKE_ROWS):
        assert all(type(k[f]) is int and k[f] == want[f] for f in ("cycles", "longest_step_cycles",
                                                                    "model_cycles"))
        assert (k["name"], k["case"]) == (want["name"], want["case"])
    assert "static RAM" in log.getvalue()  # the flash/RAM tables went to the log


def test_budget_text_prints_the_tables_and_the_kernels(fake_build):
    out, log = io.StringIO(), io.StringIO()
    assert host_budget.run_budget(out=out, log=log) == 0
    text = out.getvalue()
    assert "static RAM" in text and "libc_nano.a(libc_a-memcpy)" in text
    assert "longest step" in text and "model" in text and "86,280" in text and "12,508,973" in text
    assert log.getvalue() == ""
    out = io.StringIO()
    assert host_budget.run_budget(costs=False, as_json=True, out=out, log=io.StringIO()) == 0
    assert json.loads(out.getvalue())["kernels"] == []


def test_budget_over_budget_exits_one_and_skips_the_kernels(fake_build):
    build, calls = fake_build
    over = SYNTHETIC_MAP.replace(".bss            0x20000010      0x120",
                                 ".bss            0x20000010     0x8000")
    (build / "swarmfw.map").write_text(over)
    out = io.StringIO()
    assert host_budget.run_budget(as_json=True, out=out, log=io.StringIO()) == budget.EXIT_OVER_BUDGET
    report = json.loads(out.getvalue())
    assert report["kernels"] == [] and report["ram"]["used"] > report["ram"]["budget"]
    assert calls == []


def test_budget_build_log_goes_to_the_log_stream(tmp_path, monkeypatch):
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    cmake = bin_dir / "cmake"
    cmake.write_text("#!/bin/sh\necho \"cmake says $*\"\necho 'and warns' >&2\n")
    cmake.chmod(0o755)
    monkeypatch.setenv("PATH", f"{bin_dir}{os.pathsep}{os.environ['PATH']}")
    monkeypatch.setattr(host_budget.shutil, "which", lambda name: "/usr/bin/" + name)
    log_file = tmp_path / "log.txt"
    with open(log_file, "w") as log:  # a real file: streamed
        host_budget.build_target(tmp_path / "b", log=log)
    text = log_file.read_text()
    assert text.count("cmake says") == 2 and "--build" in text and "and warns" in text
    log = io.StringIO()  # no file descriptor: collected
    host_budget.build_target(tmp_path / "b", log=log)
    assert log.getvalue().count("cmake says") == 2
    cmake.write_text("#!/bin/sh\nexit 3\n")
    with pytest.raises(host_budget.BudgetError, match="exit 3"):
        host_budget.build_target(tmp_path / "b", log=io.StringIO())


def test_budget_command_json_on_the_real_target(target_build):
    from host.mission.inspect import per_sample_figures

    # The command loads the firmware library (its per-sample figures): a sanitized build
    # needs its runtime preloaded in the child as in this process, so the environment stays.
    done = subprocess.run([sys.executable, "-m", "host.budget", "--json", "--no-cycles",
                           "--build-dir", str(target_build)],
                          cwd=REPO, env=dict(os.environ), capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-3000:]
    report = json.loads(done.stdout)
    on_disk = json.loads((target_build / "budget.json").read_text())
    assert report == {"flash": {"used": on_disk["used"]["flash_bytes"], "budget": on_disk["budget"]["flash_bytes"]},
                      "ram": {"used": on_disk["used"]["ram_bytes"], "budget": on_disk["budget"]["ram_bytes"]},
                      "kernels": [], "per_sample": per_sample_figures()}
    assert "static RAM" in done.stderr  # tables and build log on stderr


def test_swarm_emu_budget_json_reaches_the_report(monkeypatch):
    from host import cli

    calls = []
    monkeypatch.setattr(host_budget, "run_budget", lambda **kw: calls.append(kw) or 0)
    assert cli.main(["budget", "--json", "--no-cycles"]) == 0
    assert calls == [{"build_dir": None, "jobs": 2, "costs": False, "as_json": True}]
    assert cli.main(["budget"]) == 0
    assert calls[-1]["as_json"] is False and calls[-1]["costs"] is True
