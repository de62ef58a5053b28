"""Exact algebraic (quasi-static phasor) network, docs/model.md section 2, item 1.

Augmented nodes are split into

* C: converter internal nodes (their voltages are controller outputs);
* S: fixed-voltage nodes (source internal nodes and ideal-source buses),
  with ``v_S(t) = v0 * mag * exp(j (phase + dw (t - t_ref)))``;
* B: every other node, eliminated.

With I = Y V and no injection at B nodes,

    Y_BB V_B = -Y_BC v_C - Y_BS v_S(t),
    i_k = y_c,k (v_k - V_pcc(k))          (current leaving converter k).

This is the Kron reduction, applied without ever forming the dense reduced
matrix: Y_BB is factorized once per topology by SuperLU (fill-reducing
ordering) and the factors are applied by compiled triangular solves
(:func:`lu_solve`, :func:`lu_solve_t`) inside the right-hand side.  Topology
events (trip, reclose, fault, load change, converter trip) build a new
:class:`AlgebraicNetwork`.
"""

from __future__ import annotations

from collections import namedtuple
from dataclasses import dataclass

import numba as nb
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .._jit import INTERNAL
from ..case import Case
from ..errors import InputError
from .sparse_lu import refactor_diagonal
from .ybus import NodeMap, build_augmented, conv_admittance_sys

NetArrays = namedtuple(
    "NetArrays",
    [
        "nB", "Lp", "Li", "Lx", "Up", "Ui", "Ux", "Ud", "perm_r", "perm_c",
        "pcc_b", "pcc_s", "yc", "bs_p", "bs_i", "bs_x", "v0", "mag", "phase", "dw", "t_ref",
        "pcc_in", "pcc_out", "bsr_perm", "bs_col", "bs_val", "ycs", "sym",
    ],
)


@dataclass
class NetworkState:
    """Switchable state of the network between events."""

    bus_shunt: np.ndarray  # per-bus extra admittance (loads as impedance + faults), system pu
    branch_on: np.ndarray
    conv_on: np.ndarray
    src_mag: np.ndarray
    src_phase: np.ndarray
    src_dw: np.ndarray
    src_t_ref: np.ndarray
    fault_y: np.ndarray  # per-bus fault admittance (BusFault), system pu: a shunt here, an RL
    # element to ground on the dynamic network (gridforming.dynamic)

    def copy(self) -> NetworkState:
        d = self.__dict__  # the fields, in order (a plain dataclass: no slots); writable copies
        return NetworkState(*[np.array(d[f]) for f in self.__dataclass_fields__])

    def key(self) -> tuple:
        """A hashable fingerprint of every field (equal keys: equal states, bit for bit)."""
        return tuple((np.asarray(getattr(self, f)).dtype.str, np.asarray(getattr(self, f)).tobytes())
                     for f in self.__dataclass_fields__)


class AlgebraicNetwork:
    """Factorized algebraic network of one topology.

    ``arrays`` is the :data:`NetArrays` tuple handed to compiled code.
    """

    def __init__(self, case: Case, state: NetworkState, symbolic=None):
        nm = NodeMap.of(case)
        self.case = case
        self.nodes = nm
        Y = build_augmented(
            case, bus_shunt=state.bus_shunt + state.fault_y, branch_on=state.branch_on,
            conv_on=state.conv_on, nodes=nm
        ).tocsr()
        fixed = np.zeros(nm.n, bool)
        fixed[nm.src_node] = True
        conv = np.zeros(nm.n, bool)
        conv[nm.conv_node] = True
        bmask = ~(fixed | conv)
        self.B = np.flatnonzero(bmask)
        self.S = nm.src_node.copy()
        posB = -np.ones(nm.n, dtype=np.int64)
        posB[self.B] = np.arange(len(self.B))
        posS = -np.ones(nm.n, dtype=np.int64)
        posS[self.S] = np.arange(len(self.S))
        self.Y = Y
        self.state = state
        self.Ybb = Y[self.B][:, self.B].tocsc()
        # Y_BB as built, with the shunts it was built with: the base of :meth:`with_shunts`
        self._base = (self.Ybb, state.bus_shunt + state.fault_y)
        self._fast = None
        Ybs = Y[self.B][:, self.S].tocsr()
        self.Ybs = Ybs
        nB = len(self.B)
        self.symbolic = None
        self.factor_method = "none"
        self.symmetric = False
        if nB:
            L, U, Ud, perm_r, perm_c = self._factorize(case, symbolic)
            self.nnz_lu = L.nnz + (L.nnz if self.symmetric else U.nnz) + nB
        else:
            L = U = sp.csc_matrix((0, 0), dtype=complex)
            Ud = np.zeros(0, complex)
            perm_r = perm_c = np.zeros(0, np.int64)
            self.nnz_lu = 0
        pcc = case.converters.bus
        bs_coo = Ybs.tocoo()
        yc = conv_admittance_sys(case) * state.conv_on
        self.arrays = NetArrays(
            nB=np.int64(nB),
            Lp=L.indptr.astype(np.int64), Li=L.indices.astype(np.int64), Lx=L.data.astype(complex),
            Up=U.indptr.astype(np.int64), Ui=U.indices.astype(np.int64),
            Ux=np.zeros(0, complex) if self.symmetric else U.data.astype(complex),
            Ud=1.0 / np.asarray(Ud, complex),  # stored inverted: multiply, never divide, in the solves
            perm_r=perm_r, perm_c=perm_c,
            pcc_b=posB[pcc].astype(np.int64), pcc_s=posS[pcc].astype(np.int64),
            yc=np.asarray(yc, complex),
            bs_p=Ybs.indptr.astype(np.int64), bs_i=Ybs.indices.astype(np.int64),
            bs_x=Ybs.data.astype(complex),
            v0=np.asarray(case.sources.v, complex).copy(),
            mag=np.asarray(state.src_mag, float).copy(),
            phase=np.asarray(state.src_phase, float).copy(),
            dw=np.asarray(state.src_dw, float).copy(),
            t_ref=np.asarray(state.src_t_ref, float).copy(),
            # permuted-space addressing for the fast path (no permutation passes)
            pcc_in=np.where(posB[pcc] >= 0, perm_r[np.maximum(posB[pcc], 0)] if nB else -1,
                            -1).astype(np.int64),
            pcc_out=np.where(posB[pcc] >= 0, perm_c[np.maximum(posB[pcc], 0)] if nB else -1,
                             -1).astype(np.int64),
            bsr_perm=(perm_r[bs_coo.row] if nB else np.zeros(0, np.int64)).astype(np.int64),
            bs_col=bs_coo.col.astype(np.int64),
            bs_val=bs_coo.data.astype(complex),
            # y_c scaled to converter pu currents (S_base / S_rated): the fast path's output
            ycs=np.asarray(yc * case.conv_scale(), complex),
            sym=bool(self.symmetric),
        )

    def with_shunts(self, state: NetworkState) -> AlgebraicNetwork | None:
        """The network for ``state`` when it differs from this one's only in bus shunt and fault
        admittances (load changes, bus faults): Y_BB's diagonal updated in place of a rebuild, a
        numeric refactorization on the same structure.  None when the fast path does not apply
        (another change, a changed bus that is not eliminated, no compiled factorization, a small
        pivot: the caller rebuilds)."""
        old = self.state
        if (self.symbolic is None or not (old.branch_on == state.branch_on).all()
                or not (old.conv_on == state.conv_on).all()):  # one case: equal shapes
            return None
        fast = self._fast_path()
        if fast is None:
            return None
        base, shunts, Ap, Ai, Aq0, pos_of_bus, q_of_bus = fast
        # the changes from the last full build's shunts (an exact return to them is no change)
        num = refactor_diagonal(self.symbolic, Ap, Ai, Aq0, q_of_bus,
                                np.asarray(state.bus_shunt, complex),
                                np.asarray(state.fault_y, complex), shunts)
        if num is None:
            return None
        Lx, Ux, Ud, dy = num
        new = object.__new__(AlgebraicNetwork)
        new.__dict__.update(self.__dict__)
        new.state, new.Y = state, None  # Y (augmented) is not kept on this path
        # Y_BB = base + the diagonal changes, built only if asked for (the run needs the factors)
        new._Ybb, new._ybb_delta = None, (base, pos_of_bus, dy)
        new.arrays = self.arrays._replace(Lx=Lx, Ux=self.arrays.Ux if self.symmetric else Ux,
                                          Ud=1.0 / Ud)  # a diagonal change keeps the symmetry
        return new

    @property
    def Ybb(self) -> sp.csc_matrix:
        """Y_BB (csc, system pu) of this network; on the :meth:`with_shunts` path built from the
        base and its diagonal changes at first use."""
        if self._Ybb is None:
            base, pos_of_bus, dy = self._ybb_delta
            buses = np.flatnonzero(dy != 0)
            y = base.copy()
            y.data[pos_of_bus[buses]] += dy[buses]
            self._Ybb = y
        return self._Ybb

    @Ybb.setter
    def Ybb(self, value: sp.csc_matrix) -> None:
        self._Ybb = value
        self._ybb_delta = None

    def _fast_path(self):
        """The arrays of :meth:`with_shunts`, computed once per full build (shared by the networks
        derived from it): base Y_BB and its shunts, the permuted base, the diagonal positions."""
        if self._fast is None and self.symbolic is not None:
            from .sparse_lu import permuted

            base, shunts = self._base
            Ap, Ai, Aq0, where = permuted(self.symbolic, base)
            n = base.shape[0]
            diag_pos = -np.ones(n, np.int64)  # position of (j, j) in base.data (first, if repeated)
            cols = np.repeat(np.arange(n), np.diff(base.indptr))
            hits = np.flatnonzero(base.indices == cols)
            jj, first = np.unique(cols[hits], return_index=True)
            diag_pos[jj] = hits[first]
            diag_q = np.where(diag_pos >= 0, where[np.maximum(diag_pos, 0)], -1)
            jb_of_bus = -np.ones(self.nodes.nb, np.int64)
            inb = self.B < self.nodes.nb
            jb_of_bus[self.B[inb]] = np.flatnonzero(inb)
            # per bus: its diagonal's position in base.data and in the permuted data; -1 when the
            # bus is not eliminated or has no stored diagonal (the fast path does not apply)
            jb = np.maximum(jb_of_bus, 0)
            ok = (jb_of_bus >= 0) & (diag_pos[jb] >= 0)
            pos_of_bus = np.where(ok, diag_pos[jb], -1)
            q_of_bus = np.where(ok, diag_q[jb], -1)
            self._fast = (base, shunts, Ap, Ai, Aq0, pos_of_bus, q_of_bus)
        return self._fast

    def _factorize(self, case: Case, symbolic):
        """Factors of Y_BB: compiled LU on a reusable symbolic structure, SuperLU as fallback."""
        from .sparse_lu import Symbolic, factorize

        A = self.Ybb
        # the structure travels with the case, so repeated runs (sweeps) reuse it; covers() checks
        # that the pattern still fits whatever changed since
        sym = symbolic if symbolic is not None else getattr(case, "_lu_symbolic", None)
        if sym is None or not sym.covers(A):
            sym = Symbolic.of(A)
        self.symbolic = sym
        case._lu_symbolic = sym
        num = factorize(sym, A)
        if num is not None:
            Lx, Ux, Ud = num
            n = sym.n
            L = sp.csc_matrix((Lx, sym.Li, sym.Lp), shape=(n, n))
            # complex symmetric Y_BB (no phase shifter): A = L D L^T, so U = D L^T is not kept and
            # the backward solve reads L (half the factor memory: at 1e5 buses it fits the cache)
            self.symmetric = (A != A.T).nnz == 0
            U = sp.csc_matrix((np.zeros(len(sym.Ui), complex) if self.symmetric else Ux, sym.Ui,
                               sym.Up), shape=(n, n))
            self.factor_method = "static-ordering LDL^T" if self.symmetric else "static-ordering LU"
            return L, U, Ud, sym.p, sym.p
        try:  # a small pivot: SuperLU with partial pivoting
            lu = spla.splu(A, permc_spec="MMD_AT_PLUS_A")
        except RuntimeError as exc:
            raise InputError(
                f'network "{case.name}": the bus admittance matrix is singular ({exc}); '
                "a part of the network is floating (no converter, source or shunt)"
            ) from None
        L = sp.csc_matrix(lu.L)
        U = sp.csc_matrix(lu.U)
        if not np.allclose(L.diagonal(), 1.0):
            raise RuntimeError("SuperLU returned a non-unit L")
        Ud = U.diagonal()
        if np.any(np.abs(Ud) < 1e-300):
            raise InputError(f'network "{case.name}": the bus admittance matrix is singular')
        L = sp.tril(L, -1, format="csc")
        U = sp.triu(U, 1, format="csc")
        L.sort_indices()
        U.sort_indices()
        self.factor_method = "SuperLU"
        return L, U, Ud, lu.perm_r.astype(np.int64), lu.perm_c.astype(np.int64)

    def solve_matrix(self, B: np.ndarray) -> np.ndarray:
        """Y_BB^-1 B for a dense (nB x m) B, with the compiled factors."""
        X = np.array(B, dtype=complex, order="F", copy=True)
        work = np.zeros(int(self.arrays.nB), complex)
        for j in range(X.shape[1]):
            col = np.ascontiguousarray(X[:, j])
            lu_solve(self.arrays, col, work)
            X[:, j] = col
        return X

    # Python-level helpers (tests, Jacobians, diagnostics) -------------------
    def solve(self, v_conv: np.ndarray, t: float = 0.0):
        """(V_B, i_conv system pu) for converter voltages ``v_conv`` at time ``t``."""
        VB = np.zeros(int(self.arrays.nB), complex)
        ic = np.zeros(len(v_conv), complex)
        vs = np.zeros(len(self.arrays.v0), complex)
        work = np.zeros(int(self.arrays.nB), complex)
        net_solve(t, np.asarray(v_conv, complex), self.arrays, VB, ic, vs, work)
        return VB, ic

    def bus_voltages(self, VB: np.ndarray, vS: np.ndarray) -> np.ndarray:
        """Voltages of the case's buses from the solved B and S vectors."""
        nb = self.nodes.nb
        V = np.zeros(nb, complex)
        for j, node in enumerate(self.B):
            if node < nb:
                V[node] = VB[j]
        for j, node in enumerate(self.S):
            if node < nb:
                V[node] = vS[j]
        return V


def initial_network_state(case: Case) -> NetworkState:
    """Network state at the dispatch: loads as constant impedances at their dispatch voltage."""
    from .ybus import load_admittance

    if case.dispatch is None:
        raise InputError(f'case "{case.name}": has no dispatch; run the power flow first')
    ns = len(case.sources)
    return NetworkState(
        bus_shunt=load_admittance(case, case.dispatch.v_bus),
        branch_on=case.branches.in_service.astype(bool).copy(),
        conv_on=np.ones(case.n_conv),
        src_mag=np.ones(ns),
        src_phase=np.zeros(ns),
        src_dw=np.zeros(ns),
        src_t_ref=np.zeros(ns),
        fault_y=np.zeros(len(case.buses), complex),
    )


# ---------------------------------------------------------------------------
# compiled kernels
# ---------------------------------------------------------------------------


@nb.njit(cache=True, nogil=True)
def lu_solve(net, b, work):
    """Solve Y_BB x = b in place (b overwritten by x); ``work`` has length nB.

    SuperLU: Pr A Pc = L U  =>  y[perm_r] = b, L U z = y, x = z[perm_c].
    """
    n = net.nB
    y = work
    for i in range(n):
        y[net.perm_r[i]] = b[i]
    lu_tri(n, net.Lp, net.Li, net.Lx, net.Up, net.Ui, net.Ux, net.Ud, net.sym, y)
    for j in range(n):
        b[j] = y[net.perm_c[j]]


@nb.njit(cache=True, nogil=True)
def lu_solve_t(net, b, work):
    """Solve Y_BB^T x = b in place (plain transpose, no conjugation)."""
    n = net.nB
    z = work
    for j in range(n):
        z[net.perm_c[j]] = b[j]
    lu_tri_t(n, net.Lp, net.Li, net.Lx, net.Up, net.Ui, net.Ux, net.Ud, net.sym, z)
    for i in range(n):
        b[i] = z[net.perm_r[i]]


@nb.njit(cache=True, nogil=True, inline="always")
def lu_tri(n, Lp, Li, Lx, Up, Ui, Ux, Ud, sym, y):
    """Triangular solves L U z = y in place, in the factors' permuted space (Ud holds 1/diag);
    ``sym``: A = L D L^T (U = D L^T is not stored; the backward pass reads L by columns, two
    partial sums).

    The kernels below take arrays one by one, not the NetArrays tuple: numba
    increments the reference count of every member of a tuple at each call
    site that takes the tuple, which costs more than a small network's solve.
    """
    for j in range(n):
        yj = y[j]
        if yj != 0:
            for p in range(Lp[j], Lp[j + 1]):
                y[Li[p]] -= Lx[p] * yj
    if sym:
        for j in range(n - 1, -1, -1):  # x_j = z_j / d_j - sum_{i > j} L_ij x_i
            s0, s1 = y[j] * Ud[j], 0j
            p0, p1 = Lp[j], Lp[j + 1]
            m = p0 + (p1 - p0) // 2 * 2
            for p in range(p0, m, 2):
                s0 -= Lx[p] * y[Li[p]]
                s1 -= Lx[p + 1] * y[Li[p + 1]]
            if m < p1:
                s0 -= Lx[m] * y[Li[m]]
            y[j] = s0 + s1
        return
    for j in range(n - 1, -1, -1):
        yj = y[j] * Ud[j]
        y[j] = yj
        if yj != 0:
            for p in range(Up[j], Up[j + 1]):
                y[Ui[p]] -= Ux[p] * yj


@nb.njit(cache=True, nogil=True, inline="always")
def lu_tri_t(n, Lp, Li, Lx, Up, Ui, Ux, Ud, sym, z):
    """Triangular solves U^T L^T y = z in place, in the factors' permuted space (``sym``: A^T = A,
    the solve of :func:`lu_tri`)."""
    if sym:
        lu_tri(n, Lp, Li, Lx, Up, Ui, Ux, Ud, sym, z)
        return
    for j in range(n):
        s = z[j]
        for p in range(Up[j], Up[j + 1]):
            s -= Ux[p] * z[Ui[p]]
        z[j] = s * Ud[j]
    for j in range(n - 1, -1, -1):
        s = z[j]
        for p in range(Lp[j], Lp[j + 1]):
            s -= Lx[p] * z[Li[p]]
        z[j] = s


@nb.njit(cache=True, nogil=True, inline="always")
def net_currents(t, v, net, y, ic, vs):
    """Fast path of :func:`net_solve`: converter currents only, in pu of each converter's
    rating (y: work, permuted space).

    The right-hand side is assembled directly in SuperLU's row order and only
    the PCC entries are read back, so no permutation pass is needed.
    """
    source_voltages(t, net.v0, net.mag, net.phase, net.dw, net.t_ref, vs)
    nB = net.nB
    for j in range(nB):
        y[j] = 0j
    for p in range(len(net.bs_val)):
        y[net.bsr_perm[p]] -= net.bs_val[p] * vs[net.bs_col[p]]
    nc = len(v)
    for k in range(nc):
        jb = net.pcc_in[k]
        if jb >= 0:
            y[jb] += net.yc[k] * v[k]
    if nB > 0:
        lu_tri(nB, net.Lp, net.Li, net.Lx, net.Up, net.Ui, net.Ux, net.Ud, net.sym, y)
    for k in range(nc):
        jo = net.pcc_out[k]
        if jo >= 0:
            u = y[jo]
        else:
            u = vs[net.pcc_s[k]]
        ic[k] = net.ycs[k] * (v[k] - u)


@nb.njit(**INTERNAL)
def net_adjoint_fast(nB, pcc_in, pcc_out, yc, Lp, Li, Lx, Up, Ui, Ux, Ud, sym, h, w, z):
    """Fast path of :func:`net_adjoint` (z: work of length nB)."""
    for j in range(nB):
        z[j] = 0j
    nc = len(h)
    for k in range(nc):
        jo = pcc_out[k]
        if jo >= 0:
            z[jo] += yc[k] * h[k]
    if nB > 0:
        lu_tri_t(nB, Lp, Li, Lx, Up, Ui, Ux, Ud, sym, z)
    for k in range(nc):
        w[k] = yc[k] * h[k]
        ji = pcc_in[k]
        if ji >= 0:
            w[k] -= yc[k] * z[ji]


@nb.njit(cache=True, nogil=True, inline="always")
def source_voltages(t, v0, mag, phase, dw, t_ref, vs):
    for s in range(len(v0)):
        ang = phase[s] + dw[s] * (t - t_ref[s])
        vs[s] = v0[s] * mag[s] * (np.cos(ang) + 1j * np.sin(ang))


@nb.njit(cache=True, nogil=True)
def net_solve(t, v, net, VB, ic, vs, work):
    """Bus voltages VB and converter currents ic (system pu) from converter voltages v."""
    source_voltages(t, net.v0, net.mag, net.phase, net.dw, net.t_ref, vs)
    nB = net.nB
    for j in range(nB):
        s = 0j
        for p in range(net.bs_p[j], net.bs_p[j + 1]):
            s -= net.bs_x[p] * vs[net.bs_i[p]]
        VB[j] = s
    nc = len(v)
    for k in range(nc):
        jb = net.pcc_b[k]
        if jb >= 0:
            VB[jb] += net.yc[k] * v[k]
    if nB > 0:
        lu_solve(net, VB, work)
    for k in range(nc):
        jb = net.pcc_b[k]
        if jb >= 0:
            u = VB[jb]
        else:
            u = vs[net.pcc_s[k]]
        ic[k] = net.yc[k] * (v[k] - u)


@nb.njit(cache=True, nogil=True)
def net_adjoint(net, h, w, tmp, work):
    """w = Y_red^T h for the Kron-reduced converter admittance (system pu).

    Y_red = Y_CC - Y_CB Y_BB^-1 Y_BC with Y_CC = diag(yc), Y_CB = -yc at the
    PCC, so Y_red^T h = yc h - yc (Y_BB^-T (yc h))_pcc.
    """
    nB = net.nB
    for j in range(nB):
        tmp[j] = 0j
    nc = len(h)
    for k in range(nc):
        jb = net.pcc_b[k]
        if jb >= 0:
            tmp[jb] += net.yc[k] * h[k]
    if nB > 0:
        lu_solve_t(net, tmp, work)
    for k in range(nc):
        jb = net.pcc_b[k]
        w[k] = net.yc[k] * h[k]
        if jb >= 0:
            w[k] -= net.yc[k] * tmp[jb]
