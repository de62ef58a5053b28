"""A converter = outer control (registry controller) + inner layer (:mod:`.inner`), compiled.

Every network form (algebraic ODE, algebraic DAE, dynamic DAE) calls these functions for the
converter rows; none of them knows a controller's or a fidelity's internals.  Converters are
grouped by (controller code, inner mode); for a group

* ``ideal``: the controller's kernels act on the port (v, i) at the converter's offset;
* composite modes: the outer kernels act on (v_o, i) with v_o the outer loop's own voltage
  (states at ``ooff``; for [15] at ``lc`` the capacitor voltage, at ``off``), then the inner
  kernels write the filter and loop rows.

Per-converter Jacobian blocks (:func:`conv_blocks`): Jxx[k] = d f_k / d x_k at fixed port
current and Jxi[k] = d f_k / d i_k (converter pu), over all of converter k's states.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from . import inner, inner_jac
from ._jit import INTERNAL
from .controllers.tables import call_energy, call_jac, call_jac_extra, call_rhs


@nb.njit(**INTERNAL)
def conv_rhs(x, dx, sa, v, i, w):
    """dx for every converter's states, ports (v, i) and network gradient w given."""
    for gi in range(len(sa.codes)):
        idx = sa.grp_idx[sa.grp_ptr[gi]:sa.grp_ptr[gi + 1]]
        code = sa.codes[gi]
        mode = sa.modes[gi]
        if mode == inner.M_IDEAL:
            call_rhs(sa.k_rhs[code], x, dx, idx, sa.off, v, i, w, sa.P)
        elif mode == inner.M_LC_CUR:
            call_rhs(sa.k_rhs[code], x, dx, idx, sa.off, v, i, w, sa.P)
            inner.rhs(mode, x, dx, idx, sa.off, sa.P, v, i)
        else:
            inner.fill_outer_voltage(x, idx, sa.off, sa.ooff, sa.vo)
            call_rhs(sa.k_rhs[code], x, dx, idx, sa.ooff, sa.vo, i, w, sa.P)
            inner.rhs(mode, x, dx, idx, sa.off, sa.P, v, i)
    if sa.n_off > 0:
        for k in range(sa.nc):
            if sa.active[k] == 0.0:
                o = sa.off[k]
                for q in range(sa.ns[k]):
                    dx[o + q] = 0.0


@nb.njit(**INTERNAL)
def conv_blocks(x, sa, v, i, w, Fv, Fi, Fw, Gv, Gi):
    """Fill sa.Jxx, sa.Jxi (full per-converter blocks) and the 2x2 port blocks Fv .. Gi
    (the adjoint blocks Fw, Gv, Gi are those of ideal converters)."""
    Jxx = sa.Jxx
    Jxi = sa.Jxi
    To = sa.To
    Toi = sa.Toi
    Jxx[:] = 0.0
    Jxi[:] = 0.0
    for gi in range(len(sa.codes)):
        idx = sa.grp_idx[sa.grp_ptr[gi]:sa.grp_ptr[gi + 1]]
        code = sa.codes[gi]
        mode = sa.modes[gi]
        if mode == inner.M_IDEAL:
            call_jac(sa.k_jac[code], x, idx, sa.off, v, i, w, sa.P, Fv, Fi, Fw, Gv, Gi)
            for n in range(len(idx)):
                kk = idx[n]
                for p in range(2):
                    for q in range(2):
                        Jxx[kk, p, q] = Fv[kk, p, q]
                        Jxi[kk, p, q] = Fi[kk, p, q]
            call_jac_extra(sa.k_jacx[code], x, idx, sa.off, v, i, sa.P, Jxx, Jxi)
            continue
        if mode == inner.M_LC_CUR:
            oo = sa.off
            vv = v
        else:
            inner.fill_outer_voltage(x, idx, sa.off, sa.ooff, sa.vo)
            oo = sa.ooff
            vv = sa.vo
        call_jac(sa.k_jac[code], x, idx, oo, vv, i, w, sa.P, Fv, Fi, Fw, Gv, Gi)
        for n in range(len(idx)):
            kk = idx[n]
            To[kk] = 0.0
            Toi[kk] = 0.0
            for p in range(2):
                for q in range(2):
                    To[kk, p, q] = Fv[kk, p, q]
                    Toi[kk, p, q] = Fi[kk, p, q]
        call_jac_extra(sa.k_jacx[code], x, idx, oo, vv, i, sa.P, To, Toi)
        if mode == inner.M_LC_CUR:
            call_rhs(sa.k_rhs[code], x, sa.dxo, idx, sa.off, v, i, w, sa.P)
        inner_jac.jac(mode, x, sa.dxo, idx, sa.off, sa.P, v, i, To, Toi, Jxx, Jxi)
    for k in range(sa.nc):
        if sa.active[k] == 0.0:
            Jxx[k] = 0.0
            Jxi[k] = 0.0
            Fv[k] = 0.0
            Fi[k] = 0.0
            Fw[k] = 0.0
            Gv[k] = 0.0
            Gi[k] = 0.0


@nb.njit(cache=True, nogil=True, inline="always")
def _angle_rate(vx, vy, dvx, dvy):
    """d arg v / dt (rad/s) of v = vx + j vy moving at (dvx, dvy); 0 at v = 0."""
    r2 = vx * vx + vy * vy
    return (vx * dvy - vy * dvx) / r2 if r2 > 0 else 0.0


@nb.njit(**INTERNAL)
def conv_signal_extras(x, dx, sa, v, i, w, H, extra):
    """Storage function H[k] of the outer loop and the inner signals extra[0..4, k]: bridge
    current, its ratio to i_max, saturation activity, |Z_v|, and the outer loop's own angular
    frequency deviation (rad/s): d arg v_o / dt of its voltage states (for a law that drives the
    capacitor dv/dt, the rotation of the desired dv/dt, i.e. the frequency the law commands)."""
    for gi in range(len(sa.codes)):
        idx = sa.grp_idx[sa.grp_ptr[gi]:sa.grp_ptr[gi + 1]]
        code = sa.codes[gi]
        mode = sa.modes[gi]
        if mode == inner.M_IDEAL or mode == inner.M_LC_CUR:
            call_energy(sa.k_energy[code], idx, v, i, sa.P, H)
            src = dx
            if mode == inner.M_LC_CUR:
                call_rhs(sa.k_rhs[code], x, sa.dxo, idx, sa.off, v, i, w, sa.P)
                src = sa.dxo
            for n in range(len(idx)):
                kk = idx[n]
                o = sa.off[kk]
                extra[4, kk] = _angle_rate(v[kk].real, v[kk].imag, src[o], src[o + 1])
        else:
            inner.fill_outer_voltage(x, idx, sa.off, sa.ooff, sa.vo)
            call_energy(sa.k_energy[code], idx, sa.vo, i, sa.P, H)
            for n in range(len(idx)):
                kk = idx[n]
                o = sa.ooff[kk]
                extra[4, kk] = _angle_rate(sa.vo[kk].real, sa.vo[kk].imag, dx[o], dx[o + 1])
    inner.signals(x, sa.off, sa.P, v, i, sa.dxo, extra)


@nb.njit(**INTERNAL)
def ideal_signal_extras(x, dx, sa, v, i, w, H, extra):
    """:func:`conv_signal_extras` for a system of ideal converters without virtual impedance: the
    bridge current is the port current, no saturation, no Z_v (the values of
    :func:`.inner.signals` for that mode), so the ideal signals compile no inner layer."""
    for gi in range(len(sa.codes)):
        idx = sa.grp_idx[sa.grp_ptr[gi]:sa.grp_ptr[gi + 1]]
        call_energy(sa.k_energy[sa.codes[gi]], idx, v, i, sa.P, H)
    c_imax = inner.ICOL0 + inner.I_IMAX
    for kk in range(len(sa.off)):
        o = sa.off[kk]
        extra[4, kk] = _angle_rate(v[kk].real, v[kk].imag, dx[o], dx[o + 1])
        ix = i[kk].real
        iy = i[kk].imag
        ic = np.sqrt(ix * ix + iy * iy)
        extra[0, kk] = ic
        extra[1, kk] = ic / sa.P[kk, c_imax]
        extra[2, kk] = 0.0
        extra[3, kk] = 0.0


@nb.njit(cache=True, nogil=True)
def conv_rhs_py(x, dx, sa, v, i, w):
    """:func:`conv_rhs` callable from Python (compiled only when a Python caller needs it)."""
    conv_rhs(x, dx, sa, v, i, w)


def fresh_zeros(a: np.ndarray) -> np.ndarray:
    """A zero array like ``a`` whose pages are only touched when written (np.zeros_like fills)."""
    return np.zeros(a.shape, a.dtype)


def private_scratch(sa):
    """``sa`` with its own zeroed work arrays (:func:`scratch`), for a second thread."""
    return sa._replace(**{f: fresh_zeros(getattr(sa, f)) for f in scratch(0, 0, 1, 1)})


def scratch(nc: int, nx: int, ns_max: int, no_max: int) -> dict:
    """Work arrays of the compiled converter functions (fields of SysArrays)."""
    return {"vo": np.zeros(nc, complex), "To": np.zeros((nc, no_max, no_max)),
            "Toi": np.zeros((nc, no_max, 2)), "dxo": np.zeros(nx),
            "Jxx": np.zeros((nc, ns_max, ns_max)), "Jxi": np.zeros((nc, ns_max, 2))}
