"""The platform's own Newton-Raphson power flow on the augmented network.

Used to dispatch cases built from networkx graphs (and as a cross-check of
pandapower).  Nodes of the augmented network (:mod:`.ybus`):

* source internal nodes and ideal-source buses are slack nodes (fixed V);
* converter internal nodes are PQ (``p``, ``q`` given), PV (``p``, ``vm``)
  or slack (``vm``, angle 0), per the converter's ``mode``;
* buses are PQ nodes drawing their loads (constant power in the power flow;
  during the simulation each load becomes the impedance that draws the same
  power at the dispatch voltage, so the dispatch stays an equilibrium).

An island without a source and without a slack converter gets its
largest-rated converter as slack.  Polar Newton with the standard
derivatives dS/dVa = jV conj(I - Y V) and dS/dVm = V conj(Y Vn) + conj(I) Vn
(Vn = V/|V|), sparse LU per iteration.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.sparse.csgraph import connected_components

from ..case import Case, Dispatch
from ..errors import PowerFlowError
from .ybus import NodeMap, build_augmented


def solve_powerflow(case: Case, *, tol: float = 1e-10, max_iter: int = 30) -> Dispatch:
    """Solve the dispatch power flow; return a :class:`Dispatch` (system pu)."""
    nm = NodeMap.of(case)
    Y = build_augmented(case, nodes=nm).tocsr()
    n = nm.n
    cv, src = case.converters, case.sources
    kind = np.zeros(n, dtype=np.int8)  # 0 pq, 1 pv, 2 slack
    Ssp = np.zeros(n, dtype=complex)
    V0 = np.ones(n, dtype=complex)
    if len(case.loads):
        np.add.at(Ssp, case.loads.bus, -case.loads.s)
    for k in range(len(cv)):
        node = nm.conv_node[k]
        mode = cv.mode[k]
        Ssp[node] += cv.p[k] + 1j * cv.q[k]
        if mode == "pv":
            kind[node] = 1
            V0[node] = cv.vm[k]
        elif mode == "slack":
            kind[node] = 2
            V0[node] = cv.vm[k]
    for s in range(len(src)):
        kind[nm.src_node[s]] = 2
        V0[nm.src_node[s]] = src.v[s]
    # every island needs a slack
    ncomp, lab = connected_components(abs(Y) > 0, directed=False)
    for c in range(ncomp):
        members = lab == c
        if not np.any(kind[members] == 2):
            conv_in = [k for k in range(len(cv)) if lab[nm.conv_node[k]] == c]
            if not conv_in:
                continue
            k = max(conv_in, key=lambda j: cv.s_mva[j])
            kind[nm.conv_node[k]] = 2
            V0[nm.conv_node[k]] = cv.vm[k] if cv.mode[k] == "pv" else 1.0
    V0 = _shifted_start(case, nm, kind, V0)
    pv = np.flatnonzero(kind == 1)
    pq = np.flatnonzero(kind == 0)
    pvpq = np.concatenate([pv, pq])
    V = V0.copy()
    it = 0
    npvpq, npq = len(pvpq), len(pq)

    def mismatch(V):
        return V * np.conj(Y @ V) - Ssp

    mis = mismatch(V)
    F = np.concatenate([mis[pvpq].real, mis[pq].imag])
    norm = np.max(np.abs(F)) if F.size else 0.0
    while norm > tol and it < max_iter:
        it += 1
        Ibus = Y @ V
        Vn = V / np.abs(V)
        dV = sp.diags(V)
        dS_dVa = 1j * dV @ np.conj(sp.diags(Ibus) - Y @ dV)
        dS_dVm = dV @ np.conj(Y @ sp.diags(Vn)) + np.conj(sp.diags(Ibus)) @ sp.diags(Vn)
        dS_dVa = sp.csr_matrix(dS_dVa)
        dS_dVm = sp.csr_matrix(dS_dVm)
        J = sp.bmat(
            [
                [dS_dVa[pvpq][:, pvpq].real, dS_dVm[pvpq][:, pq].real],
                [dS_dVa[pq][:, pvpq].imag, dS_dVm[pq][:, pq].imag],
            ],
            format="csc",
        )
        try:
            dx = spla.spsolve(J, F)
        except RuntimeError as exc:  # singular
            raise PowerFlowError(f"dispatch power flow: singular Jacobian at iteration {it}") from exc
        if not np.all(np.isfinite(dx)):
            break
        Va = np.angle(V)
        Vm = np.abs(V)
        Va[pvpq] -= dx[:npvpq]
        Vm[pq] -= dx[npvpq:npvpq + npq]
        V = Vm * np.exp(1j * Va)
        mis = mismatch(V)
        F = np.concatenate([mis[pvpq].real, mis[pq].imag])
        norm = np.max(np.abs(F)) if F.size else 0.0
        if not np.isfinite(norm):
            break
    if not (np.isfinite(norm) and norm <= tol) or np.any(np.abs(V[pq]) < 0.2):
        absmis = np.abs(mis)
        absmis[kind == 2] = 0.0
        worst = int(np.nanargmax(np.where(np.isfinite(absmis), absmis, np.inf)))
        who = _node_name(case, nm, worst)
        detail = "" if np.isfinite(norm) else " (diverged)"
        raise PowerFlowError(
            f"dispatch power flow did not converge in {it} iterations{detail}: largest mismatch "
            f"{norm:.3g} pu at {who}; no operating point satisfies the set-points "
            + _conv_setpoints(case)
        )
    Sinj = V * np.conj(Y @ V)
    # a source's output: the injection at its node plus the loads there (ideal sources sit on a bus)
    s_src = Sinj[nm.src_node].copy() if len(src) else np.zeros(0, complex)
    if len(src) and len(case.loads):
        load_at = np.zeros(nm.n, complex)
        np.add.at(load_at, case.loads.bus, case.loads.s)
        s_src = s_src + load_at[nm.src_node]
    _check_plausible(case, nm, V, Sinj, max_iter)
    return Dispatch(
        v_bus=V[: nm.nb].copy(),
        v_conv=V[nm.conv_node].copy(),
        s_conv=Sinj[nm.conv_node].copy(),
        s_src=s_src,
        iterations=it,
        method="gridforming-newton",
    )


MAX_CONVERTER_LOADING = 3.0  # |S| / rating above which a solution is rejected
VOLTAGE_BAND = (0.5, 1.6)  # pu band outside which a solution is rejected


def _check_plausible(case: Case, nm: NodeMap, V: np.ndarray, Sinj: np.ndarray, it: int) -> None:
    """Reject converged but spurious solutions (Newton can land on far branches)."""
    vm = np.abs(V[: nm.nb])
    bad = np.flatnonzero((vm < VOLTAGE_BAND[0]) | (vm > VOLTAGE_BAND[1]))
    if len(bad):
        j = int(bad[np.argmax(np.abs(vm[bad] - 1))])
        raise PowerFlowError(
            f'dispatch power flow: bus "{case.buses.names[j]}" ends at |V| = {vm[j]:.3f} pu, outside '
            f"{VOLTAGE_BAND}; no acceptable operating point for the set-points " + _conv_setpoints(case))
    load = np.abs(Sinj[nm.conv_node]) * case.conv_scale()
    k = int(np.argmax(load))
    if load[k] > MAX_CONVERTER_LOADING:
        raise PowerFlowError(
            f'dispatch power flow: converter "{case.converters.names[k]}" would deliver |S| = '
            f"{load[k]:.3g} times its rating ({case.converters.mode[k]} node); no acceptable operating "
            "point for the set-points")


def _shifted_start(case: Case, nm: NodeMap, kind: np.ndarray, V0: np.ndarray) -> np.ndarray:
    """Flat start with the transformer phase shifts walked out from the slack nodes.

    Across an ideal tap tau = t e^{j phi} (from side) the no-load voltage is
    V_to = V_from / tau, so the angle drops by phi; a flat start that ignores
    large shifts (30 or 150 degrees) can make Newton diverge.
    """
    from collections import deque

    br = case.branches
    on = br.in_service.astype(bool)
    adj: dict[int, list[tuple[int, float]]] = {}
    for f, t, ph, o in zip(br.f, br.t, br.shift, on):
        if o:
            adj.setdefault(int(f), []).append((int(t), -float(ph)))
            adj.setdefault(int(t), []).append((int(f), float(ph)))
    for k in range(nm.nc):  # converter internal node <-> PCC, no shift
        a, b = int(nm.conv_node[k]), int(case.converters.bus[k])
        adj.setdefault(a, []).append((b, 0.0))
        adj.setdefault(b, []).append((a, 0.0))
    for s in range(len(case.sources)):
        a, b = int(nm.src_node[s]), int(case.sources.bus[s])
        if a != b:
            adj.setdefault(a, []).append((b, 0.0))
            adj.setdefault(b, []).append((a, 0.0))
    ang = np.full(nm.n, np.nan)
    q: deque[int] = deque()
    for node in np.flatnonzero(kind == 2):
        ang[node] = np.angle(V0[node])
        q.append(int(node))
    while q:
        a = q.popleft()
        for b, dth in adj.get(a, []):
            if np.isnan(ang[b]):
                ang[b] = ang[a] + dth
                q.append(b)
    ang = np.where(np.isnan(ang), 0.0, ang)
    fixed = kind == 2
    out = np.abs(V0) * np.exp(1j * ang)
    out[fixed] = V0[fixed]
    return out


def _node_name(case: Case, nm: NodeMap, node: int) -> str:
    if node < nm.nb:
        return f'bus "{case.buses.names[node]}"'
    if node < nm.nb + nm.nc:
        return f'converter "{case.converters.names[node - nm.nb]}"'
    s = int(np.flatnonzero(nm.src_node == node)[0])
    return f'source "{case.sources.names[s]}"'


def _conv_setpoints(case: Case) -> str:
    cv = case.converters
    items = []
    for k in range(min(len(cv), 6)):
        items.append(f'converter "{cv.names[k]}" (p={cv.p[k]:.4g}, q={cv.q[k]:.4g} pu, mode {cv.mode[k]})')
    more = " ..." if len(cv) > 6 else ""
    return "; ".join(items) + more


def dispatch(case: Case, **kw) -> Case:
    """Return a copy of ``case`` with :attr:`Case.dispatch` filled by the power flow."""
    c = case.copy()
    c.validate()
    c.dispatch = solve_powerflow(c, **kw)
    return c
