"""The path's own axes: the coordinates of the output's position and velocity in the frame of a
planar path (the circle's and the ellipse's {Y_c1, Y_c2, Y_c3}, Sec. IV-A).

    y_c = Y^T (p - o_c),   y_c' = Y^T p'   (only the in-plane components of y_c' are needed)

``pp[frame : frame + 9]`` holds Y_c1, Y_c2, Y_c3 (rows), ``pp[centre : centre + 3]`` the centre
o_c; the callers pass the indices of their own layout (cpmctl.paths.layout).
"""

from __future__ import annotations

from numba import njit


@njit(cache=True, inline="always")
def frame_coords_k(pp, centre, frame, y, yd):
    """(y_c1, y_c2, y_c3, y_c1', y_c2') of the output y, yd (4,) in the path's frame."""
    px = y[0] - pp[centre]
    py = y[1] - pp[centre + 1]
    pz = y[2] - pp[centre + 2]
    f = frame
    c1 = pp[f] * px + pp[f + 1] * py + pp[f + 2] * pz
    c2 = pp[f + 3] * px + pp[f + 4] * py + pp[f + 5] * pz
    c3 = pp[f + 6] * px + pp[f + 7] * py + pp[f + 8] * pz
    d1 = pp[f] * yd[0] + pp[f + 1] * yd[1] + pp[f + 2] * yd[2]
    d2 = pp[f + 3] * yd[0] + pp[f + 4] * yd[1] + pp[f + 5] * yd[2]
    return c1, c2, c3, d1, d2
