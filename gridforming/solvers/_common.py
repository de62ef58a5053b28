"""Compiled helpers shared by the solvers."""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True, nogil=True)
def wrms_norm(e, x, xn, rtol, atol):
    """RMS of e_i / (atol + rtol max(|x_i|, |xn_i|)), the usual step-error norm."""
    s = 0.0
    n = len(e)
    for i in range(n):
        sc = atol + rtol * max(abs(x[i]), abs(xn[i]))
        r = e[i] / sc
        s += r * r
    return np.sqrt(s / max(n, 1))


@nb.njit(cache=True, nogil=True)
def all_within(X, x_end, bound):
    """Every entry of the output rows X and of the end state x_end in [-bound, bound] (so
    finite): one pass for the routine's divergence check of a segment."""
    for i in range(X.shape[0]):
        for j in range(X.shape[1]):
            if not abs(X[i, j]) <= bound:
                return False
    for j in range(len(x_end)):
        if not abs(x_end[j]) <= bound:
            return False
    return True
