"""On-target cost of the pipeline kernels: run kernels.elf in the unicorn CPU emulator.

kernels.elf (firmware/port/samd21/kernel_bench/) holds the portable kernels built for the
SAMD21 (Cortex-M0+, -Os, the flags of swarmfw.elf) and thin entry points that take one argument
block in SRAM. This module loads the ELF into a unicorn ARM engine in plain Thumb mode with the
CPU model set to Cortex-M0 (DESIGN.md "On-target cost"), writes the arguments and data into
SRAM, calls an entry with r0 = the block and lr = a dummy return address, and counts what runs.

Cycle model (Cortex-M0+ Technical Reference Manual, "Instruction timings", with the SAMD21's
single-cycle multiplier), applied per executed basic block (UC_HOOK_BLOCK) from a decode of
its Thumb-1 instructions (thumb_cycles; no capstone needed, which also keeps the harness
usable under AddressSanitizer):

- data processing, MULS, ADR, extend, reverse: 1 cycle
- LDR*/STR* (any addressing): 2; LDM/STM/PUSH/POP: 1 + N registers
- B: 2; B<cond>: 2 taken, 1 not taken; BL: 3; BX/BLX: 2 (the branch refills the 2-stage
  pipeline); POP {.., pc}: 3 + the other registers; a data-processing instruction that writes pc
  (MOV/ADD pc): 2
- flash wait states (NVMCTRL RWS = 1 at 48 MHz): +1 cycle per 32-bit word of code fetched from
  flash (each executed block fetches the words it spans) and per data load from flash (literal
  pools, the twiddle table, the exp tables). This ignores the NVM cache and the overlap of
  fetches with execution, so it is an upper estimate; `cycles_no_wait` is the zero-wait figure,
  a lower one. The real chip lies between the two.

Resumable kernels (swarmfw/work.h) run as jobs (``run_job`` and the ``run_*_job`` runners): the
harness keeps the job's struct in SRAM and calls its begin entry, its step entry with a fresh
budget until the job is done, and its finish entry, so that every step's cycles are measured
on their own, beside the cycles the step charged from its cost model (swarmfw/cost_model.h).
With ``trace=True`` a code hook on ``cost_charge`` also records every slice (its kind, units,
inner work and measured cycles): tools/fit_cost_model.py fits the models from those.

Use ``measure_costs(elf_path)`` for the table that ``swarm-emu budget`` prints (every kernel as
a job, steps of WORK_STEP_KERNEL_CYCLES, over the sizes the robot uses), and ``Target`` to call
entries directly (the tests compare its outputs with the host library's).
"""

from __future__ import annotations

import os
import shutil
import struct
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

FLASH_BASE = 0x00000000
FLASH_BYTES = 256 * 1024
SRAM_BASE = 0x20000000
SRAM_BYTES = 32 * 1024
RETURN_ADDRESS = 0x00000100  # inside the bootloader region: never code of kernels.elf
CPU_HZ = 48_000_000
STACK_TOP = SRAM_BASE + SRAM_BYTES

ROOT = Path(__file__).resolve().parents[1]

# Constants of swarmfw/config.h the argument blocks need (checked against the header
# by the tests).
BANDS_MAX = 4
BANDS_MAX_TOTAL_BINS = 512


class TargetCostError(RuntimeError):
    """kernels.elf cannot be built or run (no toolchain, no unicorn, a fault in the emulator)."""


def toolchain_available() -> bool:
    return shutil.which("arm-none-eabi-gcc") is not None


def build_kernels_elf(out_dir: Path) -> Path:
    """Build kernels.elf with the target's CMake build into out_dir (its build directory).

    The same build, flags and linker script as ``swarm-emu budget``: there is one definition
    of how the kernels are compiled for the chip (firmware/port/samd21/kernel_bench/).
    """
    if not toolchain_available():
        raise TargetCostError("arm-none-eabi-gcc is not installed")
    out_dir = Path(out_dir)
    # Under `make test` the interpreter runs with libasan preloaded; the toolchain must not.
    env = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "ASAN_OPTIONS", "UBSAN_OPTIONS")}
    steps = [
        ["cmake", "-S", str(ROOT), "-B", str(out_dir),
         f"-DCMAKE_TOOLCHAIN_FILE={ROOT / 'cmake' / 'arm-none-eabi.cmake'}", "-DCMAKE_BUILD_TYPE=MinSizeRel"],
        ["cmake", "--build", str(out_dir), "--target", "kernels.elf", "-j", "2"],
    ]
    for cmd in steps:
        done = subprocess.run(cmd, capture_output=True, text=True, env=env)
        if done.returncode != 0:
            raise TargetCostError(f"building kernels.elf failed ({' '.join(cmd)}):\n"
                                  f"{done.stdout[-2000:]}{done.stderr[-2000:]}")
    return out_dir / "kernels.elf"


# ---- ELF loading --------------------------------------------------------------------------

@dataclass
class ElfImage:
    segments: list[tuple[int, bytes]]   # (address, bytes) of every PT_LOAD segment
    symbols: dict[str, int]             # function and object addresses (Thumb bit cleared)
    sizes: dict[str, int]
    text_bytes: int                     # flash taken by code and constants


def load_elf(path: Path) -> ElfImage:
    try:
        from elftools.elf.elffile import ELFFile
    except ImportError:  # pragma: no cover - pyelftools is a test dependency
        return _load_elf_binutils(Path(path))
    segments: list[tuple[int, bytes]] = []
    symbols: dict[str, int] = {}
    sizes: dict[str, int] = {}
    with open(path, "rb") as fh:
        elf = ELFFile(fh)
        for seg in elf.iter_segments():
            if seg["p_type"] == "PT_LOAD" and seg["p_filesz"] > 0:
                segments.append((seg["p_paddr"], seg.data()))
        symtab = elf.get_section_by_name(".symtab")
        for sym in symtab.iter_symbols():
            if sym["st_info"]["type"] in ("STT_FUNC", "STT_OBJECT") and sym.name:
                symbols[sym.name] = sym["st_value"] & ~1
                sizes[sym.name] = sym["st_size"]
    text = sum(len(data) for addr, data in segments if addr < SRAM_BASE)
    return ElfImage(segments, symbols, sizes, text)


def _load_elf_binutils(path: Path) -> ElfImage:  # pragma: no cover - fallback
    binary = subprocess.run(["arm-none-eabi-objcopy", "-O", "binary", str(path), "/dev/stdout"],
                            capture_output=True, check=True).stdout
    nm = subprocess.run(["arm-none-eabi-nm", "-S", "--defined-only", str(path)],
                        capture_output=True, text=True, check=True).stdout
    symbols, sizes = {}, {}
    for line in nm.splitlines():
        parts = line.split()
        if len(parts) == 4:
            symbols[parts[3]] = int(parts[0], 16) & ~1
            sizes[parts[3]] = int(parts[1], 16)
    return ElfImage([(0x2000, binary)], symbols, sizes, len(binary))


# ---- cycle model --------------------------------------------------------------------------

@dataclass
class _Block:
    instructions: int
    cycles: int          # with the last instruction's branch not taken (if conditional)
    fetch_words: int
    conditional: bool    # ends with B<cond>
    fallthrough: int     # address after the block


def thumb_cycles(h1: int, h2: int | None = None) -> tuple[int, int, bool]:
    """(size in bytes, cycles, is_conditional_branch) of one ARMv6-M instruction whose first
    halfword is h1 (h2: the next halfword, for the 32-bit BL). Cycles are the Cortex-M0+ TRM
    timings with a conditional branch counted as not taken (+1 when taken)."""
    top5 = h1 >> 11
    if top5 in (0b11101, 0b11110, 0b11111):                 # 32-bit: BL (or MSR/MRS/barriers)
        if top5 == 0b11110 and h2 is not None and (h2 >> 14) == 0b11 and (h2 >> 12) & 1:
            return 4, 3, False                              # BL
        return 4, 3, False                                  # MRS/MSR/DMB/DSB/ISB: 3 or 4
    if (h1 >> 10) == 0b010001:                              # hi-register ops and BX/BLX
        op = (h1 >> 8) & 3
        rd = ((h1 >> 4) & 8) | (h1 & 7)
        if op == 3:
            return 2, 2, False                              # BX / BLX Rm
        if op in (0, 2) and rd == 15:
            return 2, 2, False                              # ADD/MOV pc, Rm: a branch
        return 2, 1, False
    if (h1 >> 11) == 0b01001 or (h1 >> 12) == 0b0101 or (h1 >> 13) == 0b011 \
            or (h1 >> 12) in (0b1000, 0b1001):
        return 2, 2, False                                  # every load and store
    if (h1 >> 12) == 0b1100:                                # STM / LDM
        return 2, 1 + bin(h1 & 0xFF).count("1"), False
    if (h1 >> 9) == 0b1011010:                              # PUSH {list(, lr)}
        return 2, 1 + bin(h1 & 0x1FF).count("1"), False
    if (h1 >> 9) == 0b1011110:                              # POP {list(, pc)}
        n = bin(h1 & 0xFF).count("1")
        return (2, 3 + n, False) if h1 & 0x100 else (2, 1 + n, False)
    if (h1 >> 12) == 0b1101:                                # B<cond>, UDF, SVC
        cond = (h1 >> 8) & 0xF
        if cond < 0xE:
            return 2, 1, True
        return 2, 3, False
    if (h1 >> 11) == 0b11100:                               # B
        return 2, 2, False
    return 2, 1, False                                      # data processing, MULS, extend, ...


class _CycleCounter:
    """Per-block costs (cached), accumulated by a UC_HOOK_BLOCK callback."""

    def __init__(self, uc, flash_end: int):
        self._uc = uc
        self._cache: dict[tuple[int, int], _Block] = {}
        self._flash_end = flash_end
        self.reset()

    def reset(self) -> None:
        self.instructions = 0
        self.cycles = 0
        self.fetch_waits = 0
        self.data_waits = 0
        self._pending: _Block | None = None

    def _decode(self, address: int, size: int) -> _Block:
        code = bytes(self._uc.mem_read(address, size + 2))
        n = cycles = 0
        conditional = False
        off = 0
        while off < size:
            h1 = code[off] | (code[off + 1] << 8)
            h2 = code[off + 2] | (code[off + 3] << 8) if off + 3 < len(code) else None
            length, c, conditional = thumb_cycles(h1, h2)
            cycles += c
            n += 1
            off += length
        words = ((address + size + 3) // 4) - (address // 4)
        return _Block(n, cycles, words, conditional, address + size)

    def on_block(self, uc, address, size, _user) -> None:
        key = (address, size)
        block = self._cache.get(key)
        if block is None:
            block = self._decode(address, size)
            self._cache[key] = block
        prev = self._pending
        if prev is not None and prev.conditional and address != prev.fallthrough:
            self.cycles += 1  # the previous block's conditional branch was taken
        self.instructions += block.instructions
        self.cycles += block.cycles
        if address < self._flash_end:
            self.fetch_waits += block.fetch_words
        self._pending = block

    def on_flash_read(self, uc, access, address, size, value, _user) -> None:
        self.data_waits += 1

    def finish(self) -> None:
        prev = self._pending
        if prev is not None and prev.conditional:
            self.cycles += 1
        self._pending = None


@dataclass
class Cost:
    instructions: int
    cycles_no_wait: int
    cycles: int  # with flash wait states

    @property
    def ms_at_48mhz(self) -> float:
        return self.cycles / CPU_HZ * 1e3


class Target:
    """kernels.elf loaded in a unicorn Cortex-M0 engine; call entries, read SRAM back."""

    def __init__(self, elf_path: Path):
        try:
            import unicorn
            from unicorn import arm_const
        except ImportError as exc:  # pragma: no cover
            raise TargetCostError("the unicorn package is not installed") from exc
        self._u = unicorn
        self._arm = arm_const
        self.image = load_elf(Path(elf_path))
        uc = unicorn.Uc(unicorn.UC_ARCH_ARM, unicorn.UC_MODE_THUMB)
        uc.ctl_set_cpu_model(arm_const.UC_CPU_ARM_CORTEX_M0)
        uc.mem_map(FLASH_BASE, FLASH_BYTES, unicorn.UC_PROT_READ | unicorn.UC_PROT_EXEC)
        uc.mem_map(SRAM_BASE, SRAM_BYTES, unicorn.UC_PROT_ALL)
        flash_end = FLASH_BASE
        for addr, data in self.image.segments:
            if addr >= SRAM_BASE:
                raise TargetCostError("kernels.elf has an SRAM image (writable data)")
            uc.mem_write(addr, data)
            flash_end = max(flash_end, addr + len(data))
        self._uc_engine = uc
        self._counter = _CycleCounter(uc, FLASH_BASE + FLASH_BYTES)
        uc.hook_add(unicorn.UC_HOOK_BLOCK, self._counter.on_block)
        uc.hook_add(unicorn.UC_HOOK_MEM_READ, self._counter.on_flash_read,
                    begin=FLASH_BASE, end=flash_end)
        self._alloc_next = SRAM_BASE
        # Slice tracing: every call of cost_charge(w, kind, units, inner) is one slice done.
        self._trace: list[tuple[int, int, int, int]] | None = None
        charge = self.image.symbols.get("cost_charge")
        if charge is not None:
            uc.hook_add(unicorn.UC_HOOK_CODE, self._on_charge, begin=charge, end=charge)
        self._job_sizes: dict[str, int] | None = None

    def _on_charge(self, uc, address, size, _user) -> None:
        if self._trace is not None:
            arm, c = self._arm, self._counter
            self._trace.append((uc.reg_read(arm.UC_ARM_REG_R1), uc.reg_read(arm.UC_ARM_REG_R2),
                                uc.reg_read(arm.UC_ARM_REG_R3),
                                c.cycles + c.fetch_waits + c.data_waits))

    # SRAM management: a bump allocator over the harness's part of SRAM (the stack keeps the
    # top STACK_RESERVE bytes).
    STACK_RESERVE = 2048

    def reset_sram(self) -> None:
        self._uc_engine.mem_write(SRAM_BASE, bytes(SRAM_BYTES))
        self._alloc_next = SRAM_BASE

    def alloc(self, size: int, align: int = 8) -> int:
        addr = (self._alloc_next + align - 1) & ~(align - 1)
        if addr + size > STACK_TOP - self.STACK_RESERVE:
            raise TargetCostError(f"SRAM exhausted: {size} bytes at 0x{addr:08x}")
        self._alloc_next = addr + size
        return addr

    def put(self, data: bytes, align: int = 8) -> int:
        addr = self.alloc(max(len(data), 1), align)
        self._uc_engine.mem_write(addr, bytes(data))
        return addr

    def write(self, addr: int, data: bytes) -> None:
        self._uc_engine.mem_write(addr, bytes(data))

    def read(self, addr: int, size: int) -> bytes:
        return bytes(self._uc_engine.mem_read(addr, size))

    def register(self, name: str) -> int:
        """A core register by its unicorn name without the prefix ("R0", "PRIMASK", ...)."""
        return int(self._uc_engine.reg_read(getattr(self._arm, f"UC_ARM_REG_{name}")))

    def set_register(self, name: str, value: int) -> None:
        self._uc_engine.reg_write(getattr(self._arm, f"UC_ARM_REG_{name}"), value)

    def watch(self, addr: int, size: int, on_access) -> int:
        """Calls ``on_access(is_write, address, size, value)`` at every load from or store to
        [addr, addr + size) while entries run (value: what a store writes, 0 for a load).
        Returns a handle for :meth:`unwatch`."""
        u = self._u

        def hook(uc, access, address, n, value, _user):
            on_access(access == u.UC_MEM_WRITE, address, n, value if access == u.UC_MEM_WRITE else 0)

        return self._uc_engine.hook_add(u.UC_HOOK_MEM_READ | u.UC_HOOK_MEM_WRITE, hook,
                                        begin=addr, end=addr + size - 1)

    def unwatch(self, handle: int) -> None:
        self._uc_engine.hook_del(handle)

    def call(self, name: str, arg_block: int, max_instructions: int = 200_000_000,
             trace: list | None = None) -> Cost:
        """Runs entry `name` with r0 = arg_block until it returns; returns its cost.

        With `trace` (a list), appends (kind, units, inner, cycles so far) for every slice
        the call charged (cost_charge): the cycles of a slice are the difference to the
        previous entry, or to the call's start for the first.
        """
        if name not in self.image.symbols:
            raise TargetCostError(f"kernels.elf has no symbol {name}")
        uc, arm = self._uc_engine, self._arm
        uc.reg_write(arm.UC_ARM_REG_SP, STACK_TOP)
        uc.reg_write(arm.UC_ARM_REG_LR, RETURN_ADDRESS | 1)
        uc.reg_write(arm.UC_ARM_REG_R0, arg_block)
        self._counter.reset()
        self._trace = trace
        try:
            uc.emu_start(self.image.symbols[name] | 1, RETURN_ADDRESS, count=max_instructions)
        except self._u.UcError as exc:
            pc = uc.reg_read(arm.UC_ARM_REG_PC)
            raise TargetCostError(f"{name} faulted at pc=0x{pc:08x}: {exc}") from exc
        finally:
            self._trace = None
        pc = uc.reg_read(arm.UC_ARM_REG_PC)
        if pc != RETURN_ADDRESS:
            raise TargetCostError(f"{name} did not return (pc=0x{pc:08x}, instruction limit?)")
        c = self._counter
        c.finish()
        return Cost(c.instructions, c.cycles, c.cycles + c.fetch_waits + c.data_waits)

    JOB_SIZE_FIELDS = ("hann_job", "rfft_job", "bands_job", "gp_fit_job", "gp_predict_job",
                       "gp_select_job", "gp_model", "arena", "bands_plan", "mean_job",
                       "irq_pending", "irq_pending_bits", "devices", "devices_failed",
                       "devices_fault")

    def job_sizes(self) -> dict[str, int]:
        """sizeof of the job structs on the target (bench_job_sizes)."""
        if self._job_sizes is None:
            mark = self._alloc_next
            out = self.alloc(4 * len(self.JOB_SIZE_FIELDS))
            self.call("bench_job_sizes", out)
            words = struct.unpack(f"<{len(self.JOB_SIZE_FIELDS)}I",
                                  self.read(out, 4 * len(self.JOB_SIZE_FIELDS)))
            self._alloc_next = mark
            self._job_sizes = dict(zip(self.JOB_SIZE_FIELDS, words))
        return self._job_sizes

    ESTIMATION_SIZE_FIELDS = ("modal_job", "tgp_job", "damage_job", "prior_table",
                              "prior_check_job", "mode_samples", "hal", "damage_config")

    def estimation_sizes(self) -> dict[str, int]:
        """sizeof of the on-board estimation's structs on the target (bench_estimation_sizes)."""
        if getattr(self, "_estimation_sizes", None) is None:
            fields = self.ESTIMATION_SIZE_FIELDS
            mark = self._alloc_next
            out = self.alloc(4 * len(fields))
            self.call("bench_estimation_sizes", out)
            words = struct.unpack(f"<{len(fields)}I", self.read(out, 4 * len(fields)))
            self._alloc_next = mark
            self._estimation_sizes = dict(zip(fields, words))
        return self._estimation_sizes

    def stack_used(self) -> int:
        """Bytes of the stack region written since reset_sram() (SRAM is zeroed there)."""
        data = self.read(STACK_TOP - self.STACK_RESERVE, self.STACK_RESERVE)
        for i, b in enumerate(data):
            if b != 0:
                return self.STACK_RESERVE - i
        return 0


# ---- argument blocks ----------------------------------------------------------------------

def pack_words(*values) -> bytes:
    """Little-endian 4-byte fields: int (signed or unsigned) or float."""
    out = bytearray()
    for v in values:
        if isinstance(v, float):
            out += struct.pack("<f", v)
        elif v < 0:
            out += struct.pack("<i", v)
        else:
            out += struct.pack("<I", v)
    return bytes(out)


def bands_config_bytes(sample_rate_mhz: int, bands: list[tuple[int, int]]) -> bytes:
    """struct bands_config: count, fs, centre[BANDS_MAX], width[BANDS_MAX] (mHz)."""
    centres = [c for c, _ in bands] + [0] * (BANDS_MAX - len(bands))
    widths = [w for _, w in bands] + [0] * (BANDS_MAX - len(bands))
    return pack_words(len(bands), sample_rate_mhz, *centres, *widths)


BANDS_RECORD_BYTES = 4 * (3 + 3 * BANDS_MAX) + 2 * 2 * BANDS_MAX_TOTAL_BINS


def parse_bands_record(data: bytes) -> dict:
    words = struct.unpack_from("<3I", data, 0)
    count, nfft, total = words
    first = struct.unpack_from(f"<{BANDS_MAX}I", data, 12)
    bins = struct.unpack_from(f"<{BANDS_MAX}I", data, 12 + 4 * BANDS_MAX)
    exps = struct.unpack_from(f"<{BANDS_MAX}i", data, 12 + 8 * BANDS_MAX)
    mant = np.frombuffer(data, dtype="<i2", count=2 * BANDS_MAX_TOTAL_BINS, offset=12 + 12 * BANDS_MAX)
    return {"count": count, "nfft": nfft, "total_bins": total, "first_bin": list(first),
            "bin_count": list(bins), "exp": list(exps), "mant": mant[:2 * total].copy()}


@dataclass
class PipelineResult:
    spectrum: np.ndarray      # packed int16 spectrum (dsp_rfft_q15 layout)
    block_exp: int
    record: dict              # parse_bands_record
    costs: dict = field(default_factory=dict)  # stage -> Cost


def run_pipeline(target: Target, record: np.ndarray, nfft: int, sample_rate_mhz: int,
                 bands: list[tuple[int, int]]) -> PipelineResult:
    """Window + real FFT + bands of an int16 record on the target."""
    target.reset_sram()
    buf = np.zeros(nfft, dtype="<i2")
    buf[:len(record)] = record
    buf_addr = target.put(buf.tobytes())
    costs = {}
    args = target.put(pack_words(buf_addr, len(record), nfft, 0, 0))
    costs["window"] = target.call("bench_window", args)
    exp, status = struct.unpack("<ii", target.read(args + 12, 8))
    if status != 0:
        raise TargetCostError(f"bench_window status {status}")
    args = target.put(pack_words(buf_addr, nfft, exp, 0))
    costs["rfft"] = target.call("bench_rfft", args)
    exp, status = struct.unpack("<ii", target.read(args + 8, 8))
    if status != 0:
        raise TargetCostError(f"bench_rfft status {status}")
    spectrum = np.frombuffer(target.read(buf_addr, 2 * nfft), dtype="<i2").copy()
    cfg = target.put(bands_config_bytes(sample_rate_mhz, bands))
    rec = target.alloc(BANDS_RECORD_BYTES)
    args = target.put(pack_words(buf_addr, nfft, exp, cfg, rec, 0))
    costs["bands"] = target.call("bench_bands", args)
    (status,) = struct.unpack("<i", target.read(args + 20, 4))
    if status != 0:
        raise TargetCostError(f"bench_bands status {status}")
    return PipelineResult(spectrum, exp, parse_bands_record(target.read(rec, BANDS_RECORD_BYTES)), costs)


def _f32(a) -> bytes:
    return np.ascontiguousarray(a, dtype="<f4").tobytes()


ARENA_BYTES = 16384


def run_gp_predict(target: Target, kernel: tuple[float, float, float], xy: np.ndarray,
                   values: np.ndarray | None, origin: tuple[float, float],
                   queries: np.ndarray) -> tuple[np.ndarray | None, np.ndarray, Cost]:
    """gp_fit_f32 + gp_predict_f32 on the target: (mean, var, cost)."""
    target.reset_sram()
    k = target.put(pack_words(*[float(v) for v in kernel]))
    arena = target.alloc(ARENA_BYTES)
    n = len(xy)
    xy_addr = target.put(_f32(xy)) if n else 0
    val_addr = target.put(_f32(values)) if values is not None and n else (0 if values is None else target.alloc(4))
    q_addr = target.put(_f32(queries))
    count = len(queries)
    mean_addr = target.alloc(4 * count) if values is not None else 0
    var_addr = target.alloc(4 * count)
    args = target.put(pack_words(k, arena, ARENA_BYTES, xy_addr, val_addr, n,
                                 float(origin[0]), float(origin[1]), q_addr, count,
                                 mean_addr, var_addr, 0))
    cost = target.call("bench_gp_predict", args)
    (status,) = struct.unpack("<i", target.read(args + 48, 4))
    if status != 0:
        raise TargetCostError(f"bench_gp_predict status {status}")
    var = np.frombuffer(target.read(var_addr, 4 * count), dtype="<f4").copy()
    mean = (np.frombuffer(target.read(mean_addr, 4 * count), dtype="<f4").copy()
            if values is not None else None)
    return mean, var, cost


@dataclass
class SelectConfig:
    sigma_v: float = 1.0
    length_m: float = 0.1
    sigma_n: float = 0.01
    r_t_m: float = 0.15
    r_e_m: float = 0.25
    steps: int = 10
    theta_var: float = 0.025
    theta_x_m: float = 0.01

    def pack(self) -> bytes:
        return pack_words(float(self.sigma_v), float(self.length_m), float(self.sigma_n),
                          float(self.r_t_m), float(self.r_e_m), int(self.steps),
                          float(self.theta_var), float(self.theta_x_m))


GP_TARGET_FIELDS = ("x_m", "y_m", "variance", "max_variance", "attempt", "ring", "spoke",
                    "n_train", "n_eligible")


def run_gp_select(target: Target, cfg: SelectConfig, xk: tuple[float, float],
                  samples: np.ndarray) -> tuple[int, dict, Cost]:
    """gp_select_target_f32 on the target: (status, target fields, cost)."""
    target.reset_sram()
    c = target.put(cfg.pack())
    arena = target.alloc(ARENA_BYTES)
    s_addr = target.put(_f32(samples)) if len(samples) else 0
    out = target.alloc(4 * len(GP_TARGET_FIELDS))
    args = target.put(pack_words(c, arena, ARENA_BYTES, float(xk[0]), float(xk[1]), s_addr,
                                 len(samples), out, 0, 0))
    cost = target.call("bench_gp_select", args)
    high_water, status = struct.unpack("<Ii", target.read(args + 32, 8))
    vals = struct.unpack("<4f5I", target.read(out, 36))
    fields = dict(zip(GP_TARGET_FIELDS, vals))
    fields["arena_high_water"] = high_water
    return status, fields, cost


# ---- resumable jobs, step by step ---------------------------------------------------------

# swarmfw/work.h (checked against the header by the tests)
WORK_STEP_CYCLES_MAX = 96_000
WORK_STEP_KERNEL_CYCLES = 80_000
UNLIMITED_CYCLES = 0xFFFFFFFF
FW_ERR_BUSY = -10


@dataclass
class Slice:
    """One slice a step did: its kind (enum cost_kind), units and inner work as charged, and
    its measured cycles (from the previous slice's charge, or the step's start)."""

    kind: int
    units: int
    inner: int
    cycles: int


@dataclass
class StepCost:
    cycles: int                # measured, with flash wait states
    modelled: int              # what the step charged (the budget's used_cycles)
    slices: list[Slice] = field(default_factory=list)  # with trace=True


@dataclass
class JobRun:
    """A resumable job run in unicorn: begin, every step, finish (each call measured)."""

    begin: Cost
    steps: list[StepCost]
    finish: Cost
    status: int                # the last step's

    @property
    def cycles(self) -> int:
        return self.begin.cycles + sum(s.cycles for s in self.steps) + self.finish.cycles

    @property
    def longest_step_cycles(self) -> int:
        """The longest step, begin counted with the first step and finish with the last (a
        robot calls them in the same fw_step)."""
        cycles = [s.cycles for s in self.steps] or [0]
        cycles[0] += self.begin.cycles
        cycles[-1] += self.finish.cycles
        return max(cycles)

    @property
    def model_cycles(self) -> int:
        return sum(s.modelled for s in self.steps)


def _status_at(target: Target, block: int, word: int) -> int:
    return struct.unpack("<i", target.read(block + 4 * word, 4))[0]


def run_job(target: Target, job: str, job_addr: int, begin: tuple[str, int],
            finish: tuple[str, int], budget: int, trace: bool = False,
            max_steps: int = 1_000_000) -> JobRun:
    """Runs job `job` ("mean", "window", "rfft", "bands", "gp_fit", "gp_predict", "gp_select")
    whose struct is at job_addr: the begin entry with its argument block (status in its last word),
    steps of `budget` cycles while they return FW_ERR_BUSY, then the finish entry."""
    name, block = begin
    begin_cost = target.call(name, block)
    step_args = target.put(pack_words(job_addr, budget, 0, 0))
    steps: list[StepCost] = []
    status = FW_ERR_BUSY
    while status == FW_ERR_BUSY:
        if len(steps) == max_steps:
            raise TargetCostError(f"{job}: no end after {max_steps} steps")
        target.write(step_args + 4, pack_words(budget, 0, 0))
        slices_raw: list | None = [] if trace else None
        cost = target.call(f"bench_{job}_step", step_args, trace=slices_raw)
        used, status = struct.unpack("<Ii", target.read(step_args + 8, 8))
        slices = []
        if slices_raw:
            prev = 0
            for kind, units, inner, at in slices_raw:
                slices.append(Slice(kind, units, inner, at - prev))
                prev = at
        steps.append(StepCost(cost.cycles, used, slices))
    name, block = finish
    finish_cost = target.call(name, block) if name else Cost(0, 0, 0)
    return JobRun(begin_cost, steps, finish_cost, status)


def _job_blocks(target: Target, job: str, begin_words: tuple, finish_words: tuple | None,
                budget: int, trace: bool) -> tuple[JobRun, int, int]:
    """run_job with argument blocks packed from words, each block's last word its status
    (finish_words None: the job has no finish entry). Returns (run, status, finish block):
    the first failure of begin, the steps and finish."""
    job_addr = begin_words[0]
    begin = target.put(pack_words(*begin_words, 0))
    fin = target.put(pack_words(*finish_words)) if finish_words is not None else 0
    run = run_job(target, job, job_addr, (f"bench_{job}_begin", begin),
                  (f"bench_{job}_finish" if fin else "", fin), budget, trace)
    status = (_status_at(target, begin, len(begin_words)) or run.status or
              (_status_at(target, fin, len(finish_words) - 1) if fin else 0))
    return run, status, fin


def _checked(what: str, status: int) -> None:
    if status != 0:
        raise TargetCostError(f"{what}: status {status}")


@dataclass
class PipelineJobs:
    spectrum: np.ndarray
    block_exp: int
    record: dict
    runs: dict[str, JobRun]


def run_pipeline_jobs(target: Target, record: np.ndarray, nfft: int, sample_rate_mhz: int,
                      bands: list[tuple[int, int]], budget: int = WORK_STEP_KERNEL_CYCLES,
                      trace: bool = False, remove_mean: bool = True) -> PipelineJobs:
    """The robot's processing of an int16 record on the target as resumable jobs, each step
    with a budget of `budget` modelled cycles: mean removal (unless not `remove_mean`),
    window, real FFT and bands. ``runs`` has a JobRun per stage ("mean", "window", "rfft",
    "bands")."""
    target.reset_sram()
    sizes = target.job_sizes()
    buf = np.zeros(nfft, dtype="<i2")
    buf[:len(record)] = record
    buf_addr = target.put(buf.tobytes())
    runs = {}

    if remove_mean:
        job = target.alloc(sizes["mean_job"])
        runs["mean"], status, _ = _job_blocks(target, "mean", (job, buf_addr, len(record)),
                                              (job, 0, 0), budget, trace)
        _checked("mean job", status)

    job = target.alloc(sizes["hann_job"])
    runs["window"], status, fin = _job_blocks(target, "window", (job, buf_addr, len(record), nfft, 0),
                                              (job, 0, 0), budget, trace)
    _checked("window job", status)
    exp = _status_at(target, fin, 1)

    job = target.alloc(sizes["rfft_job"])
    runs["rfft"], status, fin = _job_blocks(target, "rfft", (job, buf_addr, nfft, exp), (job, 0, 0),
                                            budget, trace)
    _checked("rfft job", status)
    exp = _status_at(target, fin, 1)
    spectrum = np.frombuffer(target.read(buf_addr, 2 * nfft), dtype="<i2").copy()

    job = target.alloc(sizes["bands_job"])
    plan = target.alloc(sizes["bands_plan"])
    cfg = target.put(bands_config_bytes(sample_rate_mhz, bands))
    args = target.put(pack_words(plan, cfg, nfft, 0))
    # The plan is made in the step that begins the job (a few hundred cycles, init_costs()):
    # not part of the job's steps.
    target.call("bench_bands_plan", args)
    _checked("bands plan", _status_at(target, args, 3))
    rec = target.alloc(BANDS_RECORD_BYTES)
    runs["bands"], status, _ = _job_blocks(target, "bands", (job, plan, buf_addr, exp, rec), None,
                                           budget, trace)
    _checked("bands job", status)
    return PipelineJobs(spectrum, exp, parse_bands_record(target.read(rec, BANDS_RECORD_BYTES)), runs)


def run_mean(target: Target, record: np.ndarray) -> tuple[np.ndarray, int, Cost]:
    """dsp_mean_remove_q15 of an int16 record on the target: (record after, mean, cost)."""
    target.reset_sram()
    n = len(record)
    buf_addr = target.put(np.ascontiguousarray(record, dtype="<i2").tobytes())
    args = target.put(pack_words(buf_addr, n, 0, 0))
    cost = target.call("bench_mean", args)
    mean, status = struct.unpack("<ii", target.read(args + 8, 8))
    _checked("bench_mean", status)
    return np.frombuffer(target.read(buf_addr, 2 * n), dtype="<i2").copy(), mean, cost


def init_costs(target: Target, n_samples: int, nfft: int, sample_rate_mhz: int,
               bands: list[tuple[int, int]]) -> dict[str, Cost]:
    """What the plans of a record's processing cost on the target, each on its own: the window
    of n_samples (dsp_hann_init_q15), the real FFT of nfft (dsp_rfft_init_q15) and the band
    plan (bands_plan_init). A robot makes them in the steps that begin the jobs, uncharged."""
    target.reset_sram()
    sizes = target.job_sizes()
    costs = {}
    for name, n in (("window", n_samples), ("rfft", nfft)):
        plan = target.alloc(64)
        args = target.put(pack_words(plan, n, 0))
        costs[name] = target.call(f"bench_{name}_init", args)
        _checked(f"bench_{name}_init", _status_at(target, args, 2))
    plan = target.alloc(sizes["bands_plan"])
    cfg = target.put(bands_config_bytes(sample_rate_mhz, bands))
    args = target.put(pack_words(plan, cfg, nfft, 0))
    costs["bands"] = target.call("bench_bands_plan", args)
    _checked("bands plan", _status_at(target, args, 3))
    return costs


def _gp_fit_in_sram(target: Target, kernel: tuple[float, float, float], xy: np.ndarray,
                    values: np.ndarray | None, origin: tuple[float, float], budget: int,
                    trace: bool) -> tuple[int, JobRun]:
    """A fit job into a model in SRAM (the arena stays allocated): (model address, run)."""
    sizes = target.job_sizes()
    k = target.put(pack_words(*[float(v) for v in kernel]))
    arena_mem = target.alloc(ARENA_BYTES)
    arena = target.alloc(sizes["arena"])
    model = target.alloc(sizes["gp_model"])
    n = len(xy)
    xy_addr = target.put(_f32(xy)) if n else 0
    val_addr = target.put(_f32(values)) if values is not None and n else (0 if values is None else target.alloc(4))
    job = target.alloc(sizes["gp_fit_job"])
    run, status, _ = _job_blocks(target, "gp_fit", (job, model, arena, arena_mem, ARENA_BYTES, k, xy_addr,
                                                    val_addr, n, float(origin[0]), float(origin[1])),
                                 (job, 0), budget, trace)
    _checked("gp fit job", status)
    return model, run


def run_gp_fit_job(target: Target, kernel: tuple[float, float, float], xy: np.ndarray,
                   values: np.ndarray | None, origin: tuple[float, float],
                   budget: int = WORK_STEP_KERNEL_CYCLES, trace: bool = False) -> JobRun:
    """gp_fit_job on the target, step by step."""
    target.reset_sram()
    return _gp_fit_in_sram(target, kernel, xy, values, origin, budget, trace)[1]


def run_gp_predict_job(target: Target, kernel: tuple[float, float, float], xy: np.ndarray,
                       values: np.ndarray | None, origin: tuple[float, float], queries: np.ndarray,
                       budget: int = WORK_STEP_KERNEL_CYCLES, trace: bool = False
                       ) -> tuple[np.ndarray | None, np.ndarray, JobRun]:
    """A fit job, then gp_predict_job at the queries (mean too if values are given), step by
    step: (mean, var, the prediction's run)."""
    target.reset_sram()
    model, _ = _gp_fit_in_sram(target, kernel, xy, values, origin, budget, False)
    sizes = target.job_sizes()
    count = len(queries)
    q_addr = target.put(_f32(queries))
    mean_addr = target.alloc(4 * count) if values is not None else 0
    var_addr = target.alloc(4 * count)
    job = target.alloc(sizes["gp_predict_job"])
    run, status, _ = _job_blocks(target, "gp_predict", (job, model, q_addr, count, mean_addr, var_addr),
                                 (job, 0), budget, trace)
    _checked("gp predict job", status)
    var = np.frombuffer(target.read(var_addr, 4 * count), dtype="<f4").copy()
    mean = (np.frombuffer(target.read(mean_addr, 4 * count), dtype="<f4").copy()
            if values is not None else None)
    return mean, var, run


def run_gp_select_job(target: Target, cfg: "SelectConfig", xk: tuple[float, float],
                      samples: np.ndarray, budget: int = WORK_STEP_KERNEL_CYCLES,
                      trace: bool = False) -> tuple[int, dict, JobRun]:
    """gp_select_job on the target, step by step: (status, target fields, run)."""
    target.reset_sram()
    sizes = target.job_sizes()
    c = target.put(cfg.pack())
    arena_mem = target.alloc(ARENA_BYTES)
    arena = target.alloc(sizes["arena"])
    s_addr = target.put(_f32(samples)) if len(samples) else 0
    out = target.alloc(4 * len(GP_TARGET_FIELDS))
    job = target.alloc(sizes["gp_select_job"])
    run, status, fin = _job_blocks(target, "gp_select", (job, arena, arena_mem, ARENA_BYTES, c, float(xk[0]),
                                                         float(xk[1]), s_addr, len(samples)),
                                   (job, out, arena, 0, 0), budget, trace)
    high_water = struct.unpack("<I", target.read(fin + 12, 4))[0]
    fields = dict(zip(GP_TARGET_FIELDS, struct.unpack("<4f5I", target.read(out, 36))))
    fields["arena_high_water"] = high_water
    return status, fields, run


# ---- the on-board estimation's jobs (swarmfw/modal.h, tile_gp.h, prior_table.h, damage_map.h) ---

def bands_record_bytes(record: dict) -> bytes:
    """struct bands_record in the target's layout from parse_bands_record's fields."""
    count = record["count"]
    first = list(record["first_bin"]) + [0] * (BANDS_MAX - count)
    bins = list(record["bin_count"]) + [0] * (BANDS_MAX - count)
    exps = list(record["exp"]) + [0] * (BANDS_MAX - count)
    mant = np.zeros(2 * BANDS_MAX_TOTAL_BINS, dtype="<i2")
    mant[:len(record["mant"])] = record["mant"]
    return pack_words(count, record["nfft"], record["total_bins"], *first[:BANDS_MAX],
                      *bins[:BANDS_MAX], *exps[:BANDS_MAX]) + mant.tobytes()


def run_modal_job(target: Target, roving: dict, reference_packed: bytes, rate_mhz: int, dt_us: int,
                  budget: int = WORK_STEP_KERNEL_CYCLES, trace: bool = False
                  ) -> tuple[np.ndarray, JobRun]:
    """modal_job of a roving record (parse_bands_record fields) against a packed reference
    record, step by step: (values, run)."""
    target.reset_sram()
    sizes = target.estimation_sizes()
    rec = target.put(bands_record_bytes(roving))
    packed = target.put(reference_packed)
    values = target.alloc(4 * BANDS_MAX)
    job = target.alloc(sizes["modal_job"])
    run, status, _ = _job_blocks(target, "modal", (job, rec, packed, len(reference_packed),
                                                   rate_mhz, dt_us), (job, values, 0), budget, trace)
    _checked("modal job", status)
    out = np.frombuffer(target.read(values, 4 * roving["count"]), dtype="<f4").astype(np.float64)
    return out, run


def run_tgp_job(target: Target, points_mm: np.ndarray, values: np.ndarray, length_um: int,
                ratio: float, origin_um: tuple[int, int], grid_x_um: np.ndarray,
                grid_y_um: np.ndarray, value_exp: int = -15, budget: int = WORK_STEP_KERNEL_CYCLES,
                trace: bool = False) -> tuple[np.ndarray, JobRun]:
    """tgp_job on int16 samples (x_mm, y_mm, value), step by step: (mean on the grid, run)."""
    target.reset_sram()
    sizes = target.estimation_sizes()
    n = len(points_mm)
    words = np.zeros((max(n, 1), 3), dtype="<i2")
    words[:n, :2] = points_mm
    words[:n, 2] = values
    kernel = target.put(pack_words(int(length_um), float(ratio)))
    samples = target.put(words.tobytes())
    index = target.put(np.arange(max(n, 1), dtype="<u2").tobytes())
    gx = target.put(np.asarray(grid_x_um, dtype="<i4").tobytes())
    gy = target.put(np.asarray(grid_y_um, dtype="<i4").tobytes())
    arena_mem = target.alloc(ARENA_BYTES)
    arena = target.alloc(target.job_sizes()["arena"])
    job = target.alloc(sizes["tgp_job"])
    run, status, fin = _job_blocks(
        target, "tgp", (job, arena, arena_mem, ARENA_BYTES, kernel, samples, 3, 2, value_exp, index,
                        n, int(origin_um[0]), int(origin_um[1]), gx, len(grid_x_um), gy,
                        len(grid_y_um)), (job, 0, 0, 0), budget, trace)
    _checked("tile GP job", status)
    mean_addr, mean_exp = struct.unpack("<Ii", target.read(fin + 4, 8))
    count = len(grid_x_um) * len(grid_y_um)
    mean = np.frombuffer(target.read(mean_addr, 8 * count), dtype="<i8").astype(np.float64)
    return mean.reshape(len(grid_x_um), len(grid_y_um)) * 2.0 ** mean_exp, run


def _storage(target: Target, image: bytes) -> tuple[int, int]:
    """The NVM image in SRAM behind a HAL, its header opened: (hal, table) addresses."""
    sizes = target.estimation_sizes()
    img = target.put(image)
    hal = target.alloc(sizes["hal"])
    table = target.alloc(sizes["prior_table"])
    args = target.put(pack_words(hal, img, table, 0))
    target.call("bench_prior_open", args)
    _checked("prior table open", _status_at(target, args, 3))
    return hal, table


def run_prior_check_job(target: Target, image: bytes, budget: int = WORK_STEP_KERNEL_CYCLES,
                        trace: bool = False) -> tuple[int, JobRun]:
    """prior_table_check_job on an NVM image, step by step: (status, run)."""
    target.reset_sram()
    hal, table = _storage(target, image)
    job = target.alloc(target.estimation_sizes()["prior_check_job"])
    run, status, _ = _job_blocks(target, "prior_check", (job, table, hal), None, budget, trace)
    return status, run


DAMAGE_STATS_FIELDS = ("samples", "tiles", "points_min", "points_max", "capped", "sign0", "sign1",
                       "sign2", "sign3", "mean_d", "std_d", "threshold", "max_d", "cells",
                       "cells_flagged", "passes_done")


def run_damage_job(target: Target, image: bytes, points_mm: np.ndarray, exps: np.ndarray,
                   mants: np.ndarray, config: dict, budget: int = WORK_STEP_KERNEL_CYCLES,
                   trace: bool = False) -> tuple[int, dict, bytes, JobRun]:
    """damage_job of two-mode samples (positions mm, shared exponents, int16 mantissas) with the
    calibration ``image``, step by step: (status, stats, the flags bitmap, run). ``config``:
    the fields of struct damage_config (length_um and noise_ratio as two-mode lists)."""
    target.reset_sram()
    sizes = target.estimation_sizes()
    hal, table = _storage(target, image)
    cells_x, cells_y = struct.unpack_from("<HH", image, 24)
    flags_bytes = (cells_x * cells_y + 7) // 8
    n = len(points_mm)
    words = np.zeros((n, 4), dtype="<i2")
    words[:, :2] = points_mm
    words[:, 2:] = mants
    store = target.alloc(sizes["mode_samples"])
    args = target.put(pack_words(store, target.put(words.tobytes()),
                                 target.put(np.asarray(exps, dtype="<i4").tobytes()), n, 0))
    target.call("bench_store_fill", args)
    _checked("sample store", _status_at(target, args, 4))
    c = config
    cfg = target.put(pack_words(2, *[int(v) for v in c["length_um"]], 0, 0,
                                *[float(v) for v in c["noise_ratio"]], 0.0, 0.0, int(c["combine"]),
                                float(c["theta_z"]), int(c["tile_cells"]), int(c["tile_reach_um"]),
                                int(c["tile_points"])))
    flags = target.alloc(flags_bytes)
    d_tile = target.alloc(4 * c["tile_cells"] ** 2)
    train = target.alloc(2 * c["tile_points"])
    arena_mem = target.alloc(ARENA_BYTES)
    arena = target.alloc(target.job_sizes()["arena"])
    stats = target.alloc(4 * len(DAMAGE_STATS_FIELDS))
    job = target.alloc(sizes["damage_job"])
    run, status, _ = _job_blocks(target, "damage", (job, cfg, store, table, hal, arena, arena_mem,
                                                    ARENA_BYTES, flags, flags_bytes, d_tile, train),
                                 (job, stats, 0), budget, trace)
    raw = struct.unpack("<5I4i4f3I", target.read(stats, 4 * len(DAMAGE_STATS_FIELDS)))
    out = dict(zip(DAMAGE_STATS_FIELDS, raw))
    return status, out, target.read(flags, flags_bytes), run


# ---- the cost table -----------------------------------------------------------------------

def two_mode_record(n: int, level: float, seed: int = 0, fs_hz: float = 400.0) -> np.ndarray:
    """A synthetic response: two lightly damped modes (16.56 and 89.75 Hz) driven by white
    noise, plus a little sensor noise, scaled to `level` of int16 full scale."""
    from scipy.signal import lfilter
    rng = np.random.default_rng(seed)
    drive = rng.standard_normal(n + 2000)
    y = np.zeros(n + 2000)
    for f, zeta, gain in ((16.56, 0.01, 1.0), (89.75, 0.01, 0.6)):
        w = 2 * np.pi * f / fs_hz
        r = np.exp(-zeta * w)
        y += gain * lfilter([1.0], [1.0, -2 * r * np.cos(w), r * r], drive) * (1 - r)
    y = y[2000:] + 0.002 * rng.standard_normal(n) * np.std(y[2000:])
    y *= level * 32767 / np.max(np.abs(y))
    return np.clip(np.round(y), -32768, 32767).astype(np.int16)


def gp_samples(n: int, xk: tuple[float, float], radius: float, min_spacing: float,
               seed: int = 0) -> np.ndarray:
    """n sample positions in the disc of `radius` around xk, at least min_spacing apart."""
    rng = np.random.default_rng(seed)
    pts: list[np.ndarray] = []
    c = np.asarray(xk, dtype=float)
    while len(pts) < n:
        p = c + rng.uniform(-radius, radius, 2)
        if np.hypot(*(p - c)) < radius and all(np.hypot(*(p - q)) >= min_spacing for q in pts):
            pts.append(p)
    return np.array(pts, dtype=np.float32).reshape(-1, 2)


PAPER_BANDS = [(17000, 10000), (90000, 10000)]  # mHz: the paper's 17 and 90 Hz, 10 Hz wide


# The mission's record: 15 s at the MPU6050's real 333.3 Hz (1 kHz / 3) is 5000 samples.
MISSION_RATE_MHZ = 333_333
MISSION_RECORD_SAMPLES = 5000
GP_TRAINING_POINTS = (16, 32, 64)
GP_QUERY_GRID = 10  # gp predict: a 10 x 10 grid of queries (mean and variance)


def gp_case(n: int) -> tuple[SelectConfig, tuple[float, float], np.ndarray, np.ndarray, np.ndarray]:
    """The GP cases of the table: (selection config, x_k, n samples within r_e of x_k, values
    at them, the query grid around x_k). All n samples train (attempt 1, theta_var 0)."""
    cfg = SelectConfig(theta_var=0.0)
    xk = (0.5, 0.5)
    samples = gp_samples(n, xk, cfg.r_e_m, cfg.theta_x_m, seed=n)
    values = (np.sin(6 * samples[:, 0]) * np.cos(4 * samples[:, 1])).astype(np.float32)
    g = np.linspace(-cfg.r_e_m, cfg.r_e_m, GP_QUERY_GRID)
    queries = np.array([(xk[0] + a, xk[1] + b) for b in g for a in g], dtype=np.float32)
    return cfg, xk, samples, values, queries


@dataclass
class KernelRun:
    """One row of the table: a kernel on one case, run as a resumable job."""

    name: str
    case: str
    run: JobRun

    def row(self) -> dict:
        return {"name": self.name, "case": self.case, "cycles": self.run.cycles,
                "longest_step_cycles": self.run.longest_step_cycles,
                "model_cycles": self.run.model_cycles, "steps": len(self.run.steps)}


def measure_kernels(target: Target, budget: int = WORK_STEP_KERNEL_CYCLES,
                    trace: bool = False) -> list[KernelRun]:
    """Every resumable kernel over the sizes the robot uses, each step with `budget` cycles:
    mean removal, window, FFT and bands of records of 5000 samples (15 s at 333.3 Hz) and
    8192, nfft 8192;
    GP fit (with values), prediction (mean and variance on a 10 x 10 grid) and target
    selection with 16, 32 and 64 training points."""
    runs: list[KernelRun] = []
    for n in (MISSION_RECORD_SAMPLES, 8192):
        rec = two_mode_record(n, 0.5, seed=1, fs_hz=MISSION_RATE_MHZ / 1000)
        res = run_pipeline_jobs(target, rec, 8192, MISSION_RATE_MHZ, PAPER_BANDS, budget, trace)
        case = f"{n} samples, nfft 8192"
        for stage in PIPELINE_STAGES:
            runs.append(KernelRun(stage, case, res.runs[stage]))
    for n in GP_TRAINING_POINTS:
        cfg, xk, samples, values, queries = gp_case(n)
        kernel = (cfg.sigma_v, cfg.length_m, cfg.sigma_n)
        runs.append(KernelRun("gp fit", f"{n} training points, with values",
                              run_gp_fit_job(target, kernel, samples, values, xk, budget, trace)))
        _, _, run = run_gp_predict_job(target, kernel, samples, values, xk, queries, budget, trace)
        runs.append(KernelRun("gp predict", f"{n} training points, {len(queries)} queries", run))
        status, fields, run = run_gp_select_job(target, cfg, xk, samples, budget, trace)
        if status != 0 or fields["n_train"] != n or fields["attempt"] != 1:
            raise TargetCostError(f"GP selection with {n} points: status {status}, {fields}")
        runs.append(KernelRun("gp select", f"{n} training points, {cfg.steps ** 2} candidates", run))
    runs.extend(measure_estimation_kernels(target, budget, trace))
    return runs


# ---- the on-board estimation's cases --------------------------------------------------------

# The paper's bands at the mission's 333.3 Hz, nfft 8192: 17 +- 5 Hz and 90 +- 5 Hz.
MISSION_BANDS_BINS = ((295, 246), (2089, 246))
MODAL_DT_US = 1500  # half a sample period: the correction's phase at its largest
TILE_GRID_UM = np.arange(12) * 10_000 + 295_000  # a 10-cell tile and its ghost ring
TILE_LENGTHS_UM = (122_500, 74_500)  # Table I's l, halved
DEFAULT_RATIO = float(np.float32(0.2))
PAPER_RATIO = float(np.float32(4.62e-7))
DAMAGE_CONFIG = {"length_um": TILE_LENGTHS_UM, "noise_ratio": (DEFAULT_RATIO, DEFAULT_RATIO),
                 "combine": 0, "theta_z": 2.0, "tile_cells": 10, "tile_reach_um": 300_000,
                 "tile_points": 64}


def modal_case(seed: int = 0) -> tuple[dict, bytes]:
    """A roving band record (parse_bands_record's fields) and a packed reference record of the
    mission's plan, random mantissas."""
    rng = np.random.default_rng(seed)
    first = [b for b, _ in MISSION_BANDS_BINS]
    counts = [c for _, c in MISSION_BANDS_BINS]
    total = sum(counts)
    roving = {"count": 2, "nfft": 8192, "total_bins": total, "first_bin": first,
              "bin_count": counts, "exp": [-3, 4],
              "mant": np.round(rng.normal(0, 9000, 2 * total)).clip(-32767, 32767).astype("<i2")}
    ref = np.round(rng.normal(0, 9000, 2 * total)).clip(-32767, 32767).astype("<i2")
    packed = struct.pack("<BBB", 1, 2, 13)
    for (f, c), e in zip(MISSION_BANDS_BINS, (-1, 2)):
        packed += struct.pack("<HHb", f, c, e)
    return roving, packed + ref.tobytes()


def tile_case(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """n samples (int mm) around a tile at (0.3, 0.3)..(0.4, 0.4), int16 values of a smooth field."""
    rng = np.random.default_rng(seed)
    pts = rng.integers(100, 600, size=(n, 2))
    vals = np.round(8000 * np.sin(pts[:, 0] / 60.0) * np.cos(pts[:, 1] / 90.0)
                    + rng.normal(0, 300, n)).astype(int)
    return pts, vals


def synthetic_table(plate_m: float, cells: int, spacing_m: float = 0.02) -> bytes:
    """A calibration image (swarmfw/prior_table.h) of two smooth doubly symmetric shapes on a
    square plate of side plate_m, one quadrant: the paper's table size at 1 m."""
    from host.mission.calibration import pack_image

    steps = int(round(plate_m / 2 / spacing_m))
    x = (np.arange(steps + 3) - 1) * spacing_m
    gx, gy = np.meshgrid(x, x, indexing="ij")
    f1 = np.sin(np.pi * gx / plate_m) * (1 + 0.2 * np.cos(2 * np.pi * gy / plate_m))
    f2 = np.sin(3 * np.pi * gx / plate_m) * (1 - 0.3 * np.cos(2 * np.pi * gy / plate_m))
    values = np.stack([f1, f2], axis=-1)
    scale = np.max(np.abs(values), axis=(0, 1)) / 32767
    words = np.rint(values / scale).astype(np.int16)
    return pack_image(words, int(round(spacing_m * 1e6)), (int(plate_m * 1e6),) * 2, (cells, cells),
                      (16_565, 89_748), (0.695, 0.305), scale, True)


def damage_case(n: int = 40, seed: int = 0):
    """A 0.2 m plate of 20 x 20 cells (2 x 2 tiles of 10) and n two-mode samples: (image,
    positions mm, shared exponents, int16 mantissas)."""
    rng = np.random.default_rng(seed)
    image = synthetic_table(0.2, 20)
    pts = rng.integers(5, 196, size=(n, 2))
    x, y = pts[:, 0] / 1000.0, pts[:, 1] / 1000.0
    vals = np.stack([np.sin(np.pi * x / 0.2) * (1 + 0.2 * np.cos(2 * np.pi * y / 0.2)),
                     np.sin(3 * np.pi * x / 0.2) * (1 - 0.3 * np.cos(2 * np.pi * y / 0.2))], 1)
    vals += np.exp(-((x - 0.07) ** 2 + (y - 0.12) ** 2) / 2e-4)[:, None] * np.array([0.02, -0.03])
    big = np.max(np.abs(vals), axis=1)
    exps = np.floor(np.log2(big)).astype(int) - 14
    mants = np.clip(np.round(vals / 2.0 ** exps[:, None]), -32767, 32767).astype(int)
    return image, pts, exps, mants


def measure_estimation_kernels(target: Target, budget: int = WORK_STEP_KERNEL_CYCLES,
                               trace: bool = False) -> list[KernelRun]:
    """The on-board estimation's jobs at the sizes the inspect mission uses: the mode values of
    a sample (the paper's bands, 492 bins, the timing correction on), the tile GP with 16, 32
    and 64 points at the default r = 0.2 (Q30) and 60 at the paper's Table I ratio (Q62), the
    calibration table's check (the paper plate's 3,216 B), and a whole damage map of a small
    plate (2 x 2 tiles, both passes)."""
    runs: list[KernelRun] = []
    roving, packed = modal_case()
    _, run = run_modal_job(target, roving, packed, MISSION_RATE_MHZ, MODAL_DT_US, budget, trace)
    runs.append(KernelRun("modal", "492 bins, dt 1.5 ms", run))
    for n, ratio, label in ((16, DEFAULT_RATIO, "r 0.2"), (32, DEFAULT_RATIO, "r 0.2"),
                            (64, DEFAULT_RATIO, "r 0.2"), (60, PAPER_RATIO, "r 4.6e-7, Q62")):
        pts, vals = tile_case(n, seed=n)
        _, run = run_tgp_job(target, pts, vals, TILE_LENGTHS_UM[1], ratio, (350_000, 350_000),
                             TILE_GRID_UM, TILE_GRID_UM, budget=budget, trace=trace)
        runs.append(KernelRun("tile gp", f"{n} points, 12 x 12 grid, {label}", run))
    status, run = run_prior_check_job(target, synthetic_table(1.0, 100), budget, trace)
    _checked("prior check job", status)
    runs.append(KernelRun("prior check", "3216 B table", run))
    image, pts, exps, mants = damage_case()
    status, stats, _, run = run_damage_job(target, image, pts, exps, mants, DAMAGE_CONFIG, budget, trace)
    _checked("damage job", status)
    runs.append(KernelRun("damage map", f"{len(pts)} samples, 2 x 2 tiles, 2 passes", run))
    return runs


# The stages of a record's processing on the robot, in order (firmware/src/missions/listen.c),
# and the name of the table's row that sums them.
PIPELINE_STAGES = ("mean", "window", "rfft", "bands")
PIPELINE_ROW = "mean+window+fft+bands"


def cost_rows(runs: list[KernelRun]) -> list[dict]:
    """Rows {"name", "case", "cycles", "longest_step_cycles", "model_cycles", "steps"} of the
    runs, plus PIPELINE_ROW per record (its stages' cycles and model summed, its longest step
    the longest of theirs)."""
    rows = [r.row() for r in runs]
    out: list[dict] = []
    for row in rows:
        out.append(row)
        if row["name"] == PIPELINE_STAGES[-1]:
            stages = [r for r in rows if r["case"] == row["case"] and r["name"] in PIPELINE_STAGES]
            out.append({"name": PIPELINE_ROW, "case": row["case"],
                        "cycles": sum(r["cycles"] for r in stages),
                        "longest_step_cycles": max(r["longest_step_cycles"] for r in stages),
                        "model_cycles": sum(r["model_cycles"] for r in stages),
                        "steps": sum(r["steps"] for r in stages)})
    return out


def measure_costs(elf_path: Path | None = None, budget: int = WORK_STEP_KERNEL_CYCLES) -> list[dict]:
    """cost_rows of measure_kernels on kernels.elf (built into build/kernel_bench when
    elf_path is None)."""
    if elf_path is None:
        elf_path = build_kernels_elf(ROOT / "build" / "kernel_bench")
    return cost_rows(measure_kernels(Target(Path(elf_path)), budget))


def format_costs(rows: list[dict]) -> str:
    """The cost table as text."""
    lines = [f"{'kernel':<21} {'case':<34} {'cycles':>11} {'ms@48MHz':>8} {'steps':>6} "
             f"{'longest step':>12} {'model':>11} {'model err':>9}"]
    for r in rows:
        err = 100.0 * (r["model_cycles"] - r["cycles"]) / r["cycles"] if r["cycles"] else 0.0
        lines.append(f"{r['name']:<21} {r['case']:<34} {r['cycles']:>11,} "
                     f"{r['cycles'] / CPU_HZ * 1e3:>8.2f} {r['steps']:>6} "
                     f"{r['longest_step_cycles']:>12,} {r['model_cycles']:>11,} {err:>+8.1f}%")
    return "\n".join(lines)


def main() -> int:
    print(format_costs(measure_costs()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
