"""Jacobian blocks of the inner layer (:mod:`.inner`): the derivatives of its right-hand side
:func:`.inner.rhs` per converter, for the stiff solvers and the small-signal analysis.

``jac`` builds each converter's full blocks from the outer controller's blocks (the chain rule
through the LC filter, the cascaded PI loops, the current saturation ``_sat_jac`` and the
virtual impedance ``_zv_jac``); the equations are those of :mod:`.inner` (docs/model.md,
"Inner loops" and "Limiters").  Checked against finite differences in ``tests/test_lc.py`` and
``tests/test_jacobian.py``.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from .inner import (
    I_BF,
    I_FFI,
    I_FFV,
    I_IMAX,
    I_KII,
    I_KIV,
    I_KPI,
    I_KPV,
    I_LF,
    I_NO,
    I_RF,
    I_SAT,
    I_TAUI,
    I_TAUV,
    I_W0,
    I_XR,
    ICOL0,
    M_IDEAL_VI,
    M_LC,
    M_LC_CUR,
    _cur_ref,
    _filtered,
    _lc_refs,
    _vi_current,
    _zv,
)


@nb.njit(cache=True, nogil=True)
def _sat_jac(P, kk, ux, uy):
    """d sat(u) / du (2x2 as four numbers)."""
    if P[kk, ICOL0 + I_SAT] == 0.0:
        return 1.0, 0.0, 0.0, 1.0
    imax = P[kk, ICOL0 + I_IMAX]
    a = np.sqrt(ux * ux + uy * uy)
    if a <= imax:
        return 1.0, 0.0, 0.0, 1.0
    s = imax / a
    nx = ux / a
    ny = uy / a
    return s * (1 - nx * nx), -s * nx * ny, -s * nx * ny, s * (1 - ny * ny)


@nb.njit(cache=True, nogil=True)
def _zv_jac(r0, P, kk, ix, iy):
    """d (Z_v(|i|) i) / di (2x2)."""
    zr, zx, a, k = _zv(r0, P, kk, ix, iy)
    if k == 0.0:
        return 0.0, 0.0, 0.0, 0.0
    s = P[kk, r0 + I_XR]
    nx = ix / a
    ny = iy / a
    # (1 + j s) * [ (zr) I + k i ihat^T ] with zr = k (|i| - i_th)
    m00 = zr + k * ix * nx
    m01 = k * ix * ny
    m10 = k * iy * nx
    m11 = zr + k * iy * ny
    return m00 - s * m10, m01 - s * m11, m10 + s * m00, m11 + s * m01


@nb.njit(cache=True, nogil=True)
def jac(mode, x, dxo, idx, off, P, v, i, To, Toi, Jxx, Jxi):
    """Full converter blocks from the outer blocks To (dF_o/dx_o), Toi (dF_o/di).

    Jxx[k] is d(rows)/d(own states) at fixed port current, Jxi[k] d(rows)/di (converter pu).
    Jxx, Jxi are zero on entry for these converters.  ``dxo``: the outer rows' values (the
    desired dv_c/dt of M_LC_CUR).
    """
    r0 = ICOL0
    for n in range(len(idx)):
        kk = idx[n]
        no = int(P[kk, r0 + I_NO])
        sh = 0 if mode == M_LC_CUR else (2 if mode == M_IDEAL_VI else 8)
        # outer rows (their v input is their own first two states)
        for p in range(no):
            if mode == M_LC_CUR and p < 2:
                continue
            for q in range(no):
                Jxx[kk, sh + p, sh + q] = To[kk, p, q]
            Jxi[kk, sh + p, 0] = Toi[kk, p, 0]
            Jxi[kk, sh + p, 1] = Toi[kk, p, 1]
        # the virtual impedance acts on i_v: the filtered current (own states at local lf_, if
        # tau_vi > 0; Zd = d(Z_v i_v)/d i_v goes to those columns of Jxx) or i (to Jxi: Zi)
        lf_ = sh + no
        ivx, ivy = _vi_current(P, kk, x, off[kk] + lf_, i[kk].real, i[kk].imag)
        z00, z01, z10, z11 = _zv_jac(r0, P, kk, ivx, ivy)
        filt = _filtered(P, kk)
        # split into Zd (state columns) and Zi (current columns)
        d00, d01, d10, d11 = (z00, z01, z10, z11) if filt else (0.0, 0.0, 0.0, 0.0)
        i00, i01, i10, i11 = (0.0, 0.0, 0.0, 0.0) if filt else (z00, z01, z10, z11)
        if filt:
            itf = 1.0 / P[kk, r0 + I_TAUI]
            Jxx[kk, lf_, lf_] = -itf
            Jxx[kk, lf_ + 1, lf_ + 1] = -itf
            Jxi[kk, lf_, 0] = itf
            Jxi[kk, lf_ + 1, 1] = itf
        if mode == M_IDEAL_VI:
            it = 1.0 / P[kk, r0 + I_TAUV]
            Jxx[kk, 0, 0] = -it
            Jxx[kk, 1, 1] = -it
            Jxx[kk, 0, 2] = it
            Jxx[kk, 1, 3] = it
            if filt:
                Jxx[kk, 0, lf_] = -it * d00
                Jxx[kk, 0, lf_ + 1] = -it * d01
                Jxx[kk, 1, lf_] = -it * d10
                Jxx[kk, 1, lf_ + 1] = -it * d11
            Jxi[kk, 0, 0] = -it * i00
            Jxi[kk, 0, 1] = -it * i01
            Jxi[kk, 1, 0] = -it * i10
            Jxi[kk, 1, 1] = -it * i11
            continue
        lf = P[kk, r0 + I_LF]
        rf = P[kk, r0 + I_RF]
        bf = P[kk, r0 + I_BF]
        w0 = P[kk, r0 + I_W0]
        kpi = P[kk, r0 + I_KPI]
        kii = P[kk, r0 + I_KII]
        ffv = P[kk, r0 + I_FFV]
        nsx = Jxx.shape[1]
        # du/d(own states) in Du (2 x ns) and du/di in Dui (2 x 2)
        Du = np.zeros((2, nsx))
        Dui = np.zeros((2, 2))
        if mode == M_LC:
            pl = 2
            kpv = P[kk, r0 + I_KPV]
            kiv = P[kk, r0 + I_KIV]
            ff = P[kk, r0 + I_FFI]
            _, _, ux, uy = _lc_refs(P, kk, x, off[kk], v, i)
            # u = F i + j bf vc + kpv (vo - Zv(|i_f|) i_f - vc) + kiv xi
            Du[0, 0] = -kpv
            Du[0, 1] = -bf
            Du[1, 0] = bf
            Du[1, 1] = -kpv
            Du[0, 6] = kiv
            Du[1, 7] = kiv
            Du[0, 8] = kpv
            Du[1, 9] = kpv
            if filt:
                Du[0, lf_] = -kpv * d00
                Du[0, lf_ + 1] = -kpv * d01
                Du[1, lf_] = -kpv * d10
                Du[1, lf_ + 1] = -kpv * d11
            Dui[0, 0] = ff - kpv * i00
            Dui[0, 1] = -kpv * i01
            Dui[1, 0] = -kpv * i10
            Dui[1, 1] = ff - kpv * i11
            s00, s01, s10, s11 = _sat_jac(P, kk, ux, uy)
            # xi rows: e_v + (S - I) u / kpv ; e_v = vo - Zv i - vc
            c00 = (s00 - 1.0) / kpv if kpv > 0 else 0.0
            c01 = s01 / kpv if kpv > 0 else 0.0
            c10 = s10 / kpv if kpv > 0 else 0.0
            c11 = (s11 - 1.0) / kpv if kpv > 0 else 0.0
            for q in range(nsx):
                Jxx[kk, 6, q] = c00 * Du[0, q] + c01 * Du[1, q]
                Jxx[kk, 7, q] = c10 * Du[0, q] + c11 * Du[1, q]
            Jxx[kk, 6, 0] -= 1.0
            Jxx[kk, 7, 1] -= 1.0
            Jxx[kk, 6, 8] += 1.0
            Jxx[kk, 7, 9] += 1.0
            if filt:
                Jxx[kk, 6, lf_] -= d00
                Jxx[kk, 6, lf_ + 1] -= d01
                Jxx[kk, 7, lf_] -= d10
                Jxx[kk, 7, lf_ + 1] -= d11
            for q in range(2):
                Jxi[kk, 6, q] = c00 * Dui[0, q] + c01 * Dui[1, q]
                Jxi[kk, 7, q] = c10 * Dui[0, q] + c11 * Dui[1, q]
            Jxi[kk, 6, 0] -= i00
            Jxi[kk, 6, 1] -= i01
            Jxi[kk, 7, 0] -= i10
            Jxi[kk, 7, 1] -= i11
        else:
            pl = no
            c = bf / w0
            # desired dv/dt = outer rows 0, 1: f(x_o, i); u = i + j bf vc + c f
            for q in range(no):
                Du[0, q] = c * To[kk, 0, q]
                Du[1, q] = c * To[kk, 1, q]
            Du[0, 1] -= bf
            Du[1, 0] += bf
            Dui[0, 0] = 1.0 + c * Toi[kk, 0, 0]
            Dui[0, 1] = c * Toi[kk, 0, 1]
            Dui[1, 0] = c * Toi[kk, 1, 0]
            Dui[1, 1] = 1.0 + c * Toi[kk, 1, 1]
            ux, uy = _cur_ref(P, kk, v, i, dxo[off[kk]], dxo[off[kk] + 1])
            s00, s01, s10, s11 = _sat_jac(P, kk, ux, uy)
        # di*/d. = S du/d.
        Ds = np.zeros((2, nsx))
        Dsi = np.zeros((2, 2))
        for q in range(nsx):
            Ds[0, q] = s00 * Du[0, q] + s01 * Du[1, q]
            Ds[1, q] = s10 * Du[0, q] + s11 * Du[1, q]
        for q in range(2):
            Dsi[0, q] = s00 * Dui[0, q] + s01 * Dui[1, q]
            Dsi[1, q] = s10 * Dui[0, q] + s11 * Dui[1, q]
        a = w0 / lf
        for p in range(2):
            for q in range(nsx):
                Jxx[kk, pl + 2 + p, q] = Ds[p, q]
                Jxx[kk, pl + p, q] = a * kpi * Ds[p, q]
            for q in range(2):
                Jxi[kk, pl + 2 + p, q] = Dsi[p, q]
                Jxi[kk, pl + p, q] = a * kpi * Dsi[p, q]
            Jxx[kk, pl + 2 + p, pl + p] -= 1.0
            Jxx[kk, pl + p, pl + p] -= a * (kpi + rf)
            Jxx[kk, pl + p, pl + 2 + p] += a * kii
            Jxx[kk, pl + p, p] += a * (ffv - 1.0)
        # capacitor rows: (w0/bf)(iL - i) - j w0 vc
        b = w0 / bf
        for q in range(nsx):
            Jxx[kk, 0, q] = 0.0
            Jxx[kk, 1, q] = 0.0
        Jxx[kk, 0, pl] = b
        Jxx[kk, 1, pl + 1] = b
        Jxx[kk, 0, 1] = w0
        Jxx[kk, 1, 0] = -w0
        Jxi[kk, 0, 0] = -b
        Jxi[kk, 0, 1] = 0.0
        Jxi[kk, 1, 0] = 0.0
        Jxi[kk, 1, 1] = -b
