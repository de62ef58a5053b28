"""PH Logistic-VOC: port-Hamiltonian Logistic-type virtual oscillator.

The paper, Section III (docs/model.md 3.1).  Shaped Hamiltonian, eq. (13):

    H = 1/2 rho~^2 + alpha/2 P~^2 + alpha/2 Q~^2,
    rho~ = |v| - rho_ref,  P~ = P - P_ref,  Q~ = Q - Q_ref,

and the radially gain-matched closed loop, eqs. (24)-(25):

    dv/dt = -(eta I + (k |v| / rho_ref) vhat vhat^T) grad H(v).

Gradient modes:

* ``local`` (default, decentralized): P + jQ = v conj((v - u) / z_m) with
  u = v - z_m i the voltage measured behind the model impedance z_m
  (default z_m = z_c, so u is the PCC voltage); u is held fixed when
  differentiating.  For z_m = jX this is eq. (5) with v_g -> u, and
  grad P, grad Q are eq. (15); the Hessian is eq. (21) generalized to a
  lossy z_m = 1/(g + jb): grad^2 P = 2g I, grad^2 Q = -2b I.
* ``network`` (centralized reference): P = v^T i, Q = v^T J i, the true
  functions of all converter voltages through the algebraic network; the
  gradient of H_net = sum_k H_k is formed with the network adjoint (port
  cotangent g_k = dH_k/di_k), so H_net never increases (eq. 27 for the
  network).

Units: per unit on the converter rating; time in s, so eta and k are in
1/s.  ``alpha`` is in pu, by default ``ALPHA_HAT |z_m|^2``: the paper's
design (0.04 in (kV, MW) at its tie-line reactance 0.792 pu) carried to
other model impedances so that alpha/|z_m|^2, the curvature the power
terms add to H, is the paper's (for paper-smib it is exactly 0.04 kV,MW).
``alpha_kVMW`` gives alpha in the paper's (kV, MW) units, converted with
alpha_pu = alpha_kVMW * S_rated^2 / V_base^2
(docs/model.md 1; the paper's alpha_cr = 0.0537 is about 4.06 pu).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ..errors import InputError
from .base import Param, validated

NAME = "ph-lvoc"
STATES = ("v_d", "v_q")
STATE_UNITS = ("pu", "pu")

PARAMS = (
    Param("eta", "1/s", 1.4, "gradient dissipation gain (Table II)", ">0"),
    Param("k", "1/s", 1.17, "radial dissipation gain (Table II)", ">0"),
    Param("alpha", "pu (converter rating)", None,
          "power-error weight of eq. (13) (default: ALPHA_HAT * |z_m|^2, the paper's design)", ">0"),
    Param("alpha_kVMW", "1/MW^2 * kV^2 (paper units)", None,
          "alpha in the paper's (kV, MW) units; overrides alpha", ">0"),
    Param("P_ref", "pu (converter rating)", None, "active-power set-point (default: dispatch)"),
    Param("Q_ref", "pu (converter rating)", None, "reactive-power set-point (default: dispatch)"),
    Param("rho_ref", "pu", None, "voltage-magnitude reference rho_h* (default: dispatch |v|)", ">0"),
    Param("zm_r", "pu (converter rating)", None, "model resistance of z_m (default: r_c)", ">=0"),
    Param("zm_x", "pu (converter rating)", None, "model reactance of z_m (default: x_c)", ">=0"),
    Param("gradient", "-", "local", "gradient mode", "local|network"),
)

# The paper's design weight alpha = 0.04 (kV, MW) on its 6 MVA / 0.69 kV base is 3.0246 pu at a
# tie-line reactance of 0.7918 pu.  With P, Q ~ 1/|z_m| the power terms of H scale as
# alpha / |z_m|^2, so the default alpha keeps that ratio: alpha = ALPHA_HAT |z_m|^2.
PAPER_ALPHA_PU = 0.04 * 6.0**2 / 0.69**2
PAPER_X_PU = 2 * np.pi * 50 * 0.2e-3 / (0.69**2 / 6.0)
ALPHA_HAT = PAPER_ALPHA_PU / PAPER_X_PU**2

# columns of the runtime parameter row
C_ETA, C_K, C_ALPHA, C_P, C_Q, C_RHO, C_ZR, C_ZX, C_MODE = range(9)
NCOL = 9


def setup(case, idx: np.ndarray, values: dict, s_pu: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Parameter rows of converters ``idx`` (validated; dispatch fills missing set-points)."""
    cv = case.converters
    if values.get("alpha") is not None and values.get("alpha_kVMW") is not None:
        raise InputError(f'converter "{cv.names[idx[0]]}": alpha and alpha_kVMW both given '
                         f"(alpha={values['alpha']!r} pu, alpha_kVMW={values['alpha_kVMW']!r}); "
                         "give one of them (the same weight in pu or in the paper's (kV, MW) units)")
    vals = validated(PARAMS, values, cv.names[idx[0]])
    rows = np.zeros((len(idx), NCOL))
    rows[:, C_ETA] = vals["eta"]
    rows[:, C_K] = vals["k"]
    rows[:, C_P] = s_pu.real if vals["P_ref"] is None else vals["P_ref"]
    rows[:, C_Q] = s_pu.imag if vals["Q_ref"] is None else vals["Q_ref"]
    rows[:, C_RHO] = np.abs(v) if vals["rho_ref"] is None else vals["rho_ref"]
    zc = cv.z[idx]
    rows[:, C_ZR] = zc.real if vals["zm_r"] is None else vals["zm_r"]
    rows[:, C_ZX] = zc.imag if vals["zm_x"] is None else vals["zm_x"]
    zero = (rows[:, C_ZR] == 0) & (rows[:, C_ZX] == 0)
    if np.any(zero):
        raise InputError(f'converter "{cv.names[idx[np.argmax(zero)]]}": model impedance z_m must be '
                         "nonzero, got 0")
    if vals["alpha_kVMW"] is not None:
        vb = case.buses.vn_kv[cv.bus[idx]]
        rows[:, C_ALPHA] = vals["alpha_kVMW"] * cv.s_mva[idx] ** 2 / vb**2
    elif vals["alpha"] is not None:
        rows[:, C_ALPHA] = vals["alpha"]
    else:
        rows[:, C_ALPHA] = ALPHA_HAT * (rows[:, C_ZR] ** 2 + rows[:, C_ZX] ** 2)
    rows[:, C_MODE] = 0.0 if vals["gradient"] == "local" else 1.0
    return rows


def needs_adjoint(row: np.ndarray) -> bool:
    return bool(row[C_MODE] == 1.0)


def model_impedance(row: np.ndarray, z_c: complex) -> complex:
    """z_m: the impedance behind which the local model measures u (default z_c)."""
    return complex(row[C_ZR], row[C_ZX])


# ---------------------------------------------------------------------------
# compiled kernels
# ---------------------------------------------------------------------------


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _local_pq(vx, vy, ix, iy, zr, zx):
    """Local model: P, Q, grad P, grad Q (w.r.t. v, u fixed), u, (g, b) of y_m."""
    ux = vx - (zr * ix - zx * iy)
    uy = vy - (zr * iy + zx * ix)
    den = zr * zr + zx * zx
    g = zr / den
    b = -zx / den
    r2 = vx * vx + vy * vy
    a = vx * ux + vy * uy
    c = vy * ux - vx * uy
    P = g * (r2 - a) - b * c
    Q = -b * (r2 - a) - g * c
    # J u = (-uy, ux)
    gPx = g * (2 * vx - ux) + b * uy
    gPy = g * (2 * vy - uy) - b * ux
    gQx = -b * (2 * vx - ux) + g * uy
    gQy = -b * (2 * vy - uy) - g * ux
    return P, Q, gPx, gPy, gQx, gQy, ux, uy, g, b


@nb.njit(cache=True, nogil=True, error_model="numpy")
def rhs(x, dx, idx, off, v, i, w, P):
    for n in range(len(idx)):
        kk = idx[n]
        o = off[kk]
        vx = v[kk].real
        vy = v[kk].imag
        ix = i[kk].real
        iy = i[kk].imag
        row = P[kk]
        eta = row[C_ETA]
        kr = row[C_K]
        al = row[C_ALPHA]
        rr = row[C_RHO]
        rho = np.sqrt(vx * vx + vy * vy)
        rt = rho - rr
        if row[C_MODE] == 0.0:
            Pv, Qv, gPx, gPy, gQx, gQy, ux, uy, g, b = _local_pq(vx, vy, ix, iy, row[C_ZR], row[C_ZX])
            Pt = Pv - row[C_P]
            Qt = Qv - row[C_Q]
            gx = rt * vx / rho + al * (Pt * gPx + Qt * gQx)
            gy = rt * vy / rho + al * (Pt * gPy + Qt * gQy)
        else:
            Pv = vx * ix + vy * iy
            Qv = vy * ix - vx * iy
            Pt = Pv - row[C_P]
            Qt = Qv - row[C_Q]
            # a = rho~ vhat + al Pt i + al Qt J i ; J i = (-iy, ix); plus network term w
            gx = rt * vx / rho + al * (Pt * ix - Qt * iy) + w[kk].real
            gy = rt * vy / rho + al * (Pt * iy + Qt * ix) + w[kk].imag
        vg = vx * gx + vy * gy
        c = kr / (rr * rho)
        dx[o] = -eta * gx - c * vx * vg
        dx[o + 1] = -eta * gy - c * vy * vg


@nb.njit(cache=True, nogil=True, error_model="numpy")
def cotangent(x, idx, off, v, i, P, gout):
    """g_k = dH_k/di_k|_v for the network mode: al Pt v - al Qt J v."""
    for n in range(len(idx)):
        kk = idx[n]
        row = P[kk]
        if row[C_MODE] == 0.0:
            gout[kk] = 0j
            continue
        vx = v[kk].real
        vy = v[kk].imag
        ix = i[kk].real
        iy = i[kk].imag
        al = row[C_ALPHA]
        Pt = vx * ix + vy * iy - row[C_P]
        Qt = vy * ix - vx * iy - row[C_Q]
        # J v = (-vy, vx)
        gout[kk] = al * (Pt * vx + Qt * vy) + 1j * al * (Pt * vy - Qt * vx)


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _outer(ax, ay, bx, by, M, s):
    M[0, 0] += s * ax * bx
    M[0, 1] += s * ax * by
    M[1, 0] += s * ay * bx
    M[1, 1] += s * ay * by


@nb.njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _mm(A, B, out):
    """out = A @ B for 2x2 arrays (written out: numba's matmul compiles BLAS glue and a
    shape-error path, seconds on a first run)."""
    for p in range(2):
        for q in range(2):
            out[p, q] = A[p, 0] * B[0, q] + A[p, 1] * B[1, q]


@nb.njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _put(out, kk, s, A, D):
    """out[kk] = s A - D (2x2)."""
    for p in range(2):
        for q in range(2):
            out[kk, p, q] = s * A[p, q] - D[p, q]


@nb.njit(cache=True, nogil=True, error_model="numpy")
def jac(x, idx, off, v, i, w, P, Fv, Fi, Fw, Gv, Gi):
    Hvv = np.zeros((2, 2))
    Hvu = np.zeros((2, 2))
    R = np.zeros((2, 2))
    D = np.zeros((2, 2))
    T = np.zeros((2, 2))
    U = np.zeros((2, 2))
    S = np.zeros((2, 2))
    Zm = np.zeros((2, 2))
    Z0 = np.zeros((2, 2))
    for n in range(len(idx)):
        kk = idx[n]
        vx = v[kk].real
        vy = v[kk].imag
        ix = i[kk].real
        iy = i[kk].imag
        row = P[kk]
        eta = row[C_ETA]
        kr = row[C_K]
        al = row[C_ALPHA]
        rr = row[C_RHO]
        rho = np.sqrt(vx * vx + vy * vy)
        rt = rho - rr
        hx = vx / rho
        hy = vy / rho
        Hvv[:, :] = 0.0
        Hvu[:, :] = 0.0
        # amplitude Hessian, eq. (20)
        Hvv[0, 0] = 1.0 - rr / rho
        Hvv[1, 1] = 1.0 - rr / rho
        _outer(hx, hy, hx, hy, Hvv, rr / rho)
        if row[C_MODE] == 0.0:
            zr = row[C_ZR]
            zx = row[C_ZX]
            Pv, Qv, gPx, gPy, gQx, gQy, ux, uy, g, b = _local_pq(vx, vy, ix, iy, zr, zx)
            Pt = Pv - row[C_P]
            Qt = Qv - row[C_Q]
            gx = rt * hx + al * (Pt * gPx + Qt * gQx)
            gy = rt * hy + al * (Pt * gPy + Qt * gQy)
            # eq. (21) for a lossy z_m
            _outer(gPx, gPy, gPx, gPy, Hvv, al)
            _outer(gQx, gQy, gQx, gQy, Hvv, al)
            Hvv[0, 0] += al * (2 * g * Pt - 2 * b * Qt)
            Hvv[1, 1] += al * (2 * g * Pt - 2 * b * Qt)
            # mixed v-u second derivatives
            uPx = -g * vx - b * vy  # grad_u P = -g v + b J v, J v = (-vy, vx)
            uPy = -g * vy + b * vx
            uQx = b * vx - g * vy  # grad_u Q = b v + g J v
            uQy = b * vy + g * vx
            _outer(gPx, gPy, uPx, uPy, Hvu, al)
            _outer(gQx, gQy, uQx, uQy, Hvu, al)
            # Pt (-g I - b J) + Qt (b I - g J), J = [[0,-1],[1,0]]
            Hvu[0, 0] += al * (-g * Pt + b * Qt)
            Hvu[1, 1] += al * (-g * Pt + b * Qt)
            Hvu[0, 1] += al * (b * Pt + g * Qt)
            Hvu[1, 0] += al * (-b * Pt - g * Qt)
        else:
            Pt = vx * ix + vy * iy - row[C_P]
            Qt = vy * ix - vx * iy - row[C_Q]
            jix = -iy
            jiy = ix
            jvx = -vy
            jvy = vx
            gx = rt * hx + al * (Pt * ix + Qt * jix) + w[kk].real
            gy = rt * hy + al * (Pt * iy + Qt * jiy) + w[kk].imag
            # A_v = d a/dv ; Hvu here holds A_i = d a/di
            _outer(ix, iy, ix, iy, Hvv, al)
            _outer(jix, jiy, jix, jiy, Hvv, al)
            # d(al Pt i)/di = al (i v^T + Pt I); d(al Qt J i)/di = al (J i (-J v)^T + Qt J)
            _outer(ix, iy, vx, vy, Hvu, al)
            Hvu[0, 0] += al * Pt
            Hvu[1, 1] += al * Pt
            _outer(jix, jiy, -jvx, -jvy, Hvu, al)
            Hvu[0, 1] += -al * Qt
            Hvu[1, 0] += al * Qt
        # R and the derivative of R(v) grad for fixed grad
        c = kr / (rr * rho)
        R[0, 0] = eta + c * vx * vx
        R[0, 1] = c * vx * vy
        R[1, 0] = c * vy * vx
        R[1, 1] = eta + c * vy * vy
        vg = vx * gx + vy * gy
        cc = kr / rr
        D[0, 0] = cc * (vg / rho + vx * gx / rho - vg * vx * vx / rho**3)
        D[0, 1] = cc * (vx * gy / rho - vg * vx * vy / rho**3)
        D[1, 0] = cc * (vy * gx / rho - vg * vy * vx / rho**3)
        D[1, 1] = cc * (vg / rho + vy * gy / rho - vg * vy * vy / rho**3)
        if row[C_MODE] == 0.0:
            # u = v - Zm i: dF/dv|_i = -R (Hvv + Hvu) - D ; dF/di = R Hvu Zm
            for p in range(2):
                for q in range(2):
                    S[p, q] = Hvv[p, q] + Hvu[p, q]
            _mm(R, S, T)
            _put(Fv, kk, -1.0, T, D)
            zr = row[C_ZR]
            zx = row[C_ZX]
            Zm[0, 0] = zr
            Zm[0, 1] = -zx
            Zm[1, 0] = zx
            Zm[1, 1] = zr
            _mm(R, Hvu, T)
            _mm(T, Zm, U)
            _put(Fi, kk, 1.0, U, Z0)
            Fw[kk] = 0.0
            Gv[kk] = 0.0
            Gi[kk] = 0.0
        else:
            _mm(R, Hvv, T)
            _put(Fv, kk, -1.0, T, D)
            _mm(R, Hvu, T)
            _put(Fi, kk, -1.0, T, Z0)
            _put(Fw, kk, -1.0, R, Z0)
            al = row[C_ALPHA]
            # g = al Pt v - al Qt J v
            jix = -iy
            jiy = ix
            jvx = -vy
            jvy = vx
            G = np.zeros((2, 2))
            # dg/dv = al (v i^T + Pt I) - al (J v (J i)^T + Qt J)
            _outer(vx, vy, ix, iy, G, al)
            G[0, 0] += al * Pt
            G[1, 1] += al * Pt
            _outer(jvx, jvy, jix, jiy, G, -al)
            G[0, 1] += al * Qt
            G[1, 0] += -al * Qt
            _put(Gv, kk, 1.0, G, Z0)
            H = np.zeros((2, 2))
            _outer(vx, vy, vx, vy, H, al)
            _outer(jvx, jvy, jvx, jvy, H, al)
            _put(Gi, kk, 1.0, H, Z0)


@nb.njit(cache=True, nogil=True, error_model="numpy")
def energy(idx, v, i, P, out):
    """H_k of eq. (13) with the converter's own P, Q model (local or true)."""
    for n in range(len(idx)):
        kk = idx[n]
        row = P[kk]
        vx = v[kk].real
        vy = v[kk].imag
        ix = i[kk].real
        iy = i[kk].imag
        rho = np.sqrt(vx * vx + vy * vy)
        if row[C_MODE] == 0.0:
            Pv, Qv, gPx, gPy, gQx, gQy, ux, uy, g, b = _local_pq(vx, vy, ix, iy, row[C_ZR], row[C_ZX])
        else:
            Pv = vx * ix + vy * iy
            Qv = vy * ix - vx * iy
        dP = Pv - row[C_P]
        dQ = Qv - row[C_Q]
        out[kk] = 0.5 * (rho - row[C_RHO]) ** 2 + 0.5 * row[C_ALPHA] * (dP * dP + dQ * dQ)


def local_rho_ref(p: float, q: float, u: complex, zm: complex) -> float:
    """|v| of the high-voltage solution of v conj((v - u)/z_m) = p + jq (converter pu).

    With c = S conj(z_m) and R = |v|^2:  R^2 - (2 Re c + |u|^2) R + |c|^2 = 0
    (for z_m = jX this is the power-flow quadratic behind eq. 5).  Returns
    NaN when no operating point exists (negative discriminant).
    """
    c = complex(p, q) * np.conj(zm)
    bq = 2 * c.real + abs(u) ** 2
    disc = bq * bq - 4 * abs(c) ** 2
    if disc < 0:
        return float("nan")
    return float(np.sqrt(0.5 * (bq + np.sqrt(disc))))


def setpoint(row: np.ndarray, *, P=None, Q=None, V=None, u: complex = 0j) -> np.ndarray:
    """New parameter row after a set-point change (docs/model.md 5).

    ``V`` sets rho_ref directly; otherwise a change of P or Q sets rho_ref to
    the high-voltage solution of the local model at the measured u.
    """
    r = row.copy()
    if P is not None:
        r[C_P] = P
    if Q is not None:
        r[C_Q] = Q
    if V is not None:
        r[C_RHO] = V
    elif P is not None or Q is not None:
        r[C_RHO] = local_rho_ref(r[C_P], r[C_Q], u, complex(r[C_ZR], r[C_ZX]))
    return r
