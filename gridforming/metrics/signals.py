"""Metrics of signals: frequency (COI, nadir, RoCoF), synchronization (spread, sync time, angle
differences), power sharing, voltage band and settling, current limiting, the dominant mode."""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ._base import (
    ROCOF_WINDOW_S,
    SETTLING_BAND,
    SETTLING_FLOOR,
    SETTLING_MIN_DWELL,
    SYNC_THRESHOLD,
    VOLTAGE_BAND,
    _active,
    _after,
    _cols,
    _nanext,
    _positive,
    _time,
)


def coi_frequency(f, s_rating, active=None) -> np.ndarray:
    """Centre-of-inertia frequency f_COI = sum_i S_i f_i / sum_i S_i (Hz), (nt,): ``f`` (nt, nc)
    in Hz, ``s_rating`` S_i in MVA, sums over the active converters (NaN where none is)."""
    f = _cols("f", f)
    s = np.asarray(s_rating, float).reshape(-1)
    if s.shape != (f.shape[1],) or not np.all(s > 0):
        raise InputError(f"s_rating must be {f.shape[1]} positive ratings (MVA), got {s_rating}")
    act = _active(active, *f.shape)
    if act.all():  # the same products and row sums without the masked copies (large systems)
        den = np.broadcast_to(s, f.shape).sum(axis=1)
        return np.multiply(f, s[None, :]).sum(axis=1) / den
    w = np.where(act, s[None, :], 0.0)
    den = w.sum(axis=1)
    return np.where(den > 0, np.where(w > 0, w * f, 0.0).sum(axis=1) / np.where(den > 0, den, 1), np.nan)


def frequency_nadir(t, f_coi, f0: float, t_event: float) -> dict:
    """The largest |f_COI - f0| (Hz) for t >= t_event: ``df_max_hz`` (>= 0), its time ``t_s`` (s),
    ``sign`` (-1 nadir, +1 zenith, 0 none) and the frequency ``f_hz`` there."""
    t = _time(t)
    sel = _after(t, t_event)
    fc = _cols("f_coi", f_coi, len(t), 1)[:, 0][sel]
    d = fc - float(f0)
    if not np.any(np.isfinite(d)):
        return {"df_max_hz": np.nan, "t_s": np.nan, "sign": 0, "f_hz": np.nan}
    k = int(np.nanargmax(np.abs(d)))
    return {"df_max_hz": float(abs(d[k])), "t_s": float(t[sel][k]), "sign": int(np.sign(d[k])),
            "f_hz": float(fc[k])}


def rocof(t, f_coi, t_event: float, window: float = ROCOF_WINDOW_S) -> float:
    """Rate of change of frequency (Hz/s): max |dF/dt| over t >= t_event, with
    F(t) = (1/W) int_{t-W}^t f_COI the *trailing* moving average of width W = ``window`` (s).

    f_COI is interpolated linearly between samples (any grid), so dF/dt = (f(t) - f(t - W)) / W
    exactly: piecewise linear, with its extremes at the samples t_k, at t_k + W or at the ends,
    where it is evaluated (the limit of an infinitely fine uniform resampling).  Only t with
    t - W >= t[0] count; NaN if there is none.
    """
    window = _positive("window", window)
    t = _time(t)
    fc = _cols("f_coi", f_coi, len(t), 1)[:, 0]
    tt, ff = t[np.isfinite(fc)], fc[np.isfinite(fc)]
    if len(tt) < 2:
        return np.nan
    lo = max(float(t_event), tt[0] + window)
    cand = np.concatenate([tt, tt + window, [lo]])
    cand = cand[(cand >= lo) & (cand <= tt[-1])]
    d = (np.interp(cand, tt, ff) - np.interp(cand - window, tt, ff)) / window
    return float(np.max(np.abs(d))) if len(d) else np.nan


def frequency_spread(f, active=None) -> np.ndarray:
    """max_i f_i - min_i f_i (Hz) over the active converters, (nt,) (NaN where none is active)."""
    f = _cols("f", f)
    hi, lo, on = row_extremes(f, _active(active, *f.shape))
    return np.where(on, hi - lo, np.nan)


def row_extremes(f: np.ndarray, act: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(max, min, any) over the active entries of each row of ``f`` (nt, nc): -inf / inf / False
    in a row with none; a NaN of an active entry propagates."""
    if f.shape[1] < 64:  # short rows: numpy reduces across contiguous rows much faster than along
        f, act, ax = np.ascontiguousarray(f.T), np.ascontiguousarray(act.T), 0  # short ones
    else:
        ax = 1
    if act.all():
        return f.max(axis=ax), f.min(axis=ax), np.ones(f.shape[1 - ax], bool)
    return (np.where(act, f, -np.inf).max(axis=ax), np.where(act, f, np.inf).min(axis=ax),
            act.any(axis=ax))


def sync_time(t, spread, t_event: float, threshold: float = SYNC_THRESHOLD) -> float:
    """Absolute time (s) >= t_event from which ``spread`` (Hz) stays below ``threshold`` (Hz) to
    the end: the crossing (linear interpolation) after the last sample at or above it, the first
    sample >= t_event if none is; NaN if the last sample is not below (not synchronized; NaN
    spreads count as not below)."""
    threshold = _positive("threshold", threshold)
    t = _time(t)
    s = _cols("spread", spread, len(t), 1)[:, 0]
    idx = np.flatnonzero(_after(t, t_event))
    bad = ~(s[idx] < threshold)
    if bad[-1] or not bad.any():
        return np.nan if bad[-1] else float(t[idx[0]])
    k0, k1 = idx[np.flatnonzero(bad)[-1]], idx[np.flatnonzero(bad)[-1] + 1]
    frac = (s[k0] - threshold) / (s[k0] - s[k1]) if np.isfinite(s[k0]) else 1.0
    return float(t[k0] + frac * (t[k1] - t[k0]))


def relative_angles(angle, active=None) -> np.ndarray:
    """Continuous angles (rad) relative to a reference converter (the one active longest), (nt, nc).

    theta_i - theta_ref is wrapped to (-pi, pi] and unwrapped in time: the common rotation of the
    frame cancels, only the relative angle must change by less than pi per sample; at the first
    sample the differences lie in (-pi, pi]."""
    a = _cols("angle", angle)
    ref = int(np.argmax(_active(active, *a.shape).sum(axis=0)))
    return unwrapped_differences(a, a[:, [ref]])


def unwrapped_differences(a: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """a - ref (rad) wrapped to (-pi, pi] (NaN to 0) and unwrapped in time (:func:`relative_angles`;
    in place on one new array: at 1e5 converters every temporary is tens of MB)."""
    d = np.subtract(a, ref)
    np.subtract(np.pi, d, out=d)
    np.mod(d, 2 * np.pi, out=d)
    np.subtract(np.pi, d, out=d)  # pi - mod(pi - (a - ref), 2 pi)
    d[~np.isfinite(d)] = 0.0
    if len(d) < 2:
        return d
    step = np.diff(d, axis=0)
    if not (np.abs(step, out=step) >= np.pi).any():  # no step to unwrap: np.unwrap would add 0
        return d
    return np.unwrap(d, axis=0)


def angle_spread(angle, active=None) -> np.ndarray:
    """max_i - min_i (rad) of the :func:`relative_angles` of the active converters, (nt,)."""
    return frequency_spread(relative_angles(angle, active), active)


def max_angle_difference(t, angle, t_event: float | None = None, active=None) -> float:
    """The largest pairwise angle difference (rad): the max over t (>= t_event if given) of
    :func:`angle_spread`; ``angle`` (nt, nc) in rad, possibly wrapped."""
    t = _time(t)
    sp = angle_spread(_cols("angle", angle, len(t)), active)
    sel = np.ones(len(t), bool) if t_event is None else _after(t, t_event)
    return float(_nanext(sp[sel, None], np.nanmax)[0])


def power_sharing(P_before, P_after, s_rating, expected=None) -> dict:
    """Sharing of a power change (e.g. a load step): ``P_before``, ``P_after`` (nc,) in pu on each
    converter's rating, ``s_rating`` (nc,) in MVA.  dP_i = (P_after_i - P_before_i) S_i (MW),
    share_i = dP_i / sum dP (NaN if sum dP = 0), ``expected`` the rating share S_i / sum S by
    default (a given array is normalized to sum 1), error = max_i |share_i - expected_i|."""
    s = np.asarray(s_rating, float).reshape(-1)
    if not np.all(s > 0):
        raise InputError(f"s_rating must be positive ratings (MVA), got {s_rating}")
    pb, pa = (np.asarray(p, float).reshape(-1) for p in (P_before, P_after))
    for name, p in (("P_before", pb), ("P_after", pa)):
        if p.shape != s.shape:
            raise InputError(f"{name} must have {len(s)} entries like s_rating, got shape {p.shape}")
    exp = s if expected is None else np.asarray(expected, float).reshape(-1)
    if exp.shape != s.shape or exp.sum() == 0:
        raise InputError(f"expected must be {len(s)} weights with a nonzero sum, got {expected}")
    exp, dP = exp / exp.sum(), (pa - pb) * s
    share = dP / dP.sum() if dP.sum() != 0 else np.full(len(s), np.nan)
    return {"share": share, "expected": exp, "error": float(np.max(np.abs(share - exp))), "dP": dP,
            "dP_total_mw": float(dP.sum())}


def peak_loading(P, t=None, t_event: float | None = None) -> np.ndarray:
    """max |P_i| (pu on converter i's rating, = P_i[MW] / S_i) after ``t_event`` (needs ``t``), (nc,)."""
    P = _cols("P", P)
    if t_event is not None:
        if t is None:
            raise InputError("peak_loading: t is required with t_event")
        P = P[_after(_cols("t", _time(t), len(P), 1)[:, 0], t_event)]
    return _nanext(np.abs(P), np.nanmax)


def time_above(t, y, level: float) -> np.ndarray:
    """Time (s) during which the linear interpolant of each column of ``y`` exceeds ``level``, (nc,)."""
    t = _time(t)
    y = _cols("y", y, len(t))
    if not np.any(y > level):
        return np.zeros(y.shape[1])
    a, b = y[:-1], y[1:]
    ia, ib = a > level, b > level
    with np.errstate(invalid="ignore", divide="ignore"):
        s = (level - a) / (b - a)
    frac = np.where(ia & ib, 1.0, np.where(ia, s, np.where(ib, 1.0 - s, 0.0)))
    return (np.nan_to_num(np.clip(frac, 0.0, 1.0)) * np.diff(t)[:, None]).sum(axis=0)


def voltage_metrics(t, v, t_event: float, band=VOLTAGE_BAND, v_ref=None, active=None) -> dict:
    """Per converter ((nc,) arrays), over the active samples after t_event: ``v_min``, ``v_max``
    (pu); ``t_outside_s`` the time (s) with |v| outside ``band`` = (lo, hi) pu (:func:`time_above`);
    ``deviation`` |v_end - v_ref| (pu), v_end the last active sample, ``v_ref`` (scalar or (nc,))
    by default v at the first sample (t = 0)."""
    t = _time(t)
    v = _cols("v", v, len(t))
    lo, hi = (float(b) for b in band)
    if not lo < hi:
        raise InputError(f"band must be (lo, hi) with lo < hi, got {band}")
    act = _active(active, *v.shape)
    sel = _after(t, t_event)
    post = np.where(act, v, np.nan)[sel]
    last = v.shape[0] - 1 - np.argmax(act[::-1], axis=0)
    v_end = np.where(act.any(axis=0), v[last, np.arange(v.shape[1])], np.nan)
    ref = v[0] if v_ref is None else np.broadcast_to(np.asarray(v_ref, float), (v.shape[1],))
    return {"v_min": _nanext(post, np.nanmin), "v_max": _nanext(post, np.nanmax),
            "t_outside_s": time_above(t[sel], -post, -lo) + time_above(t[sel], post, hi),
            "deviation": np.abs(v_end - ref)}


def settling_time(t, y, t_event: float, band: float = SETTLING_BAND, *, floor: float = SETTLING_FLOOR,
                  min_dwell: float = SETTLING_MIN_DWELL) -> np.ndarray:
    """Settling time (s after t_event) of each column of ``y``, (nc,).

    Band: |y - y_end| <= tol = band x max(|y_end - y(t_event^-)|, floor) (``floor`` absolute, in
    signal units: a signal without a step settles at once).  The settling instant is the crossing
    (linear interpolation) after the last post-event sample outside the band (t_event if none).
    Since a signal always ends inside its own band, it counts only if y then stays inside for at
    least ``min_dwell`` x (t_end - t_event); else NaN, as for non-finite post-event values.
    """
    band, floor = _positive("band", band), _positive("floor", floor)
    if not 0 <= min_dwell < 1:
        raise InputError(f"min_dwell must be in [0, 1), got {min_dwell}")
    t = _time(t)
    y = _cols("y", y, len(t))
    idx = np.flatnonzero(_after(t, t_event))
    k_pre = max(0, idx[0] - 1)
    out = np.full(y.shape[1], np.nan)
    for c in range(y.shape[1]):
        yc, tc = y[idx, c], t[idx]
        if not np.all(np.isfinite(yc)):
            continue
        e = np.abs(yc - yc[-1]) - band * max(abs(yc[-1] - y[k_pre, c]), floor)
        ts = float(t_event)
        if np.any(e > 0):
            j = int(np.flatnonzero(e > 0)[-1])
            ts = tc[j] + e[j] / (e[j] - e[j + 1]) * (tc[j + 1] - tc[j])
        if t[-1] - ts >= min_dwell * (t[-1] - float(t_event)):
            out[c] = ts - float(t_event)
    return out


def current_limiting(t, i_ratio, sat, t_event: float | None = None) -> dict:
    """Per converter ((nc,) arrays), after t_event (all samples if None): ``peak_i_ratio``
    max i_conv / i_max at ``t_peak_s``; ``t_above_1_s`` the time (s) with i_ratio > 1
    (:func:`time_above`); ``t_saturated_s`` the time (s) in saturation, the trapezoidal integral of
    the indicator sat > 0 (sat is clipped at 0, so interpolating it locates no crossing: a sample
    interval counts fully when saturated at both ends, half when at one)."""
    t = _time(t)
    ir = _cols("i_ratio", i_ratio, len(t))
    sa = _cols("sat", sat, len(t), ir.shape[1])
    sel = np.ones(len(t), bool) if t_event is None else _after(t, t_event)
    ts, ir, ind = t[sel], ir[sel], (sa[sel] > 0).astype(float)
    peak = _nanext(ir, np.nanmax)
    kp = np.argmax(np.where(np.isfinite(ir), ir, -np.inf), axis=0)
    return {"peak_i_ratio": peak, "t_peak_s": np.where(np.isfinite(peak), ts[kp], np.nan),
            "t_above_1_s": time_above(ts, ir, 1.0),
            "t_saturated_s": ((ind[1:] + ind[:-1]) * 0.5 * np.diff(ts)[:, None]).sum(axis=0)}


def dominant_mode(ss) -> dict:
    """The least damped mode of a :class:`~gridforming.smallsignal.SmallSignal`: the rightmost
    eigenvalue other than the rotational zero modes of islands and the structural zero modes of
    inert states (a state whose row of A is zero, e.g. the [15] relay state outside its
    hysteresis mode: its eigenvector lies on such states only).  ``eigenvalue`` lambda (1/s; the
    Im >= 0 member of a pair), ``damping_ratio`` -Re / |lambda| (NaN for a zero mode),
    ``freq_hz`` |Im| / 2 pi, ``decay_rate`` -Re (1/s, > 0: decaying), ``kind``, ``index`` in
    ``ss`` and ``inert_modes`` (how many structural zero modes were left out)."""
    A = np.asarray(ss.lin.A)
    inert = np.all(A == 0.0, axis=1)
    skip = []
    for i, kind in enumerate(ss.kind):
        if kind == "zero" and inert.any():
            phi = np.abs(ss.right[:, i])
            if phi[~inert].max(initial=0.0) <= 1e-9 * max(phi.max(), 1e-300):
                skip.append(i)
    cand = [i for i in range(ss.n) if ss.kind[i] != "rotational" and i not in skip]
    if not cand:
        raise InputError("the system has no mode other than rotational and inert ones")
    i = cand[int(np.argmax(ss.real[cand]))]
    lam = complex(ss.eigenvalues[i])
    return {"eigenvalue": complex(lam.real, abs(lam.imag)), "damping_ratio": float(ss.damping[i]),
            "freq_hz": abs(lam.imag) / (2 * np.pi), "decay_rate": -lam.real, "kind": ss.kind[i],
            "index": i, "inert_modes": len(skip)}
