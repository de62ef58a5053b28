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
