"""The interrupt path's pending bits on the target: set and taken with interrupts masked.

fw_irq() records a line with fw_irq_pending_set() and each step takes them all with
fw_irq_pending_take() (firmware/src/core/irq.c); both are read-modify-writes of one word that
an interrupt must not tear. On the SAMD21 the critical section is PRIMASK (port/samd21/
irq_lock.c: MRS primask + CPSID i, then MSR primask; ARMv6-M ARM B1.4.3). Here the target
build's own functions run in unicorn (kernels.elf links the same irq.c and irq_lock.c as
swarmfw.elf), with a watch on the pending word: every load and store of it must happen with
PRIMASK set, and PRIMASK must be what it was once the call returns: clear after a call made
with interrupts enabled (so CPSID i ran and the restore undid it), still set after a call
made inside an outer critical section (nesting). Skipped without the toolchain (conftest.py).
"""

from __future__ import annotations

import struct

import pytest

from host import target_cost as tc
from host.binding import lib


def watched(target, struct_size: str, word_offset: str):
    """A zeroed struct (its size the bench_job_sizes field `struct_size`) in the target's SRAM,
    its 32-bit word at `word_offset` watched: yields (address, accesses), each access
    (is_write, value stored, PRIMASK at the access)."""
    target.reset_sram()
    sizes = target.job_sizes()
    addr = target.alloc(sizes[struct_size])
    target.write(addr, bytes(sizes[struct_size]))
    accesses: list[tuple[bool, int, int]] = []
    handle = target.watch(addr + sizes[word_offset], 4, lambda write, a, n, value: accesses.append(
        (write, value, target.register("PRIMASK"))))
    yield addr, accesses
    target.unwatch(handle)
    target.set_register("PRIMASK", 0)  # the session's other tests run unmasked


@pytest.fixture
def pending(target):
    """struct fw_irq_pending, its bits word watched (see watched())."""
    yield from watched(target, "irq_pending", "irq_pending_bits")


def call(target, name: str, pending_addr: int, line: int = 0, now_us: int = 0) -> int:
    args = target.put(tc.pack_words(pending_addr, line, now_us & 0xFFFFFFFF, now_us >> 32, 0))
    target.call(name, args)
    return struct.unpack("<I", target.read(args + 16, 4))[0]


def last_us(target, pending_addr: int, line: int) -> int:
    # struct fw_irq_pending: u32 bits, then the u64 last_us[] at 8-byte alignment
    return struct.unpack("<Q", target.read(pending_addr + 8 + 8 * line, 8))[0]


def bits_word(target, pending_addr: int) -> int:
    return struct.unpack("<I", target.read(pending_addr, 4))[0]


@pytest.mark.parametrize("masked_before", [0, 1], ids=["interrupts enabled", "nested"])
def test_set_is_a_masked_read_modify_write_and_restores_primask(target, pending, masked_before):
    addr, accesses = pending
    target.set_register("PRIMASK", masked_before)
    call(target, "bench_irq_set", addr, lib.HAL_IRQ_RADIO, 0x1_2345_6789)
    assert target.register("PRIMASK") == masked_before
    assert [w for w, _, _ in accesses] == [False, True]  # one load, one store of the word
    assert all(primask == 1 for _, _, primask in accesses)
    assert accesses[-1][1] == 1 << lib.HAL_IRQ_RADIO
    assert last_us(target, addr, lib.HAL_IRQ_RADIO) == 0x1_2345_6789

    accesses.clear()
    call(target, "bench_irq_set", addr, lib.HAL_IRQ_TOF2, 77)
    assert target.register("PRIMASK") == masked_before
    assert all(primask == 1 for _, _, primask in accesses) and len(accesses) == 2
    assert bits_word(target, addr) == (1 << lib.HAL_IRQ_RADIO) | (1 << lib.HAL_IRQ_TOF2)


@pytest.mark.parametrize("masked_before", [0, 1], ids=["interrupts enabled", "nested"])
def test_take_reads_and_clears_with_interrupts_masked_and_restores_primask(target, pending,
                                                                           masked_before):
    addr, accesses = pending
    for line in (lib.HAL_IRQ_IMU, lib.HAL_IRQ_TOF0):
        call(target, "bench_irq_set", addr, line, 5)
    accesses.clear()
    target.set_register("PRIMASK", masked_before)
    taken = call(target, "bench_irq_take", addr)
    assert taken == (1 << lib.HAL_IRQ_IMU) | (1 << lib.HAL_IRQ_TOF0)
    assert target.register("PRIMASK") == masked_before
    assert [(w, v) for w, v, _ in accesses] == [(False, 0), (True, 0)]  # read, then cleared
    assert all(primask == 1 for _, _, primask in accesses)
    assert bits_word(target, addr) == 0
    assert call(target, "bench_irq_take", addr) == 0  # nothing fired since


# ---- the device failure mark (core/devices.c fw_devices_fail) --------------------------------------

@pytest.fixture
def devices(target):
    """struct fw_devices, its `failed` word watched (see watched())."""
    yield from watched(target, "devices", "devices_failed")


def fail(target, devices_addr: int, device: int, status: int) -> None:
    target.call("bench_device_fail", target.put(tc.pack_words(devices_addr, device,
                                                              status & 0xFFFFFFFF)))


def fault_of(target, devices_addr: int, device: int) -> int:
    at = devices_addr + target.job_sizes()["devices_fault"] + 4 * device
    return struct.unpack("<i", target.read(at, 4))[0]


@pytest.mark.parametrize("masked_before", [0, 1], ids=["interrupts enabled", "nested"])
def test_a_device_failure_is_marked_with_interrupts_masked_and_keeps_its_first_status(
        target, devices, masked_before):
    # The radio ISR marks the radio failed while a step may be marking the IMU: both are a
    # read-modify-write of d->failed, each must be whole (core/devices.h).
    addr, accesses = devices
    target.set_register("PRIMASK", masked_before)
    fail(target, addr, lib.FW_DEVICE_IMU, lib.FW_ERR_TIMEOUT)
    assert target.register("PRIMASK") == masked_before
    assert [w for w, _, _ in accesses] == [False, True] and accesses[-1][1] == 1 << lib.FW_DEVICE_IMU
    assert all(primask == 1 for _, _, primask in accesses)

    accesses.clear()
    fail(target, addr, lib.FW_DEVICE_RADIO, lib.FW_ERR_DEVICE)
    fail(target, addr, lib.FW_DEVICE_IMU, lib.FW_ERR_NACK)  # already failed: the first stays
    assert target.register("PRIMASK") == masked_before
    assert accesses and all(primask == 1 for _, _, primask in accesses)
    assert accesses[1][1] == (1 << lib.FW_DEVICE_IMU) | (1 << lib.FW_DEVICE_RADIO)
    assert fault_of(target, addr, lib.FW_DEVICE_IMU) == lib.FW_ERR_TIMEOUT
    assert fault_of(target, addr, lib.FW_DEVICE_RADIO) == lib.FW_ERR_DEVICE
    assert fault_of(target, addr, lib.FW_DEVICE_TOF) == lib.FW_OK
