"""Assembly: converters + network -> one compiled right-hand side and its Jacobians.

State vector ``x``: the controllers' states, converter after converter, at
offsets ``off[k]`` (the ``ideal`` fidelity has two states per converter,
the converter voltage v_k = x[off] + j x[off+1] in pu).  The network is
algebraic (:mod:`.network.algebraic`): for given converter voltages it
yields the bus voltages V_B and the port currents i_k.  The assembler only
sees controller codes, state offsets and ports (v, i, and for adjoint
controllers the cotangent g and network gradient w).

Two Jacobians:

* :meth:`System.jac_dae`: the sparse Jacobian of the index-1 DAE
  ``M z' = F(t, z)``, z = [x, Re/Im V_B], M = diag(I, 0): controller rows
  couple only a converter's own states and its PCC voltage; network rows
  are the constant real form of [Y_BC, Y_BB].  This is the sparse system a
  stiff solver with mass matrix factorizes.
* :meth:`System.jac_ode`: the Jacobian of the ODE x' = f(t, x) with the
  network eliminated, J = Fv + Fi T + Fw T^T (Gv + Gi T), T = d i/d v the
  (dense) Kron-reduced map; for small and medium systems (scipy BDF/Radau).
"""

from __future__ import annotations

from collections import namedtuple

import numba as nb
import numpy as np
import scipy.sparse as sp

from . import controllers as ctl
from . import inner, rows
from ._jit import INTERNAL
from .case import Case
from .controllers.tables import call_cotangent, call_rhs, kernels_in
from .converter import (
    conv_blocks,
    conv_rhs,
    conv_rhs_py,
    conv_signal_extras,
    fresh_zeros,
    ideal_signal_extras,
    private_scratch,
    scratch,
)
from .errors import InputError
from .network.algebraic import AlgebraicNetwork, NetworkState, net_adjoint_fast, net_currents
from .results import SIGNAL_UNITS, SIGNALS
from .signals import evaluate as evaluate_signals
from .signals import port_signals, signal_buffer
from .solvers.dopri5 import dopri5_core, register_entry

SysArrays = namedtuple(
    "SysArrays", ["nc", "off", "codes", "modes", "grp_ptr", "grp_idx", "P", "scale", "active", "adj",
                  "n_off", "n_comp", "ns", "ooff", "vo", "To", "Toi", "dxo", "Jxx", "Jxi",
                  "k_rhs", "k_cot", "k_jac", "k_jacx", "k_energy"]
)
NET_CACHE_SIZE = 16  # full network builds kept per system (System._built)
# perturbation scales of System.block_pattern's probe states (0: the dispatch state itself)
BLOCK_PROBES = (0.0, 0.01, 0.1, 0.3, 1.0, 1.0, 3.0)
# converters from which the stiff forms use the probed blocks by default: below, the LU of W is
# cheap anyway and the probe's compiled block kernel (about 10 s on a first run) would not pay
SPARSE_BLOCKS_MIN_CONVERTERS = 50
Buf = namedtuple("Buf", ["v", "isys", "iconv", "w", "g", "h", "VB", "vs", "work", "tmp"])


def _buffers(nc: int, nB: int, ns: int) -> Buf:
    c = lambda n: np.zeros(n, complex)  # noqa: E731
    return Buf(c(nc), c(nc), c(nc), c(nc), c(nc), c(nc), c(nB), c(ns), c(nB), c(nB))


@nb.njit(cache=True, nogil=True, inline="always")
def _ports_local(t, x, net, sa, buf):
    """Converter voltages and port currents (converter pu) from the network."""
    v = buf.v
    for k in range(sa.nc):
        o = sa.off[k]
        v[k] = x[o] + 1j * x[o + 1]
    net_currents(t, v, net, buf.VB, buf.iconv, buf.vs)


@nb.njit(**INTERNAL)
def _adjoint(x, net, sa, buf):
    """Network gradient w = T^T g of the adjoint controllers' cotangents g (called, not inlined:
    the ideal kernel carries it behind a branch)."""
    nc = sa.nc
    for gi in range(len(sa.codes)):
        idx = sa.grp_idx[sa.grp_ptr[gi]:sa.grp_ptr[gi + 1]]
        call_cotangent(sa.k_cot[sa.codes[gi]], x, idx, sa.off, buf.v, buf.iconv, sa.P, buf.g)
    for k in range(nc):
        buf.h[k] = sa.scale[k] * np.conj(buf.g[k]) * sa.active[k]
    net_adjoint_fast(net.nB, net.pcc_in, net.pcc_out, net.yc, net.Lp, net.Li, net.Lx, net.Up,
                     net.Ui, net.Ux, net.Ud, net.sym, buf.h, buf.w, buf.tmp)
    for k in range(nc):
        buf.w[k] = np.conj(buf.w[k])


@nb.njit(cache=True, nogil=True)
def _ports(t, x, net, sa, buf):
    """Ports and, for adjoint controllers, the network gradient (w stays zero otherwise)."""
    _ports_local(t, x, net, sa, buf)
    if sa.adj:
        _adjoint(x, net, sa, buf)


@nb.njit(cache=True, nogil=True, inline="always")
def _controllers(x, dx, sa, buf):
    """Ideal converters only: each group's rhs kernel from the system's table (the hot path)."""
    for gi in range(len(sa.codes)):
        idx = sa.grp_idx[sa.grp_ptr[gi]:sa.grp_ptr[gi + 1]]
        call_rhs(sa.k_rhs[sa.codes[gi]], x, dx, idx, sa.off, buf.v, buf.iconv, buf.w, sa.P)
    if sa.n_off > 0:
        for k in range(sa.nc):
            if sa.active[k] == 0.0:
                for q in range(sa.ns[k]):
                    dx[sa.off[k] + q] = 0.0


@nb.njit(cache=True, nogil=True)
def system_rhs(t, x, dx, net, sa, buf):
    """dx = f(t, x) for the whole system (any controller, any fidelity)."""
    _ports(t, x, net, sa, buf)
    if sa.n_comp == 0:
        _controllers(x, dx, sa, buf)
    else:
        conv_rhs(x, dx, sa, buf.v, buf.iconv, buf.w)


@nb.njit(**INTERNAL)
def rhs_kernel(t, x, dx, args):
    """Solver-facing kernel f(t, x, dx, args), args = (net, sa, buf), ideal converters, with the
    network adjoint for adjoint controllers (PH-LVOC ``network`` gradient mode).

    One kernel (and so one compiled solver entry and one signals entry) for both: the adjoint is
    a call behind ``sa.adj``, so the local path pays one branch; the kernel is called by the
    solver loops, not inlined into their call sites (one compile shared by all of them).
    """
    net, sa, buf = args
    _ports_local(t, x, net, sa, buf)
    if sa.adj:
        _adjoint(x, net, sa, buf)
    _controllers(x, dx, sa, buf)


@nb.njit(**INTERNAL)
def rhs_kernel_comp(t, x, dx, args):
    """Solver-facing kernel for systems with composite (lc, virtual-impedance) converters."""
    net, sa, buf = args
    _ports_local(t, x, net, sa, buf)
    conv_rhs(x, dx, sa, buf.v, buf.iconv, buf.w)


@nb.njit(cache=True, nogil=True)
def system_blocks(t, x, net, sa, buf, Fv, Fi, Fw, Gv, Gi):
    _ports(t, x, net, sa, buf)
    conv_blocks(x, sa, buf.v, buf.iconv, buf.w, Fv, Fi, Fw, Gv, Gi)


@nb.njit(cache=True, nogil=True, inline="always")
def _signals_loop(kernel, extras, ts, X, args, dx, f0_hz, out):
    """Per saved time the signal rows (:func:`.signals.port_signals`); the ports and dx from the
    run's own right-hand-side kernel (called; one cached entry per kernel)."""
    net, sa, buf = args
    H = np.zeros(sa.nc)
    extra = np.zeros((5, sa.nc))
    for n in range(len(ts)):
        x = X[n]
        kernel(ts[n], x, dx, args)
        extras(x, dx, sa, buf.v, buf.iconv, buf.w, H, extra)
        port_signals(n, buf.v, buf.iconv, dx, sa.off, H, extra, f0_hz, out)


@nb.njit(cache=True, nogil=True)
def signals_local(ts, X, args, dx, f0_hz, out):
    """Signals of a system of ideal converters (every converter's mode M_IDEAL)."""
    _signals_loop(rhs_kernel, ideal_signal_extras, ts, X, args, dx, f0_hz, out)


@nb.njit(cache=True, nogil=True)
def signals_comp(ts, X, args, dx, f0_hz, out):
    _signals_loop(rhs_kernel_comp, conv_signal_extras, ts, X, args, dx, f0_hz, out)


def _private(args: tuple) -> tuple:
    """(net, sa, buf) with this thread's own buffers and converter scratch (a signal block)."""
    net, sa, buf = args
    return net, private_scratch(sa), Buf(*(fresh_zeros(a) for a in buf))


def _real_block(c: complex) -> np.ndarray:
    return np.array([[c.real, -c.imag], [c.imag, c.real]])


class System:
    """A case with a controller on every converter, ready to integrate.

    ``controller``: a registry name for all converters, or a dict
    {converter name: controller name}.  ``params``: values for all
    converters; ``converter_params``: {converter name: {param: value}}
    overriding them (explicit set-points override the dispatch).
    """

    def __init__(self, case: Case, controller="ph-lvoc", params: dict | None = None,
                 converter_params: dict | None = None, net_state: NetworkState | None = None,
                 fidelity="ideal"):
        from .network.algebraic import initial_network_state

        if case.dispatch is None:
            raise InputError(f'case "{case.name}": has no dispatch; run the power flow first')
        self.case = case
        nc = case.n_conv
        names = case.converters.names
        assign, fids, mods = rows.assignment(case, controller, fidelity)
        scale = case.conv_scale()
        self.controller_names = assign
        self.fidelities = fids
        self.modules = mods
        self.params = dict(params or {})
        self.converter_params = {k: dict(v) for k, v in (converter_params or {}).items()}
        P, modes_all, adj = rows.param_rows(case, assign, fids, self.params, self.converter_params)
        codes_all = np.array([ctl.CODES[a] for a in assign], dtype=np.int64)
        keys = codes_all * 16 + modes_all
        ukeys, inverse = np.unique(keys, return_inverse=True)
        grp_idx = np.argsort(inverse, kind="stable").astype(np.int64)
        counts = np.bincount(inverse, minlength=len(ukeys))
        grp_ptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        # state layout per (controller, mode, virtual-impedance filter): one name list per kind
        vi = inner.has_vi_filter(P) if nc else np.zeros(0, bool)
        # unique (code, mode, vi) rows through one int64 key: np.unique(axis=0) sorts rows slowly
        kkey = (codes_all * 16 + modes_all) * 2 + vi
        ukk, kind_of = np.unique(kkey, return_inverse=True)
        kinds = np.column_stack([ukk // 32, (ukk // 2) % 16, ukk % 2])
        kind_of = np.asarray(kind_of).reshape(-1)
        lay = [inner.state_names(int(md), ctl._MODULES[int(c)], bool(f)) for c, md, f in kinds]
        ns = np.array([len(lay[j][0]) for j in range(len(kinds))], np.int64)[kind_of] if nc else \
            np.zeros(0, np.int64)
        off = np.concatenate([[0], np.cumsum(ns)[:-1]]).astype(np.int64)
        shift = np.array([inner.outer_shift(int(md)) for _, md, _ in kinds], np.int64)
        ooff = off + (shift[kind_of] if nc else 0)
        self.nx = int(ns.sum())
        self.ns = ns
        self.modes = modes_all
        self.state_names = [f"{names[k]}.{s}" for k in range(nc) for s in lay[kind_of[k]][0]]
        self.state_units = [u for k in range(nc) for u in lay[kind_of[k]][1]]
        no_max = max([len(m.STATES) for m in mods] + [2])
        if adj and np.any(modes_all != inner.M_IDEAL):
            bad = names[int(np.flatnonzero(modes_all != inner.M_IDEAL)[0])]
            raise InputError(f'converter "{bad}": a system with a `network`-gradient controller '
                             "needs every converter at the ideal fidelity without limiter")
        codes = (ukeys // 16).astype(np.int64)
        self.sa = SysArrays(nc=np.int64(nc), off=off, codes=codes,
                            modes=(ukeys % 16).astype(np.int64), grp_ptr=grp_ptr,
                            grp_idx=grp_idx, P=P, scale=scale.astype(float),
                            active=np.ones(nc), adj=bool(adj), n_off=np.int64(0),
                            n_comp=np.int64(np.sum(modes_all != inner.M_IDEAL)), ns=ns, ooff=ooff,
                            **scratch(nc, self.nx, int(ns.max()) if nc else 2, no_max),
                            k_rhs=ctl.kernel_table("rhs", codes),
                            k_cot=ctl.kernel_table("cotangent", codes, unset=not adj),
                            k_jac=ctl.kernel_table("jac", codes, unset=True),
                            k_jacx=ctl.kernel_table("jac_extra", codes, unset=True),
                            k_energy=ctl.kernel_table("energy", codes))
        self.net_state = net_state or initial_network_state(case)
        self.set_network(self.net_state)
        disp = case.dispatch
        self.x0 = self.equilibrium_states(disp.v_conv, disp.s_conv * scale)
        self.stats = {"rhs": 0, "jac": 0}
        self.load_state = case.loads.s.astype(complex).copy()

    def equilibrium_states(self, v: np.ndarray, s: np.ndarray) -> np.ndarray:
        """States at the port operating point (v_k, s_k = P + jQ in converter pu) of every converter:
        the outer states from the controller's ``initial_states`` at its outer voltage (v, or
        v + Z_v i with a virtual impedance), the inner states at their steady state."""
        x = np.zeros(self.nx)
        sa = self.sa
        v = np.asarray(v, complex)
        with np.errstate(divide="ignore", invalid="ignore"):
            i = np.where(v != 0, np.conj(np.asarray(s, complex) / v), 0j)
        for gi in range(len(sa.codes)):
            idx = sa.grp_idx[sa.grp_ptr[gi]:sa.grp_ptr[gi + 1]]
            m = ctl._MODULES[int(sa.codes[gi])]
            no = len(m.STATES)
            if int(sa.modes[gi]) == inner.M_IDEAL:
                xo = ctl.initial_states(m, sa.P[idx, : m.NCOL], v[idx], i[idx])
                x[sa.off[idx][:, None] + np.arange(no)] = xo
                continue
            vo = np.array([inner.steady_state(sa.P[k], complex(v[k]), complex(i[k]))["v_o"] for k in idx])
            xo = ctl.initial_states(m, sa.P[idx, : m.NCOL], vo, i[idx])
            for n, k in enumerate(idx):
                o = sa.off[k]
                x[o:o + sa.ns[k]] = inner.initial_states(sa.P[k], complex(v[k]), complex(i[k]), no, xo[n])
        return x

    def param_rows(self, params: dict | None = None, converter_params: dict | None = None) -> np.ndarray:
        """The parameter rows of this system's assignment with ``params`` / ``converter_params``
        merged over the ones it was built with (for :meth:`set_params`)."""
        p = {**self.params, **(params or {})}
        cp = {k: dict(v) for k, v in self.converter_params.items()}
        for k, v in (converter_params or {}).items():
            cp.setdefault(k, {}).update(v)
        return rows.param_rows(self.case, self.controller_names, self.fidelities, p, cp)[0]

    # ------------------------------------------------------------------
    def set_network(self, state: NetworkState) -> None:
        """(Re)factorize the network for a topology/network state."""
        self.net_state = state
        old = getattr(self, "net", None)
        fast = old.with_shunts(state) if old is not None else None
        self.net = fast or self._built(state, old)
        if not (state.conv_on == self.sa.active).all():  # else: the same rows object
            active = np.asarray(state.conv_on, float).copy()
            self.sa = self.sa._replace(active=active, n_off=np.int64(np.sum(active == 0.0)))
        a, buf = self.net.arrays, getattr(self, "buf", None)
        nc, nB, ns = int(self.sa.nc), int(a.nB), len(a.v0)
        if buf is None or (len(buf.v), len(buf.VB), len(buf.vs)) != (nc, nB, ns):
            self.buf = _buffers(nc, nB, ns)  # scratch, written before read: kept when it fits
        self._T = None

    def _built(self, state: NetworkState, old) -> AlgebraicNetwork:
        """A full build of the network for ``state``, kept in a small per-system cache: a fleet or
        sweep repeats the same topology events (a converter or branch trip) in many runs, and a
        network is a pure function of (case, state), so a repeated state reuses its factors."""
        cache = self.__dict__.setdefault("_net_cache", {})
        key = state.key()
        net = cache.pop(key, None)
        if net is None:
            net = AlgebraicNetwork(self.case, state, symbolic=old.symbolic if old else None)
            while len(cache) >= NET_CACHE_SIZE:
                cache.pop(next(iter(cache)))  # the least recently used
        cache[key] = net
        return net

    def update_sources(self, state: NetworkState) -> None:
        """Change grid-source magnitude/phase/frequency without refactorizing."""
        self.net_state = state
        net = object.__new__(AlgebraicNetwork)  # a new object: networks are shared (the prepared
        net.__dict__.update(self.net.__dict__)  # model's, the build cache), never changed in place
        self.net = net
        net.arrays = net.arrays._replace(
            mag=np.asarray(state.src_mag, float).copy(), phase=np.asarray(state.src_phase, float).copy(),
            dw=np.asarray(state.src_dw, float).copy(), t_ref=np.asarray(state.src_t_ref, float).copy())

    def set_params(self, P: np.ndarray) -> None:
        """Replace the parameter rows (same shape).  Columns that fix a converter's state layout
        (inner mode, outer state count, the virtual impedance's current filter) cannot change."""
        P = np.ascontiguousarray(P, float)
        old = self.sa.P
        if P.shape != old.shape:
            raise InputError(f"parameter array must have shape {old.shape}, got {P.shape}")
        c0 = inner.ICOL0

        def layout(Q):
            return np.column_stack([Q[:, c0 + inner.I_MODE], Q[:, c0 + inner.I_NO], inner.has_vi_filter(Q)])

        bad = np.flatnonzero(np.any(layout(P) != layout(old), axis=1))
        if len(bad):
            raise InputError(f'converter "{self.case.converters.names[bad[0]]}": a parameter change may '
                             "not change the state layout (fidelity, limiter mode or whether "
                             "tau_vi > 0); build a new System instead")
        self.sa = self.sa._replace(P=P)

    @property
    def P(self) -> np.ndarray:
        return self.sa.P

    # ------------------------------------------------------------------
    @property
    def kernel(self):
        """(compiled f(t, x, dx, args), args) for the solvers."""
        if self.sa.adj:  # the ideal kernel (its adjoint branch on) for any fidelity, as before
            k = rhs_kernel
        elif self.sa.n_comp:
            k = rhs_kernel_comp
        else:
            k = rhs_kernel
        return k, (self.net.arrays, self.sa, self.buf)

    def rhs(self, t: float, x: np.ndarray) -> np.ndarray:
        dx = np.zeros_like(x)
        system_rhs(float(t), np.ascontiguousarray(x, float), dx, self.net.arrays, self.sa, self.buf)
        self.stats["rhs"] += 1
        return dx

    def ports(self, t: float, x: np.ndarray):
        """(v, i_conv, V_B, w) at (t, x): converter voltages and currents (conv pu).

        V_B (the eliminated node voltages, in :attr:`AlgebraicNetwork.B` order)
        comes from the full solve; the compiled fast path keeps only the PCCs.
        """
        _ports(float(t), np.ascontiguousarray(x, float), self.net.arrays, self.sa, self.buf)
        b = self.buf
        v = b.v.copy()
        VB, _ = self.net.solve(v, float(t))
        return v, b.iconv.copy(), VB, b.w.copy()

    def __reduce__(self):
        raise TypeError("a System holds the addresses of this process's compiled kernels "
                        "(controllers.tables) and cannot be pickled or copied; build it again "
                        "where it is needed (System(case, ...) or gf.prepare(...))")

    def enable_jacobians(self) -> None:
        """Put the controllers' Jacobian kernels into the system's tables (each compiled on first
        use).  Until then their slots write NaN blocks: a run that needs no Jacobian (DOPRI5)
        compiles none.  Every path that evaluates Jacobian blocks calls this first."""
        if kernels_in(self.sa.k_jac) == {ctl.tables.UNSET["jac"]}:
            self.sa = self.sa._replace(k_jac=ctl.kernel_table("jac", self.sa.codes),
                                       k_jacx=ctl.kernel_table("jac_extra", self.sa.codes))

    def blocks(self, t: float, x: np.ndarray):
        self.enable_jacobians()
        nc = int(self.sa.nc)
        arrs = [np.zeros((nc, 2, 2)) for _ in range(5)]
        system_blocks(float(t), np.ascontiguousarray(x, float), self.net.arrays, self.sa, self.buf,
                      *arrs)
        return arrs

    # DAE form ----------------------------------------------------------
    def dae_size(self) -> tuple[int, int]:
        return self.nx, 2 * int(self.net.arrays.nB)

    def dae_residual(self, t: float, z: np.ndarray) -> np.ndarray:
        """F(t, z) of M z' = F: controller rhs with V_B taken from z, network residual."""
        if self.sa.adj:
            raise InputError("the DAE form is not available for the `network` gradient mode "
                             "(its Jacobian is dense by construction); use jac_ode")
        nx, ny = self.dae_size()
        x, y = z[:nx], z[nx:]
        VB = y[0::2] + 1j * y[1::2]
        sa, a = self.sa, self.net.arrays
        v = x[sa.off] + 1j * x[sa.off + 1]
        from .network.algebraic import source_voltages

        vs = np.zeros(len(a.v0), complex)
        source_voltages(float(t), a.v0, a.mag, a.phase, a.dw, a.t_ref, vs)
        u = np.where(a.pcc_b >= 0, VB[np.maximum(a.pcc_b, 0)], vs[np.maximum(a.pcc_s, 0)]
                     if len(vs) else 0)
        iconv = a.yc * (v - u) * sa.scale
        # controller part with these ports
        dx = np.zeros(nx)
        w = np.zeros(len(v), complex)
        conv_rhs_py(np.ascontiguousarray(x), dx, sa, v, iconv, w)
        G = self.net.Ybb @ VB + self.net.Ybs @ vs
        Gc = np.zeros(ny // 2, complex)
        on = a.pcc_b >= 0
        np.add.at(Gc, a.pcc_b[on], -a.yc[on] * v[on])
        G = G + Gc
        out = np.zeros(nx + ny)
        out[:nx] = dx
        out[nx::2] = G.real
        out[nx + 1::2] = G.imag
        return out

    def dae_state(self, t: float, x: np.ndarray) -> np.ndarray:
        """z = [x, Re/Im V_B] consistent with x (V_B from the converter voltages alone: the same
        numbers as :meth:`ports`, without compiling its port and adjoint kernel for a DAE run)."""
        x = np.ascontiguousarray(x, float)
        off = self.sa.off
        VB, _ = self.net.solve(x[off] + 1j * x[off + 1], float(t))
        y = np.empty(2 * len(VB))
        y[0::2] = VB.real
        y[1::2] = VB.imag
        return np.concatenate([x, y])

    def mass_matrix(self) -> sp.csr_matrix:
        nx, ny = self.dae_size()
        return sp.diags(np.concatenate([np.ones(nx), np.zeros(ny)])).tocsr()

    def state_blocks(self, t: float, x: np.ndarray):
        """Per-converter Jacobian blocks over all of a converter's states.

        Returns (Jxx, Jxi, ns, (Fw, Gv, Gi)): Jxx[k] (NS x NS) is df_k/dx_k at fixed port
        current, Jxi[k] (NS x 2) is df_k/di_k (converter pu), ns[k] the converter's state
        count; the (v_d, v_q) part comes from the controllers' 2x2 kernels, further states
        from their ``jac_extra`` kernels.  Fw, Gv, Gi: the adjoint blocks (2x2, ports).
        """
        Fv, Fi, Fw, Gv, Gi = self.blocks(t, x)
        return self.sa.Jxx.copy(), self.sa.Jxi.copy(), self.ns, (Fw, Gv, Gi)

    def full_blocks_by_default(self) -> bool:
        """Whether the stiff forms keep full converter blocks unless told otherwise (fewer than
        SPARSE_BLOCKS_MIN_CONVERTERS converters)."""
        return int(self.sa.nc) < SPARSE_BLOCKS_MIN_CONVERTERS

    def block_pattern(self) -> tuple[np.ndarray, np.ndarray]:
        """Where the converter blocks can be nonzero with the current parameter rows: (Jxx != 0,
        Jxi != 0) at any of the probe states (the dispatch state, and random states around it
        with perturbations up to the states' own size plus 1 pu, so that limiters switch).  The
        sparse Jacobian patterns of the DAE and dynamic forms are built from it; their kernels
        count any entry outside it that turns nonzero, and the routine then redoes the segment
        with full blocks (:mod:`gridforming.routine.forms`), so a probe that missed an entry
        costs time, never accuracy."""
        hit = self.__dict__.get("_block_pattern")
        if hit is not None and hit[0] is self.sa.P:
            return hit[1]
        rng = np.random.default_rng(20261217)
        x0 = np.asarray(self.x0, float)
        nc, NS = int(self.sa.nc), int(self.sa.Jxx.shape[1])
        mA = np.zeros((nc, NS, NS), bool)
        mI = np.zeros((nc, NS, 2), bool)
        self.enable_jacobians()
        sa = self.sa
        self.sa = sa._replace(active=np.ones(nc), n_off=np.int64(0))  # every converter's blocks
        try:
            for scale in BLOCK_PROBES:
                x = x0 + scale * (np.abs(x0) + 1.0) * rng.standard_normal(len(x0))
                Jxx, Jxi, _, _ = self.state_blocks(0.0, x)
                mA |= ~(Jxx == 0.0)  # NaN counts as nonzero
                mI |= ~(Jxi == 0.0)
        finally:
            self.sa = sa  # the same rows object (the forms' caches key on it)
        self.__dict__["_block_pattern"] = (self.sa.P, (mA, mI))
        return mA, mI

    def jac_dae(self, t: float, x: np.ndarray) -> sp.csr_matrix:
        """Sparse dF/dz of the DAE at (t, x) (V_B consistent with x)."""
        if self.sa.adj:
            raise InputError("the sparse DAE Jacobian is not available for the `network` gradient "
                             "mode (dense by construction); use jac_ode")
        Jxx, Jxi, ns, _ = self.state_blocks(t, x)
        self.stats["jac"] += 1
        sa, a = self.sa, self.net.arrays
        nx, ny = self.dae_size()
        rows, cols, vals = [], [], []

        def add(r0, c0, M):
            for p in range(M.shape[0]):
                for q in range(M.shape[1]):
                    rows.append(r0 + p)
                    cols.append(c0 + q)
                    vals.append(M[p, q])

        for k in range(int(sa.nc)):
            o = sa.off[k]
            s = sa.scale[k]
            yk = a.yc[k]
            n_k = ns[k]
            A = Jxx[k, :n_k, :n_k].copy()
            A[:, :2] += Jxi[k, :n_k] @ _real_block(s * yk)
            add(o, o, A)
            jb = a.pcc_b[k]
            if jb >= 0:
                add(o, nx + 2 * jb, Jxi[k, :n_k] @ _real_block(-s * yk))
                add(nx + 2 * jb, o, _real_block(-yk))
        Ybb = self.net.Ybb.tocoo()
        for r, c, yv in zip(Ybb.row, Ybb.col, Ybb.data):
            add(nx + 2 * r, nx + 2 * c, _real_block(yv))
        n = nx + ny
        return sp.csr_matrix((vals, (rows, cols)), shape=(n, n))

    # ODE form ----------------------------------------------------------
    def kron_T(self) -> np.ndarray:
        """Dense T = d i_conv / d v (complex nc x nc): S (Y_CC - Y_CB Y_BB^-1 Y_BC)."""
        if self._T is None:
            a = self.net.arrays
            nc = int(self.sa.nc)
            if nc > 4000:
                raise InputError(f"dense Kron-reduced map requested for {nc} converters (> 4000); "
                                 "use the DAE Jacobian or the explicit solver")
            yc = a.yc
            Yr = np.diag(yc).astype(complex)
            on = np.flatnonzero(a.pcc_b >= 0)
            if len(on) and int(a.nB):
                E = np.zeros((int(a.nB), len(on)), complex)
                E[a.pcc_b[on], np.arange(len(on))] = yc[on]
                Z = self.net.solve_matrix(E)
                Yr[np.ix_(on, on)] -= yc[on][:, None] * Z[a.pcc_b[on], :]
            self._T = self.sa.scale[:, None] * Yr
        return self._T

    def jac_ode(self, t: float, x: np.ndarray) -> np.ndarray:
        """Dense df/dx with the network eliminated.

        J = blockdiag(Jxx) + Jxi T_ports (+ for adjoint controllers Fw T^T (Gv + Gi T)),
        where T = d i / d v is the Kron-reduced map acting on the port-voltage states.
        """
        Jxx, Jxi, ns, (Fw, Gv, Gi) = self.state_blocks(t, x)
        self.stats["jac"] += 1
        T = self.kron_T()
        nc = T.shape[0]
        Tr = np.zeros((2 * nc, 2 * nc))
        Tr[0::2, 0::2] = T.real
        Tr[0::2, 1::2] = -T.imag
        Tr[1::2, 0::2] = T.imag
        Tr[1::2, 1::2] = T.real
        off = self.sa.off
        port = np.concatenate([[off[k], off[k] + 1] for k in range(nc)])  # port-voltage states
        J = np.zeros((self.nx, self.nx))
        Ji = np.zeros((self.nx, 2 * nc))  # df/di (all states x port currents)
        for k in range(nc):
            n_k = ns[k]
            J[off[k]:off[k] + n_k, off[k]:off[k] + n_k] = Jxx[k, :n_k, :n_k]
            Ji[off[k]:off[k] + n_k, 2 * k:2 * k + 2] = Jxi[k, :n_k]
        J[:, port] += Ji @ Tr
        if self.sa.adj:
            def bd(B):
                return sp.block_diag(list(B), format="csr")

            J[np.ix_(port, port)] += bd(Fw) @ (Tr.T @ (bd(Gv).toarray() + bd(Gi) @ Tr))
        return J

    # signals -----------------------------------------------------------
    SIGNALS = SIGNALS
    SIGNAL_UNITS = SIGNAL_UNITS

    def signals(self, ts: np.ndarray, X: np.ndarray, out: np.ndarray | None = None,
                threads: int | None = None) -> np.ndarray:
        """Signals (nt, len(SIGNALS), nc) in converter pu; ``f`` is the absolute frequency in Hz.
        ``out``: a C-contiguous float array of that shape to fill (e.g. the run's own trace rows:
        no second buffer and copy); a new one by default.  ``threads``: of a large evaluation
        (:func:`.signals.evaluate`; the same bits for any count)."""
        out = signal_buffer(out, (len(ts), len(self.SIGNALS), int(self.sa.nc)))
        if len(ts):
            kernel, args = self.kernel
            entry = signals_comp if kernel is rhs_kernel_comp else signals_local
            evaluate_signals(entry, np.ascontiguousarray(ts, float), np.ascontiguousarray(X, float),
                             args, self.nx, float(self.case.f0_hz), out, _private, threads)
        return out


@nb.njit(cache=True, nogil=True)
def _dopri5_system(args, t0, t1, x0, t_out, X_out, rtol, atol, h0, hmax, max_steps, A, B, C, E, P,
                   counters):
    """DOPRI5 bound to :func:`rhs_kernel` (cached; see solvers.dopri5.register_entry)."""
    return dopri5_core(rhs_kernel, args, t0, t1, x0, t_out, X_out, rtol, atol, h0, hmax, max_steps,
                       A, B, C, E, P, counters)


@nb.njit(cache=True, nogil=True)
def _dopri5_system_comp(args, t0, t1, x0, t_out, X_out, rtol, atol, h0, hmax, max_steps, A, B, C, E,
                        P, counters):
    """DOPRI5 bound to :func:`rhs_kernel_comp` (cached)."""
    return dopri5_core(rhs_kernel_comp, args, t0, t1, x0, t_out, X_out, rtol, atol, h0, hmax,
                       max_steps, A, B, C, E, P, counters)


register_entry(rhs_kernel, _dopri5_system)
register_entry(rhs_kernel_comp, _dopri5_system_comp)
