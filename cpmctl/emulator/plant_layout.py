"""The one definition of the true plant's extra parameter vector ``X`` (beside the model's ``P``).

``P`` (:mod:`cpmctl.model.layout`) carries the true geometry, link inertial parameters and
motors; ``X`` carries what only the true plant has: the actuators' mass data for the
extension-dependent inertia, joint friction, the stroke end stops, the voltage limit and the self-locking drives.
Joint-indexed blocks are [waist, shoulder, elbow, wrist]; actuator blocks [shoulder, elbow, wrist].

numba's on-disk cache keys a kernel on its OWN source file, so a kernel compiled against an
older version of these indices (or of :mod:`cpmctl.model.layout`) would silently read the wrong
entries. Each kernel module therefore compiles :data:`LAYOUT` into ``layout_seen_k`` and
:func:`check_compiled_layout` compares it with this file at start-up.
"""

from __future__ import annotations

from cpmctl.layout_guard import fingerprint
from cpmctl.model import layout as _model

# actuator mass data (zero when the actuators are averaged into the links)
HOUSING_ANGLE = 0  # (3,) housing pivot direction in the parent link's frame [rad]
HOUSING_X = 3  # (3,) housing pivot P_h = h (cos, sin)(housing angle) [m], x
HOUSING_Y = 6  # (3,) and y
M_HOUSING = 9  # (3,) housing (motor) mass [kg]
M_ROD = 12  # (3,) push-rod mass [kg]
VARYING = 15  # 1.0: add the actuators' inertia at the current extension; 0.0: averaged in P

# joint friction, per joint (4,) each
F_COULOMB = 16  # F_c [N m]
F_STATIC = 20  # F_s [N m]
V_STRIBECK = 24  # v_st [rad/s]
B_VISCOUS = 28  # b [N m s/rad]
V_STICK = 32  # v_stick [rad/s]

# stroke end stops on the extension d, and the amplifier
STOP_K = 36  # [N/m]
STOP_C = 37  # [N s/m]
VOLTAGE_LIMIT = 38  # |u_i| <= this [V]

# self-locking drives (cpmctl.emulator.self_lock), per joint (4,) each
LOCK_RAISE = 39  # holding capacity per unit load torque, slip raising the load: 1/eta_fwd - 1
LOCK_LOWER = 43  # the same, slip lowering it: 1 - eta_back (> 1: self-locking)
LOCK_K = 47  # contact stiffness: waist [N m/rad] at the joint, actuators [N/m] on the extension
LOCK_C = 51  # contact damping: waist [N m s/rad], actuators [N s/m]
LOCK_ON = 55  # 1.0: any capacity factor is nonzero; 0.0: the drives are frictionless

X_LEN = 56

# the state vector x of the integrator: [q (4) rad, q' (4) rad/s]
STATE_LEN = 8

# Every index above plus the model layout: its block starts, and the fingerprint of every index in
# it (cpmctl.layout_guard), so that a field moved inside a block of P invalidates these caches too.
LAYOUT = (HOUSING_ANGLE, HOUSING_X, HOUSING_Y, M_HOUSING, M_ROD, VARYING, F_COULOMB, F_STATIC, V_STRIBECK,
          B_VISCOUS, V_STICK, STOP_K, STOP_C, VOLTAGE_LIMIT, LOCK_RAISE, LOCK_LOWER, LOCK_K, LOCK_C, LOCK_ON,
          X_LEN, STATE_LEN,
          _model.PI0, _model.ACT0, _model.MOT0, _model.P_LEN, _model.GRAVITY, fingerprint(("cpmctl.model.layout",)))


def check_compiled_layout(*layout_seen_functions) -> None:
    """Raise ImportError if a kernel module was compiled (and cached) against other indices."""
    for fn in layout_seen_functions:
        seen = tuple(fn())
        if seen != LAYOUT:
            raise ImportError(
                f"{fn.__module__}: numba cache compiled against another parameter layout {seen} (now "
                f"{LAYOUT}); delete that module's __pycache__/*.nbi and *.nbc files (or NUMBA_CACHE_DIR)"
            )
