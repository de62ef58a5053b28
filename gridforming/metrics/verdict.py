"""The verdict of a run (settled / oscillating / lost synchronism / voltage collapse / diverged /
solver failure), computed from its signals with the thresholds of :mod:`._base`."""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ._base import (
    ANGLE_LIMIT,
    BAND_START_TOL,
    COLLAPSE_V,
    FINAL_WINDOW_FRAC,
    FINAL_WINDOW_S,
    OSC_FLOOR_HZ,
    OSC_FLOOR_PU,
    OSC_HYSTERESIS,
    OSC_LOOKBACK,
    OSC_MIN_TURNS,
    OSC_RATIO,
    SYNC_THRESHOLD,
    VOLTAGE_BAND,
    _active,
    _cols,
    _nanext,
    _positive,
    _time,
)
from .signals import (
    angle_spread,
    coi_frequency,
    frequency_spread,
    row_extremes,
    unwrapped_differences,
)


def _turning_points(t: np.ndarray, y: np.ndarray, h: float) -> np.ndarray:
    """Times of the extremes of ``y`` from which it reversed by more than ``h`` (zigzag)."""
    if len(y) > 4000:
        t, y = t[:: len(y) // 2000], y[:: len(y) // 2000]
    if len(y) > 2:  # only the samples where the direction changes can move the zigzag: a sample
        s = np.sign(np.diff(y))  # inside a strictly monotone run neither sets a new extreme
        keep = np.concatenate([[True], s[1:] != s[:-1], [True]])  # first nor reverses
        t, y = t[keep], y[keep]
    out, d, hi, lo, khi, klo = [], 0, y[0], y[0], 0, 0
    for k in range(1, len(y)):
        hi, khi = (y[k], k) if y[k] > hi else (hi, khi)
        lo, klo = (y[k], k) if y[k] < lo else (lo, klo)
        if d >= 0 and y[k] < hi - h:
            out += [t[khi]] if d > 0 else []
            d, lo, klo = -1, y[k], k
        elif d <= 0 and y[k] > lo + h:
            out += [t[klo]] if d < 0 else []
            d, hi, khi = 1, y[k], k
    return np.array(out)


def _oscillating(t, t0: float, W: float, name: str, y: np.ndarray, floor: float, unit: str):
    """("oscillating", reason) if ``y`` oscillates at the end of the run (see :func:`verdict`);
    only samples after ``t0`` (the event) count: the disturbance itself is not an oscillation."""
    pp = float(np.ptp(y[t >= t[-1] - W]))
    span = (t >= t[-1] - OSC_LOOKBACK * W) & (t >= t0)
    tp = _turning_points(t[span], y[span], OSC_HYSTERESIS * pp) if pp > floor else []
    if len(tp) < OSC_MIN_TURNS:
        return None
    period = 2.0 * (tp[-1] - tp[-2])
    Wp = max(W, period)
    if t[-1] - 2 * Wp < t0:  # less than two periods after the event: no growth to compare
        return None
    a, b = t >= t[-1] - Wp, (t >= t[-1] - 2 * Wp) & (t < t[-1] - Wp)
    pa, pb = float(np.ptp(y[a])), float(np.ptp(y[b]))
    need = OSC_RATIO ** (Wp / W)
    if not pa > floor or pa < need * pb:
        return None
    return "oscillating", (f"{name} peak-to-peak {pa:.3g} {unit} over the last {Wp:.3g} s vs {pb:.3g} {unit} "
                           f"over the {Wp:.3g} s before (ratio {pa / pb:.2f} >= {need:.2f}; floor {floor:g} "
                           f"{unit}), period about {period:.3g} s")


#: from this many P candidates on, :func:`_first_oscillating` screens them all at once
SCREEN_MIN_COLUMNS = 64


def _zigzag_turns(t: np.ndarray, Y: np.ndarray, h: np.ndarray):
    """The zigzag of :func:`_turning_points` run on every column of ``Y`` (n, m) at once, with the
    reversal ``h`` (m,): (number of turning points, time of the last, time of the one before) per
    column (NaN where there are fewer)."""
    n, m = Y.shape
    cnt, last, prev = np.zeros(m, np.int64), np.full(m, np.nan), np.full(m, np.nan)
    if n == 0:
        return cnt, last, prev
    d = np.zeros(m, np.int64)
    hi, lo = Y[0].copy(), Y[0].copy()
    khi, klo = np.zeros(m, np.int64), np.zeros(m, np.int64)
    for k in range(1, n):
        y = Y[k]
        _put((hi, khi), (y, k), y > hi)  # a new extreme (as the scalar zigzag, before reversing)
        _put((lo, klo), (y, k), y < lo)
        fall = (d >= 0) & (y < hi - h)
        rise = ~fall & (d <= 0) & (y > lo + h)
        turn = (fall & (d > 0)) | (rise & (d < 0))
        if turn.any():
            _put((prev, last), (last, np.where(fall, t[khi], t[klo])), turn)
            cnt += turn
        _put((d, lo, klo), (-1, y, k), fall)
        _put((d, hi, khi), (1, y, k), rise)
    return cnt, last, prev


def _put(targets, values, where) -> None:
    """targets[j][where] = values[j], in order (np.copyto; a value may be a scalar)."""
    for a, v in zip(targets, values):
        np.copyto(a, v, where=where)


def _oscillation_screen(t, t0: float, W: float, Y: np.ndarray, floor: float) -> np.ndarray:
    """Which columns of ``Y`` (nt, m) :func:`_oscillating` flags, for all of them at once (the
    same tests, vectorized: the caller confirms the first flagged one with it, for its reason)."""
    pp = np.ptp(Y[t >= t[-1] - W], axis=0)
    span = (t >= t[-1] - OSC_LOOKBACK * W) & (t >= t0)
    ts, Ys = t[span], Y[span]
    if len(ts) > 4000:
        ts, Ys = ts[:: len(ts) // 2000], Ys[:: len(ts) // 2000]
    cnt, last, prev = _zigzag_turns(ts, Ys, OSC_HYSTERESIS * pp)
    flag = np.zeros(Y.shape[1], bool)
    cand = (pp > floor) & (cnt >= OSC_MIN_TURNS)
    Wp = np.maximum(W, 2.0 * (last - prev))
    cand &= ~(t[-1] - 2 * Wp < t0)
    for wp in np.unique(Wp[cand]):  # the windows of one period at a time
        cols = np.flatnonzero(cand & (Wp == wp))
        a, b = t >= t[-1] - wp, (t >= t[-1] - 2 * wp) & (t < t[-1] - wp)
        if not b.any():  # (np.ptp of nothing: let the scalar test say so)
            flag[cols] = True
            continue
        pa, pb = np.ptp(Y[a][:, cols], axis=0), np.ptp(Y[b][:, cols], axis=0)
        flag[cols] = (pa > floor) & ~(pa < OSC_RATIO ** (wp / W) * pb)
    return flag


def _first_oscillating(t, t0: float, W: float, P: np.ndarray, cols: np.ndarray, names):
    """:func:`_oscillating` of the first of the P columns ``cols`` that oscillates (None if none);
    many columns are screened at once first (:func:`_oscillation_screen`)."""
    if len(cols) >= SCREEN_MIN_COLUMNS:
        cols = cols[_oscillation_screen(t, t0, W, P[:, cols], OSC_FLOOR_PU)]
    for c in cols:
        out = _oscillating(t, t0, W, f"P of {names[c]}", P[:, c], OSC_FLOOR_PU, "pu")
        if out:
            return out
    return None


def _collapse(v, act, last, W, names):
    on = act[last].any(axis=0)
    if not on.any():
        return "voltage collapse", f"no converter in service over the last {W:.3g} s"
    vmax = _nanext(np.where(act[last], v[last], np.nan), np.nanmax)
    low = np.flatnonzero(on & (vmax < COLLAPSE_V))
    k = low[np.argmin(vmax[low])] if len(low) else None
    return None if k is None else ("voltage collapse", f"|v| of converter {names[k]} stayed below "
                                   f"{COLLAPSE_V:g} pu over the last {W:.3g} s (max {vmax[k]:.3g} pu)")


def _out_of_band(v, act, last, W, names):
    """|v| of an active converter outside VOLTAGE_BAND over the whole final window, farther from
    the band than at the first sample (the operating point the run started from) by more than
    BAND_START_TOL: a converter dispatched outside the band (e.g. a generator's internal voltage
    behind its coupling reactance on a transmission case) is judged against its own start."""
    vv = np.where(act[last], v[last], np.nan)
    vmax, vmin = _nanext(vv, np.nanmax), _nanext(vv, np.nanmin)
    lo, hi = VOLTAGE_BAND
    dist = np.maximum(lo - vmax, vmin - hi)
    v0 = np.where(act[0], v[0], np.nan)
    dist0 = np.where(np.isfinite(v0), np.maximum(np.maximum(lo - v0, v0 - hi), 0.0), 0.0)
    bad = np.flatnonzero(act[last].all(axis=0) & ((vmax < lo) | (vmin > hi))
                         & (dist > dist0 + BAND_START_TOL))
    if not len(bad):
        return None
    k = bad[np.argmax(dist[bad])]
    return "voltage out of band", (f"|v| of converter {names[k]} stayed in [{vmin[k]:.3g}, {vmax[k]:.3g}] "
                                   f"pu over the last {W:.3g} s, outside [{lo:g}, {hi:g}] pu")


def _lost_sync(t, spread, dang, last, W, thr, drift: bool):
    """Spread above ``thr`` in the final window with a mean slip (angle growth / 2 pi W) above it,
    and an angle difference beyond ANGLE_LIMIT or (``drift``) a spread that does not decrease."""
    sp1 = float(np.nanmax(spread[last]))
    k = np.flatnonzero(last)
    d0, d1, dmax = dang[k[0]], dang[k[-1]], float(np.max(dang[last]))
    if not (sp1 > thr and d1 - d0 > 2 * np.pi * thr * W):
        return None
    head = f"frequency spread {sp1:.3g} Hz > {thr:g} Hz over the last {W:.3g} s"
    if dmax > ANGLE_LIMIT:
        return "lost synchronism", f"{head}; the angle difference grew from {d0:.3g} to {d1:.3g} rad (> pi)"
    prev = (t >= t[-1] - 2 * W) & ~last
    m1, m0 = np.nanmean(spread[last]), np.nanmean(spread[prev]) if prev.any() else np.nan
    if drift and m1 >= OSC_RATIO * m0:
        return "lost synchronism", (f"{head}, not decreasing (mean {m1:.3g} vs {m0:.3g} Hz over the "
                                    f"{W:.3g} s before); the angles slip apart ({d0:.3g} -> {d1:.3g} rad)")
    return None


def verdict(t, f, v, *, angle=None, P=None, s_rating=None, active=None, f_ref=None, angle_ref=None,
            status: str = "complete", message: str = "", t_event: float = 0.0,
            sync_threshold: float = SYNC_THRESHOLD, names=None, spreads=None) -> tuple[str, str]:
    """Classify a run: (label, reason citing its numbers), label in :data:`VERDICTS`, in this order:

    1. "diverged": ``message`` contains "diverged"; 2. "solver failure": ``status`` is not
       "complete"; then "diverged" again for non-finite f, v, angle or P of an active converter;
    3. "voltage collapse": |v| of an active converter stays below COLLAPSE_V = 0.5 pu over the
       whole final window (or no converter is in service);
    4. "lost synchronism": the spread exceeds ``sync_threshold`` (0.01 Hz) in the final window, the
       angle difference grew across it by more than 2 pi sync_threshold W, and exceeds
       ANGLE_LIMIT = pi there;
    5. "oscillating": f_COI, the spread (floor OSC_FLOOR_HZ = 1 mHz) or an active converter's P
       (floor OSC_FLOOR_PU = 1e-3 pu) reverses OSC_MIN_TURNS = 2 times by more than 10 % of its
       final peak-to-peak over the last OSC_LOOKBACK = 4 windows (a monotone drift is no
       oscillation; modes below about 1 / (4 W) = 0.5 Hz may go unseen), and with T twice the
       time between the last two reversals and W' = max(W, T), its peak-to-peak over the last W'
       is above the floor and >= OSC_RATIO^(W'/W) times that over the W' before (an envelope
       decaying slower than -ln(0.9) / W = 0.21 1/s); only samples after ``t_event`` count, and
       with less than 2 W' of the run after it no growth is judged (the disturbance itself is no
       oscillation);
    6. "lost synchronism": as 4. but with the angle below pi and a mean spread over the final
       window >= 0.9 x that over the window before (a persistent frequency offset);
    7. "voltage out of band": otherwise at rest, but |v| of an active converter is outside
       VOLTAGE_BAND = [0.9, 1.1] pu over the whole final window (a steady state a grid code would
       not accept, e.g. a depressed island after the loss of its main source), and farther from
       the band than at the first sample by more than BAND_START_TOL = 0.01 pu (a converter
       dispatched outside the band is judged against its own operating point);
    8. "settled" otherwise (synchronized, or not yet but decaying).

    Final window: the last W = min(FINAL_WINDOW_S = 0.5 s, 20 % of the post-event time) s, at
    least 2 samples.  ``f``, ``v``, ``angle``, ``P`` (nt, nc) in Hz, pu, rad, pu; ``s_rating``
    weights the COI (equal if None); ``f_ref``/``angle_ref`` (nt, nr): reference members (grid
    sources) of the spread and angle differences.  Without ``angle``, angles are 2 pi int f dt.
    ``spreads``: :func:`member_spreads` of the same arrays, if the caller has them already.
    """
    if "diverged" in (message or "").lower() or status != "complete":
        diverged = "diverged" in (message or "").lower()
        return ("diverged" if diverged else "solver failure"), f"status {status!r}: {message or 'no message'}"
    t = _time(t)
    f = _cols("f", f, len(t))
    (nt, nc), thr = f.shape, _positive("sync_threshold", sync_threshold)
    if nt < 2 or t[-1] <= t[0]:
        raise InputError(f"verdict needs at least 2 samples over a positive time span, got {nt}")
    v, act = _cols("v", v, nt, nc), _active(active, nt, nc)
    angle, P = (None if a is None else _cols(n, a, nt, nc) for n, a in (("angle", angle), ("P", P)))
    names = list(names) if names is not None else [f"#{k}" for k in range(nc)]
    for name, a in (("f", f), ("v", v), ("angle", angle), ("P", P)):
        bad = (~np.isfinite(a) & act) if a is not None else None
        if bad is not None and bad.any():
            k, c = np.argwhere(bad)[0]
            return "diverged", f"non-finite {name} of converter {names[c]} at t = {t[k]:.6g} s"
    t0 = float(t_event) if t[0] <= t_event < t[-1] else t[0]
    last = t >= t[-1] - min(FINAL_WINDOW_S, FINAL_WINDOW_FRAC * (t[-1] - t0))
    last[-2:] = True
    W = float(t[-1] - t[last][0])
    if spreads is None:
        spreads = member_spreads(t, f, angle, act, f_ref, angle_ref)
    spread, dang, n_members = spreads
    fc = coi_frequency(f, np.ones(nc) if s_rating is None else s_rating, act)
    cands = [("f_COI", fc, OSC_FLOOR_HZ, "Hz")] + ([("frequency spread", spread, OSC_FLOOR_HZ, "Hz")]
                                                   if n_members > 1 else [])
    full = act[t >= t[-1] - OSC_LOOKBACK * W].all(axis=0) & (P is not None)
    if P is not None and full.any():  # _oscillating needs a final peak-to-peak above the floor:
        full &= np.ptp(P[t >= t[-1] - W], axis=0) > OSC_FLOOR_PU  # one vectorized pre-check
    out = (_collapse(v, act, last, W, names) or _lost_sync(t, spread, dang, last, W, thr, False)
           or next((o for c in cands if (o := _oscillating(t, t0, W, *c))), None)
           or (_first_oscillating(t, t0, W, P, np.flatnonzero(full), names) if P is not None else None)
           or _lost_sync(t, spread, dang, last, W, thr, True))
    if out:
        return out
    band = _out_of_band(v, act, last, W, names)
    if band:
        return band
    sp1, vmin = float(np.nanmax(spread[last])), float(np.nanmin(np.where(act[last], v[last], np.nan)))
    return "settled", (f"{'synchronized' if sp1 <= thr else 'decaying'}: frequency spread {sp1:.3g} Hz "
                       f"(threshold {thr:g} Hz), f_COI peak-to-peak {np.ptp(fc[last]):.3g} Hz and min |v| "
                       f"{vmin:.3g} pu over the last {W:.3g} s; f_COI end {fc[-1]:.6g} Hz")


def member_spreads(t, f, angle, act, f_ref=None, angle_ref=None) -> tuple:
    """(frequency spread (nt,), angle spread (nt,), number of members) over the converters and the
    reference members (grid sources): what :func:`verdict` judges synchronism on; computed once
    by a caller that needs them too (``verdict(..., spreads=...)``)."""
    if angle is None or f_ref is None:
        fm, am, actm = _members(t, f, angle, act, f_ref, angle_ref)
        return frequency_spread(fm, actm), angle_spread(am, actm), fm.shape[1]
    # angles given, with reference members: the same spreads as over the stacked members, block by
    # block (at 1e5 converters a stacked copy costs more than the reductions)
    if angle_ref is None:
        raise InputError("angle_ref is required with f_ref when angle is given")
    fr = _cols("f_ref", f_ref, len(t))
    ar = _cols("angle_ref", angle_ref, len(t), fr.shape[1])
    blocks = [(f, angle, act), (fr, ar, np.ones(fr.shape, bool))]
    k = int(np.argmax(np.concatenate([act.sum(axis=0), np.full(fr.shape[1], len(t))])))
    ref = angle[:, [k]] if k < f.shape[1] else ar[:, [k - f.shape[1]]]  # the member active longest
    return (_spread(blocks, lambda b: b[0]), _spread(blocks, lambda b: unwrapped_differences(b[1], ref)),
            f.shape[1] + fr.shape[1])


def _spread(blocks, values) -> np.ndarray:
    """max - min over the active entries of every block's ``values(block)`` (NaN where none is)."""
    ext = [row_extremes(values(b), b[2]) for b in blocks]
    hi, lo = np.maximum.reduce([e[0] for e in ext]), np.minimum.reduce([e[1] for e in ext])
    return np.where(np.logical_or.reduce([e[2] for e in ext]), hi - lo, np.nan)


def _members(t, f, angle, act, f_ref, angle_ref):
    """Frequencies, angles and activity of the converters plus the reference members."""
    fr = None if f_ref is None else _cols("f_ref", f_ref, len(t))
    if angle is None:  # 2 pi int f dt (trapezoid), zero initial differences
        fa = f if fr is None else np.hstack([f, fr])
        fin = np.isfinite(fa)
        fa = np.where(fin, fa - (fa[fin][0] if fin.any() else 0.0), 0.0)
        am = 2 * np.pi * np.vstack([np.zeros(fa.shape[1]),
                                    np.cumsum(0.5 * (fa[1:] + fa[:-1]) * np.diff(t)[:, None], axis=0)])
    elif fr is not None:
        if angle_ref is None:
            raise InputError("angle_ref is required with f_ref when angle is given")
        am = np.hstack([angle, _cols("angle_ref", angle_ref, len(t), fr.shape[1])])
    else:
        am = angle
    if fr is None:
        return f, am, act
    return np.hstack([f, fr]), am, np.hstack([act, np.ones(fr.shape, bool)])
