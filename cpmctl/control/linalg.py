"""Small dense linear algebra for the per-cycle kernels: in-place LU, solves, 1- and 2-norms.

numba's np.linalg allocates, so the kernels use these instead. n is the matrix order (4 here).
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True)
def copy_matrix_k(src, dst, n):
    for i in range(n):
        for j in range(n):
            dst[i, j] = src[i, j]


@njit(cache=True)
def lu_factor_k(a, piv, n):
    """LU with partial pivoting of a (n,n), in place (unit-lower L below, U on and above).

    piv[k] holds the row swapped with row k (as a float). Returns False when a pivot is exactly
    zero or not finite (the matrix is singular to working precision); the factors are then unusable.
    """
    for k in range(n):
        p = k
        big = abs(a[k, k])
        for i in range(k + 1, n):
            if abs(a[i, k]) > big:
                big = abs(a[i, k])
                p = i
        piv[k] = p
        if not (big > 0.0) or big == float("inf"):
            return False
        if p != k:
            for j in range(n):
                t = a[k, j]
                a[k, j] = a[p, j]
                a[p, j] = t
        inv = 1.0 / a[k, k]
        for i in range(k + 1, n):
            a[i, k] *= inv
            f = a[i, k]
            for j in range(k + 1, n):
                a[i, j] -= f * a[k, j]
    return True


@njit(cache=True)
def lu_solve_k(lu, piv, b, x, n):
    """Solve A x = b from lu_factor_k's factors; b is left unchanged (x may not alias b)."""
    for i in range(n):
        x[i] = b[i]
    for k in range(n):
        p = int(piv[k])
        if p != k:
            t = x[k]
            x[k] = x[p]
            x[p] = t
    for i in range(n):
        s = x[i]
        for j in range(i):
            s -= lu[i, j] * x[j]
        x[i] = s
    for i in range(n - 1, -1, -1):
        s = x[i]
        for j in range(i + 1, n):
            s -= lu[i, j] * x[j]
        x[i] = s / lu[i, i]


@njit(cache=True)
def lu_inverse_k(lu, piv, inv, col, tmp, n):
    """inv = A^-1 from the LU factors; col and tmp are (n,) scratch vectors."""
    for j in range(n):
        for i in range(n):
            col[i] = 0.0
        col[j] = 1.0
        lu_solve_k(lu, piv, col, tmp, n)
        for i in range(n):
            inv[i, j] = tmp[i]


@njit(cache=True)
def norm1_k(a, n):
    """Induced 1-norm: the largest absolute column sum."""
    best = 0.0
    for j in range(n):
        s = 0.0
        for i in range(n):
            s += abs(a[i, j])
        if s > best:
            best = s
    return best


@njit(cache=True)
def norm2_k(x, n):
    """Euclidean norm of x[:n] (summed in index order)."""
    s = 0.0
    for i in range(n):
        s += x[i] * x[i]
    return math.sqrt(s)
