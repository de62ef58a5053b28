"""The signal rows every network form writes (:data:`.results.SIGNALS` order), shared by the
algebraic forms (:mod:`.system`) and the dynamic network (:mod:`.dynamic`)."""

from __future__ import annotations

import numba as nb
import numpy as np

from ._jit import INTERNAL


@nb.njit(**INTERNAL)
def port_signals(n, v, iconv, dx, off, H, extra, out):
    """Row n of the signals (:data:`SIGNALS` order): |v|, angle, P, Q, the outer loop's angular
    frequency deviation (rad/s; extra[4]), |i|, H, the inner signals (|i_conv|, |i_conv| / i_max,
    saturation, |Z_v|; extra[0..3]) and the terminal angular frequency deviation d(arg v)/dt."""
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
        out[n, 4, k] = extra[4, k]
        out[n, 5, k] = abs(ik)
        out[n, 6, k] = H[k]
        for q in range(4):
            out[n, 7 + q, k] = extra[q, k]
        out[n, 11, k] = (vk.real * dx[o + 1] - vk.imag * dx[o]) / r2 if r2 > 0 else 0.0


def signal_buffer(out: np.ndarray | None, shape: tuple) -> np.ndarray:
    """``out`` checked (float64, C-contiguous, ``shape``: the compiled signal loops write it
    directly), or a new zero array."""
    if out is None:
        return np.zeros(shape)
    if out.shape != shape or out.dtype != np.float64 or not out.flags.c_contiguous:
        raise ValueError(f"signals: out must be a C-contiguous float64 array of shape {shape}, got "
                         f"{out.dtype} {out.shape}")
    return out


def frequencies_to_hz(out: np.ndarray, f0_hz: float) -> None:
    """The angular-frequency deviations (rad/s) of ``f`` and ``f_meas`` (signal rows 4 and 11) to
    absolute frequencies in Hz, in place (f0 + w / (2 pi), the same rounding as out of place)."""
    for q in (4, 11):
        row = out[:, q, :]
        np.divide(row, 2 * np.pi, out=row)
        np.add(f0_hz, row, out=row)
