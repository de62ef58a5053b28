"""The form a run integrates, behind one interface: the algebraic network as an ODE (explicit and
scipy solvers), the algebraic network as the sparse DAE (compiled Rosenbrock solvers) or the
dynamic network (compiled Rosenbrock solvers).

A :class:`Form` turns the system's current network and parameters into a solver
:class:`~gridforming.solvers.Problem`, maps the run's state to the solver's and back, evaluates
the signals, and follows the system through events.  The routine never asks which form it has.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..solvers import Problem


class Form:
    """Algebraic network, network-eliminated ODE: the run's state is the controllers' state."""

    name = "ode"

    def __init__(self, system, solver):
        self.system = system
        self.solver = solver

    @property
    def n(self) -> int:
        return self.system.nx

    @property
    def names(self) -> list[str]:
        return list(self.system.state_names)

    def initial(self, x0: np.ndarray | None) -> np.ndarray:
        x = self.system.x0.copy() if x0 is None else np.asarray(x0, float).copy()
        if x.shape != (self.system.nx,):
            raise InputError(f"x0 must have {self.system.nx} entries, got shape {x.shape}")
        return x

    def integrate(self, t0: float, t1: float, x: np.ndarray, t_out: np.ndarray, h0: float):
        s = self.system
        prob = Problem(rhs=s.rhs, n=s.nx, jac=s.jac_ode if self.solver.name.startswith("scipy") else None,
                       kernel=s.kernel)
        return self.solver.integrate(prob, t0, t1, x, t_out, h0=h0)

    def signals(self, ts: np.ndarray, X: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        return self.system.signals(ts, X, out)

    def controller_part(self, x: np.ndarray) -> np.ndarray:
        return x[: self.system.nx]

    def after_event(self, t: float, x: np.ndarray, changed: bool) -> np.ndarray:
        """The state to continue from after the system changed at ``t`` (continuous states)."""
        return x


class DaeForm(Form):
    """Algebraic network as the index-1 DAE [x, V_B] with the sparse Jacobian (Rosenbrock); the
    run's state is still the controllers' state, the node voltages are re-solved per segment."""

    name = "dae"

    def integrate(self, t0, t1, x, t_out, h0):
        s = self.system
        z0 = s.dae_state(t0, x)
        seg = _guarded(self.solver, dae_form(s, None), t0, t1, z0, t_out, h0)
        if seg is None:  # an entry outside the probed block pattern: this segment again, with
            # full blocks (per segment, so that a run's result never depends on earlier runs)
            seg = _guarded(self.solver, dae_form(s, full_blocks=True), t0, t1, z0, t_out, h0)
        seg.x_out = seg.x_out[:, : s.nx]
        seg.x_end = seg.x_end[: s.nx]
        return seg


def _guarded(solver, form, t0, t1, z0, t_out, h0):
    """The segment, or None when the form's Jacobian had a nonzero outside its pattern (the
    segment must be redone with full converter blocks)."""
    form.clear_dropped()
    seg = solver.integrate(form.problem(), t0, t1, z0, t_out, h0=h0)
    return None if form.dropped() and not form.full_blocks else seg


def dae_form(system, full_blocks: bool | None = None):
    """The DAE form of the system's current network and parameters, with the probed converter
    blocks or full ones (None: the system's default, :meth:`System.full_blocks_by_default`).
    Its pattern depends on the network and on those blocks: a change of the parameter rows
    keeps the pattern and swaps the arguments.  The forms of the last few networks are kept (a
    prepared model returns to its first network at every run)."""
    from ..dae import DaeForm as _Dae

    system.enable_jacobians()  # before system.sa is kept as the cache key
    cache = system.__dict__.setdefault("_dae_forms", {})
    a = system.net.arrays
    if full_blocks is None:
        full_blocks = system.full_blocks_by_default()
    key = (id(a), bool(full_blocks))
    hit = cache.pop(key, None)  # re-inserted below: the most recently used last
    if hit is None or hit[0] is not a:
        if len(cache) >= 4:
            cache.pop(next(iter(cache)))
        hit = (a, system.sa, _Dae(system, full_blocks=full_blocks))
    elif hit[1] is not system.sa:
        hit = (a, system.sa, hit[2].with_system_arrays(system.sa))
    cache[key] = hit
    return hit[2]


class DynamicNetworkForm(Form):
    """Dynamic network: the run's state is [controllers, element currents, node voltages]."""

    name = "dynamic"

    def __init__(self, system, solver, fault_buses: tuple[int, ...], cache: dict | None = None,
                 line_dynamics="all"):
        super().__init__(system, solver)
        from ..dynamic import DynamicForm

        self.fault_buses = fault_buses
        self.line_dynamics = line_dynamics
        # the form of the run's start is kept per fault-bus set (a prepared model's runs share it)
        cache = {} if cache is None else cache
        system.enable_jacobians()  # before system.sa is kept as the cache key
        hit = cache.get(fault_buses)
        if hit is None or hit[0] is not system.net.arrays or hit[1] is not system.sa:
            hit = (system.net.arrays, system.sa,
                   DynamicForm(system, fault_buses=fault_buses, line_dynamics=line_dynamics))
            cache[fault_buses] = hit
        self.dyn = hit[2]

    @property
    def n(self) -> int:
        return self.dyn.n

    @property
    def names(self) -> list[str]:
        return list(self.dyn.names)

    def initial(self, x0):
        s = self.system
        x = s.x0.copy() if x0 is None else np.asarray(x0, float).copy()
        if x.shape == (self.dyn.n,):
            return self.dyn.consistent(0.0, x)  # a full state given: only its algebraic part re-solved
        if x.shape == (s.nx,):
            return self.dyn.initial_state(x)  # the controllers' state: the network at steady state
        raise InputError(f"x0 must have {s.nx} (controller) or {self.dyn.n} (controller + network) "
                         f"entries, got shape {x.shape}")

    def integrate(self, t0, t1, x, t_out, h0):
        seg = _guarded(self.solver, self.dyn, t0, t1, x, t_out, h0)
        if seg is None:  # an entry outside the probed block pattern: this segment with full blocks
            from ..dynamic import DynamicForm

            full = DynamicForm(self.system, fault_buses=self.fault_buses,
                               line_dynamics=self.line_dynamics, full_blocks=True)
            seg = _guarded(self.solver, full, t0, t1, x, t_out, h0)
        return seg

    def signals(self, ts, X, out=None):
        return self.dyn.signals(ts, X, out)

    def after_event(self, t, x, changed):
        from ..dynamic import DynamicForm

        # new parameter rows or network: a new form (same state layout); algebraic rows re-solved
        self.dyn = DynamicForm(self.system, fault_buses=self.fault_buses,
                               line_dynamics=self.line_dynamics)
        return self.dyn.consistent(t, x) if changed else x


def make_form(system, solver, network: str, fault_buses: tuple[int, ...] = (),
              cache: dict | None = None, line_dynamics="all") -> Form:
    """The form for ``network`` ("algebraic" or "dynamic") and the solver's kind."""
    sparse_dae = getattr(solver, "sparse_dae", False)  # the compiled Rosenbrock solvers
    if network == "dynamic":
        return DynamicNetworkForm(system, solver, fault_buses, cache, line_dynamics)
    return DaeForm(system, solver) if sparse_dae else Form(system, solver)


def check_combination(system, solver, network: str, line_dynamics="all") -> None:
    """Reject a network form / solver / controller combination that cannot run, before any work."""
    if network not in ("algebraic", "dynamic"):
        raise InputError(f'network must be "algebraic" or "dynamic", got {network!r}')
    if network != "dynamic" and not (isinstance(line_dynamics, str) and line_dynamics == "all"):
        raise InputError(f'line_dynamics={line_dynamics!r} needs network="dynamic" (the algebraic '
                         "network has no line dynamics)")
    if network == "dynamic":
        from ..dynamic import branch_dynamic

        c = np.zeros(len(system.case.buses))  # validates the choice (names, cutoff) at once
        branch_dynamic(system.case, line_dynamics, c, np.zeros(len(c), bool))
    sparse_dae = getattr(solver, "sparse_dae", False)
    if sparse_dae and system.sa.adj:
        raise InputError(f'solver "{solver.name}" integrates the sparse DAE form, which the PH-LVOC '
                         "`network` gradient mode does not have (its Jacobian is dense); use dopri5 "
                         "or bdf")
    if network == "dynamic" and not sparse_dae:
        raise InputError(f'network="dynamic" is stiff (line time constants of ms): use '
                         f'solver="rodas4" or "ros34pw2", got "{solver.name}"')
