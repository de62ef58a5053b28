"""The signal rows every network form writes (:data:`.results.SIGNALS` order), shared by the
algebraic forms (:mod:`.system`) and the dynamic network (:mod:`.dynamic`)."""

from __future__ import annotations

import numba as nb
import numpy as np

from ._jit import INTERNAL


@nb.njit(**INTERNAL)
def port_signals(n, v, iconv, dx, off, H, extra, f0_hz, out):
    """Row n of the signals (:data:`SIGNALS` order): |v|, angle, P, Q, the outer loop's frequency
    (extra[4]: its angular deviation, rad/s), |i|, H, the inner signals (|i_conv|, |i_conv| /
    i_max, saturation, |Z_v|; extra[0..3]) and the terminal frequency (deviation d(arg v)/dt);
    both frequencies absolute, f0_hz + w / (2 pi) Hz."""
    two_pi = 2.0 * np.pi
    for k in range(len(v)):
        vk = v[k]
        ik = iconv[k]
        o = off[k]
        r2 = vk.real ** 2 + vk.imag ** 2
        s = vk * np.conj(ik)
        out[n, 0, k] = np.sqrt(r2)
        out[n, 1, k] = np.arctan2(vk.imag, vk.real)
        out[n, 2, k] = s.real
        out[n, 3, k] = s.imag
        out[n, 4, k] = f0_hz + extra[4, k] / two_pi
        out[n, 5, k] = abs(ik)
        out[n, 6, k] = H[k]
        for q in range(4):
            out[n, 7 + q, k] = extra[q, k]
        w = (vk.real * dx[o + 1] - vk.imag * dx[o]) / r2 if r2 > 0 else 0.0
        out[n, 11, k] = f0_hz + w / two_pi


def signal_buffer(out: np.ndarray | None, shape: tuple) -> np.ndarray:
    """``out`` checked (float64, C-contiguous, ``shape``: the compiled signal loops write it
    directly), or a new zero array."""
    if out is None:
        return np.zeros(shape)
    if out.shape != shape or out.dtype != np.float64 or not out.flags.c_contiguous:
        raise ValueError(f"signals: out must be a C-contiguous float64 array of shape {shape}, got "
                         f"{out.dtype} {out.shape}")
    return out
