"""Compiled index-1 DAE form of a system: M z' = F(t, z), with its sparse Jacobian.

z = [x, y]: the controller states x and the eliminated node voltages
y = (Re V_B0, Im V_B0, Re V_B1, ...).  Rows:

    x' = f(x, i(x, V_B))                         (controllers; M = 1)
    0  = Y_BB V_B + Y_BC v + Y_BS v_S(t)          (network; M = 0)

with i_k = y_c,k (v_k - V_pcc(k)) in converter pu.  The Jacobian has a fixed
pattern per topology (:class:`DaeForm` builds it once, with the position of
every value), and the compiled kernel fills only the values: controller
blocks from the controllers' own Jacobian kernels (dF/dv, dF/di), network
blocks constant.  This is what a stiff solver with a mass matrix sees (docs/model.md
2, item 1; the dynamic network of a later fidelity adds states to the same
scheme).  Controllers that need the network adjoint (PH-LVOC ``network``
mode) have a dense Jacobian by construction and are not available here.
"""

from __future__ import annotations

from collections import namedtuple

import numba as nb
import numpy as np
import scipy.sparse as sp

from ._jit import INTERNAL
from .converter import conv_blocks, conv_rhs
from .errors import InputError
from .network.algebraic import source_voltages
from .solvers.base import Problem
from .solvers.rosenbrock import register_entry, ros_core

DaeArrays = namedtuple("DaeArrays", [
    "nx", "nB", "Yp", "Yi", "Yx", "posA", "posB", "posC", "const_pos", "const_val",
    "Fv", "Fi", "Fw", "Gv", "Gi", "VB", "Jxx", "Jxi", "ns", "dropped",
])


@nb.njit(cache=True, nogil=True, inline="always")
def _ports_from_z(t, z, net, sa, buf, dae):
    nx = dae.nx
    v = buf.v
    for k in range(sa.nc):
        o = sa.off[k]
        v[k] = z[o] + 1j * z[o + 1]
    source_voltages(t, net.v0, net.mag, net.phase, net.dw, net.t_ref, buf.vs)
    VB = dae.VB
    for j in range(dae.nB):
        VB[j] = z[nx + 2 * j] + 1j * z[nx + 2 * j + 1]
    for k in range(sa.nc):
        jb = net.pcc_b[k]
        u = VB[jb] if jb >= 0 else buf.vs[net.pcc_s[k]]
        buf.iconv[k] = net.ycs[k] * (v[k] - u)


@nb.njit(**INTERNAL)
def dae_kernel(t, z, dz, args):
    """F(t, z) of M z' = F: controller rows, then the network rows."""
    net, sa, buf, dae = args
    _ports_from_z(t, z, net, sa, buf, dae)
    nx = dae.nx
    conv_rhs(z[:nx], dz[:nx], sa, buf.v, buf.iconv, buf.w)
    VB = dae.VB
    for j in range(dae.nB):
        g = 0j
        for p in range(dae.Yp[j], dae.Yp[j + 1]):
            g += dae.Yx[p] * VB[dae.Yi[p]]
        for p in range(net.bs_p[j], net.bs_p[j + 1]):
            g += net.bs_x[p] * buf.vs[net.bs_i[p]]
        dz[nx + 2 * j] = g.real
        dz[nx + 2 * j + 1] = g.imag
    for k in range(sa.nc):
        jb = net.pcc_b[k]
        if jb >= 0:
            c = net.yc[k] * buf.v[k]
            dz[nx + 2 * jb] -= c.real
            dz[nx + 2 * jb + 1] -= c.imag


@nb.njit(**INTERNAL)
def dae_jac_kernel(t, z, vals, args):
    """Values of dF/dz in the fixed CSC pattern of :class:`DaeForm`."""
    net, sa, buf, dae = args
    _ports_from_z(t, z, net, sa, buf, dae)
    nx = dae.nx
    conv_blocks(z[:nx], sa, buf.v, buf.iconv, buf.w, dae.Fv, dae.Fi, dae.Fw, dae.Gv, dae.Gi)
    for p in range(len(dae.const_pos)):
        vals[dae.const_pos[p]] = dae.const_val[p]
    NS = sa.Jxx.shape[1]
    for k in range(sa.nc):
        on = sa.active[k] != 0.0
        c = net.ycs[k]
        cr = c.real
        ci = c.imag
        n_k = dae.ns[k]
        for p in range(n_k):
            # Jxi[p] @ [[cr, -ci], [ci, cr]]: the current's dependence on v_k (+) and V_pcc (-)
            m0 = sa.Jxi[k, p, 0] * cr + sa.Jxi[k, p, 1] * ci
            m1 = -sa.Jxi[k, p, 0] * ci + sa.Jxi[k, p, 1] * cr
            for q in range(n_k):
                val = sa.Jxx[k, p, q]
                if q == 0:
                    val += m0
                elif q == 1:
                    val += m1
                pa = dae.posA[k, p * NS + q]
                if pa >= 0:
                    vals[pa] = val if on else 0.0
                elif on and val != 0.0:  # outside the probed pattern: the routine redoes it
                    dae.dropped[0] += 1
            if dae.posB[k, 2 * p] >= 0:  # (the coupling columns are kept whole)
                vals[dae.posB[k, 2 * p]] = -m0 if on else 0.0
                vals[dae.posB[k, 2 * p + 1]] = -m1 if on else 0.0


@nb.njit(cache=True, nogil=True)
def dae_kernel_py(t, z, dz, args):
    """:func:`dae_kernel` callable from Python (the form's ``residual``)."""
    dae_kernel(t, z, dz, args)


@nb.njit(cache=True, nogil=True)
def dae_jac_kernel_py(t, z, vals, args):
    """:func:`dae_jac_kernel` callable from Python (the form's ``jacobian``)."""
    dae_jac_kernel(t, z, vals, args)


class CompiledForm:
    """Shared solver-facing part of a compiled DAE form (``n``, ``pattern``, ``mass_diag``,
    ``args`` and ``kernels()`` = (F kernel, Jacobian kernel) set by the subclass).

    The converter blocks of the pattern are the probed ones (:meth:`System.block_pattern`)
    unless ``full_blocks`` (None: :meth:`System.full_blocks_by_default`); the Jacobian kernel
    counts in ``arrays.dropped`` the evaluations of an entry outside the pattern that turned
    nonzero (:meth:`dropped`)."""

    full_blocks = True

    def dropped(self) -> int:
        """Entries outside the pattern found nonzero since :meth:`clear_dropped`."""
        return int(self.arrays.dropped[0])

    def clear_dropped(self) -> None:
        self.arrays.dropped[0] = 0

    def problem(self) -> Problem:
        """The solver-facing description: kernels, fixed pattern, 0/1 mass diagonal."""
        f, j = self.kernels()
        return Problem(rhs=self.residual, n=self.n, kernel=(f, self.args), jac_kernel=(j, self.args),
                       jac_pattern=self.pattern, mass_diag=self.mass_diag, autonomous=False)

    def residual(self, t: float, z: np.ndarray) -> np.ndarray:
        dz = np.zeros(self.n)
        self.python_kernels()[0](float(t), np.ascontiguousarray(z, float), dz, self.args)
        return dz

    def jacobian(self, t: float, z: np.ndarray, check: bool = True) -> sp.csc_matrix:
        """dF/dz at (t, z) in the form's pattern; an error if a converter entry outside it is
        nonzero there (build the form with ``full_blocks=True``), unless ``check`` is False (for
        a caller that reads only the network rows)."""
        vals = np.zeros(len(self.pattern[1]))
        before = self.dropped()
        self.python_kernels()[1](float(t), np.ascontiguousarray(z, float), vals, self.args)
        if check and self.dropped() != before:
            raise InputError(f"the Jacobian at t = {t:g} s has nonzero converter entries outside "
                             "the probed pattern; build the form with full_blocks=True")
        indptr, indices, n = self.pattern
        return sp.csc_matrix((vals, indices, indptr), shape=(n, n))


def _dae_block_mask(system) -> np.ndarray:
    """(nc, NS, NS) where the DAE's converter block can be nonzero: the blocks' probed pattern
    (:meth:`System.block_pattern`) and, in the columns of the converter voltage, the coupling
    through the port current (Jxi y_c)."""
    mA, mI = system.block_pattern()
    keep = mA.copy()
    keep[:, :, :2] |= mI.any(axis=2)[:, :, None]
    return keep


class DaeForm(CompiledForm):
    """Pattern, positions and compiled arguments of a system's DAE (one topology)."""

    def __init__(self, system, full_blocks: bool | None = None):
        if system.sa.adj:
            raise InputError("the DAE form is not available for the `network` gradient mode "
                             "(its Jacobian is dense by construction)")
        system.enable_jacobians()
        net = system.net
        a = net.arrays
        sa = system.sa
        nx = system.nx
        nB = int(a.nB)
        n = nx + 2 * nB
        nc = int(sa.nc)
        ns = system.ns
        NS = int(sa.Jxx.shape[1])
        off = sa.off.astype(np.int64)
        jb = a.pcc_b.astype(np.int64)
        R, C, KIND, KK, ENT, VAL = [], [], [], [], [], []  # kind 0: A, 1: B, 2: constant
        if full_blocks is None:
            full_blocks = system.full_blocks_by_default()
        self.full_blocks = bool(full_blocks)
        keepA = None if full_blocks else _dae_block_mask(system)

        def put(r, c, kind, k, ent, val, keep=None):
            sel = slice(None) if keep is None else np.broadcast_to(keep, r.shape).ravel()
            R.append(r.ravel()[sel])
            C.append(np.broadcast_to(c, r.shape).ravel()[sel])
            KIND.append(np.full(r.size, kind, np.int64)[sel])
            KK.append(np.broadcast_to(k, r.shape).ravel()[sel])
            ENT.append(np.broadcast_to(ent, r.shape).ravel()[sel])
            VAL.append(np.broadcast_to(val, r.shape).ravel().astype(float)[sel])

        for m in np.unique(ns):  # converters with the same number of states, vectorized
            ks = np.flatnonzero(ns == m)
            p = np.arange(m)[None, :, None]
            q = np.arange(m)[None, None, :]
            o = off[ks][:, None, None]
            kk = ks[:, None, None]
            put(o + p + 0 * q, o + q + 0 * p, 0, kk, p * NS + q, 0.0,
                None if keepA is None else keepA[ks][:, :m, :m])
            ksb = ks[jb[ks] >= 0]
            o = off[ksb][:, None, None]
            jj = jb[ksb][:, None, None]
            kk = ksb[:, None, None]
            q2 = np.arange(2)[None, None, :]
            put(o + p + 0 * q2, nx + 2 * jj + q2 + 0 * p, 1, kk, 2 * p + q2, 0.0)
        # network rows on the converter voltages: the real form of -y_c (0 when tripped)
        kb = np.flatnonzero(jb >= 0)
        yk = np.where(sa.active[kb] != 0.0, -a.yc[kb], 0.0)
        blk = np.stack([np.stack([yk.real, -yk.imag], -1), np.stack([yk.imag, yk.real], -1)], -2)
        p2 = np.arange(2)[None, :, None]
        q2 = np.arange(2)[None, None, :]
        put(nx + 2 * jb[kb][:, None, None] + p2 + 0 * q2, off[kb][:, None, None] + q2 + 0 * p2, 2, 0,
            0, blk)
        Ybb = net.Ybb.tocoo()
        yv = Ybb.data
        blk = np.stack([np.stack([yv.real, -yv.imag], -1), np.stack([yv.imag, yv.real], -1)], -2)
        put(nx + 2 * Ybb.row.astype(np.int64)[:, None, None] + p2 + 0 * q2,
            nx + 2 * Ybb.col.astype(np.int64)[:, None, None] + q2 + 0 * p2, 2, 0, 0, blk)
        rows, cols = np.concatenate(R), np.concatenate(C)
        kind, kidx, ent, cval_all = (np.concatenate(KIND), np.concatenate(KK), np.concatenate(ENT),
                                     np.concatenate(VAL))
        order = np.lexsort((rows, cols))  # CSC order: by column, then row
        pos = np.empty(len(order), np.int64)
        pos[order] = np.arange(len(order))
        sr, sc = rows[order], cols[order]
        if len(sr) > 1 and np.any((np.diff(sc) == 0) & (np.diff(sr) == 0)):
            raise RuntimeError("duplicate entries in the DAE Jacobian pattern")
        indptr = np.zeros(n + 1, np.int64)
        np.add.at(indptr, sc + 1, 1)
        indptr = np.cumsum(indptr)
        self.pattern = (indptr, sr.astype(np.int64), n)
        posA = -np.ones((nc, NS * NS), np.int64)
        posB = -np.ones((nc, 2 * NS), np.int64)
        sel = kind == 0
        posA[kidx[sel], ent[sel]] = pos[sel]
        sel = kind == 1
        posB[kidx[sel], ent[sel]] = pos[sel]
        sel = kind == 2
        cpos, cval = pos[sel], cval_all[sel]
        Ycsr = net.Ybb.tocsr()
        Ycsr.sort_indices()
        z3 = np.zeros((nc, 2, 2))
        self.arrays = DaeArrays(
            nx=np.int64(nx), nB=np.int64(nB), Yp=Ycsr.indptr.astype(np.int64),
            Yi=Ycsr.indices.astype(np.int64), Yx=Ycsr.data.astype(complex), posA=posA, posB=posB,
            posC=np.zeros(0, np.int64), const_pos=np.asarray(cpos, np.int64),
            const_val=np.asarray(cval, float), Fv=z3.copy(), Fi=z3.copy(), Fw=z3.copy(),
            Gv=z3.copy(), Gi=z3.copy(), VB=np.zeros(nB, complex), Jxx=np.zeros((nc, NS, NS)),
            Jxi=np.zeros((nc, NS, 2)), ns=ns, dropped=np.zeros(1, np.int64))
        self.n = n
        self.nx = nx
        self.mass_diag = np.concatenate([np.ones(nx), np.zeros(2 * nB)])
        self.args = (a, sa, system.buf, self.arrays)

    def kernels(self):
        return dae_kernel, dae_jac_kernel

    def python_kernels(self):
        return dae_kernel_py, dae_jac_kernel_py

    def with_system_arrays(self, sa) -> DaeForm:
        """The same form (pattern, positions) for new parameter rows ``sa`` of the same layout and
        converter status (the pattern depends on the network, the layout and the probed blocks
        of the first rows: an entry that new rows make nonzero outside it is counted)."""
        import copy

        if sa.active is not self.args[1].active and not np.array_equal(sa.active, self.args[1].active):
            raise ValueError("with_system_arrays: the converter status changed; build a new form")
        form = copy.copy(self)
        form.args = (self.args[0], sa, self.args[2], self.args[3])
        return form


@nb.njit(cache=True, nogil=True)
def _rodas4_dae(args, t0, t1, x0, t_out, X_out, rtol, atol, h0, hmax, max_steps, autonomous,
                jac_reuse, mass, st, tab, counters):
    """Rodas4 bound to the DAE kernels (cached; see solvers.rosenbrock.register_entry)."""
    return ros_core(dae_kernel, args, dae_jac_kernel, args, t0, t1, x0, t_out, X_out, rtol, atol,
                       h0, hmax, max_steps, autonomous, jac_reuse, mass, st, tab, counters)


register_entry(dae_kernel, dae_jac_kernel, _rodas4_dae, shared_args=True)
