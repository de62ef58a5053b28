"""Droop: P-f and Q-V droop with first-order power-measurement filters, the reference baseline.

Pogaku, Prodanovic, Green, "Modeling, analysis and testing of autonomous operation of an
inverter-based microgrid", IEEE Trans. Power Electron. 22(2), 2007, eqs. (1)-(3): the measured
powers pass a low-pass filter of cut-off w_c, the frequency and the voltage magnitude follow
the filtered powers,

    dp_m/dt = w_c (P - p_m),        dq_m/dt = w_c (Q - q_m),
    f - f0  = -m_p (p_m - P_ref)    (Hz; w - w0 = 2 pi (f - f0)),
    |v|     = E = v_ref - n_q (q_m - Q_ref),

with P + jQ = v conj(i) the converter's own port power (generator convention, pu on its
rating).  In the frame rotating at w0 the outer voltage v = |v| e^{j theta} (states ``v_d``,
``v_q``) moves as

    dv/dt = (w - w0) J v + (d|v|/dt) v / |v|,
    d|v|/dt = w_c (v_ref - n_q (Q - Q_ref) - |v|)                       (docs/model.md 3.4).

The second line is the Q filter written for |v| itself: on the manifold |v| = E(q_m) it is
exactly -n_q dq_m/dt, and off it |v| - E decays at the rate w_c, so q_m is not a separate state.
States: ``v_d``, ``v_q``, ``p_m`` (the filtered active power, pu).

Steady state: every converter of an island at one frequency f_s obeys the static droop law
f0 - f_s = m_p (P - P_ref), so a load change is shared in proportion to 1 / m_p; |v| =
v_ref - n_q (Q - Q_ref).  With the dispatch as references (the default) the dispatch is an
equilibrium.

Defaults: Pogaku et al. 2007, Table I (10 kVA, 381 V line-to-line, 50 Hz): m = 9.4e-5 rad/s
per W, n = 1.3e-3 V per var, w_c = 31.41 rad/s; in pu on the rating m_p = 9.4e-5 * 1e4 / 2 pi
= 0.1496 Hz per pu and n_q = 1.3e-3 * 1e4 / 381 = 0.0341 pu per pu.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from .base import Param, reference_setpoint, validated

NAME = "droop"
STATES = ("v_d", "v_q", "p_m")
STATE_UNITS = ("pu", "pu", "pu")

_S_POGAKU = 10e3  # W, var
_V_POGAKU = 381.0  # V
PARAMS = (
    Param("m_p", "Hz/pu", round(9.4e-5 * _S_POGAKU / (2 * np.pi), 5),
          "P-f droop slope: f0 - f = m_p (p_m - P_ref) (Pogaku 2007)", ">0"),
    Param("n_q", "pu/pu", round(1.3e-3 * _S_POGAKU / _V_POGAKU, 5),
          "Q-V droop slope: |v| = v_ref - n_q (q_m - Q_ref) (Pogaku 2007)", ">=0"),
    Param("w_c", "rad/s", 31.41, "cut-off of the power-measurement filters (Pogaku 2007)", ">0"),
    Param("P_ref", "pu (converter rating)", None, "active-power set-point (default: dispatch)"),
    Param("Q_ref", "pu (converter rating)", None, "reactive-power set-point (default: dispatch)"),
    Param("v_ref", "pu", None, "voltage magnitude at Q = Q_ref (default: dispatch |v|)", ">0"),
)

C_MP, C_NQ, C_WC, C_P, C_Q, C_V, C_CP = range(7)
NCOL = 7  # C_CP = 2 pi m_p (rad/s per pu), derived


def setup(case, idx: np.ndarray, values: dict, s_pu: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Parameter rows of converters ``idx`` (validated; the dispatch fills missing set-points)."""
    vals = validated(PARAMS, values, case.converters.names[idx[0]])
    rows = np.zeros((len(idx), NCOL))
    rows[:, C_MP] = vals["m_p"]
    rows[:, C_NQ] = vals["n_q"]
    rows[:, C_WC] = vals["w_c"]
    rows[:, C_P] = s_pu.real if vals["P_ref"] is None else vals["P_ref"]
    rows[:, C_Q] = s_pu.imag if vals["Q_ref"] is None else vals["Q_ref"]
    rows[:, C_V] = np.abs(v) if vals["v_ref"] is None else vals["v_ref"]
    rows[:, C_CP] = 2 * np.pi * rows[:, C_MP]
    return rows


def initial_states(rows: np.ndarray, v: np.ndarray, i: np.ndarray) -> np.ndarray:
    """At an equilibrium the filtered power equals the port power P = Re(v conj(i))."""
    x = np.zeros((len(rows), 3))
    x[:, 0] = np.real(v)
    x[:, 1] = np.imag(v)
    x[:, 2] = np.real(v * np.conj(i))
    return x


setpoint = reference_setpoint(
    C_P, C_Q, C_V, doc="New parameter row after a set-point change: P_ref, Q_ref, v_ref "
    "(docs/model.md 5); the droop slopes and the filter are unchanged.")


@nb.njit(cache=True, nogil=True, error_model="numpy")
def rhs(x, dx, idx, off, v, i, w, P):
    for n in range(len(idx)):
        kk = idx[n]
        o = off[kk]
        row = P[kk]
        vx = v[kk].real
        vy = v[kk].imag
        ix = i[kk].real
        iy = i[kk].imag
        wc = row[C_WC]
        rho = np.sqrt(vx * vx + vy * vy)
        p = vx * ix + vy * iy
        q = vy * ix - vx * iy
        dw = -row[C_CP] * (x[o + 2] - row[C_P])
        g = wc * ((row[C_V] - row[C_NQ] * (q - row[C_Q])) / rho - 1.0)  # (d|v|/dt) / |v|
        dx[o] = -dw * vy + g * vx
        dx[o + 1] = dw * vx + g * vy
        dx[o + 2] = wc * (p - x[o + 2])


@nb.njit(cache=True, nogil=True, error_model="numpy")
def jac(x, idx, off, v, i, w, P, Fv, Fi, Fw, Gv, Gi):
    """2x2 blocks of the voltage rows (dF/dv at fixed i and p_m, dF/di)."""
    for n in range(len(idx)):
        kk = idx[n]
        o = off[kk]
        row = P[kk]
        vx = v[kk].real
        vy = v[kk].imag
        ix = i[kk].real
        iy = i[kk].imag
        wc = row[C_WC]
        nq = row[C_NQ]
        r2 = vx * vx + vy * vy
        rho = np.sqrt(r2)
        q = vy * ix - vx * iy
        a = row[C_V] - nq * (q - row[C_Q])
        dw = -row[C_CP] * (x[o + 2] - row[C_P])
        g = wc * (a / rho - 1.0)
        # g = wc (a / rho - 1), a = v_ref - n_q (Q - Q_ref), Q = vy ix - vx iy
        gvx = wc * (nq * iy / rho - a * vx / (rho * r2))
        gvy = wc * (-nq * ix / rho - a * vy / (rho * r2))
        gix = -wc * nq * vy / rho
        giy = wc * nq * vx / rho
        Fv[kk, 0, 0] = g + vx * gvx
        Fv[kk, 0, 1] = -dw + vx * gvy
        Fv[kk, 1, 0] = dw + vy * gvx
        Fv[kk, 1, 1] = g + vy * gvy
        Fi[kk, 0, 0] = vx * gix
        Fi[kk, 0, 1] = vx * giy
        Fi[kk, 1, 0] = vy * gix
        Fi[kk, 1, 1] = vy * giy
        Fw[kk] = 0.0
        Gv[kk] = 0.0
        Gi[kk] = 0.0


@nb.njit(cache=True, nogil=True, error_model="numpy")
def jac_extra(x, idx, off, v, i, P, Jxx, Jxi):
    """Rows and columns of p_m (state 2) in the full blocks."""
    for n in range(len(idx)):
        kk = idx[n]
        row = P[kk]
        vx = v[kk].real
        vy = v[kk].imag
        cp = row[C_CP]
        wc = row[C_WC]
        Jxx[kk, 0, 2] = cp * vy  # d(-dw vy)/dp_m, dw = -cp (p_m - P_ref)
        Jxx[kk, 1, 2] = -cp * vx
        Jxx[kk, 2, 0] = wc * i[kk].real  # dP/dv at fixed i
        Jxx[kk, 2, 1] = wc * i[kk].imag
        Jxx[kk, 2, 2] = -wc
        Jxi[kk, 2, 0] = wc * vx
        Jxi[kk, 2, 1] = wc * vy


@nb.njit(cache=True, nogil=True, error_model="numpy")
def energy(idx, v, i, P, out):
    """Droop has no storage function: NaN."""
    for n in range(len(idx)):
        out[idx[n]] = np.nan
