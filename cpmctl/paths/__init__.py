"""Paths to follow: validated specs (:mod:`.spec`, :mod:`.ellipse_spec`), their registry
(:mod:`.registry`) and jitted kernels behind one interface.

Kernels (:mod:`.kernels`): ``path_eval_k(kind, pp, y, yd, phi, grad, hphi, info) -> status`` and
``path_point_k(kind, pp, arc, sig, dsig) -> status``; layouts in :mod:`.layout`.
"""

from cpmctl.paths.ellipse_spec import EllipsePath
from cpmctl.paths.spec import CirclePath, check_frame

__all__ = ["CirclePath", "EllipsePath", "check_frame"]
