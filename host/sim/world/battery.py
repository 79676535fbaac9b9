"""The battery: charge drawn by each activity over simulated time, brown-out as an event.

The robot's current is the sum of its components' currents, each set by the component's mode
(host/robot_params.toml, section ``currents``); whoever knows a mode reports it when it
changes (the kernel knows when the CPU is busy or asleep, the MPU6050 model whether the IMU
samples, the radio model its state, the drive the motor duties). Between reports the current
is constant, so the charge is integrated exactly and the brown-out instant is known in
advance: it is scheduled as an event on the :class:`~host.sim.kernel.Scheduler` and moved at
every report. At brown-out ``on_brownout(now_us)`` is called once; the battery goes on
draining (what the robot does next is the caller's business) down to empty.

Components and modes:

=========  =====================================  =============================
component  modes                                  current (``currents.*``)
=========  =====================================  =============================
mcu        active, sleep                          mcu_active_ma, mcu_sleep_ma
imu        on (gyro + accel), accel, off          imu_on_ma, imu_accel_ma, imu_off_ma
radio      rx, tx, standby, off                   radio_*_ma
tof0..2    ranging, standby                       tof_ranging_ma, tof_standby_ma
motor0..1  duty (set_motor_duty)                  motor_full_ma * |duty| / 32767
=========  =====================================  =============================

plus ``base_ma`` always. Initial modes: mcu active, imu off, radio off, ToF standby, motors 0.

Besides modes, a charge can be drawn at once (:meth:`Battery.consume`): a robot whose CPU
sleeps between short bursts of work is cheaper to account as "asleep, plus the extra charge of
each burst" than by two mode reports per burst.

Cost: a report that only delays the brown-out (a current that falls) leaves the scheduled
event where it is; when it fires too early it looks again and moves on. Only a report that
brings the brown-out nearer reschedules it.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from host.sim.kernel import PRIORITY_DEVICE, Event, Scheduler
from host.sim.world.motor import DUTY_FULL_SCALE, check_duty
from host.sim.world.params import RobotParams

_US_PER_HOUR = 3.6e9

MODES: dict[str, dict[str, str]] = {
    "mcu": {"active": "mcu_active_ma", "sleep": "mcu_sleep_ma"},
    "imu": {"on": "imu_on_ma", "accel": "imu_accel_ma", "off": "imu_off_ma"},
    "radio": {"rx": "radio_rx_ma", "tx": "radio_tx_ma", "standby": "radio_standby_ma", "off": "radio_off_ma"},
    "tof0": {"ranging": "tof_ranging_ma", "standby": "tof_standby_ma"},
    "tof1": {"ranging": "tof_ranging_ma", "standby": "tof_standby_ma"},
    "tof2": {"ranging": "tof_ranging_ma", "standby": "tof_standby_ma"},
}
INITIAL_MODES = {"mcu": "active", "imu": "off", "radio": "off", "tof0": "standby", "tof1": "standby",
                 "tof2": "standby"}


class Battery:
    """One robot's battery (module docstring).

    Parameters
    ----------
    scheduler
        Where the brown-out event is scheduled; its clock must not run ahead of the reports.
    params
        The robot's parameters (``battery`` and ``currents``).
    on_brownout
        Called once with the simulated time at which the charge reaches
        ``battery.brownout_fraction`` of the capacity.
    """

    def __init__(self, scheduler: Scheduler, params: RobotParams,
                 on_brownout: Callable[[int], None] | None = None) -> None:
        self.scheduler = scheduler
        self.params = params
        self.on_brownout = on_brownout
        bat = params.battery
        self.capacity_mah = bat.capacity_mah
        self._charge_mah = bat.capacity_mah * bat.initial_fraction
        self._brownout_mah = bat.capacity_mah * bat.brownout_fraction
        self._t_us = scheduler.now_us
        self.modes = dict(INITIAL_MODES)
        self._component_ma = {c: getattr(params.currents, MODES[c][m]) for c, m in self.modes.items()}
        self._component_ma["motor0"] = 0.0
        self._component_ma["motor1"] = 0.0
        self._current_ma = params.currents.base_ma + sum(self._component_ma.values())
        self.brownout_us: int | None = None
        self._event: Event | None = None
        if self._charge_mah <= self._brownout_mah:
            self.brownout_us = self._t_us
        else:
            self._reschedule()

    # -- reports -----------------------------------------------------------------------------
    def set_mode(self, component: str, mode: str, now_us: int) -> None:
        """``component`` is in ``mode`` from ``now_us`` on (see the module table)."""
        modes = MODES.get(component)
        if modes is None:
            raise ValueError(f"unknown battery component {component!r} (known: "
                             f"{', '.join(list(MODES) + ['motor0', 'motor1'])})")
        key = modes.get(mode)
        if key is None:
            raise ValueError(f"{component}: unknown mode {mode!r} (known: {', '.join(modes)})")
        self.modes[component] = mode
        self._set_component(component, getattr(self.params.currents, key), now_us)

    def set_motor_duty(self, motor: int, duty: int, now_us: int) -> None:
        """Motor ``motor`` (0, 1) runs at ``duty`` from ``now_us`` on (a Drive listener)."""
        if motor not in (0, 1):
            raise ValueError(f"motor must be 0 or 1, got {motor!r}")
        fraction = min(1.0, abs(check_duty(duty)) / DUTY_FULL_SCALE)
        self._set_component(f"motor{motor}", self.params.currents.motor_full_ma * fraction, now_us)

    def consume(self, charge_mah: float, now_us: int) -> None:
        """Draw ``charge_mah`` at ``now_us``, at once (on top of the modes' currents)."""
        if not (math.isfinite(charge_mah) and charge_mah >= 0):
            raise ValueError(f"charge_mah must be finite and >= 0, got {charge_mah!r}")
        self._advance(now_us)
        if charge_mah == 0.0:
            return
        self._charge_mah = max(0.0, self._charge_mah - charge_mah)
        self._reschedule()

    def _set_component(self, component: str, current_ma: float, now_us: int) -> None:
        self._advance(now_us)
        if self._component_ma[component] == current_ma:
            return
        self._component_ma[component] = current_ma
        self._current_ma = self.params.currents.base_ma + sum(self._component_ma.values())
        self._reschedule()

    # -- state -------------------------------------------------------------------------------
    @property
    def current_ma(self) -> float:
        """The robot's current now (mA)."""
        return self._current_ma

    @property
    def browned_out(self) -> bool:
        return self.brownout_us is not None

    def charge_mah(self, now_us: int) -> float:
        """Charge left at ``now_us`` (mA h), not below 0."""
        if now_us < self._t_us:
            raise ValueError(f"battery asked at {now_us} us, before its last report at {self._t_us} us")
        return max(0.0, self._charge_mah - self._current_ma * (now_us - self._t_us) / _US_PER_HOUR)

    def remaining_fraction(self, now_us: int) -> float:
        """State of charge at ``now_us``, 0..1."""
        return self.charge_mah(now_us) / self.capacity_mah

    # -- internals ---------------------------------------------------------------------------
    def _advance(self, now_us: int) -> None:
        self._charge_mah = self.charge_mah(now_us)
        self._t_us = now_us

    def _due_us(self) -> int | None:
        """When the charge reaches the threshold at the present current (None: never)."""
        if self.brownout_us is not None or self._current_ma <= 0.0:
            return None
        left_mah = self._charge_mah - self._brownout_mah
        return max(self._t_us + math.ceil(left_mah / self._current_ma * _US_PER_HOUR), self.scheduler.now_us)

    def _reschedule(self) -> None:
        due = self._due_us()
        if due is None:
            if self._event is not None:
                self._event.cancel()
                self._event = None
            return
        if self._event is not None:
            if self._event.time_us <= due:
                return  # it fires early and looks again (module docstring)
            self._event.cancel()
        self._event = self.scheduler.at(due, self._brownout, PRIORITY_DEVICE)

    def _brownout(self) -> None:
        self._event = None
        now = self.scheduler.now_us
        self._advance(now)
        if self._charge_mah > self._brownout_mah:
            due = self._due_us()
            if due is None:
                return  # no current any more: no brown-out
            if due > now:  # the current fell since this event was set: not yet
                self._event = self.scheduler.at(due, self._brownout, PRIORITY_DEVICE)
                return
        self.brownout_us = now
        if self.on_brownout is not None:
            self.on_brownout(now)
