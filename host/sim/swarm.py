"""Robots in the co-simulation: each firmware instance scheduled by its own wake-up times.

Simulated CPU time. A firmware step runs at one instant of simulated time, and then the robot
is busy for what the step cost on the SAMD21: the cycles it charged (its kernels' cost models)
at 48 MHz, plus the wire time of its polled bus transfers. The next step runs no earlier than
the end of that busy time. Interrupts are not held up by it: as on the chip, an ISR preempts
the main loop, so ``fw_irq`` runs at the interrupt's own time, and its cost extends the busy
time. (A step's bus transactions happen at its first instant, its cost follows: the order of
events is the chip's, their spread inside one step is not modelled.)

``irq_held_while_busy`` models a main loop that masks interrupts while it computes: an interrupt
that arrives in a busy stretch is delivered when it ends.

Each robot reads its own crystal (``RobotHardware.robot_clock``): the firmware gets local
times, and its wake-up times are converted back to the scheduler's true time.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from host.binding import FirmwareRobot, lib
from host.sim.hardware import RobotHardware
from host.sim.kernel import PRIORITY_DEVICE, PRIORITY_FIRMWARE, PRIORITY_IRQ, Event, Scheduler

FW_WAKE_NEVER = lib.HAL_WAKE_NEVER
FW_OK = lib.FW_OK
CPU_HZ = lib.WORK_CPU_HZ


@dataclass(frozen=True)
class Timing:
    """How a robot spends simulated time.

    Attributes
    ----------
    cpu_time
        Charge each step and interrupt its CPU cycles and bus wire time (the robot is busy).
        False: every call takes no time (the firmware's results must not depend on it).
    irq_held_while_busy
        Interrupts arriving while the robot is busy wait until it is idle.
    wake_jitter_us
        Each wake-up comes up to this many µs late (uniform, seeded): a loaded main loop.
    jitter_seed
        Seed of the jitter (a robot's own stream).
    """

    cpu_time: bool = True
    irq_held_while_busy: bool = False
    wake_jitter_us: int = 0
    jitter_seed: int = 0

    def __post_init__(self) -> None:
        if self.wake_jitter_us < 0:
            raise ValueError(f"wake_jitter_us must be >= 0, got {self.wake_jitter_us}")


@dataclass
class CpuStats:
    """What a robot's CPU did, in simulated time."""

    busy_us: int = 0  # total busy time: steps and interrupts
    longest_step_us: int = 0  # the busiest single step
    steps: int = 0
    irqs: int = 0
    irqs_deferred: int = 0  # interrupts held until the end of a busy stretch
    step_log: list[tuple[int, int]] | None = None  # (time, busy µs) of every step, if a list


def _busy_us(cycles: int, bus_ns: int) -> int:
    """Whole µs (rounded up) of ``cycles`` at the SAMD21's clock plus ``bus_ns`` on the wire."""
    ns = -(-cycles * 1_000_000_000 // CPU_HZ) + bus_ns
    return -(-ns // 1000)


class SimRobot:
    """One robot: its hardware, its firmware, and its place in the event queue.

    The firmware asks for its next wake-up at every step; an interrupt runs ``fw_irq`` and
    brings the next step forward (to the end of the ISR), replacing the pending wake-up.
    Devices that change their pins by themselves (``hardware.timed_devices``) are updated at
    the times they name, re-asked after every step, since a bus transaction may change them.
    """

    def __init__(self, scheduler: Scheduler, hardware: RobotHardware, config: Any,
                 timing: Timing = Timing(),
                 on_stop: Callable[["SimRobot"], None] | None = None) -> None:
        self.scheduler = scheduler
        self.hardware = hardware
        self.timing = timing
        self.clock = hardware.robot_clock
        self.firmware = FirmwareRobot(hardware, config, now_us=self.clock.local_us(scheduler.now_us))
        self.status = FW_OK
        self.stopped = False
        self.cpu = CpuStats()
        self.busy_until_us = scheduler.now_us
        self._jitter = np.random.default_rng([timing.jitter_seed, 0x717]) if timing.wake_jitter_us else None
        self._wake: Event | None = None
        self._device_events: list[Event | None] = [None] * len(hardware.timed_devices)
        self._device_updates = [self._device_update(i) for i in range(len(hardware.timed_devices))]
        self._on_stop = on_stop
        for line in hardware.irq_lines:
            line.on_event = self._irq_event
        self._schedule(scheduler.now_us)

    # -- time -------------------------------------------------------------------------------
    def _charge(self, cycles: int) -> int:
        """The busy time of a call that charged ``cycles`` (its bus time is taken here too)."""
        bus_ns = self.hardware.take_bus_time_ns()
        return _busy_us(cycles, bus_ns) if self.timing.cpu_time else 0

    def _late(self, time_us: int) -> int:
        if self._jitter is None:
            return time_us
        return time_us + int(self._jitter.integers(0, self.timing.wake_jitter_us + 1))

    def _schedule(self, time_us: int) -> None:
        if self._wake is not None:
            self._wake.cancel()
        self._wake = self.scheduler.at(max(time_us, self.busy_until_us, self.scheduler.now_us),
                                       self._step, PRIORITY_FIRMWARE)

    def _device_update(self, index: int) -> Callable[[], None]:
        device = self.hardware.timed_devices[index]

        def update() -> None:
            self._device_events[index] = None  # this event has run
            device.update(self.scheduler.now_us)
            self._schedule_device(index)

        return update

    def _schedule_device(self, index: int) -> None:
        pending = self._device_events[index]
        now = self.scheduler.now_us
        due = self.hardware.timed_devices[index].next_event_us(now)
        if due is None or self.stopped:
            if pending is not None:
                pending.cancel()
                self._device_events[index] = None
            return
        due = max(due, now)
        if pending is not None:
            if pending.time_us == due:
                return  # already asked for then (most steps change no device's next event)
            pending.cancel()
        self._device_events[index] = self.scheduler.at(due, self._device_updates[index], PRIORITY_DEVICE)

    # -- firmware calls -----------------------------------------------------------------------
    def _step(self) -> None:
        self._wake = None
        now = self.scheduler.now_us
        run = self.firmware.step(self.clock.local_us(now))
        busy = self._charge(run.cycles)
        self.busy_until_us = now + busy
        self.cpu.busy_us += busy
        self.cpu.steps += 1
        self.cpu.longest_step_us = max(self.cpu.longest_step_us, busy)
        if self.cpu.step_log is not None:
            self.cpu.step_log.append((now, busy))
        for index in range(len(self._device_events)):
            self._schedule_device(index)
        if run.status != FW_OK or (run.next_wake_us == FW_WAKE_NEVER and self._is_done()):
            self._stop(run.status)
            return
        if run.next_wake_us != FW_WAKE_NEVER:
            self._schedule(self._late(self.clock.true_us(run.next_wake_us)))

    def halt(self) -> None:
        """The robot loses power (a brown-out): no more steps, interrupts or device events."""
        if self.stopped:
            return
        if self._wake is not None:
            self._wake.cancel()
            self._wake = None
        for index, pending in enumerate(self._device_events):
            if pending is not None:
                pending.cancel()
                self._device_events[index] = None
        self._stop(self.status)

    def _is_done(self) -> bool:
        return self.firmware.report().state == "done"

    def _stop(self, status: int) -> None:
        self.status = status
        self.stopped = True
        if self._on_stop is not None:
            self._on_stop(self)

    def _irq_event(self, line: int) -> None:
        if self.stopped:
            return
        self.scheduler.at(self.scheduler.now_us, lambda: self._deliver_irq(line), PRIORITY_IRQ)

    def _deliver_irq(self, line: int) -> None:
        if self.stopped:
            return
        now = self.scheduler.now_us
        if self.timing.irq_held_while_busy and now < self.busy_until_us:
            self.cpu.irqs_deferred += 1
            self.scheduler.at(self.busy_until_us, lambda: self._deliver_irq(line), PRIORITY_IRQ)
            return
        run = self.firmware.irq(line, self.clock.local_us(now))
        isr = self._charge(run.cycles)
        # The ISR preempts whatever the main loop is doing: that work ends later by its time.
        self.busy_until_us = max(self.busy_until_us, now) + isr
        self.cpu.busy_us += isr
        self.cpu.irqs += 1
        self._schedule(self._late(now))


class Swarm:
    """N robots on one scheduler; tracks which have stopped (done or fault)."""

    def __init__(self, scheduler: Scheduler) -> None:
        self.scheduler = scheduler
        self.robots: list[SimRobot] = []
        self.stopped = 0

    def add(self, hardware: RobotHardware, config: Any, timing: Timing = Timing()) -> SimRobot:
        robot = SimRobot(self.scheduler, hardware, config, timing, on_stop=self._robot_stopped)
        self.robots.append(robot)
        return robot

    def _robot_stopped(self, robot: SimRobot) -> None:
        self.stopped += 1

    def all_stopped(self) -> bool:
        return self.stopped == len(self.robots)

    def run(self, until_us: int, progress: Callable[[int], None] | None = None) -> int:
        """Run until ``until_us`` or until every robot is done or faulted."""
        return self.scheduler.run(until_us, stop=self.all_stopped, progress=progress)
