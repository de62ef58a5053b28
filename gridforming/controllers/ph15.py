"""PH-based design of the paper's reference [15] (RECONSTRUCTION), both fidelities.

[15] L. Kong, Y. Xue, L. Qiao, F. Wang, "Control Design of Passive Grid-Forming
Inverters in Port-Hamiltonian Framework", IEEE Trans. Power Electron. 39(1),
pp. 332-345, Jan. 2024.  The published paper is NOT available to us: this is
the reconstruction of docs/model.md 3.3 from the summary in the paper's Table I
(column [15]) and the abstract of [15].  It is not a verified implementation
of [15]; every assumption is listed below.

Equations as implemented (rotating frame at w0, per unit on the converter
rating, time in s; P = v^T i, Q = v^T J i the converter's own port powers,
i the current leaving it, J = [[0, -1], [1, 0]]):

    Ptil = P_ref / v_ref^2 - P / |v|^2,   Qtil = Q_ref / v_ref^2 - Q / |v|^2
    Phi  = 1/2 C_f (|v|^2 - v_ref^2),      H_C  = Phi^2 / (2 eps^2)
    w - w0 = xi3 Ptil                                   (frequency law)
    a      = xi1 (v_ref^2 - |v|^2) + S_Q xi2 Qtil       (amplitude law)
    dv/dt  = (w - w0) J v + a v

and S_Q, ideally -sign(Qtil Phi), realized by ``s_q_mode``:

* ``boundary`` (default): S_Q = -sat(z / delta), z = Qtil Phi,
  sat(y) = clip(y, -1, 1).  Piecewise smooth (kinks at |z| = delta).
* ``hysteresis``: S_Q = s, an extra controller state (the relay output),

      ds/dt = (sat(2 s - z / h) - s) / tau,

  a bistable first-order system: s = +1 is an equilibrium for z <= h and
  s = -1 for z >= -h, the middle one s = -z/h is unstable.  So S_Q = +1 is
  held until z exceeds +h, then flips to -1 within a few tau and is held
  until z falls below -h: a relay -sign(z) with hysteresis half-width h,
  Lipschitz (no discontinuous right-hand side for the ODE solver).
  [-1, 1] is forward invariant.  Why a state: a hysteresis needs memory and
  the simulation routine has no discrete states or zero-crossing events;
  keeping the memory in the parameter row would be corrupted by the
  solver's trial stages and rejected steps.
* ``plus``: S_Q = +1 (for testing the dVOC reduction below).

The relay state ``s_Q`` is declared in STATES for every mode (the state
count is per module); it is inert (ds/dt = 0) outside ``hysteresis``.  The
assembler starts it at 0 (it only initializes v_d, v_q; a controller has
no hook for the initial value of an extra state).  s = 0 is the relay's
unstable middle equilibrium at z = 0, and S_Q = 0 at Phi = 0 gives a = 0:
{Phi = 0, s = 0} is invariant, so from the dispatch (Phi = 0) the
hysteresis mode behaves like the ideal sliding mode (|v| = v_ref whatever
the network does) until |v| is moved off v_ref (a v_ref change, or x0);
pass ``x0`` with s = +-1 for a decided relay.  A decided relay has
in-band equilibria whenever xi2 Qtil^2 C_f / (2 xi1) < h (small |Qtil|):
a = 0 with S_Q = +-1 held, Phi = S_Q xi2 Qtil C_f / (2 xi1), i.e. |v| off
v_ref with the sign set by the relay's history.  There S_Q z =
xi2 Qtil^2 C_f / (2 xi1) > 0: the relay sits on the side of its band where
the Q term pumps, and H_C > 0 persists; S_Q = +1 is the dVOC droop point
(Q moves towards Q_ref), S_Q = -1 an anti-droop point (Q moves away).  For
larger |Qtil| it limit-cycles around |v| = v_ref at about
f_sw = xi2 Qtil^2 C_f v_ref^2 / (4 h).

Energy (the ``H`` signal): H_C.  Along any trajectory
dH_C/dt = (C_f |v|^2 / eps^2) Phi a
        = -(C_f |v|^2 / eps^2) (2 xi1 Phi^2 / C_f - xi2 S_Q Qtil Phi)
(the rotation J v is lossless).  With the ideal sign the last term is
-xi2 |Qtil Phi| <= 0; with the boundary layer S_Q z = -sat(z/delta) z <= 0
as well, so H_C never increases (at all times, whatever the network does;
set-point changes of v_ref make it jump).  With the hysteresis it is
non-increasing only while S_Q z <= 0 (from a relay switch to the next zero
crossing of z); inside the band, after z changed sign and before the relay
follows, the Q term pumps.  With ``plus`` there is no such property.
Consequence: Phi = 0 is invariant and attracting for ``boundary``: the
amplitude slides to v_ref and stays there, so Q is whatever the network
gives at |v| = v_ref and the frequency law's P: Q_ref is NOT tracked in
steady state (docs/model.md 3.3 calls this a property of the design).  The
steady state of the boundary layer is exactly |v| = v_ref (a = 0 and
Phi a = -(2 xi1/C_f) Phi^2 - xi2 |z| sat(|z|/delta) force Phi = 0).

Reduction to dVOC (docs/model.md 3.2) with S_Q = +1: since i = v (P - jQ) / |v|^2
exactly, dVOC with kappa = pi/2 and quadratic Phi_d is

    dv/dt = eta Ptil J v + eta Qtil v + alpha_d (1 - |v|^2 / v*^2) v,

which is this law with

    xi3 = eta,   xi2 = eta,   xi1 = alpha_d / v_ref^2   (v_ref = v*).

The defaults follow that mapping with the platform's dVOC defaults
(dvoc.py: eta = 1.4, taken there from the paper's Table II eta, and
alpha_d = 5.0 1/s): xi2 = xi3 = 1.4 and xi1 = alpha_d / v_ref^2 per
converter (``alpha_d`` given, ``xi1`` omitted).  These are NOT values of [15].

delta = h = 1e-4 (pu of Qtil Phi) and tau = 1 ms are our own choices
(placeholders): with C_f = 0.05 and |Qtil| = 0.1 pu, |z| = delta at
||v|^2 - v_ref^2| = 0.04 (|v| about 2 % off v_ref).  Inside the boundary
layer the Q term adds a radial rate of about xi2 Qtil^2 C_f v_ref^2 / delta
(about 175 1/s at |Qtil| = 0.5 pu, v_ref = 1): a smaller delta makes the ODE stiffer.

Assumptions (reconstruction):

1. Everything of docs/model.md 3.3 is taken as given; Table I of the paper lists
   H_C, Phi, the amplitude term, "R_sw >= 0 via switching S_Q in {-1, 1}"
   and the structure x' = (J - R) grad(H_P + H_C) + L xi; nothing else of
   [15] is known to us.
2. Reduced ``ideal`` version: the inner loops (auxiliary current loop,
   inductor-current control) realize the desired dv/dt exactly, so v (the
   converter voltage behind z_c) is the only oscillator state.  At the ``lc``
   fidelity the auxiliary current loop is modeled as docs/model.md 3.3 states it (a PI
   inductor-current controller with capacitor-voltage feed-forward; [15]'s own
   current controller is unknown to us).  H_P and the port input L xi are not
   modeled; the reported energy is H_C alone.
3. Amplitude law: Table I's term C_f xi1 (v_ref^2 - v^2) v + C_f S_Q xi2 Qtil v
   is read as the capacitor current C_f dv/dt, hence dv/dt gets a v without
   C_f (docs/model.md's a).
4. Frequency law w = w0 + xi3 Ptil: not in Table I (docs/model.md 3.3); it is the
   dVOC (kappa = pi/2) frequency channel.
5. C_f is the filter susceptance b_f at w0 in pu on the converter rating
   (dimensionless), so Phi is half the deviation of the capacitor's reactive
   power; a physical capacitance (or b_f / w0 with time in s) would only
   rescale Phi, hence delta, h and H_C.  In the ideal version C_f only
   scales Phi.  Default 0.05 pu is a PLACEHOLDER: the common LC(L)-filter
   design rule that the capacitor's reactive power stays below 5 % of the
   rating (Liserre, Blaabjerg, Hansen, IEEE Trans. Ind. Appl. 41(5), 2005),
   not a value from [15].
6. eps has no published value: default 1 (placeholder); it only scales H_C,
   the reduced dynamics do not depend on it.
7. P, Q are instantaneous (no measurement filter); [15]'s "outer power
   dispatching loop that generates the voltage and frequency references"
   (abstract) is not modeled: v_ref is constant between set-point events.
8. S_Q realizations as above (boundary layer, hysteresis state); the ideal
   discontinuous sign is not offered (it chatters / slides in an ODE solver).
9. Gains are constants: a set-point event changes P_ref, Q_ref, v_ref only
   (xi1 keeps its setup value even when it came from alpha_d / v_ref^2).
10. The law is undefined at v = 0 (P / |v|^2); trajectories are assumed to
    stay away from it.

Jacobian: ``jac`` gives the 2x2 blocks dF/dv|_i and dF/di of the voltage rows (with s
held fixed in hysteresis mode); ``jac_extra`` adds the s couplings (dF/ds, ds'/dv|_i, ds'/di,
ds'/ds, from ``jac_s``), so every mode's Jacobian is complete.

The ``lc`` fidelity (gridforming.inner, mode M_LC_CUR) realizes this law on an LC filter: the
capacitor voltage is v, the right-hand side above is the *desired* dv/dt, and the auxiliary
current loop of docs/model.md 3.3 tracks i_L* = i_o + j b_f v + (b_f / w0) dv/dt; C_f is then set
to the filter's b_f.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from .base import Param, reference_setpoint, validated

NAME = "ph15"
STATES = ("v_d", "v_q", "s_Q")
STATE_UNITS = ("pu", "pu", "-")
DRIVES = "dvdt"  # at lc the law is the desired capacitor dv/dt (the auxiliary current loop)

MODES = ("boundary", "hysteresis", "plus")

PARAMS = (
    Param("xi1", "1/s per pu^2", None,
          "amplitude gain xi1 (default: alpha_d / v_ref^2, the dVOC mapping)", ">0"),
    Param("alpha_d", "1/s", 5.0, "dVOC-equivalent amplitude gain, used when xi1 is not given "
          "(dvoc.py default)", ">0"),
    Param("xi2", "1/s per pu", 1.4, "switched reactive-power gain xi2 (= dVOC eta; dvoc.py default)",
          ">=0"),
    Param("xi3", "rad/s per pu", 1.4, "frequency gain xi3 (= dVOC eta; dvoc.py default)", ">0"),
    Param("C_f", "pu (converter rating)", 0.05,
          "filter susceptance b_f scaling Phi (placeholder: 5 % reactive-power rule)", ">0"),
    Param("eps", "-", 1.0, "H_C = Phi^2 / (2 eps^2) scale (placeholder; no effect on dynamics)", ">0"),
    Param("delta", "pu (of Qtil*Phi)", 1e-4, "boundary-layer width of S_Q = -sat(Qtil Phi / delta)",
          ">0"),
    Param("s_q_mode", "-", "boundary", "realization of S_Q", "|".join(MODES)),
    Param("hyst_h", "pu (of Qtil*Phi)", 1e-4, "hysteresis half-width h of the S_Q relay", ">0"),
    Param("hyst_tau", "s", 1e-3, "time constant of the S_Q relay state", ">0"),
    Param("P_ref", "pu (converter rating)", None, "active-power set-point (default: dispatch)"),
    Param("Q_ref", "pu (converter rating)", None, "reactive-power set-point (default: dispatch)"),
    Param("v_ref", "pu", None, "voltage-magnitude reference (default: dispatch |v|)", ">0"),
)

# columns of the runtime parameter row
C_XI1, C_XI2, C_XI3, C_CF, C_EPS, C_DELTA, C_P, C_Q, C_V, C_MODE, C_HH, C_HTAU = range(12)
NCOL = 12
M_BOUNDARY, M_HYST, M_PLUS = 0.0, 1.0, 2.0


def setup(case, idx: np.ndarray, values: dict, s_pu: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Parameter rows of converters ``idx`` (validated; dispatch fills missing set-points)."""
    vals = validated(PARAMS, values, case.converters.names[idx[0]])
    rows = np.zeros((len(idx), NCOL))
    rows[:, C_P] = s_pu.real if vals["P_ref"] is None else vals["P_ref"]
    rows[:, C_Q] = s_pu.imag if vals["Q_ref"] is None else vals["Q_ref"]
    rows[:, C_V] = np.abs(v) if vals["v_ref"] is None else vals["v_ref"]
    rows[:, C_XI1] = vals["alpha_d"] / rows[:, C_V] ** 2 if vals["xi1"] is None else vals["xi1"]
    rows[:, C_XI2] = vals["xi2"]
    rows[:, C_XI3] = vals["xi3"]
    rows[:, C_CF] = vals["C_f"]
    rows[:, C_EPS] = vals["eps"]
    rows[:, C_DELTA] = vals["delta"]
    rows[:, C_MODE] = float(MODES.index(vals["s_q_mode"]))
    rows[:, C_HH] = vals["hyst_h"]
    rows[:, C_HTAU] = vals["hyst_tau"]
    return rows


def filter_setup(rows: np.ndarray, b_f: np.ndarray) -> np.ndarray:
    """At ``lc`` the law's C_f is the filter's susceptance b_f (assumption 5)."""
    rows = rows.copy()
    rows[:, C_CF] = b_f
    return rows


setpoint = reference_setpoint(
    C_P, C_Q, C_V,
    doc="New parameter row after a set-point change: P_ref, Q_ref, v_ref (docs/model.md 5); gains unchanged.")


# ---------------------------------------------------------------------------
# compiled kernels
# ---------------------------------------------------------------------------


@nb.njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _sat(y):
    if y > 1.0:
        return 1.0
    if y < -1.0:
        return -1.0
    return y


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _core(vx, vy, ix, iy, row):
    """r2, Ptil, Qtil, Phi, z, P/r2, Q/r2 at (v, i)."""
    r2 = vx * vx + vy * vy
    vr2 = row[C_V] * row[C_V]
    Pv = vx * ix + vy * iy
    Qv = vy * ix - vx * iy
    pn = Pv / r2
    qn = Qv / r2
    Pt = row[C_P] / vr2 - pn
    Qt = row[C_Q] / vr2 - qn
    Phi = 0.5 * row[C_CF] * (r2 - vr2)
    return r2, Pt, Qt, Phi, Qt * Phi, pn, qn


@nb.njit(cache=True, nogil=True, error_model="numpy")
def rhs(x, dx, idx, off, v, i, w, P):
    for n in range(len(idx)):
        kk = idx[n]
        o = off[kk]
        row = P[kk]
        vx = v[kk].real
        vy = v[kk].imag
        r2, Pt, Qt, Phi, z, pn, qn = _core(vx, vy, i[kk].real, i[kk].imag, row)
        mode = row[C_MODE]
        if mode == 0.0:
            sq = -_sat(z / row[C_DELTA])
        elif mode == 1.0:
            sq = x[o + 2]
        else:
            sq = 1.0
        a = row[C_XI1] * (row[C_V] * row[C_V] - r2) + sq * row[C_XI2] * Qt
        wd = row[C_XI3] * Pt
        # (w - w0) J v + a v, J v = (-vy, vx)
        dx[o] = -wd * vy + a * vx
        dx[o + 1] = wd * vx + a * vy
        if mode == 1.0:
            s = x[o + 2]
            dx[o + 2] = (_sat(2.0 * s - z / row[C_HH]) - s) / row[C_HTAU]
        else:
            dx[o + 2] = 0.0


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _grads(vx, vy, ix, iy, r2, pn, qn, Phi, Qt, cf):
    """Gradients (w.r.t. v at fixed i, and w.r.t. i) of Ptil, Qtil and z = Qtil Phi."""
    # grad_v Ptil = (-i + 2 (P/r2) v) / r2 ; grad_v Qtil = (-J i + 2 (Q/r2) v) / r2, J i = (-iy, ix)
    dPvx = (-ix + 2.0 * pn * vx) / r2
    dPvy = (-iy + 2.0 * pn * vy) / r2
    dQvx = (iy + 2.0 * qn * vx) / r2
    dQvy = (-ix + 2.0 * qn * vy) / r2
    # grad_i Ptil = -v / r2 ; grad_i Qtil = J v / r2, J v = (-vy, vx)
    dPix = -vx / r2
    dPiy = -vy / r2
    dQix = -vy / r2
    dQiy = vx / r2
    # z = Qt Phi, grad_v Phi = C_f v, grad_i Phi = 0
    dzvx = Phi * dQvx + Qt * cf * vx
    dzvy = Phi * dQvy + Qt * cf * vy
    dzix = Phi * dQix
    dziy = Phi * dQiy
    return dPvx, dPvy, dQvx, dQvy, dPix, dPiy, dQix, dQiy, dzvx, dzvy, dzix, dziy


@nb.njit(cache=True, nogil=True, error_model="numpy")
def jac(x, idx, off, v, i, w, P, Fv, Fi, Fw, Gv, Gi):
    for n in range(len(idx)):
        kk = idx[n]
        o = off[kk]
        row = P[kk]
        vx = v[kk].real
        vy = v[kk].imag
        ix = i[kk].real
        iy = i[kk].imag
        r2, Pt, Qt, Phi, z, pn, qn = _core(vx, vy, ix, iy, row)
        (dPvx, dPvy, dQvx, dQvy, dPix, dPiy, dQix, dQiy, dzvx, dzvy, dzix,
         dziy) = _grads(vx, vy, ix, iy, r2, pn, qn, Phi, Qt, row[C_CF])
        mode = row[C_MODE]
        xi1 = row[C_XI1]
        xi2 = row[C_XI2]
        xi3 = row[C_XI3]
        # S_Q and its gradients
        dSvx = 0.0
        dSvy = 0.0
        dSix = 0.0
        dSiy = 0.0
        if mode == 0.0:
            y = z / row[C_DELTA]
            sq = -_sat(y)
            if -1.0 < y < 1.0:
                c = -1.0 / row[C_DELTA]
                dSvx = c * dzvx
                dSvy = c * dzvy
                dSix = c * dzix
                dSiy = c * dziy
        elif mode == 1.0:
            sq = x[o + 2]
        else:
            sq = 1.0
        a = xi1 * (row[C_V] * row[C_V] - r2) + sq * xi2 * Qt
        wd = xi3 * Pt
        # grad a
        davx = -2.0 * xi1 * vx + xi2 * (sq * dQvx + Qt * dSvx)
        davy = -2.0 * xi1 * vy + xi2 * (sq * dQvy + Qt * dSvy)
        daix = xi2 * (sq * dQix + Qt * dSix)
        daiy = xi2 * (sq * dQiy + Qt * dSiy)
        jvx = -vy
        jvy = vx
        # F = wd J v + a v ; dF/dv = xi3 J v grad_v Ptil^T + wd J + v grad_v a^T + a I
        Fv[kk, 0, 0] = xi3 * jvx * dPvx + vx * davx + a
        Fv[kk, 0, 1] = xi3 * jvx * dPvy - wd + vx * davy
        Fv[kk, 1, 0] = xi3 * jvy * dPvx + wd + vy * davx
        Fv[kk, 1, 1] = xi3 * jvy * dPvy + vy * davy + a
        Fi[kk, 0, 0] = xi3 * jvx * dPix + vx * daix
        Fi[kk, 0, 1] = xi3 * jvx * dPiy + vx * daiy
        Fi[kk, 1, 0] = xi3 * jvy * dPix + vy * daix
        Fi[kk, 1, 1] = xi3 * jvy * dPiy + vy * daiy
        Fw[kk] = 0.0
        Gv[kk] = 0.0
        Gi[kk] = 0.0


@nb.njit(cache=True, nogil=True, error_model="numpy")
def jac_s(x, idx, off, v, i, P, Fs, Sv, Si, Ss):
    """The relay-state couplings the assembler's 2x2 blocks cannot hold (hysteresis mode).

    Fs[k] = dF/ds (2), Sv[k] = d(ds/dt)/dv|_i (2), Si[k] = d(ds/dt)/di (2),
    Ss[k] = d(ds/dt)/ds; all zero in the other modes (s is inert there).
    """
    for n in range(len(idx)):
        kk = idx[n]
        o = off[kk]
        row = P[kk]
        Fs[kk, :] = 0.0
        Sv[kk, :] = 0.0
        Si[kk, :] = 0.0
        Ss[kk] = 0.0
        if row[C_MODE] != 1.0:
            continue
        vx = v[kk].real
        vy = v[kk].imag
        ix = i[kk].real
        iy = i[kk].imag
        r2, Pt, Qt, Phi, z, pn, qn = _core(vx, vy, ix, iy, row)
        (dPvx, dPvy, dQvx, dQvy, dPix, dPiy, dQix, dQiy, dzvx, dzvy, dzix,
         dziy) = _grads(vx, vy, ix, iy, r2, pn, qn, Phi, Qt, row[C_CF])
        Fs[kk, 0] = row[C_XI2] * Qt * vx
        Fs[kk, 1] = row[C_XI2] * Qt * vy
        s = x[o + 2]
        h = row[C_HH]
        tau = row[C_HTAU]
        y = 2.0 * s - z / h
        if -1.0 < y < 1.0:
            c = -1.0 / (h * tau)
            Sv[kk, 0] = c * dzvx
            Sv[kk, 1] = c * dzvy
            Si[kk, 0] = c * dzix
            Si[kk, 1] = c * dziy
            Ss[kk] = 1.0 / tau
        else:
            Ss[kk] = -1.0 / tau


@nb.njit(cache=True, nogil=True, error_model="numpy")
def jac_extra(x, idx, off, v, i, P, Jxx, Jxi):
    """Full-state blocks for the relay state s (index 2): Jxx[k] over (v_d, v_q, s), Jxi[k]."""
    nc = Jxx.shape[0]
    Fs = np.zeros((nc, 2))
    Sv = np.zeros((nc, 2))
    Si = np.zeros((nc, 2))
    Ss = np.zeros(nc)
    jac_s(x, idx, off, v, i, P, Fs, Sv, Si, Ss)
    for n in range(len(idx)):
        kk = idx[n]
        Jxx[kk, 0, 2] = Fs[kk, 0]
        Jxx[kk, 1, 2] = Fs[kk, 1]
        Jxx[kk, 2, 0] = Sv[kk, 0]
        Jxx[kk, 2, 1] = Sv[kk, 1]
        Jxx[kk, 2, 2] = Ss[kk]
        Jxi[kk, 2, 0] = Si[kk, 0]
        Jxi[kk, 2, 1] = Si[kk, 1]


@nb.njit(cache=True, nogil=True, error_model="numpy")
def energy(idx, v, i, P, out):
    """H_C = Phi^2 / (2 eps^2), Phi = 1/2 C_f (|v|^2 - v_ref^2)."""
    for n in range(len(idx)):
        kk = idx[n]
        row = P[kk]
        vx = v[kk].real
        vy = v[kk].imag
        Phi = 0.5 * row[C_CF] * (vx * vx + vy * vy - row[C_V] * row[C_V])
        out[kk] = Phi * Phi / (2.0 * row[C_EPS] * row[C_EPS])


def switching_argument(row: np.ndarray, v: complex, i: complex) -> dict:
    """Ptil, Qtil, Phi, z = Qtil Phi and the (boundary-layer or ideal) S_Q at a port (v, i), in Python."""
    r2 = abs(v) ** 2
    s = v * np.conj(i)
    vr2 = row[C_V] ** 2
    Pt = row[C_P] / vr2 - s.real / r2
    Qt = row[C_Q] / vr2 - s.imag / r2
    Phi = 0.5 * row[C_CF] * (r2 - vr2)
    z = Qt * Phi
    return {"Ptil": Pt, "Qtil": Qt, "Phi": Phi, "z": z,
            "S_Q_boundary": -float(np.clip(z / row[C_DELTA], -1, 1)), "S_Q_ideal": -float(np.sign(z))}

