"""The two saturations every law applies, defined once for all of them (numba-callable).

* the output clip: u_i -> clip(u_i, -u_max, u_max), the voltage limit of the H-bridge (13);
* the clamped integrator: an integral I of an error, weighted by a gain k_i >= 0 in the law,
  is kept to |k_i I| <= limit, i.e. |I| <= limit / k_i (no clamp when k_i = 0: the integral
  then never reaches the output).

Used by the tangential PI (24) (:mod:`cpmctl.control.outer`), the PID baseline
(:mod:`cpmctl.control.pid`), the TFL output (:mod:`cpmctl.control.tfl`) and the joint servo of
HOLD/JOG (:mod:`cpmctl.runtime.servo`). The conditional integration (freeze while the output is
clipped in the direction more integration would deepen) differs per law and stays with each.
"""

from __future__ import annotations

from numba import njit


@njit(cache=True, inline="always")
def clip_k(x, limit):
    """x clipped to [-limit, limit] (limit >= 0)."""
    if x > limit:
        return limit
    if x < -limit:
        return -limit
    return x


@njit(cache=True, inline="always")
def clamp_integral_k(integral, ki, limit):
    """The integral clamped to |ki * integral| <= limit; unchanged when ki <= 0."""
    if ki > 0.0:
        return clip_k(integral, limit / ki)
    return integral
