"""The scenario of the stiff benchmark (``bench_stiff.py``) and (a): the compiled methods through
``gf.simulate``, timed by parts by wrapping the solver's ``integrate`` / ``structure``, ``System`` and
``DynamicForm`` from here (the library is not changed).  Imported by ``bench_stiff.py`` after it has
set the BLAS thread variables.
"""

from __future__ import annotations

import contextlib
import importlib
import time

import numpy as np

import gridforming as gf
import gridforming.dynamic as gf_dynamic
from gridforming import inner
from gridforming.errors import SimulationError
from gridforming.results import SIGNALS

# the routine's modules (instrumented below)
gf_model = importlib.import_module("gridforming.routine.model")
gf_schedule = importlib.import_module("gridforming.routine.schedule")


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


def line_dynamics(args):
    """The dynamic network's ``line_dynamics`` of ``--line-dynamics`` (all, none, cutoff:HZ)."""
    from gridforming.dynamic import parse_line_dynamics

    return parse_line_dynamics(args.line_dynamics)


def dynamic_form(system, args, fault_buses):
    """The benchmark's DynamicForm (its faults and line dynamics)."""
    return gf_dynamic.DynamicForm(system, fault_buses=fault_buses, line_dynamics=line_dynamics(args))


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
                              line_dynamics=line_dynamics(args),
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
