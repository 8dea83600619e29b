"""The one definition of the packed path description that the path kernels read.

A path is ``(kind, params)``: an int naming the curve and a float64 parameter vector whose layout
depends on the kind. Every kind answers the same kernel questions (:mod:`cpmctl.paths.kernels`):

* ``phi`` (4,): the virtual output of paper (7) evaluated at the output y = h(q):
  ``phi = [pi, s1, s2, s3]`` with pi the projection (6) (arc position [m]) and s (18) the
  transversal functions whose zero set is the path;
* ``grad`` (4, 4): d phi / d y;
* ``hphi`` (4,): the Hessian contraction ``(yd^T Hess(phi_k) yd)_k`` for an output velocity yd;
* ``info`` (INFO_LEN,): distance to the path [m], regularity margin of the projection [m]
  (for a circle: the distance rho_c from its axis; pi is undefined at 0), and the period of pi
  [m] (arc length of a closed path; 0 for an open one).

Kinds are small ints so that the kernels can dispatch without Python objects.
"""

from __future__ import annotations

# --- kinds -------------------------------------------------------------------------------------
PATH_CIRCLE = 1
PATH_ELLIPSE = 2
# (the names of the kinds, their specs and config sections: cpmctl.paths.registry)

# --- status codes returned by the path kernels ---------------------------------------------------
PATH_OK = 0
PATH_PROJECTION_UNDEFINED = 1  # e.g. exactly on a circle's axis: pi and its derivatives are set to 0
PATH_UNKNOWN_KIND = 2

# --- virtual output phi = [pi, s1, s2, s3] (paper (7), (18), (19)) -------------------------------
PHI_PI = 0  # eta_2^1: arc position [m]
PHI_S1 = 1  # cylinder (circle) / first transversal function [m]
PHI_S2 = 2  # plane / second transversal function [m]
PHI_S3 = 3  # end-effector pitch error y4 - psi [rad]
PHI_LEN = 4

# --- info ------------------------------------------------------------------------------------------
INFO_DISTANCE = 0  # Euclidean distance of the wrist point to the curve [m]
INFO_REGULARITY = 1  # distance to the set where the projection is undefined [m] (circle: rho_c)
INFO_PERIOD = 2  # period of pi along a closed path [m] (2 pi r for a circle), 0 if open
INFO_LEN = 4

# --- circle parameters (16), (17) -----------------------------------------------------------------
# params[C_CENTRE:+3] = o_c [m]; params[C_FRAME + 3 k : +3] = Y_c(k+1), k = 0, 1, 2 (unit vectors,
# expressed in the output frame {Y1, Y2, Y3}); params[C_RADIUS] = r [m]; params[C_PSI] = psi [rad].
C_CENTRE = 0
C_FRAME = 3
C_RADIUS = 12
C_PSI = 13
CIRCLE_LEN = 14

# --- ellipse parameters (cpmctl.paths.ellipse): the circle's layout with r -> a, then b and the ---
# arc-length series. params[E_A] = a (semi-axis along Y_c1), params[E_B] = b (along Y_c2) [m];
# arc(theta) = params[E_F0] theta + sum_k params[E_COEF + k - 1] sin(2 k theta), k = 1..E_NCOEF [m].
E_CENTRE = C_CENTRE
E_FRAME = C_FRAME
E_A = C_RADIUS
E_PSI = C_PSI
E_B = 14
E_F0 = 15  # mean of |d sigma / d theta| over a turn: the perimeter is 2 pi E_F0
E_COEF = 16
E_NCOEF = 64
ELLIPSE_LEN = E_COEF + E_NCOEF
