"""The path kernel interface: one jitted dispatcher over ``(kind, params)`` for every curve.

Adding a curve (spline, ...) means: a kind constant and parameter layout in
:mod:`cpmctl.paths.layout`, a module with ``<curve>_eval_k`` and ``<curve>_point_k`` of the same
signatures as :mod:`cpmctl.paths.circle`, a branch in each function below, its validated spec and
config section, and its entry in :mod:`cpmctl.paths.registry` (docs/extending.md). The controllers
only ever call these two functions.
"""

from __future__ import annotations

from numba import njit

from cpmctl.layout_guard import FINGERPRINT, check_compiled_layout
from cpmctl.paths.circle import circle_eval_k, circle_point_k
from cpmctl.paths.ellipse import ellipse_eval_k, ellipse_point_k
from cpmctl.paths.layout import PATH_CIRCLE, PATH_ELLIPSE, PATH_OK, PATH_UNKNOWN_KIND


@njit(cache=True)
def path_eval_k(kind, pp, y, yd, phi, grad, hphi, info):
    """phi (4,), grad = d phi / d y (4,4), hphi (4,), info (INFO_LEN,) at output y, velocity yd.

    Returns a PATH_* status. phi = [pi, s1, s2, s3]; see :mod:`cpmctl.paths.layout`.
    """
    if kind == PATH_CIRCLE:
        return circle_eval_k(pp, y, yd, phi, grad, hphi, info)
    if kind == PATH_ELLIPSE:
        return ellipse_eval_k(pp, y, yd, phi, grad, hphi, info)
    return PATH_UNKNOWN_KIND


@njit(cache=True)
def path_point_k(kind, pp, arc, sig, dsig):
    """sigma(arc) (4,) and d sigma / d arc (4,): the path by arc position [m], for references."""
    if kind == PATH_CIRCLE:
        circle_point_k(pp, arc, sig, dsig)
        return PATH_OK
    if kind == PATH_ELLIPSE:
        ellipse_point_k(pp, arc, sig, dsig)
        return PATH_OK
    return PATH_UNKNOWN_KIND


@njit(cache=True)
def layout_seen_k():
    """The packed-array layout (cpmctl.layout_guard) this module's cached kernels were compiled against."""
    return FINGERPRINT


check_compiled_layout(layout_seen_k)
