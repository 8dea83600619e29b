"""The H-bridge's voltage limit, shared by both plant engines (no model code: plant side only)."""

from __future__ import annotations

from numba import njit


@njit(cache=True)
def clip_voltages_k(u, lim, out):
    """out = u clipped to +-lim [V] (a NaN command: 0 V, the amplifier has nothing to apply);
    returns a bit mask of the axes limited or NaN."""
    mask = 0
    for i in range(4):
        v = u[i]
        if not v == v:
            v = 0.0
            mask |= 1 << i
        elif v > lim:
            v = lim
            mask |= 1 << i
        elif v < -lim:
            v = -lim
            mask |= 1 << i
        out[i] = v
    return mask
