"""dVOC baseline: dispatchable virtual oscillator control.

Paper Section II-A, eq. (3), and its reference [2] (Colombino et al., IEEE
TAC 2019), in the frame rotating at w0 (docs/model.md 3.2):

    dv/dt = eta (K v - R(kappa) i) + alpha_d Phi(v) v,
    K = (1 / v*^2) R(kappa) [[p*, q*], [-q*, p*]],

i.e. in complex form dv/dt = eta e^{j kappa} ((p* - j q*) v / v*^2 - i)
+ alpha_d Phi(|v|) v.  Phi is ``quadratic`` (v*^2 - |v|^2) / v*^2 as in [2]
or ``linear`` (v* - |v|) / v* as in eq. (2).  With consistent set-points
(the dispatch) K v = R(kappa) i exactly, so the dispatch is an equilibrium
for any eta, alpha_d > 0.  kappa = atan(x/r) of the lines (pi/2 for
inductive networks; the default is taken from the converter's coupling
impedance when not given).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from .base import Param, reference_setpoint, validated

NAME = "dvoc"
STATES = ("v_d", "v_q")
STATE_UNITS = ("pu", "pu")

PARAMS = (
    Param("eta", "1/s", 1.4, "synchronization gain eta_d", ">0"),
    Param("alpha_d", "1/s", 5.0, "amplitude-regulation gain alpha_d", ">0"),
    Param("P_ref", "pu (converter rating)", None, "p* (default: dispatch)"),
    Param("Q_ref", "pu (converter rating)", None, "q* (default: dispatch)"),
    Param("v_ref", "pu", None, "v* (default: dispatch |v|)", ">0"),
    Param("kappa", "rad", None, "network impedance angle atan(x/r) (default: angle of z_c)"),
    Param("phi", "-", "quadratic", "amplitude regulation Phi", "quadratic|linear"),
)

C_ETA, C_AD, C_P, C_Q, C_V, C_KAPPA, C_PHI, C_COS, C_SIN = range(9)
NCOL = 9  # C_COS, C_SIN: cos/sin kappa, derived


def setup(case, idx: np.ndarray, values: dict, s_pu: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Parameter rows of converters ``idx`` (validated; dispatch fills missing set-points)."""
    vals = validated(PARAMS, values, case.converters.names[idx[0]])
    rows = np.zeros((len(idx), NCOL))
    rows[:, C_ETA] = vals["eta"]
    rows[:, C_AD] = vals["alpha_d"]
    rows[:, C_P] = s_pu.real if vals["P_ref"] is None else vals["P_ref"]
    rows[:, C_Q] = s_pu.imag if vals["Q_ref"] is None else vals["Q_ref"]
    rows[:, C_V] = np.abs(v) if vals["v_ref"] is None else vals["v_ref"]
    rows[:, C_KAPPA] = np.angle(case.converters.z[idx]) if vals["kappa"] is None else vals["kappa"]
    rows[:, C_PHI] = 0.0 if vals["phi"] == "quadratic" else 1.0
    rows[:, C_COS] = np.cos(rows[:, C_KAPPA])
    rows[:, C_SIN] = np.sin(rows[:, C_KAPPA])
    return rows


@nb.njit(cache=True, nogil=True, error_model="numpy")
def rhs(x, dx, idx, off, v, i, w, P):
    # real arithmetic: f = eta e^{j kappa} ((p - j q) v / v*^2 - i) + alpha_d Phi v
    for n in range(len(idx)):
        kk = idx[n]
        o = off[kk]
        row = P[kk]
        vx = v[kk].real
        vy = v[kk].imag
        vs = row[C_V]
        iv2 = 1.0 / (vs * vs)
        p = row[C_P] * iv2
        q = row[C_Q] * iv2
        # (p - jq) v - i
        ax = p * vx + q * vy - i[kk].real
        ay = p * vy - q * vx - i[kk].imag
        ec = row[C_ETA] * row[C_COS]
        es = row[C_ETA] * row[C_SIN]
        r2 = vx * vx + vy * vy
        if row[C_PHI] == 0.0:
            phi = 1.0 - r2 * iv2
        else:
            phi = 1.0 - np.sqrt(r2) / vs
        ad = row[C_AD] * phi
        dx[o] = ec * ax - es * ay + ad * vx
        dx[o + 1] = es * ax + ec * ay + ad * vy


@nb.njit(cache=True, nogil=True, error_model="numpy")
def jac(x, idx, off, v, i, w, P, Fv, Fi, Fw, Gv, Gi):
    for n in range(len(idx)):
        kk = idx[n]
        row = P[kk]
        vs = row[C_V]
        e = row[C_ETA] * (row[C_COS] + 1j * row[C_SIN])
        c = e * (row[C_P] - 1j * row[C_Q]) / (vs * vs)
        vx = v[kk].real
        vy = v[kk].imag
        rho = np.sqrt(vx * vx + vy * vy)
        if row[C_PHI] == 0.0:
            phi = (vs * vs - rho * rho) / (vs * vs)
            dpx = -2 * vx / (vs * vs)
            dpy = -2 * vy / (vs * vs)
        else:
            phi = (vs - rho) / vs
            dpx = -vx / (rho * vs)
            dpy = -vy / (rho * vs)
        ad = row[C_AD]
        Fv[kk, 0, 0] = c.real + ad * (phi + vx * dpx)
        Fv[kk, 0, 1] = -c.imag + ad * vx * dpy
        Fv[kk, 1, 0] = c.imag + ad * vy * dpx
        Fv[kk, 1, 1] = c.real + ad * (phi + vy * dpy)
        Fi[kk, 0, 0] = -e.real
        Fi[kk, 0, 1] = e.imag
        Fi[kk, 1, 0] = -e.imag
        Fi[kk, 1, 1] = -e.real
        Fw[kk] = 0.0
        Gv[kk] = 0.0
        Gi[kk] = 0.0


@nb.njit(cache=True, nogil=True, error_model="numpy")
def energy(idx, v, i, P, out):
    for n in range(len(idx)):
        out[idx[n]] = np.nan


setpoint = reference_setpoint(
    C_P, C_Q, C_V, doc="New parameter row after a set-point change: p*, q*, v* (docs/model.md 5).")
