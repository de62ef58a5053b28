"""Dynamic (dq) network form of a system: M z' = F(t, z), docs/model.md section 2, item 2.

z = [x, i_E, V_N]: the controller states x (as in :class:`~gridforming.system.System`), the
currents of the series elements (Re, Im per element) and the node voltages (Re, Im per node),
all in system pu in the frame rotating at w0 (docs/model.md 1).

Series elements, in this order (the layout is fixed per case, so a form rebuilt after an event
continues from the old z):

* every branch of the case (pi model, complex tap tau = tap e^{j shift} on the from side, as in
  :mod:`.network.ybus`); a branch out of service carries a frozen zero current (row 0 = -i);
* one coupling per converter, from its internal voltage v_k = (x[off], x[off+1]) to its PCC,
  z_c in system pu (z_c,rating * S_base / S_rated), tau = 1; a tripped converter's coupling is
  out of service like a branch (i = 0);
* one Thevenin impedance per source with z != 0, from the fixed internal voltage v_s(t) to its bus;
* one fault element per bus in ``fault_buses`` (bus names, or indices as ints: the buses of a run's
  BusFault events, so the layout is the same before, during and after a fault), from the bus to
  ground with z_f = 1 / NetworkState.fault_y: at a node with capacitance and with x_f > 0 an
  inductor with its own current state (a static susceptance -j/x_f there would instead give an
  undamped mode near w0 / (x_f C_j) - w0, ~1e7 1/s for a bolted fault); out of service (i = 0)
  while no fault is applied.  A fault at a node without capacitance (which is then algebraic with
  the fault as its shunt), a capacitive fault, or one at a bus not in ``fault_buses`` stays a static
  shunt; ideal-source buses have no node (a fault there changes nothing, in both forms).
  Several faults at one bus share its element, z_f = 1 / (sum of their admittances): exact at
  steady state; when one of them clears, the element keeps the whole current.

Element e (docs/model.md 2, item 2, with the tap; row scaled by w0 / x so its mass entry is 1):

    di/dt = (w0 / x) (v_from / tau - v_to - (r + j x) i)          (x > 0, mass 1)
    0     = v_from / tau - v_to - r i                             (x = 0, mass 0)

It injects -i / conj(tau) into its from node and +i into its to node.  A branch made
quasi-static (``line_dynamics``, :func:`branch_dynamic`: by name, all or none, or every branch
whose own LC resonance lies above a cutoff) keeps its current as a state with mass 0, so the
row is the phasor relation 0 = v_from / tau - v_to - (r + j x) i, and both its end buses become
algebraic nodes (C_j = 0: every charging there is a static susceptance, already part of y_j; a
phasor branch between two dynamic capacitances would add a mode near w0 / (x C), faster than
the LC mode it removes); a dynamic branch between two such nodes is made quasi-static too (to
closure).  Its inductor no longer rings against the bus capacitances (the short-cable modes of
1e5 1/s and more); the equilibria and the state layout are unchanged.  Limitation: a dynamic
inductor that ends at an algebraic node with little static admittance (a lightly loaded cluster
of quasi-static cables) has a mode near w0 / (x |y|), which can be faster than the LC modes
removed; "none" (only the converter couplings, sources and faults dynamic) never has it, a
cutoff should be checked with ``small_signal(..., form="dynamic", line_dynamics=...)``.

Nodes = the buses that are not ideal-source buses (an ideal source, z = 0, fixes its bus voltage
v_s(t)).  Node j has the shunt admittance y_j = (fixed shunts) + NetworkState.bus_shunt (loads as
impedances, faults) + (j b/2 of each in-service branch end, / |tau|^2 on the from side), exactly
the diagonal of :func:`.network.ybus.build_augmented`.  Its capacitance C_j (pu susceptance at w0)
is the *positive* susceptance of the line charging (b/2 per in-service end, b > 0, with the same
1/|tau|^2) plus that of the capacitive fixed shunts (Im y > 0); loads, faults and inductive
shunts are static.  With C_j the dynamic part of y_j:

    dV/dt = (w0 / C_j) (sum of element currents into j - y_j V)  (C_j > 0, mass 1)
    0     = sum of element currents into j - y_j V               (C_j = 0, mass 0)

i.e. (C_j / w0) dV/dt = I_j - (y_j - j C_j) V - j C_j V.  With all derivatives zero these are
the algebraic network's equations I = Y V, so both forms share their equilibria.

The converters see v_k and i_k = i_coupling,k * S_base / S_rated (converter pu); their rows
are :func:`.converter.conv_rhs`.  The Jacobian has a fixed CSC pattern per topology: all
network entries are constant (precomputed values); every converter's full block over its own
states and its coupling current (d f_k / d x_k and d f_k / d i_coupling = Jxi * S_base / S_rated)
is filled by :func:`dyn_jac_kernel` from :func:`.converter.conv_blocks`.  The ``network``
gradient mode (network adjoint) is rejected.

Index: a node with C_j = 0 and y_j = 0 joined only by inductive elements (e.g. a transformer
star point, cigre-mv-der's 110 kV bus) would make the DAE index 2; such nodes get the dynamic-only
capacitance ``c_reg`` (default 1e-3 pu: (c_reg / w0) dV/dt = I_j - y_j V, y_j unchanged, so the
equilibria are untouched).  With ``c_reg = 0`` a singular algebraic block raises InputError.
"""

from __future__ import annotations

from collections import namedtuple

import numba as nb
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ._jit import INTERNAL
from .converter import conv_blocks, conv_rhs, conv_signal_extras, fresh_zeros, private_scratch
from .dae import CompiledForm
from .errors import InputError
from .network.algebraic import source_voltages
from .results import SIGNAL_UNITS, SIGNALS
from .signals import evaluate as evaluate_signals
from .signals import port_signals, signal_buffer
from .solvers.rosenbrock import register_entry, ros_core

# endpoint kinds of a series element (GROUND: the to-end of a fault element, voltage 0)
NODE, SOURCE, CONV, GROUND = 0, 1, 2, 3

# the work arrays the kernels write (a thread evaluating signals needs its own: _private)
DYN_WORK = ("v", "iconv", "w", "vs", "ie", "V", "Fv", "Fi", "Fw", "Gv", "Gi")
DynArrays = namedtuple("DynArrays", [
    "nx", "ne", "nn", "fk", "fi", "tk", "ti", "af", "at", "ai", "cf", "ct", "ysc", "cel", "scale",
    "posA", "posI", "const_pos", "const_val", "v0", "mag", "phase", "dw", "t_ref", *DYN_WORK,
    "dropped",
])


@nb.njit(cache=True, nogil=True, inline="always")
def _unpack(t, z, sa, d):
    """Converter voltages, source voltages, element currents, node voltages and converter-pu
    port currents from z (into the work arrays of ``d``)."""
    nx = d.nx
    for k in range(sa.nc):
        o = sa.off[k]
        d.v[k] = z[o] + 1j * z[o + 1]
    source_voltages(t, d.v0, d.mag, d.phase, d.dw, d.t_ref, d.vs)
    for e in range(d.ne):
        d.ie[e] = z[nx + 2 * e] + 1j * z[nx + 2 * e + 1]
    b = nx + 2 * d.ne
    for j in range(d.nn):
        d.V[j] = z[b + 2 * j] + 1j * z[b + 2 * j + 1]
    for k in range(sa.nc):
        d.iconv[k] = d.scale[k] * d.ie[d.cel[k]]


@nb.njit(cache=True, nogil=True, inline="always")
def _endpoint(kind, idx, d):
    if kind == NODE:
        return d.V[idx]
    if kind == SOURCE:
        return d.vs[idx]
    return d.v[idx]


@nb.njit(**INTERNAL)
def dyn_kernel(t, z, dz, args):
    """F(t, z) of M z' = F: controller rows, element rows, node rows (docs/model.md 2, item 2)."""
    sa, d = args
    _unpack(t, z, sa, d)
    nx = d.nx
    conv_rhs(z[:nx], dz[:nx], sa, d.v, d.iconv, d.w)
    b = nx + 2 * d.ne
    for j in range(d.nn):
        g = -d.ysc[j] * d.V[j]
        dz[b + 2 * j] = g.real
        dz[b + 2 * j + 1] = g.imag
    for e in range(d.ne):
        ie = d.ie[e]
        g = d.ai[e] * ie
        if d.af[e] != 0:
            g += d.af[e] * _endpoint(d.fk[e], d.fi[e], d)
        if d.at[e] != 0:
            g += d.at[e] * _endpoint(d.tk[e], d.ti[e], d)
        dz[nx + 2 * e] = g.real
        dz[nx + 2 * e + 1] = g.imag
        if d.fk[e] == NODE:
            c = d.cf[e] * ie
            dz[b + 2 * d.fi[e]] += c.real
            dz[b + 2 * d.fi[e] + 1] += c.imag
        if d.tk[e] == NODE:
            c = d.ct[e] * ie
            dz[b + 2 * d.ti[e]] += c.real
            dz[b + 2 * d.ti[e] + 1] += c.imag


@nb.njit(**INTERNAL)
def dyn_jac_kernel(t, z, vals, args):
    """Values of dF/dz in the fixed CSC pattern of :class:`DynamicForm`."""
    sa, d = args
    _unpack(t, z, sa, d)
    conv_blocks(z[:d.nx], sa, d.v, d.iconv, d.w, d.Fv, d.Fi, d.Fw, d.Gv, d.Gi)
    for p in range(len(d.const_pos)):
        vals[d.const_pos[p]] = d.const_val[p]
    NS = sa.Jxx.shape[1]
    for k in range(sa.nc):
        on = sa.active[k] != 0.0
        s = d.scale[k]
        for p in range(sa.ns[k]):
            for q in range(sa.ns[k]):
                pa = d.posA[k, p * NS + q]
                if pa >= 0:
                    vals[pa] = sa.Jxx[k, p, q] if on else 0.0
                elif on and sa.Jxx[k, p, q] != 0.0:  # outside the probed pattern: redone
                    d.dropped[0] += 1
            for q in range(2):
                pi = d.posI[k, 2 * p + q]
                if pi >= 0:
                    vals[pi] = s * sa.Jxi[k, p, q] if on else 0.0
                elif on and sa.Jxi[k, p, q] != 0.0:
                    d.dropped[0] += 1


@nb.njit(cache=True, nogil=True)
def dyn_kernel_py(t, z, dz, args):
    """:func:`dyn_kernel` callable from Python (the form's ``residual``)."""
    dyn_kernel(t, z, dz, args)


@nb.njit(cache=True, nogil=True)
def dyn_jac_kernel_py(t, z, vals, args):
    """:func:`dyn_jac_kernel` callable from Python (the form's ``jacobian``)."""
    dyn_jac_kernel(t, z, vals, args)


@nb.njit(cache=True, nogil=True)
def dyn_signals(ts, Z, args, dz, f0_hz, out):
    """Per saved time the signal rows (:func:`.signals.port_signals`)."""
    sa, d = args
    H = np.zeros(sa.nc)
    extra = np.zeros((5, sa.nc))
    for n in range(len(ts)):
        dyn_kernel(ts[n], Z[n], dz, args)
        conv_signal_extras(Z[n][:d.nx], dz[:d.nx], sa, d.v, d.iconv, d.w, H, extra)
        port_signals(n, d.v, d.iconv, dz, sa.off, H, extra, f0_hz, out)


def _private(args: tuple) -> tuple:
    """(sa, d) with this thread's own work arrays (a block of signal samples)."""
    sa, d = args
    return private_scratch(sa), d._replace(**{f: fresh_zeros(getattr(d, f)) for f in DYN_WORK})


LINE_DYNAMICS = ('"all"', '"none"', "a list of branch names", '{"cutoff_hz": f}')


def parse_line_dynamics(text: str):
    """The ``line_dynamics`` of a text form (the CLI's ``--line-dynamics``): "all", "none",
    "cutoff:HZ" ({"cutoff_hz": HZ}) or branch names separated by commas (a list)."""
    if text in ("all", "none"):
        return text
    if text.startswith("cutoff:"):
        try:
            return {"cutoff_hz": float(text.split(":", 1)[1])}
        except ValueError:
            raise InputError(f"line dynamics cutoff:HZ needs a number, got {text!r}") from None
    names = [b.strip() for b in text.split(",") if b.strip()]
    if not names:
        raise InputError(f'line dynamics: give "all", "none", "cutoff:HZ" or branch names, got {text!r}')
    return names


def branch_dynamic(case, line_dynamics, C: np.ndarray, fixed: np.ndarray) -> np.ndarray:
    """Which branches keep their inductor dynamics (bool per branch); the others are quasi-static.

    ``line_dynamics``: "all" (default), "none", a list of the branch names that stay dynamic, or
    ``{"cutoff_hz": f}``: a branch is quasi-static when its own LC resonance
    f_res = f0 / sqrt(x C_eff) lies above f, with C_eff (pu susceptance at w0) the series
    combination of the capacitances C_j of its two end buses (the differential mode of an
    inductor between two capacitors to ground); an end held by an ideal source counts as an
    infinite capacitance, an end without capacitance is left out; a branch with no capacitance at
    either end has no resonance of its own and stays dynamic.  ``C`` (per bus) and ``fixed`` (bus
    held by an ideal source) are the form's.  A quasi-static branch keeps its current as a state
    with mass 0: 0 = v_from / tau - v_to - (r + j x) i, the equilibria are unchanged.
    """
    br = case.branches
    nbr = len(br)
    if isinstance(line_dynamics, str):
        if line_dynamics == "all":
            return np.ones(nbr, bool)
        if line_dynamics == "none":
            return np.zeros(nbr, bool)
        raise InputError(f"line_dynamics must be one of {', '.join(LINE_DYNAMICS)}, got {line_dynamics!r}")
    if isinstance(line_dynamics, dict):
        unknown = set(line_dynamics) - {"cutoff_hz"}
        if unknown or "cutoff_hz" not in line_dynamics:
            raise InputError(f'line_dynamics as a dict takes exactly the key "cutoff_hz", got '
                             f"{sorted(line_dynamics)}")
        fc = line_dynamics["cutoff_hz"]
        if isinstance(fc, bool) or not isinstance(fc, (int, float, np.number)) or not fc > 0 \
                or not np.isfinite(fc):
            raise InputError(f"line_dynamics cutoff_hz must be a positive frequency (Hz), got {fc!r}")
        return ~(branch_resonance_hz(case, C, fixed) > float(fc))  # NaN (no resonance): dynamic
    names = [line_dynamics] if not isinstance(line_dynamics, (list, tuple, set, np.ndarray)) \
        else list(line_dynamics)
    keep = np.zeros(nbr, bool)
    for nm in names:
        if not isinstance(nm, str):
            raise InputError(f"line_dynamics: branch names are strings, got {nm!r} "
                             f"(or one of {', '.join(LINE_DYNAMICS)})")
        keep[case.branch_index(nm)] = True
    return keep


def branch_resonance_hz(case, C: np.ndarray, fixed: np.ndarray) -> np.ndarray:
    """f_res = f0 / sqrt(x C_eff) per branch (Hz; inf without an inductance, NaN without a
    capacitance at either end), C_eff as in :func:`branch_dynamic`."""
    br = case.branches
    inv = np.zeros(len(br))
    have = np.zeros(len(br), bool)
    for end in (br.f, br.t):
        c = C[end]
        ok = (c > 0) & ~fixed[end]
        inv += np.where(ok, 1.0 / np.where(ok, c, 1.0), 0.0)
        have |= ok | fixed[end]
    with np.errstate(divide="ignore", invalid="ignore"):
        c_eff = np.where(inv > 0, 1.0 / np.where(inv > 0, inv, 1.0), np.inf)  # both ends fixed: inf
        f = np.where(br.x > 0, case.f0_hz / np.sqrt(br.x * c_eff), np.inf)
    return np.where(have, f, np.nan)


class DynamicForm(CompiledForm):
    """Dynamic-network DAE of a system for its current :class:`NetworkState` (one topology).

    ``net_state`` defaults to ``system.net_state``.  Attributes: ``n``, ``nx``, ``n_elements``,
    ``n_nodes``, ``regularized`` (nodes given ``c_reg``), ``mass_diag`` (0/1),
    ``pattern`` (CSC indptr, indices, n), ``args`` (compiled
    arguments), ``state_names`` (network states), ``names`` (all of z), ``node_bus`` (bus of
    each node), ``capacitance`` (C_j), ``shunt`` (y_j), ``element_names``.
    """

    SIGNALS = SIGNALS
    SIGNAL_UNITS = SIGNAL_UNITS

    def __init__(self, system, net_state=None, c_reg: float = 1e-3, fault_buses=(),
                 line_dynamics="all", full_blocks: bool | None = None):
        if system.sa.adj:
            raise InputError("the dynamic network form is not available for the `network` gradient "
                             "mode (it needs the algebraic network's adjoint)")
        system.enable_jacobians()
        case = system.case
        st = net_state if net_state is not None else system.net_state
        self.system = system
        self.net_state = st
        self.line_dynamics = line_dynamics  # as given (a form rebuilt after an event passes it on)
        if full_blocks is None:
            full_blocks = system.full_blocks_by_default()
        self.full_blocks = bool(full_blocks)
        sa = system.sa._replace(active=np.asarray(st.conv_on, float).copy(),
                                n_off=np.int64(np.sum(np.asarray(st.conv_on) == 0.0)))
        self.sa = sa
        w0 = case.w0
        nb_ = len(case.buses)
        nc = case.n_conv
        nx = system.nx
        br, src, cv = case.branches, case.sources, case.converters
        # nodes: buses without an ideal source
        ideal_src = -np.ones(nb_, np.int64)
        for s in range(len(src)):
            if src.z[s] == 0 and ideal_src[src.bus[s]] < 0:
                ideal_src[src.bus[s]] = s
        node_bus = np.flatnonzero(ideal_src < 0)
        node_of = -np.ones(nb_, np.int64)
        node_of[node_bus] = np.arange(len(node_bus))
        nn = len(node_bus)

        def bus_end(b):
            return (NODE, int(node_of[b])) if node_of[b] >= 0 else (SOURCE, int(ideal_src[b]))

        # elements
        el = []  # (name, from kind, from idx, to kind, to idx, tau, r, x, on)
        on_br = np.asarray(st.branch_on, bool)
        for m in range(len(br)):
            tau = br.tap[m] * np.exp(1j * br.shift[m])
            el.append((f"branch {br.names[m]}", *bus_end(br.f[m]), *bus_end(br.t[m]), tau,
                       br.r[m], br.x[m], bool(on_br[m])))
        zc = cv.z * case.s_base_mva / cv.s_mva
        cel = np.zeros(nc, np.int64)
        for k in range(nc):
            cel[k] = len(el)
            el.append((f"conv {cv.names[k]}", CONV, k, *bus_end(cv.bus[k]), 1.0 + 0j,
                       zc[k].real, zc[k].imag, bool(st.conv_on[k] != 0.0)))
        for s in range(len(src)):
            if src.z[s] != 0:
                el.append((f"source {src.names[s]}", SOURCE, s, *bus_end(src.bus[s]), 1.0 + 0j,
                           src.z[s].real, src.z[s].imag, True))
        # node shunts and (physical) capacitances
        y = np.zeros(nb_, complex)
        C = np.zeros(nb_)
        if len(case.shunts):
            np.add.at(y, case.shunts.bus, case.shunts.y)
            np.add.at(C, case.shunts.bus, np.maximum(case.shunts.y.imag, 0.0))
        y += np.asarray(st.bus_shunt, complex)
        for m in range(len(br)):
            if on_br[m]:
                a2 = abs(br.tap[m]) ** 2
                y[br.f[m]] += 0.5j * br.b[m] / a2
                y[br.t[m]] += 0.5j * br.b[m]
                C[br.f[m]] += max(br.b[m], 0.0) * 0.5 / a2
                C[br.t[m]] += max(br.b[m], 0.0) * 0.5
        # quasi-static branches (line_dynamics): their end buses become algebraic nodes (their
        # charging a static susceptance, already in y); a phasor branch between two dynamic
        # capacitances would add a mode near w0 / (x C), faster than the LC mode it removes
        self.branch_dynamic = branch_dynamic(case, line_dynamics, C, ideal_src >= 0)
        alg = np.zeros(nb_, bool)
        while True:  # closure: a dynamic branch between two algebraic nodes is quasi-static too
            qs = on_br & ~self.branch_dynamic
            alg[br.f[qs]] = alg[br.t[qs]] = True
            both = on_br & self.branch_dynamic & alg[br.f] & alg[br.t]
            if not both.any():
                break
            self.branch_dynamic = self.branch_dynamic & ~both
        C[alg] = 0.0
        # fault elements (module docstring): an inductive fault at a node with capacitance is an RL
        # element; otherwise (no capacitance: the node is algebraic with the fault as its shunt, not
        # regularized; a capacitive fault; a bus not in fault_buses) the fault stays a shunt
        fy = np.asarray(getattr(st, "fault_y", np.zeros(nb_)), complex)
        static_fault = fy.copy()
        self.fault_buses = []
        for name in fault_buses:
            b = case.bus_index(name) if isinstance(name, str) else int(name)
            if node_of[b] < 0 or b in self.fault_buses:
                continue  # an ideal-source bus: its voltage is fixed, a fault there has no effect
            self.fault_buses.append(b)
            zf = 1.0 / fy[b] if fy[b] != 0 else 0j
            on = fy[b] != 0 and zf.imag > 0 and C[b] > 0
            if on:
                static_fault[b] = 0.0
            el.append((f"fault {case.buses.names[b]}", NODE, int(node_of[b]), GROUND, 0, 1.0 + 0j,
                       zf.real if on else 0.0, zf.imag if on else 0.0, bool(on)))
        ne = len(el)
        y += static_fault
        yn, Cn = y[node_bus], C[node_bus].copy()
        # regularization: a node with neither capacitance nor shunt joined only by inductive elements
        # would make the DAE index 2; it gets the dynamic-only capacitance c_reg (not part of y_j,
        # so the equilibria stay exactly the algebraic network's)
        self.regularized = np.flatnonzero((Cn == 0) & (yn == 0))
        if c_reg > 0:
            Cn[self.regularized] = c_reg
        sn = np.where(Cn > 0, w0 / np.where(Cn > 0, Cn, 1.0), 1.0)  # node row scale
        # element coefficients: row = af v_from + at v_to + ai i
        fk = np.array([e[1] for e in el], np.int64)
        fi = np.array([e[2] for e in el], np.int64)
        tk = np.array([e[3] for e in el], np.int64)
        ti = np.array([e[4] for e in el], np.int64)
        tau = np.array([e[5] for e in el], complex)
        r = np.array([e[6] for e in el], float)
        x = np.array([e[7] for e in el], float)
        eon = np.array([e[8] for e in el], bool)
        if np.any(eon & (x < 0)):
            bad = [el[e][0] for e in np.flatnonzero(eon & (x < 0))]
            raise InputError(f"dynamic network: series element(s) {', '.join(bad[:5])} have a "
                             "negative reactance (a series capacitor has no inductor-current state)")
        if np.any(eon & (x == 0) & (r == 0)):
            bad = [el[e][0] for e in np.flatnonzero(eon & (x == 0) & (r == 0))]
            raise InputError(f"dynamic network: series element(s) {', '.join(bad[:5])} have zero "
                             "impedance")
        dyn_el = eon & (x > 0)
        dyn_el[:len(br)] &= self.branch_dynamic
        se = np.where(dyn_el, w0 / np.where(x > 0, x, 1.0), 1.0)
        af = np.where(eon, se / tau, 0.0)
        at = np.where(eon & (tk != GROUND), -se, 0.0).astype(complex)
        ai = np.where(eon, -se * (r + 1j * x), -1.0)
        # node injections: -i / conj(tau) at the from node, +i at the to node (row scale of the node)
        cf = np.zeros(ne, complex)
        ct = np.zeros(ne, complex)
        for e in range(ne):
            if eon[e] and fk[e] == NODE:
                cf[e] = -sn[fi[e]] / np.conj(tau[e])
            if eon[e] and tk[e] == NODE:
                ct[e] = sn[ti[e]]
        ysc = sn * yn
        # pattern: rows/cols with constant values, and the controller (variable) entries
        n = nx + 2 * ne + 2 * nn
        eb = nx
        nb0 = nx + 2 * ne
        # network entries as complex 2x2 blocks (row, col, value), expanded to real entries at once
        br_, bc_, bv_ = [], [], []
        E = np.arange(ne)
        eb_rows = eb + 2 * E
        br_.append(eb_rows)
        bc_.append(eb_rows)
        bv_.append(ai.astype(complex))
        for kind, idx, coef in ((fk, fi, af), (tk, ti, at)):
            cols = np.where(kind == NODE, nb0 + 2 * idx,
                            np.where(kind == CONV, np.asarray(sa.off)[np.where(kind == CONV, idx, 0)], -1))
            m = cols >= 0
            br_.append(eb_rows[m])
            bc_.append(cols[m])
            bv_.append(np.asarray(coef, complex)[m])
        for kind, idx, coef in ((fk, fi, cf), (tk, ti, ct)):
            m = kind == NODE
            br_.append(nb0 + 2 * idx[m])
            bc_.append(eb_rows[m])
            bv_.append(coef[m])
        J = np.arange(nn)
        br_.append(nb0 + 2 * J)
        bc_.append(nb0 + 2 * J)
        bv_.append(-ysc.astype(complex))
        R0, C0, V0 = (np.concatenate(br_).astype(np.int64), np.concatenate(bc_).astype(np.int64),
                      np.concatenate(bv_))
        # _real_block(c) = [[Re, -Im], [Im, Re]]
        rr = np.concatenate([R0, R0, R0 + 1, R0 + 1])
        cc = np.concatenate([C0, C0 + 1, C0, C0 + 1])
        vv = np.concatenate([V0.real, -V0.imag, V0.imag, V0.real])
        Cm = sp.coo_matrix((vv, (rr, cc)), shape=(n, n)).tocsc()
        Cm.sum_duplicates()
        Cm.sort_indices()
        # controller (variable) entries: every converter's full block and its coupling-current columns
        NS = int(sa.Jxx.shape[1])
        ns_k = np.asarray(system.ns, np.int64)
        off_k = np.asarray(sa.off, np.int64)
        vr, vc, vk, ve, vkind = [], [], [], [], []
        mA, mI = (None, None) if full_blocks else system.block_pattern()
        for m in np.unique(ns_k):
            ks = np.flatnonzero(ns_k == m)
            P, Q = np.meshgrid(np.arange(m), np.arange(m), indexing="ij")
            P, Q = P.ravel(), Q.ravel()
            keep = (slice(None) if mA is None else mA[ks][:, :m, :m].reshape(len(ks), -1).ravel())
            vr.append((off_k[ks][:, None] + P).ravel()[keep])
            vc.append((off_k[ks][:, None] + Q).ravel()[keep])
            vk.append(np.repeat(ks, m * m)[keep])
            ve.append(np.tile(P * NS + Q, len(ks))[keep])
            vkind.append(np.zeros(len(ks) * m * m, np.int64)[keep])
            P2, Q2 = np.meshgrid(np.arange(m), np.arange(2), indexing="ij")
            P2, Q2 = P2.ravel(), Q2.ravel()
            keep = (slice(None) if mI is None else mI[ks][:, :m, :].reshape(len(ks), -1).ravel())
            vr.append((off_k[ks][:, None] + P2).ravel()[keep])
            vc.append((eb + 2 * cel[ks][:, None] + Q2).ravel()[keep])
            vk.append(np.repeat(ks, 2 * m)[keep])
            ve.append(np.tile(2 * P2 + Q2, len(ks))[keep])
            vkind.append(np.ones(len(ks) * 2 * m, np.int64)[keep])
        cat = (lambda L: np.concatenate(L).astype(np.int64) if L else np.zeros(0, np.int64))  # noqa: E731
        vr, vc, vk, ve, vkind = cat(vr), cat(vc), cat(vk), cat(ve), cat(vkind)
        Cc = Cm.tocoo()
        allr = np.concatenate([Cc.row.astype(np.int64), vr])
        allc = np.concatenate([Cc.col.astype(np.int64), vc])
        keys = allc * n + allr
        order = np.argsort(keys, kind="stable")
        ukeys = keys[order]
        if len(ukeys) > 1 and np.any(ukeys[1:] == ukeys[:-1]):
            raise RuntimeError("controller entries overlap network entries in the dynamic pattern")
        sr = (ukeys % n).astype(np.int64)
        sc = (ukeys // n).astype(np.int64)
        indptr = np.zeros(n + 1, np.int64)
        np.add.at(indptr, sc + 1, 1)
        indptr = np.cumsum(indptr)
        self.pattern = (indptr, sr, n)
        pos = np.empty(len(keys), np.int64)
        pos[order] = np.arange(len(keys))
        nconst = len(Cc.data)
        const_pos = pos[:nconst].astype(np.int64)
        vpos = pos[nconst:]
        posA = -np.ones((nc, NS * NS), np.int64)
        posI = -np.ones((nc, 2 * NS), np.int64)
        posA[vk[vkind == 0], ve[vkind == 0]] = vpos[vkind == 0]
        posI[vk[vkind == 1], ve[vkind == 1]] = vpos[vkind == 1]
        z3 = np.zeros((nc, 2, 2))
        c = lambda m: np.zeros(m, complex)  # noqa: E731
        self.arrays = DynArrays(
            nx=np.int64(nx), ne=np.int64(ne), nn=np.int64(nn), fk=fk, fi=fi, tk=tk, ti=ti,
            af=af.astype(complex), at=at, ai=ai.astype(complex), cf=cf, ct=ct,
            ysc=ysc.astype(complex), cel=cel, scale=case.conv_scale().astype(float),
            posA=posA, posI=posI, const_pos=const_pos, const_val=Cc.data.astype(float),
            v0=np.asarray(src.v, complex).copy(), mag=np.asarray(st.src_mag, float).copy(),
            phase=np.asarray(st.src_phase, float).copy(), dw=np.asarray(st.src_dw, float).copy(),
            t_ref=np.asarray(st.src_t_ref, float).copy(),
            v=c(nc), iconv=c(nc), w=c(nc), vs=c(len(src)), ie=c(ne), V=c(nn),
            Fv=z3.copy(), Fi=z3.copy(), Fw=z3.copy(), Gv=z3.copy(), Gi=z3.copy(),
            dropped=np.zeros(1, np.int64))
        self.args = (sa, self.arrays)
        self.n, self.nx, self.n_elements, self.n_nodes = n, nx, ne, nn
        self.mass_diag = np.concatenate([np.ones(nx), np.repeat(dyn_el.astype(float), 2),
                                         np.repeat((Cn > 0).astype(float), 2)])
        self.node_bus = node_bus
        self.capacitance = Cn
        self.shunt = yn
        self.element_names = [e[0] for e in el]
        self.conv_element = cel
        self.state_names = ([f"{nm}.i_{a}" for nm in self.element_names for a in "dq"]
                            + [f"bus {case.buses.names[b]}.v_{a}" for b in node_bus for a in "dq"])
        self.names = list(system.state_names) + self.state_names
        self.f0_hz = case.f0_hz
        self._check_index1(case)

    def _check_index1(self, case) -> None:
        """The algebraic block (mass-0 rows and states) must be nonsingular: a node with neither
        capacitance nor shunt (y_j = 0) joined only by inductive elements makes the DAE index 2."""
        a = np.flatnonzero(self.mass_diag == 0.0)
        if len(a) == 0:
            return
        z = np.zeros(self.n)
        z[:self.nx] = self.system.x0  # nonzero converter voltages for the controller kernels
        A = self.jacobian(0.0, z, check=False)[a][:, a].tocsc()
        try:
            spla.splu(A)
        except RuntimeError:
            nb0 = self.nx + 2 * self.n_elements
            bad = [case.buses.names[self.node_bus[j]] for j in range(self.n_nodes)
                   if self.mass_diag[nb0 + 2 * j] == 0.0 and self.shunt[j] == 0]
            raise InputError("dynamic network: the algebraic part is singular (the DAE is not index 1); "
                             f"bus(es) {', '.join(bad[:5]) or '?'} have neither capacitance nor shunt "
                             "admittance (give them line charging or a shunt)") from None

    # ------------------------------------------------------------------
    def kernels(self):
        return dyn_kernel, dyn_jac_kernel

    def python_kernels(self):
        return dyn_kernel_py, dyn_jac_kernel_py

    def initial_state(self, x: np.ndarray, t: float = 0.0) -> np.ndarray:
        """z = [x, i_E, V_N] with the network at steady state for the controller states x.

        Solves the dynamic form's own network rows with all derivatives zero (a sparse LU of
        their constant Jacobian block): F_net(t, [x, y]) = 0 is linear in y.  At steady state
        these are the algebraic network's equations, so y agrees with ``system.net.solve``.
        """
        nx = self.nx
        z = np.zeros(self.n)
        z[:nx] = np.asarray(x, float)
        if self.n == nx:
            return z
        F0 = self.residual(t, z)[nx:]
        A = self.jacobian(t, z, check=False)[nx:, nx:].tocsc()
        try:
            y = spla.splu(A).solve(-F0)
        except RuntimeError as exc:
            raise InputError(f"dynamic network: the steady-state network equations are singular "
                             f"({exc}); a part of the network is floating") from None
        z[nx:] = y
        return z

    def consistent(self, t: float, z: np.ndarray) -> np.ndarray:
        """z with its algebraic (mass 0) components re-solved, the differential ones kept.

        For a restart after an event (new topology: a fault at an uncharged node, a trip).  The
        algebraic rows are affine in the network states, so one sparse solve is exact.
        """
        z = np.array(z, float)
        a = np.flatnonzero(self.mass_diag == 0.0)
        if len(a) == 0:
            return z
        F = self.residual(t, z)[a]
        A = self.jacobian(t, z, check=False)[a][:, a].tocsc()
        z[a] -= spla.splu(A).solve(F)
        return z

    def node_voltages(self, z: np.ndarray) -> np.ndarray:
        """Complex voltages of all buses (nodes from z, ideal-source buses from v_s at t = 0)."""
        case = self.system.case
        V = np.zeros(len(case.buses), complex)
        b = self.nx + 2 * self.n_elements
        V[self.node_bus] = z[b::2][: self.n_nodes] + 1j * z[b + 1::2][: self.n_nodes]
        src = case.sources
        a = self.arrays
        for s in range(len(src)):
            if src.z[s] == 0:
                V[src.bus[s]] = a.v0[s] * a.mag[s] * np.exp(1j * a.phase[s] - 1j * a.dw[s] * a.t_ref[s])
        return V

    def element_currents(self, Z: np.ndarray) -> np.ndarray:
        """Complex element currents (system pu), shape (..., n_elements)."""
        Z = np.asarray(Z, float)
        e = Z[..., self.nx:self.nx + 2 * self.n_elements]
        return e[..., 0::2] + 1j * e[..., 1::2]

    def signals(self, ts: np.ndarray, Z: np.ndarray, out: np.ndarray | None = None,
                threads: int | None = None) -> np.ndarray:
        """Signals (nt, len(SIGNALS), nc) as :meth:`System.signals` (``out`` and ``threads``
        likewise), i from the coupling-current states."""
        out = signal_buffer(out, (len(ts), len(self.SIGNALS), int(self.sa.nc)))
        if len(ts):
            evaluate_signals(dyn_signals, np.ascontiguousarray(ts, float),
                             np.ascontiguousarray(np.atleast_2d(Z), float), self.args, self.n,
                             float(self.f0_hz), out, _private, threads)
        return out


@nb.njit(cache=True, nogil=True)
def _rodas4_dyn(args, t0, t1, x0, t_out, X_out, rtol, atol, h0, hmax, max_steps, autonomous,
                jac_reuse, mass, st, tab, counters):
    """Rodas4 bound to the dynamic-network kernels (cached; see solvers.rosenbrock.register_entry)."""
    return ros_core(dyn_kernel, args, dyn_jac_kernel, args, t0, t1, x0, t_out, X_out, rtol, atol,
                       h0, hmax, max_steps, autonomous, jac_reuse, mass, st, tab, counters)


register_entry(dyn_kernel, dyn_jac_kernel, _rodas4_dyn, shared_args=True)
