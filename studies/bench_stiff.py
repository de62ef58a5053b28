#!/usr/bin/env python
"""Stiff benchmark: dynamic-network mesh(N) with ``lc`` converters through a bus fault, compiled Rodas4
vs. scipy Radau and BDF.

Scenario (per N in ``--sizes``): ``gridforming.load_case("mesh", n=N, seed=--seed,
c_nf_per_km=--c-nf-per-km)``, every converter ``--controller`` (default dvoc) at the ``lc``
fidelity (LC filter + cascaded PI loops, :mod:`gridforming.inner`) with ``params={"limiter":
--limiter}``, the dynamic network (RL branch currents and bus voltages as states,
:mod:`gridforming.dynamic`), simulated for ``--t-end`` s with a bus fault
``BusFault(--t-fault, bus, r=--fault-r, x=--fault-x, duration=--fault-duration)`` at the bus
nearest the centroid of the mesh (``case.meta["xy_km"]``).

Why these defaults (each was measured with this code base, see the notes printed at the end):

* ``--c-nf-per-km 273``: mesh's line impedance 0.16 + 0.11j ohm/km is the cable NA2XS2Y 1x185
  RM/25 12/20 kV, whose datasheet capacitance is 273 nF/km (pandapower std type).  ``mesh`` builds
  cables *without* charging by default (``c_nf_per_km = 0``): then every node has zero capacitance,
  ``DynamicForm.mass_diag`` has 2 zeros per node and the model is an index-1 DAE, which scipy's
  ``solve_ivp`` (no mass matrix) cannot take.  With charging every node has C_j > 0 and every
  series element x > 0, so ``mass_diag`` is all ones except the fault element's current while no
  fault is applied (out of service: the row 0 = -i) and during the fault the DAE is the ODE
  z' = F(t, z): scipy gets exactly Rodas4's right-hand side and Jacobian.  Outside the fault, and
  with ``--c-nf-per-km 0``, the scipy methods integrate the ODE with the algebraic components
  eliminated exactly (their rows are linear with constant coefficients: z_a = S z_d, checked
  numerically; see :class:`Reduced`), a slightly smaller system than Rodas4's.
* ``--limiter saturation``: with ``saturation+virtual-impedance`` (and ``tau_vi = 0``, the default:
  the virtual impedance on the instantaneous current) the dynamic-network run does not
  survive the fault (measured at N = 100: dvoc at rtol 1e-4 and 1e-6 with line charging and at 1e-4
  without, ph-lvoc at 1e-4 with charging): after the fault every converter stays saturated until
  t_end, |v_c| between 0.2 and 2.2 pu, frequency signals off by ~1.8 kHz; the same case on the
  algebraic network recovers, and ``virtual-impedance`` alone fails at t = 0.2015 s (step size
  below the minimum, |v_c| at 28 pu).  The Jacobian agrees with finite differences in these states
  (saturation and virtual impedance active), so this is the model's behaviour, not the solver's.
  Circular current-reference saturation alone recovers (all converters out of saturation, |v_c|
  within 1e-2 pu of the pre-fault values).  So does ``saturation+virtual-impedance`` with the
  current low-passed, ``tau_vi = 0.01`` (README, current limiting).  The table's ``recov`` column
  checks every run.
* ``--fault-r 1e-3 --fault-x 1e-3`` (|z_f| = 1.4e-3 pu on the 1 MVA base: a near-bolted fault).
  On the dynamic network the fault is an RL element to ground with its own current
  (:mod:`gridforming.dynamic`, ``fault_buses``).  It used to be a static shunt -j/x, which at a
  node with capacitance C_j gave an undamped mode near w0 / (x C_j), about 1e7 1/s; resolving it
  took Rodas4 11.7k of 13.6k steps at N = 100 with r = 0, hence r = x here.  With the RL element a
  reactance-only fault costs about the same as r = x (N = 100: 2309 steps at r = 0, x = 1e-3;
  2421 at x = 1e-4; 2201 at r = x = 1e-3).  The default is kept so the numbers stay comparable.

Methods (same ``--rtol`` / ``--atol`` for all; default 1e-4 / 1e-6: states are pu of order 1, the
output-grid differences against the reference are printed in the table, so the accuracy reached
is measured, not assumed):

(a) ``rodas4``: ``gf.simulate(case, ctrl, params, network="dynamic", solver="rodas4",
    fidelity="lc", events, rtol, atol, dt_out)``.  Timed end to end (``e2e``) and by parts, by
    wrapping (from this script, the library is not changed) the solver's ``integrate`` and
    ``structure`` (ordering + symbolic LU, once per run), ``System``, ``DynamicForm`` (build,
    ``initial_state``/``consistent``, ``signals``).  ``integ`` = integrate calls less the one-off
    symbolic structure.
(b) ``Radau`` and (c) ``BDF``: scipy.integrate's ``Radau`` / ``BDF`` (the ``OdeSolver`` classes
    stepped as ``solve_ivp`` does, so the steps can be counted; outputs from their dense output at
    the same grid) with ``fun = form.residual`` and ``jac = form.jacobian`` (sparse CSC, the same
    values Rodas4 uses; scipy then factorizes with SuperLU ``splu``).  The segment driver of this
    file (:func:`drive`) repeats ``gridforming.simulate``'s event handling: segments [0, t_f],
    [t_f, t_f + d], [t_f + d, t_end], at each event time ``EventContext`` + ``apply`` +
    ``set_params`` + ``set_network`` + a new ``DynamicForm`` + ``consistent`` (a fresh solver
    restart per segment).  Check: at the smallest N the same driver with Rodas4 reproduces
    ``simulate``'s trajectory (difference printed).  ``integ`` = time inside the solver objects;
    ``e2e`` = the whole driver (System, forms, integration).
(ref) the compiled method at ``--ref-rtol`` / ``--ref-atol`` (default 1e-7 / 1e-9) through
    ``simulate``, for N <= ``--ref-max-n``; ``max|dz|`` = largest difference of any state (pu;
    integrator states in pu s) against it over all common output times (the grid ``--dt-out``
    plus the event instants).  At the smallest N the reference is checked against a 10x tighter
    run.  ``rodas4 x0.1 tol``: the compiled method also at 10x tighter tolerances (``--rodas-extra``),
    for N <= ``--ref-max-n``: at the common tolerance scipy's Radau is the more accurate, so this row
    shows the speed at (about) Radau's accuracy.

Reported per N and method: states, wall seconds per simulated second (integration and end to
end), the ratio (time of the better scipy method) / (time of the method), steps (accepted; Rodas4
also counts rejected ones), RHS / Jacobian / LU counts, max|dz|, peak |i_L|/i_max over the output
samples (bridge-current ratio, from the states; for (a) checked against simulate's ``i_ratio``
signal) and ``recov`` (at t_end no converter saturated and every |v| within 0.05 pu of its
pre-fault value).  scipy runs are stopped once they have used ``--scipy-budget`` s, and a scipy
method is skipped at an N where the estimate from the smaller sizes exceeds the budget
("skipped (estimated X s)": time at the previous N times (states ratio)^alpha, alpha fitted from
the two previous sizes when both were measured, else 1).  Where the time goes: the compiled
kernels of one Rodas4 step timed one by one at each N (RHS, Jacobian, building W, numeric LU, one
LU solve) times the run's counts, against the measured integration time; for scipy the time in
fun, jac, splu, LU solves and the rest (scipy's Python).

Timings exclude numba compilation (a warm-up run at N = 20 comes first).  OpenBLAS threads are
limited to ``--blas-threads`` (default 1; SuperLU calls BLAS) before numpy is imported.

Run: ``python studies/bench_stiff.py`` (about 20 minutes on 2 cores with the default scipy budget of
300 s; BDF at N = 100 and Radau at N = 10000 use most of it), ``--quick`` (N = 100, 1000, t_end
0.5 s, scipy budget 120 s: about 6 minutes).  Results:
``data/results/bench_stiff/bench_stiff.{json,md}``.
"""

from __future__ import annotations

import argparse
import os
import sys

_PRE = argparse.ArgumentParser(add_help=False)
_PRE.add_argument("--blas-threads", default="1")
_BLAS_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
_PRE_NS = _PRE.parse_known_args()[0]
if _PRE_NS.blas_threads != "default":
    for _var in _BLAS_VARS:
        os.environ[_var] = str(_PRE_NS.blas_threads)

import contextlib  # noqa: E402
import importlib  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numba  # noqa: E402
import numpy as np  # noqa: E402
import scipy.sparse as sp  # noqa: E402
import scipy.sparse.linalg as spla  # noqa: E402
from scipy.integrate import BDF, Radau  # noqa: E402
from scipy.integrate._ivp import bdf as _scipy_bdf  # noqa: E402
from scipy.integrate._ivp import radau as _scipy_radau  # noqa: E402

import gridforming as gf  # noqa: E402
import gridforming.dynamic as gf_dynamic  # noqa: E402
from gridforming import inner  # noqa: E402
from gridforming.dynamic import DynamicForm, dyn_jac_kernel, dyn_kernel  # noqa: E402
from gridforming.errors import SimulationError  # noqa: E402
from gridforming.events import EventContext  # noqa: E402
from gridforming.network.sparse_lu import _numeric  # noqa: E402
from gridforming.results import SIGNALS  # noqa: E402
from gridforming.solvers import make_solver  # noqa: E402
from gridforming.solvers._lu import PIVOT_TOL, Structure, _build_w, _lu_solve  # noqa: E402
from gridforming.solvers.rosenbrock_tableaux import GAMMA, TABLEAU  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))  # studies/, also when this file is loaded by path
import _bench_common as bc  # noqa: E402
from _bench_common import fmt, pf  # noqa: E402

# the routine's modules (instrumented below)
gf_model = importlib.import_module("gridforming.routine.model")
gf_schedule = importlib.import_module("gridforming.routine.schedule")

REPO = Path(__file__).resolve().parents[1]
OUT_DIR = REPO / "data" / "results" / "bench_stiff"

TARGET_SPEEDUP_N1000 = 10.0  # (a) at least 10x faster than the better scipy method at N = 1000
TARGET_S_PER_S_N10000 = 2.0  # (a) at most 2 s wall per simulated second at N = 10000
SCIPY_METHODS = {"Radau": Radau, "BDF": BDF}


# ---------------------------------------------------------------------------
# scenario
# ---------------------------------------------------------------------------


def build_case(n: int, args):
    return gf.load_case("mesh", n=n, seed=args.seed, c_nf_per_km=args.c_nf_per_km)


def central_bus(case) -> str:
    """The bus nearest the centroid of the mesh's bus coordinates (bus 0 if there are none)."""
    xy = case.meta.get("xy_km") if isinstance(case.meta, dict) else None
    if xy is None:
        return case.buses.names[0]
    xy = np.asarray(xy, float)
    return case.buses.names[int(np.argmin(((xy - xy.mean(axis=0)) ** 2).sum(axis=1)))]


def scenario_events(args, bus: str) -> list:
    return [gf.BusFault(args.t_fault, bus, r=args.fault_r, x=args.fault_x, duration=args.fault_duration)]


def scenario_params(args) -> dict:
    return {"limiter": args.limiter}


def make_system(case, args):
    return gf.System(case, args.controller, scenario_params(args), fidelity="lc")


def output_grid(args, events, n_store: int) -> np.ndarray:
    ev_times = sorted({p.t for e in events for p in e.expand() if p.t <= args.t_end})
    return gf_schedule.output_grid(float(args.t_end), args.dt_out, n_store, ev_times)


class Observables:
    """Bridge-current ratio |i_L| / i_max from the states, and the recovery check."""

    def __init__(self, system):
        names = system.state_names
        idx = {nm: j for j, nm in enumerate(names)}
        conv = system.case.converters.names
        self.id = np.array([idx.get(f"{c}.iL_d", -1) for c in conv])
        self.iq = np.array([idx.get(f"{c}.iL_q", -1) for c in conv])
        self.ok = bool(np.all(self.id >= 0) and np.all(self.iq >= 0))
        self.imax = system.P[:, inner.ICOL0 + inner.I_IMAX].copy()

    def peak_ratio(self, X: np.ndarray) -> float:
        if not self.ok or not len(X):
            return float("nan")
        return float(np.max(np.hypot(X[:, self.id], X[:, self.iq]) / self.imax))


def recovered(sig0: np.ndarray, sig1: np.ndarray) -> bool:
    """No converter saturated at t_end and every |v| within 0.05 pu of its pre-fault value."""
    v, s = SIGNALS.index("v"), SIGNALS.index("sat")
    return bool(np.all(sig1[s] <= 0.0) and np.all(np.abs(sig1[v] - sig0[v]) < 0.05))


# ---------------------------------------------------------------------------
# (a) the compiled Rodas4 through gf.simulate, timed by parts
# ---------------------------------------------------------------------------


class Probe:
    def __init__(self):
        self.integrate = 0.0
        self.structure = 0.0
        self.system = 0.0
        self.form_build = 0.0
        self.n_forms = 0
        self.net_init = 0.0
        self.signals = 0.0
        self.set_network = 0.0  # the algebraic network's factorization (inside System and events)
        self.segments = []


def _timed(method, probe, counter: str):
    """``method`` with its wall time added to ``probe.<counter>``."""
    def wrapped(self, *a, **k):
        t0 = time.perf_counter()
        try:
            return method(self, *a, **k)
        finally:
            setattr(probe, counter, getattr(probe, counter) + time.perf_counter() - t0)
    return wrapped


@contextlib.contextmanager
def instrumented(probe: Probe):
    """Time the solver's integrate/structure, System and DynamicForm inside ``gf.simulate``."""
    orig_make, orig_system, orig_form = gf_model.make_solver, gf_model.System, gf_dynamic.DynamicForm

    def make(*args, **kwargs):
        slv = orig_make(*args, **kwargs)
        integ, struct = slv.integrate, slv.structure

        def structure(problem):
            t0 = time.perf_counter()
            try:
                return struct(problem)
            finally:
                probe.structure += time.perf_counter() - t0

        def integrate(problem, t0_, t1_, *a, **k):
            t0 = time.perf_counter()
            s0 = probe.structure
            seg = None
            try:
                seg = integ(problem, t0_, t1_, *a, **k)
                return seg
            finally:
                dt = time.perf_counter() - t0
                probe.integrate += dt
                probe.segments.append({"t0": float(t0_), "t1": float(t1_), "wall": dt,
                                       "structure": probe.structure - s0,
                                       "counters": dict(seg.counters) if seg is not None else {}})

        slv.structure, slv.integrate = structure, integrate
        return slv

    class TimedSystem(orig_system):
        def __init__(self, *a, **k):
            t0 = time.perf_counter()
            super().__init__(*a, **k)
            probe.system += time.perf_counter() - t0

        def set_network(self, state):
            t0 = time.perf_counter()
            try:
                return super().set_network(state)
            finally:
                probe.set_network += time.perf_counter() - t0

    class TimedForm(orig_form):
        def __init__(self, *a, **k):
            t0 = time.perf_counter()
            super().__init__(*a, **k)
            probe.form_build += time.perf_counter() - t0
            probe.n_forms += 1

        initial_state = _timed(orig_form.initial_state, probe, "net_init")
        consistent = _timed(orig_form.consistent, probe, "net_init")
        signals = _timed(orig_form.signals, probe, "signals")

    gf_model.make_solver, gf_model.System, gf_dynamic.DynamicForm = make, TimedSystem, TimedForm
    try:
        yield probe
    finally:
        gf_model.make_solver, gf_model.System = orig_make, orig_system
        gf_dynamic.DynamicForm = orig_form


# the compiled variants: label -> (solver, solver_options)
COMPILED = {"rodas4": ("rodas4", {}), "rodas4+reuse": ("rodas4", {"jac_reuse": True}),
            "ros34pw2": ("ros34pw2", {})}


def run_rodas(case, args, bus, rtol, atol, method: str = "rodas4") -> dict:
    probe = Probe()
    events = scenario_events(args, bus)
    solver, opts = COMPILED[method]
    with instrumented(probe):
        t0 = time.perf_counter()
        try:
            run = gf.simulate(case, args.controller, scenario_params(args), t_end=args.t_end,
                              events=events, network="dynamic", solver=solver, fidelity="lc",
                              rtol=rtol, atol=atol, dt_out=args.dt_out, progress=False,
                              solver_options=opts)
        except SimulationError as exc:
            run = exc.run
        total = time.perf_counter() - t0
    st = run.stats
    integ = probe.integrate - probe.structure
    out = {"method": method, "rtol": rtol, "atol": atol, "status": run.status, "message": run.message,
           "total": total, "integrate": integ, "structure": probe.structure, "system": probe.system,
           "form_build": probe.form_build, "n_forms": probe.n_forms, "net_init": probe.net_init,
           "signals": probe.signals,
           "other": (total - probe.integrate - probe.system - probe.form_build - probe.net_init
                     - probe.signals),
           "steps": st["steps"], "accepted": st["accepted"], "rejected": st["rejected"],
           "rhs": st["rhs"], "jac": st["jac"], "lu": st["lu"], "segments": probe.segments,
           "t_reached": float(run.t[-1]) if len(run.t) else 0.0, "n_out": max(len(run.t) - 1, 0),
           "set_network": probe.set_network, "T": run.t, "X": run.x}
    si = SIGNALS
    if len(run.t):
        out["sig0"], out["sig1"] = run.signals[0], run.signals[-1]
        out["signal_peak_ratio"] = float(np.max(run.signals[:, si.index("i_ratio")]))
    return out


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
        self.form.kernels()[1](float(t), self.full(y), vals, self.form.args)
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
    form = DynamicForm(system, fault_buses=form.fault_buses)
    if changed:
        z = form.consistent(tn, z)
    return form, z, rest


def drive(case, args, bus, method: str, rtol, atol, budget_s=np.inf) -> dict:
    """The scenario segment by segment (as gf.simulate) with ``method`` in Radau, BDF or rodas4."""
    t_start = time.perf_counter()
    deadline = t_start + budget_s
    events = scenario_events(args, bus)
    system = make_system(case, args)
    form = DynamicForm(system, fault_buses=[bus])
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


# ---------------------------------------------------------------------------
# where the time goes in one Rodas4 step: the compiled kernels one by one
# ---------------------------------------------------------------------------


@numba.njit
def _noop(*a):
    return 0


@numba.njit
def _step_vector_ops(x, f0, K, fu, ft, mass, u, r, xn, err, tab, h, rtol, atol, n_out, X_out):
    """The n-vector loops of one Rodas4 step as in ``rodas4_core`` (stage arguments and right-hand
    sides of the 6 stages, new solution and error, error norm, ``n_out`` dense outputs, f_t and
    1/diag(U)), without its kernel calls: their cost inside the step loop."""
    A = tab[0:6]
    C = tab[6:12]
    D = tab[13]
    B = tab[14]
    E = tab[15]
    H = tab[16:18]
    n = len(x)
    for i in range(n):
        ft[i] = (fu[i] - f0[i]) / 1e-8
    for i in range(n):
        r[i] = 1.0 / (1.0 + abs(r[i]))
    for s in range(6):
        if s == 0:
            for i in range(n):
                fu[i] = f0[i]
        else:
            for i in range(n):
                acc = 0.0
                for j in range(s):
                    acc += A[s, j] * K[j, i]
                u[i] = x[i] + acc
        hd = h * D[s]
        for i in range(n):
            acc = 0.0
            for j in range(s):
                acc += C[s, j] * K[j, i]
            r[i] = fu[i] + hd * ft[i] + mass[i] * (acc / h)
    for i in range(n):
        acc = 0.0
        ea = 0.0
        for j in range(6):
            acc += B[j] * K[j, i]
            ea += E[j] * K[j, i]
        xn[i] = x[i] + acc
        err[i] = ea
    s2 = 0.0
    for i in range(n):
        sc = atol + rtol * max(abs(x[i]), abs(xn[i]))
        q = err[i] / sc
        s2 += q * q
    for m in range(n_out):
        th = 0.5
        th1 = 0.5
        for i in range(n):
            h1 = 0.0
            h2 = 0.0
            for j in range(5):
                h1 += H[0, j] * K[j, i]
                h2 += H[1, j] * K[j, i]
            X_out[m, i] = th1 * x[i] + th * (xn[i] + th1 * (h1 + th * h2))
    return np.sqrt(s2 / n)


def kernel_profile(case, args, bus) -> dict:
    """Per-call times of Rodas4's parts on the fault-on form at a perturbed fault-on state."""
    system = make_system(case, args)
    form = DynamicForm(system, fault_buses=[bus])
    z = form.initial_state(system.x0)
    ctx = EventContext(system, z[: system.nx], args.t_fault)
    scenario_events(args, bus)[0].expand()[0].apply(ctx)
    system.set_params(ctx.P)
    system.set_network(ctx.net_state)
    form = DynamicForm(system, fault_buses=[bus])
    z = z + 1e-3 * np.random.default_rng(3).standard_normal(form.n)
    indptr, indices, n = form.pattern
    t0 = time.perf_counter()
    st = Structure(indptr, indices, n)
    t_struct = time.perf_counter() - t0
    q, jmap, dpos, Wp, Wi, Lp, Li, Up, Ui = st.arrays
    dz = np.zeros(n)
    vals = np.zeros(len(indices))
    args_ = form.args
    # each kernel called from Python with its arguments, less the cost of the same call of a no-op
    # (argument unboxing, ~7 us for the form's argument tuple: inside the compiled loop there is none)

    def best(f):  # best time of one call over 5 batches of ~0.2 s
        return bc.time_calls(f, target_s=0.2, repeats=5, min_n=1)[0]

    def timed(fn, *a):
        return max(best(lambda: fn(*a)) - best(lambda: _noop(*a)), 0.0), best(lambda: _noop(*a))

    t_rhs, ovh = timed(dyn_kernel, 0.3, z, dz, args_)
    t_jac, _ = timed(dyn_jac_kernel, 0.3, z, vals, args_)
    mass_q = np.ascontiguousarray(form.mass_diag[q])
    Wx = np.zeros(len(Wi))
    rs = np.ones(n)
    h = 1e-4
    t_w, _ = timed(_build_w, n, h, GAMMA, vals, jmap, dpos, mass_q, Wp, Wi, Wx, rs)
    Lx, Ux, Ud, work = np.zeros(len(Li)), np.zeros(len(Ui)), np.zeros(n), np.zeros(n)
    bad = _numeric(n, Wp, Wi, Wx, Lp, Li, Up, Ui, Lx, Ux, Ud, work, PIVOT_TOL)
    t_lu, _ = timed(_numeric, n, Wp, Wi, Wx, Lp, Li, Up, Ui, Lx, Ux, Ud, work, PIVOT_TOL)
    Udi = 1.0 / Ud
    b = np.random.default_rng(4).standard_normal(n)
    y, o = np.zeros(n), np.zeros(n)
    t_sol, _ = timed(_lu_solve, n, q, rs, Lp, Li, Lx, Up, Ui, Ux, Udi, b, y, o)
    rng = np.random.default_rng(5)
    K = rng.standard_normal((6, n)) * 1e-3
    f0, fu, ft, u, r, xn, err = (rng.standard_normal(n) for _ in range(7))
    Xo = np.zeros((1, n))
    t_vec, _ = timed(_step_vector_ops, z, f0, K, fu, ft, np.ones(n), u, r, xn, err, TABLEAU, 1e-4, 1e-4,
                     1e-6, 0, Xo)
    t_vec1, _ = timed(_step_vector_ops, z, f0, K, fu, ft, np.ones(n), u, r, xn, err, TABLEAU, 1e-4, 1e-4,
                      1e-6, 1, Xo)
    lnnz = np.diff(Lp)
    flops = int(sum(int(lnnz[Ui[Up[j]:Up[j + 1]]].sum()) for j in range(n))) if n <= 400_000 else -1
    W = sp.csc_matrix((Wx.copy(), Wi, Wp), shape=(n, n))
    t0 = time.perf_counter()
    slu = spla.splu(W)
    t_superlu = time.perf_counter() - t0
    return {"n": n, "nnz_J": int(len(indices)), "nnz_W": int(len(Wi)), "nnz_LU": int(len(Li) + len(Ui) + n),
            "lu_flops": flops, "pivot_ok": bool(bad < 0), "structure_s": t_struct, "rhs_s": t_rhs,
            "jac_s": t_jac, "build_w_s": t_w, "call_overhead_s": ovh, "vector_ops_s": t_vec,
            "dense_output_s": max(t_vec1 - t_vec, 0.0), "lu_s": t_lu, "solve_s": t_sol,
            "superlu_colamd_s": t_superlu, "superlu_nnz": int(slu.L.nnz + slu.U.nnz)}


def rodas_breakdown(r: dict, kp: dict) -> dict:
    """The run's counts times the per-call kernel times, against its measured integration time."""
    parts = {"rhs": r["rhs"] * kp["rhs_s"], "jac": r["jac"] * kp["jac_s"],
             "build_W": r["lu"] * kp["build_w_s"], "LU": r["lu"] * kp["lu_s"],
             "solves": 6 * r["steps"] * kp["solve_s"],
             "vector ops": r["steps"] * kp["vector_ops_s"] + r["n_out"] * kp["dense_output_s"]}
    parts["unaccounted"] = r["integrate"] - sum(parts.values())
    return parts


# ---------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------


def max_diff(a: dict, ref: dict | None):
    """(max |z - z_ref| over the common output times and all states, index of the state)."""
    if ref is None or not len(a["T"]):
        return None, None
    ia, ib = bc.common_samples(a["T"], ref["T"])
    if not len(ia):
        return None, None
    D = np.abs(a["X"][ia] - ref["X"][ib])
    j = int(np.argmax(np.max(D, axis=0)))
    return float(D[:, j].max()), j


def summarize(r: dict, obs: Observables, ref: dict | None, names) -> dict:
    """Drop the trajectories, keep the numbers."""
    d, j = max_diff(r, ref)
    out = {k: v for k, v in r.items() if k not in ("T", "X", "sig0", "sig1")}
    out["max_diff"] = d
    out["max_diff_state"] = names[j] if j is not None else None
    out["peak_ratio"] = obs.peak_ratio(r["X"])
    out["recovered"] = (recovered(r["sig0"], r["sig1"]) if r["status"] == "complete"
                        and "sig0" in r else False)
    return out


# ---------------------------------------------------------------------------
# main
# ---------------------------------------------------------------------------


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="Results: data/results/bench_stiff/bench_stiff.{json,md}")
    p.add_argument("--sizes", default=None, help="mesh sizes N, comma separated (default 100,1000,10000)")
    p.add_argument("--quick", action="store_true",
                   help="N = 100, 1000, t_end 0.5 s, scipy budget 120 s (unless given explicitly)")
    p.add_argument("--controller", default="dvoc", help="outer controller of every converter")
    p.add_argument("--limiter", default="saturation", choices=inner.LIMITERS,
                   help="current limiter of the lc converters (see the module docstring)")
    p.add_argument("--seed", type=int, default=0, help="mesh seed")
    p.add_argument("--c-nf-per-km", type=float, default=273.0,
                   help="cable capacitance (nF/km; 0 = mesh's default without charging: a DAE)")
    p.add_argument("--t-end", type=float, default=None, help="simulated time, s (default 1, --quick 0.5)")
    p.add_argument("--t-fault", type=float, default=0.2, help="fault time, s")
    p.add_argument("--fault-duration", type=float, default=0.15, help="fault duration, s")
    p.add_argument("--fault-r", type=float, default=1e-3, help="fault resistance, pu (system base)")
    p.add_argument("--fault-x", type=float, default=1e-3, help="fault reactance, pu (system base)")
    p.add_argument("--fault-bus", default=None, help="faulted bus (default: nearest the centroid)")
    p.add_argument("--rtol", type=float, default=1e-4)
    p.add_argument("--atol", type=float, default=1e-6)
    p.add_argument("--ref-rtol", type=float, default=1e-7, help="reference run (compiled Rodas4) rtol")
    p.add_argument("--ref-atol", type=float, default=1e-9, help="reference run atol")
    p.add_argument("--ref-max-n", type=int, default=1000, help="largest N with a reference run")
    p.add_argument("--no-ref-check", action="store_true",
                   help="skip the 10x tighter check of the reference at the smallest N")
    p.add_argument("--compiled", default="rodas4,rodas4+reuse,ros34pw2",
                   help="compiled variants besides rodas4: rodas4+reuse (jac_reuse: J and the LU kept "
                        "while h is held), ros34pw2 (the W-method)")
    p.add_argument("--rodas-extra", default="0.1",
                   help="also run rodas4 at rtol, atol times these factors (N <= --ref-max-n; empty: none)")
    p.add_argument("--dt-out", type=float, default=1e-3, help="output grid step, s (all methods)")
    p.add_argument("--scipy", default="Radau,BDF", help="scipy methods (Radau, BDF; empty: none)")
    p.add_argument("--scipy-budget", type=float, default=None,
                   help="wall-time budget per scipy run, s (default 300, --quick 120)")
    p.add_argument("--repeats", type=int, default=3, help="best of this many for fast Rodas4 runs")
    p.add_argument("--repeat-below", type=float, default=5.0, help="repeat Rodas4 runs shorter than this, s")
    p.add_argument("--no-profile", action="store_true", help="skip the per-kernel timing of Rodas4")
    p.add_argument("--blas-threads", default="1",
                   help="OpenBLAS/OMP/MKL threads, set before numpy is imported ('default': leave)")
    p.add_argument("--out", type=Path, default=OUT_DIR, help="output folder")
    a = p.parse_args(argv)
    if a.sizes is None:
        a.sizes = "100,1000" if a.quick else "100,1000,10000"
    a.sizes = sorted(int(s) for s in a.sizes.split(",") if s.strip())
    if a.t_end is None:
        a.t_end = 0.5 if a.quick else 1.0
    if a.scipy_budget is None:
        a.scipy_budget = 120.0 if a.quick else 300.0
    a.scipy = [s.strip() for s in a.scipy.split(",") if s.strip()]
    a.rodas_extra = [float(s) for s in a.rodas_extra.split(",") if s.strip()]
    a.compiled = [s.strip() for s in a.compiled.split(",") if s.strip()]
    for s in a.compiled:
        if s not in COMPILED:
            p.error(f"--compiled: unknown variant {s!r} (known: {', '.join(COMPILED)})")
    for s in a.scipy:
        if s not in SCIPY_METHODS:
            p.error(f"--scipy: unknown method {s!r} (known: {', '.join(SCIPY_METHODS)})")
    if not 0 < a.t_fault < a.t_fault + a.fault_duration < a.t_end:
        p.error("need 0 < t_fault < t_fault + fault_duration < t_end")
    return a


def estimate(hist: list, n_states: int):
    """Wall-time estimate at n_states from [(states, seconds, measured?)] of the smaller sizes."""
    if not hist:
        return None, ""
    n1, t1, ok1 = hist[-1]
    alpha = 1.0
    if len(hist) >= 2 and ok1 and hist[-2][2]:
        n0, t0, _ = hist[-2]
        alpha = max(1.0, float(np.log(t1 / t0) / np.log(n1 / n0)))
    est = t1 * (n_states / n1) ** alpha
    how = (f"{t1:.3g} s at {n1} states x ({n_states}/{n1})^{alpha:.2f}"
           + ("" if ok1 else " (that run was stopped at the budget: a lower bound)"))
    return est, how


def main(argv=None) -> int:
    args = parse_args(argv)
    mon_all = bc.CpuMonitor()
    info = bc.machine_info(_BLAS_VARS)
    print("== gridforming stiff benchmark (dynamic network, lc converters, bus fault) ==")
    print(f"machine: {info['cpu_count']} CPUs, {info['cpu_model']}; python {info['python']}, numpy "
          f"{info['numpy']}, scipy {info['scipy']}, numba {info['numba']}, "
          f"gridforming {info['gridforming']}; "
          f"BLAS threads {_PRE_NS.blas_threads}; load average {info['loadavg_start']}")
    print(f"scenario: mesh(N, seed={args.seed}, c_nf_per_km={args.c_nf_per_km:g}), controller "
          f"{args.controller}, fidelity lc, limiter {args.limiter}; BusFault(t={args.t_fault}, central bus, "
          f"r={args.fault_r:g}, x={args.fault_x:g}, duration={args.fault_duration}); t_end {args.t_end} s; "
          f"rtol {args.rtol:g}, atol {args.atol:g} (reference {args.ref_rtol:g}/{args.ref_atol:g} for "
          f"N <= {args.ref_max_n}); output every {args.dt_out:g} s; scipy budget {args.scipy_budget:g} s")
    sys.stdout.flush()

    # warm-up: numba compilation / cache load, scipy paths
    t0 = time.perf_counter()
    cw = build_case(20, args)
    bw = central_bus(cw)
    run_rodas(cw, args, bw, args.rtol, args.atol)
    for m in args.scipy:
        drive(cw, args, bw, m, 1e-2, 1e-4, budget_s=20.0)
    warm = time.perf_counter() - t0
    print(f"warm-up (mesh(20), compile or cache load): {warm:.1f} s")
    sys.stdout.flush()

    rows, blocks, notes_run = [], [], []
    hist = {m: [] for m in args.scipy}
    for n in args.sizes:
        mon = bc.CpuMonitor()
        t0 = time.perf_counter()
        case = build_case(n, args)
        t_case = time.perf_counter() - t0
        bus = args.fault_bus or central_bus(case)
        system = make_system(case, args)
        form = DynamicForm(system, fault_buses=[bus])
        obs = Observables(system)
        names = form.names
        block = {"N": n, "states": form.n, "nx": form.nx, "elements": form.n_elements,
                 "nodes": form.n_nodes, "fault_bus": bus, "case_build_s": t_case,
                 "mass_all_ones": bool(np.all(form.mass_diag == 1.0)),
                 "mass_zeros": int(np.sum(form.mass_diag == 0.0)),
                 "c_min": float(form.capacitance.min()) if form.n_nodes else None,
                 "regularized_nodes": int(len(form.regularized))}
        del system, form
        print(f"\nN = {n}: {block['states']} states ({block['nx']} converter, {2 * block['elements']} "
              f"element-current, {2 * block['nodes']} node-voltage); fault at bus {bus}; mass_diag "
              + ("all ones: an ODE, scipy gets z' = F(t, z) directly" if block["mass_all_ones"] else
                 f"has {block['mass_zeros']} zeros (nodes without capacitance, elements out of "
                 "service such as the fault element before the fault): a DAE; scipy gets the ODE with "
                 "these algebraic components eliminated"))
        sys.stdout.flush()
        # (a)
        a = bc.best_of(lambda case=case, bus=bus: run_rodas(case, args, bus, args.rtol, args.atol),
                       args.repeats, args.repeat_below)
        print(f"  rodas4   {a['total']:.3g} s e2e, {a['integrate']:.3g} s integration, {a['steps']} steps "
              f"({a['status']})")
        others = []  # the other compiled variants (--compiled)
        for v in args.compiled:
            if v == "rodas4":
                continue
            b = bc.best_of(lambda case=case, bus=bus, v=v: run_rodas(case, args, bus, args.rtol,
                                                                     args.atol, v),
                           args.repeats, args.repeat_below)
            print(f"  {v:<12} {b['total']:.3g} s e2e, {b['integrate']:.3g} s integration, {b['steps']} "
                  f"steps, {b['lu']} LU ({b['status']})")
            others.append(b)
        sys.stdout.flush()
        sys.stdout.flush()
        # reference
        ref = None
        if n <= args.ref_max_n:
            ref = run_rodas(case, args, bus, args.ref_rtol, args.ref_atol)
            print(f"  ref      {ref['total']:.3g} s, {ref['steps']} steps ({ref['status']})")
            if ref["status"] != "complete":
                notes_run.append(f"N = {n}: the reference run failed ({ref['message']}); no max|dz|")
                ref = None
            sys.stdout.flush()
            if ref is not None and n == args.sizes[0] and not args.no_ref_check:
                chk = run_rodas(case, args, bus, args.ref_rtol / 10, args.ref_atol / 10)
                d, j = max_diff(ref, chk)
                block["ref_check"] = {"rtol": args.ref_rtol / 10, "atol": args.ref_atol / 10,
                                      "max_diff": d, "state": names[j] if j is not None else None,
                                      "steps": chk["steps"], "total": chk["total"]}
                print(f"  ref check: rtol {args.ref_rtol / 10:g} vs {args.ref_rtol:g}: max|dz| = {fmt(d)}")
                # the driver reproduces simulate (same segments, events, consistent states)
                drv = drive(case, args, bus, "rodas4", args.rtol, args.atol)
                d2, _ = max_diff(drv, a)
                block["driver_check"] = {"max_diff": d2, "steps_driver": drv["steps"],
                                         "steps_simulate": a["steps"]}
                print(f"  driver check: this script's segment driver with Rodas4 vs simulate: max|dz| = "
                      f"{fmt(d2)}, steps {drv['steps']} vs {a['steps']}")
                del chk, drv
        ra = summarize(a, obs, ref, names)
        ra["signal_peak_ratio"] = a.get("signal_peak_ratio")
        ra["N"], ra["states"] = n, block["states"]
        rows.append(ra)
        for b in others:
            rb = summarize(b, obs, ref, names)
            rb["N"], rb["states"] = n, block["states"]
            rows.append(rb)
        del others
        if ref is not None:
            rr = summarize(ref, obs, None, names)
            rr["method"] = "rodas4 (ref)"
            rr["N"], rr["states"] = n, block["states"]
            rows.append(rr)
        # (a) at tighter tolerances (work-precision: the accuracy scipy reaches at the common tolerance)
        if n <= args.ref_max_n:
            for f in args.rodas_extra:
                x = run_rodas(case, args, bus, args.rtol * f, args.atol * f)
                rx = summarize(x, obs, ref, names)
                rx["method"] = f"rodas4 x{f:g} tol"
                rx["N"], rx["states"] = n, block["states"]
                rows.append(rx)
                print(f"  rodas4 at rtol {args.rtol * f:g}: {x['total']:.3g} s e2e, {x['integrate']:.3g} s "
                      f"integration, {x['steps']} steps, max|dz| {fmt(rx['max_diff'])}")
                del x
        # (b), (c)
        for m in args.scipy:
            est, how = estimate(hist[m], block["states"])
            if est is not None and est > args.scipy_budget:
                rows.append({"N": n, "states": block["states"], "method": m, "status": "skipped",
                             "estimate_s": est, "estimate_how": how})
                print(f"  {m:<8} skipped (estimated {est:.3g} s > budget {args.scipy_budget:g} s: {how})")
                continue
            r = drive(case, args, bus, m, args.rtol, args.atol, budget_s=args.scipy_budget)
            hist[m].append((block["states"], r["total"], r["status"] == "complete"))
            rs = summarize(r, obs, ref, names)
            rs["N"], rs["states"] = n, block["states"]
            rows.append(rs)
            where = f" at t = {r['t_reached']:.4g} s" if r["status"] != "complete" else ""
            print(f"  {m:<8} {r['total']:.3g} s e2e, {r['integrate']:.3g} s integration, {r['steps']} steps, "
                  f"{r['lu']} LU ({r['status']}{where})")
            sys.stdout.flush()
            del r
        del a, ref
        if not args.no_profile:
            block["kernels"] = kernel_profile(case, args, bus)
            ra["breakdown"] = rodas_breakdown(ra, block["kernels"])
        block["other_cores_busy"] = mon.other_cores()
        blocks.append(block)
        del case

    for r in rows:  # ratios against the better scipy method at the same N
        sc = [x for x in rows
              if x["N"] == r["N"] and x["method"] in SCIPY_METHODS and x["status"] == "complete"]
        if sc and r["status"] == "complete":
            best_i = min(sc, key=lambda x: x["integrate"])
            best_t = min(sc, key=lambda x: x["total"])
            r["ratio_integrate"] = best_i["integrate"] / r["integrate"]
            r["ratio_total"] = best_t["total"] / r["total"]
            r["ratio_vs"] = best_i["method"]
    result = {"machine": info,
              "args": bc.args_dict(args),
              "warmup_s": warm, "blocks": blocks, "rows": rows, "notes_run": notes_run,
              "other_cores_busy_overall": mon_all.other_cores(), "loadavg_end": list(os.getloadavg())}
    result["targets"] = targets(result)
    text = report(result)
    print()
    print(text)
    bc.write_results(args.out, "bench_stiff", result, markdown(result, text))
    return 0


def targets(result) -> list:
    t_end = result["args"]["t_end"]
    out = []
    best = {}  # per N: the fastest complete compiled variant (integration time)
    for r in result["rows"]:
        if r["method"] in COMPILED and r["status"] == "complete":
            if r["N"] not in best or r["integrate"] < best[r["N"]]["integrate"]:
                best[r["N"]] = r
    for r in best.values():
        m = r["method"]
        if r["N"] == 1000:
            for part in ("integrate", "total"):
                key = f"ratio_{part}"
                val = r.get(key)
                skipped = [x for x in result["rows"] if x["N"] == 1000 and x["status"] == "skipped"]
                if val is None and skipped:
                    est = min(x["estimate_s"] for x in skipped)
                    val = est / r[part]
                    txt = f"(every scipy method skipped: estimate {est:.3g} s)"
                else:
                    txt = ""
                what = "integration" if part == "integrate" else "end to end"
                out.append({"target": f"N=1000: {m} >= {TARGET_SPEEDUP_N1000:g}x faster than the better "
                                      f"scipy method ({what})",
                            "value": val, "unit": "x",
                            "ok": bool(val is not None and val >= TARGET_SPEEDUP_N1000), "note": txt})
        if r["N"] == 10000:
            for part in ("integrate", "total"):
                val = r[part] / t_end if r["status"] == "complete" else None
                what = "integration" if part == "integrate" else "end to end"
                out.append({"target": f"N=10000: {m} <= {TARGET_S_PER_S_N10000:g} s per simulated s "
                                      f"({what})",
                            "value": val, "unit": "s/s",
                            "ok": bool(val is not None and val <= TARGET_S_PER_S_N10000), "note": ""})
    return out


def _table(result):
    t_end = result["args"]["t_end"]
    head = ["N", "states", "method", "integ s/s", "e2e s/s", "x vs scipy", "steps", "rhs", "jac", "LU",
            "max|dz|", "peak iL/imax", "recov", "status"]
    body = []
    for r in result["rows"]:
        if r["status"] == "skipped":
            body.append([str(r["N"]), str(r["states"]), r["method"],
                         f"skipped (estimated {r['estimate_s']:.3g} s)",
                         "-", "-", "-", "-", "-", "-", "-", "-", "-", "skipped"])
            continue
        ratio = "-"
        if r.get("ratio_integrate") is not None:
            ratio = f"{fmt(r['ratio_integrate'])} / {fmt(r['ratio_total'])}"
        st = r["status"] if r["status"] == "complete" else f"{r['status']} at t={r['t_reached']:.4g}"
        steps = str(r["steps"]) + (f" ({r['rejected']} rej)" if r.get("rejected", -1) >= 0 else "")
        body.append([str(r["N"]), str(r["states"]), r["method"], fmt(r["integrate"] / t_end),
                     fmt(r["total"] / t_end), ratio, steps, str(r["rhs"]), str(r["jac"]), str(r["lu"]),
                     fmt(r.get("max_diff")), fmt(r.get("peak_ratio")), "yes" if r.get("recovered") else "no",
                     st[:60]])
    return head, body


def report(result) -> str:
    return "\n".join(bc.text_table(*_table(result)) + _notes(result))


def _notes(result) -> list[str]:
    a = result["args"]
    t_end = a["t_end"]
    L = ["",
         f"integ s/s, e2e s/s: wall s per simulated s (t_end {t_end:g} s); integ = inside the solver "
         "(rodas4: integrate calls less the one-off ordering/symbolic LU; scipy: the OdeSolver objects), "
         "e2e = rodas4: the whole gf.simulate call; scipy: this script's driver (System, forms, "
         "integration). "
         "'x vs scipy' = (time of the better scipy method) / (time of this method), integration / e2e. "
         f"All methods rtol {a['rtol']:g}, atol {a['atol']:g}. steps: rodas4 counts attempted steps "
         "(rejected in parentheses), scipy accepted steps (its step() retries internally). "
         f"max|dz|: largest difference of any state (pu) against 'rodas4 (ref)' (rtol {a['ref_rtol']:g}, "
         f"atol {a['ref_atol']:g}) at the {a['dt_out']:g} s output grid (and the event instants). "
         "peak iL/imax: largest bridge current / i_max over the output samples. recov: at t_end no "
         "converter saturated and every |v| within 0.05 pu of its pre-fault value."]
    for b in result["blocks"]:
        msg = (f"N = {b['N']}: {b['states']} states, mass_diag "
               + ("all ones (min node capacitance " + fmt(b["c_min"]) + " pu)" if b["mass_all_ones"]
                  else f"with {b['mass_zeros']} zeros") + f", fault bus {b['fault_bus']}, case build "
               f"{fmt(b['case_build_s'])} s")
        if b.get("other_cores_busy") is not None:
            msg += f", other processes kept {b['other_cores_busy']:.2f} cores busy"
        L.append(msg)
        if b.get("ref_check"):
            c = b["ref_check"]
            L.append(f"  reference check: rtol {c['rtol']:g} / atol {c['atol']:g} vs the reference: max|dz| "
                     f"{fmt(c['max_diff'])} ({c['state']}), {c['steps']} steps")
        if b.get("driver_check"):
            c = b["driver_check"]
            L.append(f"  driver check: the scipy runs' segment driver with Rodas4 vs gf.simulate: max|dz| "
                     f"{fmt(c['max_diff'])}, steps {c['steps_driver']} vs {c['steps_simulate']}")
    for r in result["rows"]:
        if r["status"] == "skipped":
            L.append(f"N = {r['N']} {r['method']} skipped: estimated {r['estimate_s']:.3g} s > budget "
                     f"{a['scipy_budget']:g} s ({r['estimate_how']})")
        elif r["status"] not in ("complete", "skipped"):
            L.append(f"N = {r['N']} {r['method']}: {r['status']} at t = {r['t_reached']:.5g} s after "
                     f"{r['total']:.3g} s {r.get('message', '')}")
        if r.get("max_diff_state") and r["method"] != "rodas4 (ref)":
            L.append(f"N = {r['N']} {r['method']}: max|dz| {fmt(r['max_diff'])} in state "
                     f"{r['max_diff_state']}")
    L.extend(result.get("notes_run", []))
    L += ["", "where the time goes (rodas4 kernels timed one by one from Python on the fault-on form, less "
          "the call overhead of a compiled no-op with the same arguments; 'vector ops' = the n-vector loops "
          "of one step replicated in this script (_step_vector_ops) plus the dense outputs; 'unaccounted' = "
          "measured minus the sum: cache misses inside the step loop, where each kernel finds its data "
          "evicted by the others, and memory traffic of other processes):"]
    for r in result["rows"]:
        if r["method"] == "rodas4":
            L.append(f"  N = {r['N']} rodas4 e2e {fmt(r['total'])} s = integration {fmt(r['integrate'])} + "
                     f"ordering/symbolic LU {fmt(r['structure'])} + System {fmt(r['system'])} + "
                     f"{r['n_forms']} DynamicForm builds {fmt(r['form_build'])} + initial/consistent "
                     f"{fmt(r['net_init'])} + signals {fmt(r['signals'])} + rest {fmt(r['other'])} s; "
                     f"of these, algebraic-network factorizations (System.set_network, unused by the "
                     f"dynamic form) {fmt(r.get('set_network'))} s"
                     + (f" (best of {r['repeats']}, spread {100 * r['spread']:.0f} %)"
                        if r.get("repeats", 1) > 1 else ""))
            b = next(x for x in result["blocks"] if x["N"] == r["N"])
            k = b.get("kernels")
            if k and r.get("breakdown"):
                per = r["integrate"] / max(r["steps"], 1)
                L.append(f"    per step {fmt(per * 1e3)} ms; kernels per call: RHS {fmt(k['rhs_s'] * 1e3)} "
                         f"ms, Jacobian {fmt(k['jac_s'] * 1e3)} ms, build W {fmt(k['build_w_s'] * 1e3)} ms, "
                         f"numeric LU {fmt(k['lu_s'] * 1e3)} ms (nnz L+U {k['nnz_LU']}, {k['lu_flops']} "
                         "mult-adds; SuperLU COLAMD on the same W "
                         f"{fmt(k['superlu_colamd_s'] * 1e3)} ms, nnz {k['superlu_nnz']}), LU solve "
                         f"{fmt(k['solve_s'] * 1e3)} ms; nnz J {k['nnz_J']}")
                tot = r["integrate"]
                L.append("    integration (run counts x per-call times) = " + " + ".join(
                    f"{name} {fmt(v)} s ({100 * v / tot:.0f} %)" for name, v in r["breakdown"].items()))
            segs = r.get("segments") or []
            if segs:
                L.append("    segments: " + "; ".join(
                    f"[{s['t0']:g}, {s['t1']:g}] {s['counters'].get('steps', '?')} steps {fmt(s['wall'])} s"
                    for s in segs))
        elif r["method"] in SCIPY_METHODS and r["status"] != "skipped" and "fun_s" in r:
            tot = r["integrate"]
            L.append(f"  N = {r['N']} {r['method']} integration {fmt(tot)} s = fun {fmt(r['fun_s'])} + jac "
                     f"{fmt(r['jac_s'])} + splu {fmt(r['lu_s'])} ({r['lu']}) + LU solves {fmt(r['solve_s'])} "
                     f"({r['n_solve']}) + scipy's Python {fmt(r['scipy_rest_s'])} s "
                     f"({100 * r['scipy_rest_s'] / max(tot, 1e-12):.0f} %)")
    L += ["", "targets:"]
    for t in result["targets"]:
        L.append(f"  {pf(t['ok'])}  {t['target']}: measured {fmt(t['value'])} {t['unit']} "
                 f"{t['note']}".rstrip())
    other = result.get("other_cores_busy_overall")
    if other is not None:
        L.append("")
        L.append(f"machine load: other processes kept on average {other:.2f} cores busy during the run "
                 f"(load average at end {[round(x, 2) for x in result['loadavg_end']]})"
                 + ("; timings may be noisy (shared memory bandwidth)" if other > 0.25 else ""))
    return L


def markdown(result, text) -> str:
    return bc.markdown_report("Stiff benchmark (studies/bench_stiff.py)",
                              f"{bc.machine_line(result['machine'])}.", *_table(result), _notes(result), text)


if __name__ == "__main__":
    sys.exit(main())
