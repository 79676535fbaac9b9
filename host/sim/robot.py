"""One complete simulated robot: its HAL endpoint with every device model attached.

A robot's hardware is always complete, whatever its mission: the MPU6050 on the plate, the
three VL53L0X of the front PCB looking at the world, the nRF24L01 on the shared medium, two
motors and their encoders on the world's wheels, and a battery. What is position-dependent
reads the robot's pose through the World hook (host.sim.pose): the IMU's signal source, the
ToF scene, the radio medium and the base station.

The battery (host.sim.world.battery) is told what each component does by
:class:`PowerMonitor`: the motor duties as they are set, the CPU busy after each firmware step
and asleep once that work is done, and the modes of the IMU, the radio and the ToF sensors as
each step leaves them. At brown-out the robot stops: no more steps, motors off, radio off; the
monitor records when, and the robot's log says so.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from host.sim.clock import RobotClock
from host.sim.devices import Mpu6050, Mpu6050Config, Vl53l0x, attach_mpu6050, attach_vl53l0x_array
from host.sim.devices.mpu6050 import PWR2_STBY_XG, PWR2_STBY_YG, PWR2_STBY_ZG, PWR_MGMT_2
from host.sim.devices.scene import Scene
from host.sim.devices.signal_sources import SignalSource
from host.sim.hardware import LogLine, MotorDrive, RobotHardware
from host.sim.kernel import Scheduler
from host.radio import Nrf24l01

_GYRO_STANDBY = PWR2_STBY_XG | PWR2_STBY_YG | PWR2_STBY_ZG


def _radio_mode(mode_name: str) -> str:
    """The battery's radio mode (host.sim.world.battery.MODES) of an nRF24L01 mode."""
    # ACK_WAIT: the PTX receives the ACK (PS+ 7.4.2); PRX_ACK: the PRX sends it (7.4.1).
    if mode_name in ("RX", "RX_SETTLING", "ACK_WAIT"):
        return "rx"
    if mode_name in ("TX", "TX_SETTLING", "PRX_ACK"):
        return "tx"
    if mode_name == "POWER_DOWN":
        return "off"
    return "standby"  # STANDBY_I, STANDBY_II, START_UP


class PowerMonitor:
    """Feeds one robot's :class:`~host.sim.world.battery.Battery` (module docstring).

    It sits in the robot's ``timed_devices``: the co-simulation asks every timed device for its
    next event after each firmware step (and after each device event), and that question is
    when the monitor looks at the devices; it never asks for an event of its own. The CPU is
    "asleep" to the battery; each busy stretch of the robot (steps and interrupts, as the
    co-simulation counts them) draws the difference of the active and the sleep current on top
    (:meth:`Battery.consume`), booked when the monitor next looks.
    """

    def __init__(self, battery: Any, hardware: RobotHardware, imu: Mpu6050, tof: list[Vl53l0x],
                 radio: Nrf24l01) -> None:
        self.battery = battery
        self.hardware = hardware
        self.imu = imu
        self.tof = tof
        self.radio = radio
        self.sim_robot: Any = None
        self.brownout_us: int | None = None
        self.on_brownout: Callable[[int], None] | None = None
        currents = battery.params.currents
        self._busy_mah_per_us = (currents.mcu_active_ma - currents.mcu_sleep_ma) / 3.6e9
        self._busy_us = 0
        self._modes: dict[str, str] = dict(battery.modes)
        self._last_us = -1
        self._tof_names = [f"tof{i}" for i in range(len(tof))]
        self._radio_mode: Any = None
        battery.set_mode("mcu", "sleep", battery.scheduler.now_us)
        self._modes["mcu"] = "sleep"
        battery.on_brownout = self._brownout

    def attach(self, sim_robot: Any) -> None:
        """The robot's :class:`~host.sim.swarm.SimRobot` (its busy time, and what to halt)."""
        self.sim_robot = sim_robot

    # -- reports ---------------------------------------------------------------------------
    def _set(self, component: str, mode: str, now_us: int) -> None:
        if self._modes[component] != mode:
            self._modes[component] = mode
            self.battery.set_mode(component, mode, now_us)

    def _book_cpu(self, now_us: int) -> None:
        robot = self.sim_robot
        if robot is None:
            return
        busy = robot.cpu.busy_us
        if busy != self._busy_us:
            extra, self._busy_us = busy - self._busy_us, busy
            self.battery.consume(extra * self._busy_mah_per_us, now_us)

    def motor_duty(self, motor: int, duty: int, now_us: int) -> None:
        """A Drive listener: the motor runs at ``duty`` from ``now_us`` on."""
        self.battery.set_motor_duty(motor, duty, now_us)

    def next_event_us(self, now_us: int) -> int | None:
        """After each firmware step (and each device event): look at the devices."""
        if self.brownout_us is not None:
            return None
        self._book_cpu(now_us)
        if now_us == self._last_us:
            return None
        self._last_us = now_us
        imu = self.imu
        if not imu.awake:
            self._set("imu", "off", now_us)
        else:
            gyro_off = imu.peek(PWR_MGMT_2) & _GYRO_STANDBY == _GYRO_STANDBY
            self._set("imu", "accel" if gyro_off else "on", now_us)
        mode = self.radio.mode
        if mode is not self._radio_mode:
            self._radio_mode = mode
            self._set("radio", _radio_mode(mode.name), now_us)
        for name, sensor in zip(self._tof_names, self.tof):
            self._set(name, "ranging" if sensor.ranging else "standby", now_us)
        return None

    def update(self, now_us: int) -> None:
        """Never asked: the monitor has no events of its own."""

    def remaining_fraction(self, now_us: int) -> float:
        """The state of charge at ``now_us`` (the CPU's work booked up to then)."""
        if self.brownout_us is None:
            self._book_cpu(now_us)
        return self.battery.remaining_fraction(now_us)

    # -- brown-out -------------------------------------------------------------------------
    def _brownout(self, now_us: int) -> None:
        from host.binding import lib

        self.brownout_us = now_us
        self.hardware.log_write(lib.HAL_LOG_ERROR, f"brown-out at {now_us / 1e6:.3f} s: the robot stops")
        if self.sim_robot is not None:
            self.sim_robot.halt()
        drive = self.hardware.drive
        if drive is not None:
            drive.set_duty(0, 0, now_us)
            drive.set_duty(1, 0, now_us)
        self.hardware.gpio_write(lib.HAL_PIN_RADIO_CE, False)  # the radio leaves RX
        # Powered off: what still draws is the regulator and leakage (base_ma).
        for component, mode in (("imu", "off"), ("radio", "off"), ("tof0", "standby"),
                                ("tof1", "standby"), ("tof2", "standby")):
            self._set(component, mode, now_us)
        if self.on_brownout is not None:
            self.on_brownout(now_us)


@dataclass
class RobotDevices:
    """The device models of one robot, for the mission's references and the tests."""

    hardware: RobotHardware
    imu: Mpu6050
    tof: list[Vl53l0x]
    radio: Nrf24l01
    source: SignalSource | None = None
    power: PowerMonitor | None = None


def build_robot(index: int, scheduler: Scheduler, *, imu_source: SignalSource, scene: Scene,
                medium: Any, seed: int, drive: MotorDrive | None = None, battery: Any = None,
                imu_config: Mpu6050Config | None = None,
                robot_clock: RobotClock = RobotClock(),
                log_sink: Callable[[LogLine], None] | None = None) -> RobotDevices:
    """Robot ``index`` with all its devices: the MPU6050 on ``imu_source``, the three VL53L0X
    looking at ``scene``, the radio on ``medium``, the wheels ``drive`` (None: motors that go
    nowhere, encoders that stay at 0) and its ``battery`` (None: unlimited power). ``seed`` is
    the mission's: each device draws its own stream from it and the robot's index."""
    hardware = RobotHardware(clock=lambda: scheduler.now_us, seed=seed * 1000 + index,
                             robot_clock=robot_clock, log_sink=log_sink)
    hardware.drive = drive
    rng = np.random.default_rng([seed, 0x1A, index])
    imu = attach_mpu6050(hardware, imu_source, rng, config=imu_config)
    tof = attach_vl53l0x_array(hardware, scene, np.random.default_rng([seed, 0x70F, index]))
    radio = Nrf24l01(scheduler, medium, name=f"robot{index}")
    radio.attach(hardware)
    power = None
    if battery is not None:
        power = PowerMonitor(battery, hardware, imu, tof, radio)
        hardware.timed_devices.append(power)
        if drive is not None and hasattr(drive, "listeners"):
            drive.listeners.append(power.motor_duty)
    return RobotDevices(hardware, imu, tof, radio, imu_source, power)
