"""The signal rows every network form writes (:data:`.results.SIGNALS` order), shared by the
algebraic forms (:mod:`.system`) and the dynamic network (:mod:`.dynamic`)."""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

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


def _threads_from_env() -> int:
    text = os.environ.get("GRIDFORMING_SIGNAL_THREADS", "").strip()
    if not text:
        return min(2, os.cpu_count() or 1)
    if not text.isdigit() or int(text) < 1:
        raise ValueError(f"GRIDFORMING_SIGNAL_THREADS must be a whole number >= 1, got {text!r}")
    return int(text)


#: threads of one large signal evaluation (:func:`evaluate`; any count gives the same bits): the
#: environment's GRIDFORMING_SIGNAL_THREADS (a fleet's workers get 1), else up to 2
SIGNAL_THREADS = _threads_from_env()
#: samples x converters from which a signal evaluation is split over the threads
PARALLEL_MIN = 200_000


def evaluate(entry, ts: np.ndarray, X: np.ndarray, args: tuple, nx: int, f0_hz: float,
             out: np.ndarray, private, threads: int | None = None) -> None:
    """``entry(ts, X, args, dx, f0_hz, out)`` (a compiled signal loop that releases the GIL) over
    all samples; a large call is cut into contiguous blocks of samples, one per thread
    (``threads``, default :data:`SIGNAL_THREADS`), each with its own scratch ``private(args)``.
    Every sample's row is computed from its own state alone by the same code, so the result is
    bit-identical for any thread count."""
    nt = len(ts)
    if threads is not None and (isinstance(threads, bool) or not isinstance(threads, int) or threads < 1):
        raise ValueError(f"signals: threads must be a whole number >= 1, got {threads!r}")
    k = SIGNAL_THREADS if threads is None else threads
    k = min(k, nt) if nt * out.shape[2] >= PARALLEL_MIN or threads is not None else 1
    if k <= 1:
        entry(ts, X, args, np.zeros(nx), f0_hz, out)
        return
    cuts = np.linspace(0, nt, k + 1).astype(np.int64)
    with ThreadPoolExecutor(k) as pool:
        jobs = [pool.submit(entry, ts[a:b], X[a:b], args if j == 0 else private(args), np.zeros(nx),
                            f0_hz, out[a:b]) for j, (a, b) in enumerate(zip(cuts[:-1], cuts[1:]))]
        for job in jobs:
            job.result()
