"""Converter fidelity: the inner layer between an outer loop and the network (docs/model.md 3).

A converter is composed as in PowerSimulationsDynamics.jl: outer control (a registry
controller: PH-LVOC, dVOC, [15]) -> inner control -> filter -> port.  The assembler sees only
the port (v, i): v the voltage of the node behind the coupling impedance z_c (states 0, 1 of the
converter) and i the current leaving it into z_c (converter pu).  Modes (column ``I_MODE``):

``ideal`` (M_IDEAL)
    The outer loop's voltage is the port voltage (the paper's assumption); no inner states.
``ideal`` + virtual impedance (M_IDEAL_VI)
    The port voltage follows v* = v_o - Z_v(|i|) i with a first-order lag ``tau_v`` (the
    bandwidth of the inner voltage tracking), dv/dt = (v* - v) / tau_v; v_o is the outer loop's
    voltage.  The lag removes the algebraic loop v <-> i the virtual impedance would close
    through the algebraic network.  States: v (port), then the outer states.
``lc`` (M_LC): LC filter with cascaded dq voltage and current PI loops (Pogaku, Prodanovic,
    Green, "Modeling, analysis and testing of autonomous operation of an inverter-based
    microgrid", IEEE Trans. Power Electron. 22(2), 2007, eqs. 8-14), in per unit on the
    converter rating, time in s, frame rotating at w0:

        v*    = v_o - Z_v(|i_o|) i_o                  (virtual impedance, if enabled)
        u     = F i_o + j b_f v_c + kp_v (v* - v_c) + ki_v xi       (voltage PI, feed-forward F,
                                                                     decoupling j b_f v_c)
        i_L*  = sat(u) = u min(1, i_max / |u|)        (circular saturation, if enabled)
        dxi/dt = (v* - v_c) + (i_L* - u) / kp_v       (back-calculation anti-windup, T_t = kp/ki)
        e     = F_v v_c + j l_f i_L + kp_i (i_L* - i_L) + ki_i gamma   (current PI, decoupling
                                                                        j l_f i_L, voltage
                                                                        feed-forward F_v)
        dgamma/dt = i_L* - i_L
        (l_f / w0) di_L/dt = e - v_c - (r_f + j l_f) i_L              (filter inductor)
        (b_f / w0) dv_c/dt = i_L - i_o - j b_f v_c                    (filter capacitor)

    The bridge is averaged (e = its reference, no PWM delay, no DC link).  The port voltage is
    v_c.  States: v_c, i_L, gamma, xi, then the outer states (the first two are v_o).
``lc`` for [15] (M_LC_CUR): the auxiliary current loop of docs/model.md 3.3.  The capacitor voltage
    *is* the oscillator state; the outer loop's right-hand side is the desired dv_c/dt and

        i_L* = sat(i_o + j b_f v_c + (b_f / w0) (desired dv_c/dt))

    is tracked by the same current PI (no voltage loop), by default with the capacitor-voltage
    feed-forward F_v = 1: without it the integrator alone must produce the rotating bridge
    voltage, and its lag (about dw / ki_i of the current, times w0 / b_f on dv_c/dt) slowed the
    P step of paper-smib by ~20 %.  Nothing corrects v_c towards a reference here, so any
    current-tracking error integrates into v_c.  States: the outer states (v_c, s_Q), then i_L,
    gamma.

Steady state of ``lc``: v_c = v* (voltage integral), i_L = i_L* = i_o + j b_f v_c (the
capacitor current), e = v_c + (r_f + j l_f) i_L (the filter's drop), gamma =
((1 - F_v) v_c + r_f i_L) / ki_i, xi = (1 - F) i_o / ki_v; so the port equilibrium equals
the ``ideal`` one and only the bridge quantities (i_L, e) differ (:func:`steady_state`).

Virtual impedance (Paquette, Divan, "Virtual impedance current limiting for inverters in
microgrids with synchronous generators", IEEE Trans. Ind. Appl. 51(2), 2015): above the
threshold i_th, Z_v = k_vi (|i| - i_th) (1 + j sigma_vi), sigma_vi = X_v / R_v.  The default
k_vi makes |Z_v| limit a bolted fault at the converter's own port to i_max from |v*| = v_ref:
k_vi = v_ref / (i_max (i_max - i_th) sqrt(1 + sigma_vi^2)).

Defaults are Pogaku et al. 2007 (Table I: 10 kVA, 381 V, 50 Hz; L_f 1.35 mH, R_f 0.1 ohm,
C_f 50 uF, K_pv 0.05, K_iv 390, F 0.75, K_pc 10.5, K_ic 16e3) converted to per unit on
Z_b = 14.52 ohm: l_f = 0.0292, r_f = 0.0069, b_f = 0.228, kp_v = 0.726, ki_v = 5663 1/s,
kp_i = 0.723, ki_i = 1102 1/s.  i_max = 1.2 pu (an assumption).

Parameters sit in columns ``ICOL0 + I_*`` of each converter's parameter row (after the outer
controller's columns), so sweeps never recompile.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from .controllers.base import Param, validated
from .errors import InputError

FIDELITIES = ("ideal", "lc")
LIMITERS = ("none", "saturation", "virtual-impedance", "saturation+virtual-impedance")

_ZB = 3 * 220.0**2 / 10e3  # Pogaku et al. 2007: 10 kVA, 220 V phase (rms)
_W = 2 * np.pi * 50.0

PARAMS = (
    Param("l_f", "pu (converter rating)", round(_W * 1.35e-3 / _ZB, 5),
          "filter inductor reactance at w0 (Pogaku 2007)", ">0"),
    Param("r_f", "pu (converter rating)", round(0.1 / _ZB, 5), "filter inductor resistance", ">=0"),
    Param("b_f", "pu (converter rating)", round(_W * 50e-6 * _ZB, 5),
          "filter capacitor susceptance at w0 (Pogaku 2007)", ">0"),
    Param("kp_v", "pu", round(0.05 * _ZB, 4), "voltage-loop proportional gain", ">=0"),
    Param("ki_v", "1/s (pu)", round(390 * _ZB, 1), "voltage-loop integral gain", ">0"),
    Param("kp_i", "pu", round(10.5 / _ZB, 4), "current-loop proportional gain", ">0"),
    Param("ki_i", "1/s (pu)", round(16e3 / _ZB, 1), "current-loop integral gain", ">0"),
    Param("ff_i", "-", 0.75, "output-current feed-forward F of the voltage loop", ">=0"),
    Param("ff_v", "-", None, "capacitor-voltage feed-forward of the current loop (default: 0 as in "
          "Pogaku 2007 for the cascaded loops, 1 for [15]'s auxiliary current loop)", ">=0"),
    Param("i_max", "pu (converter rating)", 1.2, "converter current limit (bridge current for lc)",
          ">0"),
    Param("limiter", "-", "none", "current limiter", "|".join(LIMITERS)),
    Param("i_th", "pu (converter rating)", 1.0, "virtual-impedance threshold current", ">=0"),
    Param("sigma_vi", "-", 5.0, "virtual-impedance X/R ratio", ">=0"),
    Param("k_vi", "pu impedance per pu current", None,
          "virtual-impedance slope (default: limits a bolted port fault to i_max)", ">0"),
    Param("tau_v", "s", 1e-3, "voltage-tracking lag of an ideal converter with virtual impedance",
          ">0"),
    Param("tau_vi", "s", 0.0, "low-pass time constant of the output current the virtual impedance "
          "acts on (0: the instantaneous current; > 0 adds the filter states ivi_d, ivi_q)", ">=0"),
)
NAMES = {p.name for p in PARAMS}

ICOL0 = 16  # first inner column of a parameter row (every outer controller has NCOL <= ICOL0)
(I_MODE, I_LF, I_RF, I_BF, I_KPV, I_KIV, I_KPI, I_KII, I_FFI, I_FFV, I_IMAX, I_SAT, I_VI, I_ITH,
 I_XR, I_KVI, I_TAUV, I_NO, I_W0, I_TAUI) = range(20)
NI = 20
M_IDEAL, M_IDEAL_VI, M_LC, M_LC_CUR = 0, 1, 2, 3
N_INNER = {M_IDEAL: 0, M_IDEAL_VI: 2, M_LC: 8, M_LC_CUR: 4}
INNER_NAMES = {M_IDEAL: (), M_IDEAL_VI: ("v_d", "v_q"),
               M_LC: ("v_d", "v_q", "iL_d", "iL_q", "gi_d", "gi_q", "xv_d", "xv_q"),
               M_LC_CUR: ("iL_d", "iL_q", "gi_d", "gi_q")}
INNER_UNITS = {M_IDEAL: (), M_IDEAL_VI: ("pu", "pu"),
               M_LC: ("pu", "pu", "pu", "pu", "pu s", "pu s", "pu s", "pu s"),
               M_LC_CUR: ("pu", "pu", "pu s", "pu s")}


def mode_of(fidelity: str, outer, limiter: str) -> int:
    """The inner mode for a fidelity, an outer controller module and a limiter."""
    vi = "virtual-impedance" in limiter
    if fidelity == "ideal":
        if "saturation" in limiter:
            raise InputError(f'limiter "{limiter}" needs the lc fidelity (an ideal converter has no '
                             'current reference to saturate); use "virtual-impedance"')
        return M_IDEAL_VI if vi else M_IDEAL
    if getattr(outer, "DRIVES", "voltage") == "dvdt":
        if vi:
            raise InputError(f'controller "{outer.NAME}" at the lc fidelity sets the capacitor dv/dt '
                             'directly (no voltage reference for a virtual impedance); use '
                             'limiter="saturation"')
        return M_LC_CUR
    return M_LC


VI_NAMES = ("ivi_d", "ivi_q")  # the low-passed output current the virtual impedance acts on


def state_names(mode: int, outer, vi: bool = False) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """Names and units of a converter's states in the composite layout: inner, outer, then (with
    the virtual impedance) its filtered current."""
    on, ou = tuple(outer.STATES), tuple(outer.STATE_UNITS)
    if mode == M_IDEAL:
        return on, ou
    if mode == M_LC_CUR:
        return on + INNER_NAMES[mode], ou + INNER_UNITS[mode]
    ref = ("vo_d", "vo_q") + on[2:]
    if vi:
        return INNER_NAMES[mode] + ref + VI_NAMES, INNER_UNITS[mode] + ou + ("pu", "pu")
    return INNER_NAMES[mode] + ref, INNER_UNITS[mode] + ou


def outer_shift(mode: int) -> int:
    """Position of the outer states within the converter's states."""
    return 0 if mode in (M_IDEAL, M_LC_CUR) else N_INNER[mode]


def setup(case, idx: np.ndarray, values: dict, mode: int, n_outer: int, v: np.ndarray) -> np.ndarray:
    """Inner parameter columns (NI) of converters ``idx`` (validated)."""
    vals = validated(PARAMS, values, case.converters.names[idx[0]])
    rows = np.zeros((len(idx), NI))
    rows[:, I_MODE] = mode
    for name, col in (("l_f", I_LF), ("r_f", I_RF), ("b_f", I_BF), ("kp_v", I_KPV), ("ki_v", I_KIV),
                      ("kp_i", I_KPI), ("ki_i", I_KII), ("ff_i", I_FFI),
                      ("i_max", I_IMAX), ("i_th", I_ITH), ("sigma_vi", I_XR), ("tau_v", I_TAUV),
                      ("tau_vi", I_TAUI)):
        rows[:, col] = vals[name]
    rows[:, I_FFV] = (1.0 if mode == M_LC_CUR else 0.0) if vals["ff_v"] is None else vals["ff_v"]
    lim = vals["limiter"]
    rows[:, I_SAT] = 1.0 if "saturation" in lim else 0.0
    rows[:, I_VI] = 1.0 if "virtual-impedance" in lim else 0.0
    name = case.converters.names[idx[0]]
    if vals["tau_vi"] > 0 and not rows[0, I_VI]:
        raise InputError(f'converter "{name}": tau_vi filters the current of the virtual-impedance '
                         f'limiter, which limiter "{lim}" does not have; got tau_vi = {vals["tau_vi"]}')
    if rows[0, I_VI] and vals["i_th"] >= vals["i_max"]:
        raise InputError(f'converter "{name}": i_th must be < i_max for the virtual-impedance limiter, '
                         f'got i_th = {vals["i_th"]}, i_max = {vals["i_max"]}')
    if mode == M_LC and vals["kp_v"] == 0 and rows[0, I_SAT]:
        raise InputError(f'converter "{name}": kp_v must be > 0 with the saturation limiter (the '
                         "anti-windup gain is 1/kp_v), got 0")
    if vals["k_vi"] is None:
        rows[:, I_KVI] = np.abs(v) / (vals["i_max"] * max(vals["i_max"] - vals["i_th"], 1e-12)
                                      * np.sqrt(1 + vals["sigma_vi"] ** 2))
    else:
        rows[:, I_KVI] = vals["k_vi"]
    rows[:, I_NO] = n_outer
    rows[:, I_W0] = case.w0
    return rows


def steady_state(row: np.ndarray, v: complex, i: complex) -> dict:
    """Inner states and bridge quantities at an equilibrium with port (v, i) (converter pu).

    v_o is the outer voltage giving v_c = v: v_o = v + Z_v(|i|) i.  Closed forms of the module
    docstring (docs/model.md 3, ``lc``)."""
    r = row[ICOL0:]
    mode = int(r[I_MODE])
    zv = _zv_py(r, i)
    out = {"v_o": v + zv * i, "i_L": i, "e": v, "gamma": 0j, "xi": 0j}
    if mode in (M_LC, M_LC_CUR):
        iL = i + 1j * r[I_BF] * v
        e = v + (r[I_RF] + 1j * r[I_LF]) * iL
        out.update(i_L=iL, e=e, gamma=((1 - r[I_FFV]) * v + r[I_RF] * iL) / r[I_KII],
                   xi=(1 - r[I_FFI]) * i / r[I_KIV])
        if mode == M_LC_CUR:
            out["v_o"] = v
    return out


def has_vi_filter(P: np.ndarray):
    """True if the converter (parameter row; for a 2-D array, per row) carries the virtual
    impedance's current filter states: the limiter is on and tau_vi > 0."""
    P = np.asarray(P)
    f = (P[..., ICOL0 + I_VI] != 0) & (P[..., ICOL0 + I_TAUI] > 0)
    return bool(f) if f.ndim == 0 else f


def _zv_py(r, i: complex) -> complex:
    if not r[I_VI]:
        return 0j
    a = abs(i)
    return r[I_KVI] * max(a - r[I_ITH], 0.0) * (1 + 1j * r[I_XR])


def initial_states(row: np.ndarray, v: complex, i: complex, n_outer: int, x_outer: np.ndarray) -> np.ndarray:
    """The full state vector of one converter at the equilibrium (v, i), given the outer states."""
    r = row[ICOL0:]
    mode = int(r[I_MODE])
    ss = steady_state(row, v, i)
    xo = np.array(x_outer, float)
    if mode == M_IDEAL:
        return xo
    if mode == M_LC_CUR:
        xo[0], xo[1] = v.real, v.imag
        return np.concatenate([xo, [ss["i_L"].real, ss["i_L"].imag, ss["gamma"].real,
                                    ss["gamma"].imag]])
    xo[0], xo[1] = ss["v_o"].real, ss["v_o"].imag
    tail = [i.real, i.imag] if has_vi_filter(row) else []  # the filtered current equals i at rest
    if mode == M_IDEAL_VI:
        return np.concatenate([[v.real, v.imag], xo, tail])
    return np.concatenate([[v.real, v.imag, ss["i_L"].real, ss["i_L"].imag, ss["gamma"].real,
                            ss["gamma"].imag, ss["xi"].real, ss["xi"].imag], xo, tail])


# ---------------------------------------------------------------------------
# compiled kernels (called by gridforming.converter for the converters of a group)
# ---------------------------------------------------------------------------


@nb.njit(cache=True, nogil=True)
def _zv(r0, P, kk, ix, iy):
    """Virtual impedance Z_v (real, imag) at the current (ix, iy) and its magnitude factor."""
    if P[kk, r0 + I_VI] == 0.0:
        return 0.0, 0.0, 0.0, 0.0
    a = np.sqrt(ix * ix + iy * iy)
    d = a - P[kk, r0 + I_ITH]
    if d <= 0.0:
        return 0.0, 0.0, a, 0.0
    k = P[kk, r0 + I_KVI]
    return k * d, k * d * P[kk, r0 + I_XR], a, k


@nb.njit(cache=True, nogil=True, inline="always")
def _sat(P, kk, ux, uy):
    """Circular saturation of (ux, uy) at i_max (if enabled): (sx, sy, scale)."""
    if P[kk, ICOL0 + I_SAT] == 0.0:
        return ux, uy, 1.0
    imax = P[kk, ICOL0 + I_IMAX]
    a = np.sqrt(ux * ux + uy * uy)
    if a <= imax:
        return ux, uy, 1.0
    s = imax / a
    return ux * s, uy * s, s


@nb.njit(cache=True, nogil=True)
def fill_outer_voltage(x, idx, off, ooff, vo):
    """vo[k] = the outer loop's voltage (its first two states)."""
    for n in range(len(idx)):
        kk = idx[n]
        o = ooff[kk]
        vo[kk] = x[o] + 1j * x[o + 1]


@nb.njit(cache=True, nogil=True, inline="always")
def _vi_pos(P, kk, o, sh):
    """Position of the filtered current i_f (after the sh inner and the outer states)."""
    return o + sh + int(P[kk, ICOL0 + I_NO])


@nb.njit(cache=True, nogil=True, inline="always")
def _filtered(P, kk):
    """Compiled :func:`has_vi_filter` for converter kk."""
    return P[kk, ICOL0 + I_VI] != 0.0 and P[kk, ICOL0 + I_TAUI] > 0.0


@nb.njit(cache=True, nogil=True, inline="always")
def _vi_current(P, kk, x, pf, ix, iy):
    """The current the virtual impedance acts on: i_f (states at pf) if the filter exists (virtual
    impedance on and tau_vi > 0), else i."""
    if _filtered(P, kk):
        return x[pf], x[pf + 1]
    return ix, iy


@nb.njit(cache=True, nogil=True)
def _vi_drop(P, kk, x, pf, ix, iy):
    """The virtual-impedance drop Z_v(|i_v|) i_v, i_v = :func:`_vi_current` (0 without the limiter)."""
    if P[kk, ICOL0 + I_VI] == 0.0:
        return 0.0, 0.0
    fx, fy = _vi_current(P, kk, x, pf, ix, iy)
    zr, zx, _, _ = _zv(ICOL0, P, kk, fx, fy)
    return zr * fx - zx * fy, zr * fy + zx * fx


@nb.njit(cache=True, nogil=True)
def _vi_filter_rows(P, kk, x, dx, pf, ix, iy):
    """tau_vi di_f/dt = i - i_f (rows present only with the virtual impedance and tau_vi > 0)."""
    if _filtered(P, kk):
        tf = P[kk, ICOL0 + I_TAUI]
        dx[pf] = (ix - x[pf]) / tf
        dx[pf + 1] = (iy - x[pf + 1]) / tf


@nb.njit(cache=True, nogil=True)
def _lc_refs(P, kk, x, o, v, i):
    """M_LC: the voltage reference v* = v_o - Z_v(|i_v|) i_v and the unsaturated current reference u."""
    r0 = ICOL0
    ix = i[kk].real
    iy = i[kk].imag
    dvx, dvy = _vi_drop(P, kk, x, _vi_pos(P, kk, o, 8), ix, iy)
    sx = x[o + 8] - dvx
    sy = x[o + 9] - dvy
    bf = P[kk, r0 + I_BF]
    kpv = P[kk, r0 + I_KPV]
    kiv = P[kk, r0 + I_KIV]
    ff = P[kk, r0 + I_FFI]
    vcx = v[kk].real
    vcy = v[kk].imag
    ux = ff * ix - bf * vcy + kpv * (sx - vcx) + kiv * x[o + 6]
    uy = ff * iy + bf * vcx + kpv * (sy - vcy) + kiv * x[o + 7]
    return sx, sy, ux, uy


@nb.njit(cache=True, nogil=True, inline="always")
def _cur_ref(P, kk, v, i, fx, fy):
    """M_LC_CUR: the unsaturated current reference i_o + j b_f v_c + (b_f / w0) f."""
    bf = P[kk, ICOL0 + I_BF]
    c = bf / P[kk, ICOL0 + I_W0]
    return i[kk].real - bf * v[kk].imag + c * fx, i[kk].imag + bf * v[kk].real + c * fy


@nb.njit(cache=True, nogil=True)
def rhs(mode, x, dx, idx, off, P, v, i):
    """Inner/filter rows after the outer rows were written (see the module docstring)."""
    r0 = ICOL0
    for n in range(len(idx)):
        kk = idx[n]
        o = off[kk]
        ix = i[kk].real
        iy = i[kk].imag
        vcx = v[kk].real
        vcy = v[kk].imag
        if mode == M_IDEAL_VI:
            pf = _vi_pos(P, kk, o, 2)
            dvx, dvy = _vi_drop(P, kk, x, pf, ix, iy)
            tau = P[kk, r0 + I_TAUV]
            dx[o] = (x[o + 2] - dvx - vcx) / tau
            dx[o + 1] = (x[o + 3] - dvy - vcy) / tau
            _vi_filter_rows(P, kk, x, dx, pf, ix, iy)
            continue
        lf = P[kk, r0 + I_LF]
        rf = P[kk, r0 + I_RF]
        bf = P[kk, r0 + I_BF]
        w0 = P[kk, r0 + I_W0]
        kpi = P[kk, r0 + I_KPI]
        kii = P[kk, r0 + I_KII]
        ffv = P[kk, r0 + I_FFV]
        if mode == M_LC:
            pl = o + 2
            sx, sy, ux, uy = _lc_refs(P, kk, x, o, v, i)
            evx = sx - vcx
            evy = sy - vcy
            kpv = P[kk, r0 + I_KPV]
            isx, isy, _ = _sat(P, kk, ux, uy)
            if kpv > 0.0:
                dx[o + 6] = evx + (isx - ux) / kpv
                dx[o + 7] = evy + (isy - uy) / kpv
            else:
                dx[o + 6] = evx
                dx[o + 7] = evy
            _vi_filter_rows(P, kk, x, dx, _vi_pos(P, kk, o, 8), ix, iy)
        else:  # M_LC_CUR: dx[o], dx[o+1] hold the desired dv_c/dt from the outer loop
            pl = o + int(P[kk, r0 + I_NO])
            ux, uy = _cur_ref(P, kk, v, i, dx[o], dx[o + 1])
            isx, isy, _ = _sat(P, kk, ux, uy)
        ilx = x[pl]
        ily = x[pl + 1]
        # current loop and filter
        dx[pl + 2] = isx - ilx
        dx[pl + 3] = isy - ily
        a = w0 / lf
        dx[pl] = a * ((ffv - 1.0) * vcx + kpi * (isx - ilx) + kii * x[pl + 2] - rf * ilx)
        dx[pl + 1] = a * ((ffv - 1.0) * vcy + kpi * (isy - ily) + kii * x[pl + 3] - rf * ily)
        b = w0 / bf
        dx[o] = b * (ilx - ix) + w0 * vcy
        dx[o + 1] = b * (ily - iy) - w0 * vcx


@nb.njit(cache=True, nogil=True)
def signals(x, off, P, v, i, dxo, out_row):
    """Bridge current |i_conv|, |i_conv| / i_max, saturation activity 1 - i_max/|u| (0 when
    inactive) and |Z_v| per converter into out_row[0..3, k].  ``dxo``: the outer rows'
    derivative (needed for M_LC_CUR's reference)."""
    r0 = ICOL0
    for kk in range(len(off)):
        o = off[kk]
        mode = P[kk, r0 + I_MODE]
        ix = i[kk].real
        iy = i[kk].imag
        zr, zx = 0.0, 0.0
        if P[kk, r0 + I_VI] != 0.0:
            ivx, ivy = _vi_current(P, kk, x, _vi_pos(P, kk, o, 2 if mode == M_IDEAL_VI else 8), ix, iy)
            zr, zx, _, _ = _zv(r0, P, kk, ivx, ivy)
        ic = np.sqrt(ix * ix + iy * iy)
        sat = 0.0
        if mode == M_LC or mode == M_LC_CUR:
            if mode == M_LC:
                pl = o + 2
                _, _, ux, uy = _lc_refs(P, kk, x, o, v, i)
            else:
                pl = o + int(P[kk, r0 + I_NO])
                ux, uy = _cur_ref(P, kk, v, i, dxo[o], dxo[o + 1])
            ic = np.sqrt(x[pl] ** 2 + x[pl + 1] ** 2)
            _, _, s = _sat(P, kk, ux, uy)
            sat = 1.0 - s
        out_row[0, kk] = ic
        out_row[1, kk] = ic / P[kk, r0 + I_IMAX]
        out_row[2, kk] = sat
        out_row[3, kk] = np.sqrt(zr * zr + zx * zx)
