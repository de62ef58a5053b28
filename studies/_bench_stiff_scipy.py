"""(b), (c) of the stiff benchmark (``bench_stiff.py``): scipy's Radau / BDF (the ``OdeSolver``
classes stepped as ``solve_ivp`` does) through a segment driver that repeats ``gf.simulate``'s event
handling on the dynamic network, with the algebraic components eliminated exactly where the mass
matrix has zeros (:class:`Reduced`); SuperLU factorizations and solves timed.
"""

from __future__ import annotations

import contextlib
import importlib
import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from _bench_stiff_scenario import dynamic_form, make_system, output_grid, scenario_events
from scipy.integrate import BDF, Radau
from scipy.integrate._ivp import bdf as _scipy_bdf
from scipy.integrate._ivp import radau as _scipy_radau

from gridforming.dynamic import DynamicForm
from gridforming.events import EventContext
from gridforming.solvers import make_solver

gf_model = importlib.import_module("gridforming.routine.model")

SCIPY_METHODS = {"Radau": Radau, "BDF": BDF}


# ---------------------------------------------------------------------------
# (b), (c): scipy's Radau / BDF through this script's segment driver
# ---------------------------------------------------------------------------


class Budget(Exception):
    pass


class ScipyProbe:
    def __init__(self):
        self.fun = 0.0
        self.jac = 0.0
        self.lu = 0.0
        self.solve = 0.0
        self.n_solve = 0
        self.solver = 0.0  # inside the OdeSolver objects (construction + steps + dense output)


class _TimedLU:
    __slots__ = ("lu", "probe")

    def __init__(self, lu, probe):
        self.lu, self.probe = lu, probe

    def solve(self, b):
        t0 = time.perf_counter()
        try:
            return self.lu.solve(b)
        finally:
            self.probe.solve += time.perf_counter() - t0
            self.probe.n_solve += 1


@contextlib.contextmanager
def timed_splu(probe: ScipyProbe):
    """Time SuperLU factorizations and solves inside scipy's Radau and BDF."""
    mods = (_scipy_radau, _scipy_bdf)
    orig = [m.splu for m in mods]

    def splu(A, *a, **k):
        t0 = time.perf_counter()
        lu = spla.splu(A, *a, **k)
        probe.lu += time.perf_counter() - t0
        return _TimedLU(lu, probe)

    for m in mods:
        m.splu = splu
    try:
        yield
    finally:
        for m, o in zip(mods, orig):
            m.splu = o


def _inverse(A: sp.csc_matrix) -> sp.csr_matrix:
    """Inverse of a sparse matrix that is block diagonal in consecutive 2x2 blocks (the Re/Im pair of
    a node without capacitance couples only to itself), else by SuperLU column by column."""
    n = A.shape[0]
    C = A.tocoo()
    if n % 2 == 0 and np.all(C.row // 2 == C.col // 2):
        blk = np.zeros((n // 2, 2, 2))
        np.add.at(blk, (C.row // 2, C.row % 2, C.col % 2), C.data)
        inv = np.linalg.inv(blk)
        k = np.arange(n // 2)
        rows = np.stack([2 * k, 2 * k, 2 * k + 1, 2 * k + 1], axis=1).ravel()
        cols = np.stack([2 * k, 2 * k + 1, 2 * k, 2 * k + 1], axis=1).ravel()
        return sp.csr_matrix((inv.reshape(-1, 4).ravel(), (rows, cols)), shape=(n, n))
    return sp.csr_matrix(spla.spsolve(A.tocsc(), sp.identity(n, format="csc")))


class Reduced:
    """Exact elimination of the algebraic (mass 0) components of a form: z_a = S z_d.

    Valid when the algebraic rows are F_a = A_ad z_d + A_aa z_a with constant A (network node rows
    without capacitance: currents in minus y_j V_j, no time dependence); checked numerically at
    two perturbed states.  Then z_d' = F_d(t, [z_d, S z_d]), Jacobian J_dd + J_da S (J_da is
    constant too, checked)."""

    def __init__(self, form, z_ref: np.ndarray):
        m = form.mass_diag
        self.d = np.flatnonzero(m == 1.0)
        self.a = np.flatnonzero(m == 0.0)
        if len(self.d) + len(self.a) != form.n:
            raise ValueError("mass_diag has entries other than 0 and 1")
        self.form, self.n = form, form.n
        J = form.jacobian(0.0, z_ref).tocsr()
        Aaa, Aad = J[self.a][:, self.a].tocsc(), J[self.a][:, self.d].tocsc()
        self.S = sp.csr_matrix(-_inverse(Aaa) @ Aad)
        rng = np.random.default_rng(7)
        for k in range(2):
            z = z_ref + 1e-2 * rng.standard_normal(form.n)
            t = 0.1 * (k + 1)
            Fa = form.residual(t, z)[self.a]
            lin = Aad @ z[self.d] + Aaa @ z[self.a]
            if np.max(np.abs(Fa - lin)) > 1e-8 * max(1.0, np.max(np.abs(Fa))):
                raise ValueError("the algebraic rows are not linear with constant coefficients")
            J2 = form.jacobian(t, z).tocsr()
            if abs(J2[self.d][:, self.a] - J[self.d][:, self.a]).max() > 1e-12 * max(1.0, abs(J).max()):
                raise ValueError("dF_d/dz_a is not constant")
        Jda = J[self.d][:, self.a]
        C = (Jda @ self.S).tocoo()
        nr = len(self.d)
        # the reduced pattern: the structural (d, d) pattern of the form (not only the entries that are
        # nonzero at z_ref) united with the pattern of the constant term J_da S
        indptr, indices, _ = form.pattern
        cols = np.repeat(np.arange(form.n), np.diff(indptr))
        rows = np.asarray(indices, np.int64)
        pos_d = -np.ones(form.n, np.int64)
        pos_d[self.d] = np.arange(nr)
        self.sel = np.flatnonzero((pos_d[rows] >= 0) & (pos_d[cols] >= 0))
        kd = pos_d[cols[self.sel]] * nr + pos_d[rows[self.sel]]  # col * nr + row
        kc = C.col.astype(np.int64) * nr + C.row.astype(np.int64)
        keys = np.union1d(kd, kc)
        self.sel_pos = np.searchsorted(keys, kd)
        self.c0 = np.zeros(len(keys))
        np.add.at(self.c0, np.searchsorted(keys, kc), C.data)
        rp = np.zeros(nr + 1, np.int64)
        np.add.at(rp, keys // nr + 1, 1)
        self.pattern = (np.cumsum(rp), (keys % nr).astype(np.int64))
        # check against the direct formula J_dd + J_da S at a perturbed state
        z = z_ref + 1e-2 * rng.standard_normal(form.n)
        z[self.a] = self.S @ z[self.d]
        Jz = form.jacobian(0.15, z).tocsr()
        direct = Jz[self.d][:, self.d] + Jz[self.d][:, self.a] @ self.S
        err = abs(self.jac(0.15, z[self.d]) - direct).max()
        if err > 1e-9 * max(1.0, abs(direct).max()):
            raise RuntimeError(f"reduced Jacobian assembly is wrong (max error {err:.3g})")

    def full(self, y: np.ndarray) -> np.ndarray:
        z = np.empty(self.n)
        z[self.d] = y
        z[self.a] = self.S @ y
        return z

    def fun(self, t, y):
        return self.form.residual(t, self.full(y))[self.d]

    def jac(self, t, y):
        indptr, indices, n = self.form.pattern
        vals = np.zeros(len(indices))
        self.form.python_kernels()[1](float(t), self.full(y), vals, self.form.args)
        v = self.c0.copy()
        np.add.at(v, self.sel_pos, vals[self.sel])
        nr = len(self.d)
        return sp.csc_matrix((v, self.pattern[1], self.pattern[0]), shape=(nr, nr))


def scipy_segment(method: str, form, t0, t1, z0, t_out, rtol, atol, probe: ScipyProbe, deadline):
    """One segment by scipy's OdeSolver ``method``; returns (X at t_out, z(t1), counters, status, t)."""
    red = None
    if not np.all(form.mass_diag == 1.0):
        red = Reduced(form, z0)
        y0 = z0[red.d].copy()
        f_raw, j_raw = red.fun, red.jac
    else:
        y0 = np.array(z0, float)
        f_raw, j_raw = form.residual, form.jacobian

    def fun(t, y):
        if time.perf_counter() > deadline:
            raise Budget
        a = time.perf_counter()
        try:
            return f_raw(t, y)
        finally:
            probe.fun += time.perf_counter() - a

    def jac(t, y):
        a = time.perf_counter()
        try:
            return j_raw(t, y)
        finally:
            probe.jac += time.perf_counter() - a

    X = np.zeros((len(t_out), form.n))
    nfill, steps, status, t_now = 0, 0, "complete", float(t0)
    a0 = time.perf_counter()
    slv = None
    try:
        with timed_splu(probe):
            slv = SCIPY_METHODS[method](fun, t0, y0, t1, rtol=rtol, atol=atol, jac=jac)
            while slv.status == "running":
                msg = slv.step()
                if slv.status == "failed":
                    status = f"failed: {msg}"
                    break
                steps += 1
                t_now = float(slv.t)
                hi = nfill
                while hi < len(t_out) and t_out[hi] <= t_now + 1e-12 * max(1.0, abs(t_now)):
                    hi += 1
                if hi > nfill:
                    ys = np.asarray(slv.dense_output()(np.minimum(t_out[nfill:hi], t_now))).reshape(
                        len(y0), hi - nfill).T
                    X[nfill:hi] = ys if red is None else np.array([red.full(y) for y in ys])
                    nfill = hi
                if time.perf_counter() > deadline and slv.status == "running":
                    raise Budget
    except Budget:
        status = "aborted"
        if slv is not None:
            t_now = float(slv.t)
    probe.solver += time.perf_counter() - a0
    if slv is not None:
        y_end = slv.y
        cnt = {"steps": steps, "rhs": int(slv.nfev), "jac": int(slv.njev), "lu": int(slv.nlu)}
    else:
        y_end, cnt = y0, {"steps": 0, "rhs": 0, "jac": 0, "lu": 0}
    z_end = y_end.copy() if red is None else red.full(y_end)
    return X[:nfill], z_end, cnt, status, t_now


def apply_events_at(system, form, z, pending, tn):
    """gridforming.simulate's apply_events_at for the dynamic network (same calls, same order)."""
    now = [e for e in pending if e.t <= tn + 1e-15]
    rest = [e for e in pending if e.t > tn + 1e-15]
    if not now:
        return form, z, rest
    ctx = EventContext(system, z[: system.nx], tn)
    for e in now:
        e.apply(ctx)
    system.set_params(ctx.P)
    changed = ctx.refactor or not gf_model._same_sources(ctx.net_state, system.net_state)
    if ctx.refactor:
        system.set_network(ctx.net_state)
    elif changed:
        system.update_sources(ctx.net_state)
    form = DynamicForm(system, fault_buses=form.fault_buses, line_dynamics=form.line_dynamics)
    if changed:
        z = form.consistent(tn, z)
    return form, z, rest


def drive(case, args, bus, method: str, rtol, atol, budget_s=np.inf) -> dict:
    """The scenario segment by segment (as gf.simulate) with ``method`` in Radau, BDF or rodas4."""
    t_start = time.perf_counter()
    deadline = t_start + budget_s
    events = scenario_events(args, bus)
    system = make_system(case, args)
    form = dynamic_form(system, args, [bus])
    z = form.initial_state(system.x0)
    sig0 = form.signals(np.zeros(1), z[None, :])[0]
    grid = output_grid(args, events, form.n)
    T = np.zeros(len(grid))
    X = np.zeros((len(grid), form.n))
    X[0] = z
    filled = 1
    prim = sorted((p for e in events for p in e.expand()), key=lambda e: e.t)
    ev_times = sorted({p.t for p in prim if p.t <= args.t_end})
    pending = list(prim)
    probe = ScipyProbe()
    cnt = {"steps": 0, "accepted": 0, "rejected": 0, "rhs": 0, "jac": 0, "lu": 0}
    slv = make_solver("rodas4", rtol, atol) if method == "rodas4" else None
    if slv is not None:
        slv.reset()
    t, h, status, integ = 0.0, 0.0, "complete", 0.0
    form, z, pending = apply_events_at(system, form, z, pending, 0.0)
    for tb in [x for x in ev_times if x > 0.0] + [float(args.t_end)]:
        t_out = grid[(grid > t + 1e-15) & (grid <= tb + 1e-15)]
        if slv is not None:
            a = time.perf_counter()
            seg = slv.integrate(form.problem(), t, tb, z, t_out, h0=h)
            integ += time.perf_counter() - a
            for k, v in seg.counters.items():
                cnt[k] += v
            Xs, z_end, t_now, h = seg.x_out, seg.x_end, seg.t_end, seg.h_last
            st = "complete" if seg.status == 0 else f"failed: {seg.message}"
        else:
            Xs, z_end, c, st, t_now = scipy_segment(method, form, t, tb, z, t_out, rtol, atol, probe,
                                                    deadline)
            for k, v in c.items():
                cnt[k] += v
        T[filled:filled + len(Xs)] = t_out[:len(Xs)]
        X[filled:filled + len(Xs)] = Xs
        filled += len(Xs)
        if st != "complete":
            status, t = st, t_now
            break
        z, t = z_end, tb
        form, z, pending = apply_events_at(system, form, z, pending, tb)
    total = time.perf_counter() - t_start
    if slv is None:
        integ = probe.solver
        cnt["accepted"] = cnt["steps"]
        cnt["rejected"] = -1
    out = {"method": method, "rtol": rtol, "atol": atol, "status": status, "total": total,
           "integrate": integ, "t_reached": float(t), "T": T[:filled], "X": X[:filled], **cnt,
           "sig0": sig0, "sig1": form.signals(np.array([t]), z[None, :])[0],
           "mass_all_ones": bool(np.all(form.mass_diag == 1.0))}
    if slv is None:
        out.update({"fun_s": probe.fun, "jac_s": probe.jac, "lu_s": probe.lu, "solve_s": probe.solve,
                    "n_solve": probe.n_solve,
                    "scipy_rest_s": probe.solver - probe.fun - probe.jac - probe.lu - probe.solve})
    return out
