"""The simulation routine: a prepared model run through scenarios.

``model = prepare(case, controller=..., params=..., fidelity=..., network=..., solver=...)``
builds the system (parameter rows, state layout, compiled-form arguments, the network's
factorization) and the solver once; ``model.run(t_end=..., events=...)`` runs one scenario and
returns a :class:`~gridforming.results.Run`.  Runs of one model are independent: each starts from
the prepared network, loads and parameter rows (with the run's overrides), so a sweep or a fleet
of scenarios pays the set-up once.  :func:`gridforming.simulate` is ``prepare(...).run(...)``.

A run cuts time at every event (:mod:`.schedule`); each smooth piece is integrated by the solver
from the state reached (states are continuous across events; signals such as P may jump),
events are applied to the network state and the parameter rows (topology events refactor the
network), samples are recorded on the output grid (:class:`Trace`), and the run is assembled.
On failure the run keeps what was computed, is marked ``failed`` with the reason, is saved if
``out`` was given, and :class:`~gridforming.errors.SimulationError` is raised with it attached
(or the failed run is returned with ``raise_on_failure=False``).
"""

from __future__ import annotations

import bisect
import functools
import time
import uuid

import numpy as np

from .. import __version__, inner
from ..case import Case
from ..errors import InputError, Interrupted, SimulationError
from ..events import EventContext
from ..results import Run
from ..solvers import make_solver
from ..solvers._common import all_within
from ..solvers.base import STATUS_INTERRUPTED
from ..system import System
from . import schedule
from .forms import check_combination, make_form
from .progress import Progress

DEFAULT_RTOL = 1e-6
DEFAULT_ATOL = 1e-8
# a run whose state leaves |x| <= this (pu; integrator states pu s) has diverged: it stops as failed,
# keeping the samples up to the first one beyond the bound
DIVERGENCE_BOUND = 1.0e6
COUNTERS = ("steps", "accepted", "rejected", "rhs", "jac", "lu")


class Trace:
    """The run's samples on the output grid: times, states and signals, filled in time order.

    States are recorded as segments finish; signals are evaluated in batches by :meth:`flush`
    with the system as it is between events: the rows before an event instant just before the
    events are applied, a row at an event instant (and the rows after it) after, so that the
    sample at an event instant shows the post-event signals.  One compiled call per batch."""

    def __init__(self, grid: np.ndarray, n_state: int, n_signal: int, n_conv: int):
        self.grid = grid
        # for bisect, a Python search without a numpy call per segment (a short grid only)
        self.grid_list = grid.tolist() if len(grid) <= schedule.UNIFORM_KEEP else None
        # rows [0, filled) are written before they are read (append, flush; the rows a failed
        # flush left are zeroed by fail_pending), the rest is never shown: no memset
        self.T = np.empty(len(grid))
        self.X = np.empty((len(grid), n_state))
        self.S = np.empty((len(grid), n_signal, n_conv))
        self.filled = 0
        self.done = 0  # rows [0, done) have their signals
        self.finite = True  # no NaN or inf among the states recorded (set by the caller's scan)

    def append(self, t: np.ndarray, X: np.ndarray) -> None:
        n = len(t)
        self.T[self.filled:self.filled + n] = t
        self.X[self.filled:self.filled + n] = X
        self.filled += n

    def fail_pending(self) -> None:
        """The rows whose signals could not be evaluated: zeros."""
        self.S[self.done:self.filled] = 0.0

    def flush(self, form, before: float | None = None) -> None:
        """Signals of the pending rows (only those with t < ``before`` if given)."""
        end = self.filled
        if before is not None:
            end = self.done + int(np.searchsorted(self.T[self.done:self.filled], before - 1e-12))
        if end > self.done:
            form.signals(self.T[self.done:end], self.X[self.done:end], out=self.S[self.done:end])
            self.done = end


class _Stop(Exception):
    """A segment ended the run: ``status`` ("failed" or "interrupted") and the message."""

    def __init__(self, message: str, status: str = "failed"):
        super().__init__(message)
        self.status = status


class Model:
    """A case with a controller on every converter, a fidelity, a network form and a solver,
    ready to run scenarios (see the module docstring and :func:`prepare`)."""

    def __init__(self, case: Case, controller="ph-lvoc", params: dict | None = None, *,
                 converter_params: dict | None = None, fidelity="ideal", network: str = "algebraic",
                 solver: str = "dopri5", rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL,
                 solver_options: dict | None = None, line_dynamics="all"):
        from ..network.powerflow import dispatch as _dispatch

        if not isinstance(case, Case):
            raise InputError(f"case must be a gridforming Case, got {type(case).__name__}")
        case = _dispatch(case) if case.dispatch is None else case.validate()
        self.case = case
        self.network = network
        self.system = System(case, controller, params, converter_params, fidelity=fidelity)
        self.solver = make_solver(solver, rtol, atol, **(solver_options or {}))
        check_combination(self.system, self.solver, network, line_dynamics)
        self.line_dynamics = line_dynamics
        s = self.system
        self._P0 = s.sa.P.copy()
        self._x0 = s.x0.copy()
        self._net0 = (s.net, _frozen(s.net_state.copy()), s.sa.active, s.buf)
        self._load0 = s.case.loads.s.astype(complex).copy()
        self._forms: dict = {}  # dynamic-network forms of the prepared state, per fault-bus set
        self._param_names = {**{m.NAME: [p.name for p in m.PARAMS] for m in set(s.modules)},
                             "inner": [p.name for p in inner.PARAMS]}
        self._columns = _columns(s)

    # ------------------------------------------------------------------------------------------
    def _reset(self, params: dict | None, converter_params: dict | None) -> np.ndarray:
        """Back to the prepared network, loads and rows (with this run's overrides); returns the
        default initial state (the dispatch equilibrium of these rows)."""
        s = self.system
        net, state, active, buf = self._net0
        if s.net is not net:
            s.net, s.buf, s._T = net, buf, None
        s.net_state = state  # read-only: an event works on a copy (EventContext)
        if s.sa.active is not active:
            s.sa = s.sa._replace(active=active, n_off=np.int64(0))
        s.load_state = self._load0.copy()
        if params or converter_params:
            s.set_params(s.param_rows(params, converter_params))
            disp = self.case.dispatch
            s.x0 = s.equilibrium_states(disp.v_conv, disp.s_conv * self.case.conv_scale())
        elif s.sa.P is not self._P0:
            s.sa = s.sa._replace(P=self._P0)
            s.x0 = self._x0
        return s.x0

    def run(self, t_end: float, events=(), *, params: dict | None = None,
            converter_params: dict | None = None, x0: np.ndarray | None = None,
            dt_out: float | None = None, progress: bool | None = None, run_id: str | None = None,
            out=None, overwrite: bool = False, raise_on_failure: bool = True,
            verdict: bool = True) -> Run:
        """Run one scenario from t = 0 to ``t_end`` (s).

        ``events``: :mod:`gridforming.events` records (or one) with 0 <= t <= t_end.
        ``params`` / ``converter_params``: overrides merged over the prepared ones for this run
        only; they must keep the state layout (fidelity, limiter mode, tau_vi > 0).
        ``x0``: the initial state (default: the dispatch equilibrium); on the dynamic network
        also the full state [controllers, network] (its algebraic part is re-solved).
        ``dt_out``: output sampling (s; default 1 ms, coarser for very large systems).
        ``progress``: a progress bar (None: when stderr is a terminal); it never changes results.
        ``out``: HDF5 path the run (complete or failed) is appended to; checked before anything
        is computed (:func:`gridforming.store.check_writable`: the folder, a lock, a taken run id
        unless ``overwrite``); a write that still fails goes to a recovery file next to it.
        ``raise_on_failure``: raise :class:`SimulationError` (the run attached) on a failed run;
        False returns the failed run (for sweeps).
        ``verdict``: judge the run (:func:`gridforming.metrics.verdict_of_run` after its last
        event) into ``run.meta["verdict"]`` / ``["verdict_reason"]`` (a few ms; callers that
        compute :func:`gridforming.metrics.run_metrics` anyway pass False).
        """
        wall0 = time.perf_counter()
        t_end = schedule.check_t_end(t_end)
        run_id = run_id or f"{self.case.name}-{uuid.uuid4().hex[:8]}"
        if out is not None:  # a store that cannot take the run is reported before computing
            from ..store import check_writable

            check_writable(out, run_id, overwrite=overwrite)
        case, s = self.case, self.system
        prim = schedule.primitives(case, events, t_end)
        times = schedule.event_times(prim, t_end)
        self._reset(params, converter_params)
        self.solver.reset()
        self.solver.stop_requested = False
        form = make_form(s, self.solver, self.network, schedule.fault_buses(case, prim), self._forms,
                         self.line_dynamics)
        x = form.initial(x0)
        trace = Trace(schedule.output_grid(t_end, dt_out, len(x), times), len(x), len(s.SIGNALS),
                      case.n_conv)
        counters = {**dict.fromkeys(COUNTERS, 0), "network_factorizations": 1, "segments": 0}
        status, message = "complete", ""
        applied: list[dict] = []
        pending = list(prim)
        bar = Progress.start(progress, t_end, self._label, self.solver)
        t = 0.0
        try:
            trace.append(np.zeros(1), x[None])
            trace.finite = bool(np.isfinite(x).all())
            x, pending = self._apply_events(form, 0.0, x, pending, applied, counters, trace)
            h = 0.0
            for tb in [tb for tb in times if tb > 0.0] + [t_end]:
                if t < tb - 1e-15:
                    x, h = self._segment(form, t, tb, x, h, trace, counters, bar)
                    t = tb
                x, pending = self._apply_events(form, tb, x, pending, applied, counters, trace)
        except _Stop as stop:
            status, message = stop.status, str(stop)
        except KeyboardInterrupt:  # unwatched: Ctrl-C arrives when a segment returns
            status, message = "interrupted", f"interrupted by the user at t = {t:.6g} s"
        except (InputError, FloatingPointError, ZeroDivisionError, np.linalg.LinAlgError) as exc:
            status, message = "failed", f"simulation stopped at t = {t:.6g} s: {exc}"
        finally:
            bar.close()
        try:
            trace.flush(form)
        except (InputError, FloatingPointError, ZeroDivisionError) as exc:  # keep the states
            trace.fail_pending()
            status, message = "failed", message or f"signal evaluation failed: {exc}"
        n = trace.filled
        if status == "complete" and not trace.finite:
            status, message = "failed", "the state became non-finite"
        run = Run(
            run_id=run_id, case=case,
            controllers=list(s.controller_names), params=s.P.copy(), param_names=self._param_names,
            t=trace.T[:n], x=trace.X[:n], state_names=form.names,
            state_units=list(s.state_units) + ["pu"] * (form.n - s.nx), signals=trace.S[:n],
            events=applied + [e.to_dict() for e in pending], solver=self.solver.describe(),
            stats=counters, wall_time_s=time.perf_counter() - wall0, status=status, message=message,
            meta={"version": __version__, "t_end": t_end, "network": self.network,
                  "fidelity": list(s.fidelities), "controller_columns": self._columns})
        if self.network == "dynamic":
            ld = self.line_dynamics
            run.meta["line_dynamics"] = ld if isinstance(ld, (str, dict)) else [str(b) for b in ld]
        run.meta["overcurrent"] = overcurrent(run)
        if verdict:
            run.meta["verdict"], run.meta["verdict_reason"] = judge(run)
        if out is not None:
            run.save(out, overwrite=overwrite)
        if status == "interrupted":
            raise Interrupted(message + (f"; partial run saved to {out}" if out else ""), run=run)
        if status != "complete" and raise_on_failure:
            raise SimulationError(message + (f"; partial run saved to {out}" if out else ""), run=run)
        return run

    # ------------------------------------------------------------------------------------------
    def _segment(self, form, t: float, t1: float, x: np.ndarray, h: float, trace: Trace,
                 counters: dict, bar) -> tuple[np.ndarray, float]:
        """Integrate the smooth piece [t, t1], record its samples; (state at t1, last step)."""
        grid, gl = trace.grid, trace.grid_list  # the samples in (t + eps, t1 + eps]
        if gl is not None:
            t_out = grid[bisect.bisect_right(gl, t + 1e-15):bisect.bisect_right(gl, t1 + 1e-15)]
        else:
            t_out = grid[np.searchsorted(grid, t + 1e-15, "right"):
                         np.searchsorted(grid, t1 + 1e-15, "right")]
        seg = bar.integrate(form.integrate, t, t1, x, t_out, h)
        for key, val in seg.counters.items():
            if val is None or val < 0 or counters[key] is None:
                counters[key] = None  # not reported by this solver (scipy's step counts)
            else:
                counters[key] += val
        counters["segments"] += 1
        nf = seg.n_filled
        div, finite = _scan(seg.x_out[:nf], seg.x_end)
        trace.finite &= finite
        if div is not None:
            nf = min(nf, div[0] + 1)
        if nf:
            trace.append(t_out[:nf], seg.x_out[:nf])
        if div is not None:
            t_div = t_out[div[0]] if div[0] < len(t_out) and div[0] < seg.n_filled else seg.t_end
            raise _Stop(f"the run diverged: state {form.names[div[1]]} reached {div[2]:.3g} (bound "
                        f"{DIVERGENCE_BOUND:g}) at t = {t_div:.6g} s with solver {self.solver.name}")
        if seg.status == STATUS_INTERRUPTED or getattr(seg, "interrupted", False):
            raise _Stop(f"interrupted by the user at t = {seg.t_end:.6g} s", "interrupted")
        if seg.status != 0:
            raise _Stop(f"integration failed at t = {seg.t_end:.6g} s with solver {self.solver.name}: "
                        f"{seg.message}")
        return seg.x_end, seg.h_last

    def _apply_events(self, form, tn: float, x: np.ndarray, pending: list, applied: list,
                      counters: dict, trace: Trace):
        """Apply the pending events due at ``tn``; (state to continue from, still pending)."""
        now = [e for e in pending if e.t <= tn + 1e-15]
        if not now:
            return x, pending
        s = self.system
        trace.flush(form, before=tn)  # the samples before tn see the system before the events
        ctx = EventContext(s, form.controller_part(x), tn)
        for e in now:
            e.apply(ctx)
            applied.append(e.to_dict())
        P = ctx.new_params()
        if P is not None:
            s.set_params(P)
        changed = ctx.refactor or not _same_sources(ctx.net_state, s.net_state)
        if ctx.refactor:
            s.set_network(ctx.net_state)
            counters["network_factorizations"] += 1
        elif changed:
            s.update_sources(ctx.net_state)
        x = form.after_event(tn, x, changed)
        return x, [e for e in pending if e.t > tn + 1e-15]

    @functools.cached_property
    def _label(self) -> str:
        names = sorted(set(self.system.controller_names))
        return f"{'+'.join(names)}/{'+'.join(sorted(set(self.system.fidelities)))}"


def prepare(case: Case, controller="ph-lvoc", params: dict | None = None, *,
            converter_params: dict | None = None, fidelity="ideal", network: str = "algebraic",
            solver: str = "dopri5", rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL,
            solver_options: dict | None = None, line_dynamics="all") -> Model:
    """Build a :class:`Model` once for many :meth:`Model.run` calls (see the module docstring).

    ``controller``: registry name ("ph-lvoc", "dvoc", "ph15", "droop") or {converter: name};
    ``params``: values for all converters; ``converter_params``: {converter: {param: value}}
    overrides (explicit set-points override the dispatch); ``fidelity``: "ideal" or "lc" for all
    converters or {converter: fidelity} (inner parameters such as ``l_f``, ``limiter``, ``i_max``
    go into ``params`` like a controller's; ``lc`` is stiff: use ``solver="rodas4"``);
    ``network``: "algebraic" (quasi-static phasors, docs/model.md 2 item 1) or "dynamic" (RL
    branch currents and bus voltages as states, item 2; needs "rodas4" or "ros34pw2");
    ``line_dynamics`` (dynamic network only): "all" (default), "none", the names of the branches
    that keep their RL dynamics, or ``{"cutoff_hz": f}`` (quasi-static: every branch whose own LC
    resonance lies above f; :func:`gridforming.dynamic.branch_dynamic`);
    ``solver``, ``rtol``, ``atol``, ``solver_options``: see :mod:`gridforming.solvers`.
    """
    return Model(case, controller, params, converter_params=converter_params, fidelity=fidelity,
                 network=network, solver=solver, rtol=rtol, atol=atol, solver_options=solver_options,
                 line_dynamics=line_dynamics)


def judge(run: Run) -> tuple[str, str]:
    """The run's verdict after its last event (:mod:`gridforming.metrics`); a run too short to
    judge (fewer than 2 samples) is "solver failure" if it failed, else "settled" with a reason."""
    from .. import metrics

    if len(run.t) < 2:
        return ("solver failure" if run.status != "complete" else "settled",
                f"{len(run.t)} sample(s): nothing to judge" + (f"; {run.message}" if run.message else ""))
    return metrics.verdict_of_run(run, metrics.last_event_time(run, 0.0))


def overcurrent(run: Run) -> dict:
    """{converter: {"peak_ratio", "t_s"}} for every converter whose current |i_conv| exceeded its
    limit i_max (the ``i_ratio`` signal above 1) at an output sample: a peak shorter than the
    output step can fall between samples (a bolted fault's first millisecond at ``lc``)."""
    if "i_ratio" not in run.signal_names or not len(run.t):
        return {}
    r = run.signals[:, run.signal_names.index("i_ratio"), :]
    if not np.fmax.reduce(r, axis=None) > 1.0:  # NaN-ignoring: the common case, one reduction
        return {}
    out = {}
    for k in np.flatnonzero(np.max(r, axis=0) > 1.0):
        j = int(np.argmax(r[:, k]))
        out[run.case.converters.names[k]] = {"peak_ratio": float(r[j, k]), "t_s": float(run.t[j])}
    return out


def _scan(X: np.ndarray, x_end: np.ndarray):
    """(divergence, finite) of a segment's output rows ``X`` and end state: divergence is
    (row, state, value) of the first row with a |x| > DIVERGENCE_BOUND, NaN aside (row = len(X)
    if only the end state is beyond it), or None; finite is False if a row holds a NaN or inf."""
    x_end = np.asarray(x_end, float)
    if all_within(X, x_end, DIVERGENCE_BOUND):
        return None, True  # one compiled pass: the common case
    finite = True
    for row0, M in ((0, X), (len(X), x_end[None])):
        if not M.size:
            continue
        if M.max() <= DIVERGENCE_BOUND and M.min() >= -DIVERGENCE_BOUND:
            continue  # (a NaN fails both tests)
        if row0 == 0:
            finite = bool(np.isfinite(M).all())
        with np.errstate(invalid="ignore"):
            big = np.abs(M) > DIVERGENCE_BOUND  # NaN compares False
        rows = np.flatnonzero(big.any(axis=1))
        if len(rows):
            r = rows[0]
            k = int(np.flatnonzero(big[r])[0])
            return (row0 + r, k, float(M[r, k])), finite
    return None, finite


def _frozen(state):
    """``state`` with read-only arrays (the prepared network state every run starts from)."""
    for a in state.__dict__.values():
        a.setflags(write=False)
    return state


def _same_sources(a, b) -> bool:
    return (np.array_equal(a.src_mag, b.src_mag) and np.array_equal(a.src_phase, b.src_phase)
            and np.array_equal(a.src_dw, b.src_dw) and np.array_equal(a.src_t_ref, b.src_t_ref))


def _columns(system: System) -> dict:
    """Names of the parameter-row columns per controller and of the inner layer (stored runs)."""
    out = {}
    for m in set(system.modules):
        cols = [n for n in dir(m) if n.startswith("C_")]
        out[m.NAME] = sorted(cols, key=lambda c: getattr(m, c))
    out["inner"] = [f"I_{c[2:]}@{inner.ICOL0 + getattr(inner, c)}" for c in sorted(
        (n for n in dir(inner) if n.startswith("I_")), key=lambda c: getattr(inner, c))]
    return out
