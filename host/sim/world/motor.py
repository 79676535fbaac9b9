"""The motor model and the slip noise, as vectorised pure functions.

Motor (one per wheel)
---------------------
The duty ``d`` (the HAL's int16, -32767..32767; -32768 is taken as -32767) commands a wheel
speed through a dead band and a saturation::

    u = d / 32767                                  (|u| <= 1: the duty saturates at full scale)
    w_cmd = sign(u) * g * w_max * max(0, |u| - b) / (1 - b)

with ``w_max`` the nominal wheel speed at full duty (top speed over wheel radius), ``b`` the
dead band (fraction of full duty) and ``g`` the motor's own gain (per robot and motor, drawn
once from N(1, gain_sigma)). The wheel speed follows ``w_cmd`` with a first-order lag of time
constant ``tau``; over a step ``dt`` with ``w_cmd`` constant the exact solution is::

    w(t0 + s) = w_cmd + (w0 - w_cmd) exp(-s / tau)
    phi(t0 + s) - phi(t0) = w_cmd s + (w0 - w_cmd) tau (1 - exp(-s / tau))

(the world steps it so), so the model has no discretisation error whatever the step.

Slip noise
----------
Each wheel's ground speed is ``r w (1 + e)`` and the body slides sideways at ``eta`` times its
forward speed, where ``e`` and ``eta`` are Ornstein-Uhlenbeck processes (exact update per
step, frozen while the robot's wheels stand still). Their Gaussian increments for a robot and
a step come from that robot's own generator, keyed by (seed, robot, block of steps): one
robot's slip does not depend on what the other robots do.
"""

from __future__ import annotations

import numpy as np

DUTY_FULL_SCALE = 32767
DUTY_MIN = -32768
DUTY_MAX = 32767

def check_duty(duty: int) -> int:
    """The duty as an int in the HAL's range, or ValueError."""
    if isinstance(duty, bool) or not isinstance(duty, (int, np.integer)):
        raise ValueError(f"duty must be an integer, got {duty!r}")
    if not DUTY_MIN <= duty <= DUTY_MAX:
        raise ValueError(f"duty {duty} out of the int16 range {DUTY_MIN}..{DUTY_MAX}")
    return int(duty)


def commanded_speed_scalar(duty: int, gain: float, w_max_rad_s: float, dead_band: float) -> float:
    """:func:`commanded_speed_rad_s` of one motor in plain floats (the same operations in the
    same order, so the same bits), for the per-command path where numpy's overhead dominates."""
    u = min(1.0, max(-1.0, duty / DUTY_FULL_SCALE))
    magnitude = max(abs(u) - dead_band, 0.0) / (1.0 - dead_band)
    sign = (u > 0.0) - (u < 0.0)
    return float(sign * gain * w_max_rad_s * magnitude)


def commanded_speed_rad_s(duty: np.ndarray, gain: np.ndarray, w_max_rad_s: float,
                          dead_band: float) -> np.ndarray:
    """Wheel speed the motors settle at for ``duty`` (module docstring)."""
    u = np.clip(np.asarray(duty, dtype=np.float64) / DUTY_FULL_SCALE, -1.0, 1.0)
    magnitude = np.maximum(np.abs(u) - dead_band, 0.0) / (1.0 - dead_band)
    return np.sign(u) * gain * w_max_rad_s * magnitude
