"""Bad input: a clear error naming the element and the value (at least twelve kinds)."""

from __future__ import annotations

import numpy as np
import pytest

import gridforming as gf
from gridforming.case import CaseBuilder
from gridforming.errors import InputError, PowerFlowError, StoreError


def small(**over):
    b = CaseBuilder("small", 1.0, 50.0)
    b.bus("1", 1.0).bus("2", 1.0).bus("3", 1.0)
    b.line("l12", "1", "2", over.get("r", 0.01), over.get("x", 0.05))
    b.line("l23", "2", "3", 0.01, 0.05)
    b.load("ld3", "3", over.get("p_load", 0.3), 0.05)
    b.source("grid", "1", 1.0, 0.01j)
    b.converter("pv3", over.get("conv_bus", "3"), 1.0, complex(over.get("r_c", 0.0), 0.1),
                p=over.get("p", 0.2), q=0.0)
    return b


def test_disconnected_network():
    b = small()
    b.bus("7", 1.0)
    b.bus("8", 1.0)
    b.line("l78", "7", "8", 0.01, 0.05)
    with pytest.raises(InputError, match='disconnected network: bus "7"'):
        gf.dispatch(b.build())


@pytest.mark.parametrize("r,x,msg", [(0.0, 0.0, 'branch "l12": impedance r \\+ jx must be nonzero')])
def test_bad_branch_impedance(r, x, msg):
    with pytest.raises(InputError, match=msg):
        gf.dispatch(small(r=r, x=x).build())


def test_negative_branch_resistance_warns():
    """r < 0 (a phase-shifter or reduction equivalent) is kept, with a warning naming the branch."""
    with pytest.warns(gf.NegativeImpedanceWarning, match=r'line "l12" \(r = -0.01, x = 0.05 pu\)'):
        case = gf.dispatch(small(r=-0.01, x=0.05).build())
    assert case.branches.r[case.branch_index("l12")] == -0.01


def test_negative_coupling_resistance():
    with pytest.raises(InputError, match='converter "pv3": r_c must be >= 0, got -0.1'):
        gf.dispatch(small(r_c=-0.1).build())


def test_converter_on_missing_bus():
    with pytest.raises(InputError, match='converter "pv3": bus "9" does not exist'):
        small(conv_bus="9").build()


def test_nan_setpoint():
    with pytest.raises(InputError, match='converter "pv3": set-point p must be finite, got nan'):
        gf.dispatch(small(p=float("nan")).build())
    case = gf.dispatch(small().build())
    with pytest.raises(InputError, match='converter "pv3": P_ref must be finite, got inf'):
        gf.simulate(case, "ph-lvoc", converter_params={"pv3": {"P_ref": float("inf")}}, t_end=0.1)


@pytest.mark.parametrize("name,val", [("alpha", 0.0), ("alpha", -1.0), ("eta", 0.0), ("eta", -2),
                                      ("k", -1.0)])
def test_nonpositive_gains(name, val):
    case = gf.dispatch(small().build())
    with pytest.raises(InputError, match=f'converter "pv3": {name} must be > 0, got {float(val)}'):
        gf.System(case, "ph-lvoc", {name: val})


def test_unknown_controller_and_parameter():
    case = gf.dispatch(small().build())
    with pytest.raises(InputError, match='unknown controller "vsm"'):
        gf.System(case, "vsm")
    with pytest.raises(InputError, match='unknown parameter "alpah"'):
        gf.System(case, "ph-lvoc", {"alpah": 0.1})
    with pytest.raises(InputError, match='unknown converter "pv9"'):
        gf.System(case, "ph-lvoc", converter_params={"pv9": {"alpha": 1.0}})


def test_unknown_elements_in_events():
    case = gf.dispatch(small().build())
    with pytest.raises(InputError, match='unknown converter "pv7"'):
        gf.simulate(case, "dvoc", t_end=1.0, events=[gf.SetPoint(0.5, "pv7", P=0.1)])
    with pytest.raises(InputError, match='unknown bus "42"'):
        gf.simulate(case, "dvoc", t_end=1.0, events=[gf.BusFault(0.5, "42")])
    with pytest.raises(InputError, match='unknown branch "l99"'):
        gf.simulate(case, "dvoc", t_end=1.0, events=[gf.BranchTrip(0.5, "l99")])


@pytest.mark.parametrize("t", [-0.1, 1.5, float("nan")])
def test_event_outside_time_span(t):
    case = gf.dispatch(small().build())
    with pytest.raises(InputError, match="outside \\[0, t_end = 1.0\\]"):
        gf.simulate(case, "dvoc", t_end=1.0, events=[gf.GridPhaseJump(t, 10.0)])


def test_powerflow_does_not_converge():
    with pytest.raises(PowerFlowError, match="did not converge.*pv3"):
        gf.dispatch(small(p_load=80.0).build())


def test_setpoint_without_operating_point():
    case = gf.dispatch(small().build())
    with pytest.raises(gf.SimulationError, match='converter "pv3": no operating point') as ei:
        gf.simulate(case, "ph-lvoc", t_end=1.0, events=[gf.SetPoint(0.5, "pv3", P=50.0, Q=0.0)])
    assert ei.value.run.t[-1] == pytest.approx(0.5)  # what was computed before is kept


def test_duplicate_names():
    b = small()
    with pytest.raises(InputError, match='duplicate bus name "2"'):
        b.bus("2", 1.0)
    b = small()
    b.converter("pv3", "2", 1.0, 0.1j)
    with pytest.raises(InputError, match='duplicate converter name "pv3"'):
        gf.dispatch(b.build())


def test_store_errors(tmp_path):
    case = gf.dispatch(small().build())
    run = gf.simulate(case, "dvoc", t_end=0.05, run_id="a")
    f = tmp_path / "runs.h5"
    run.save(f)
    with pytest.raises(StoreError, match='"zz"|zz'):
        gf.open_run(f, "zz")
    txt = tmp_path / "notes.h5"
    txt.write_text("hello")
    with pytest.raises(StoreError, match="not readable HDF5"):
        gf.open_run(txt, "a")
    import h5py

    with h5py.File(tmp_path / "foreign.h5", "w") as h:
        h["x"] = np.arange(3)
    with pytest.raises(StoreError, match="not a gridforming run store"):
        gf.open_run(tmp_path / "foreign.h5", "a")


def test_bad_t_end_and_options():
    case = gf.dispatch(small().build())
    with pytest.raises(InputError, match="t_end must be"):
        gf.simulate(case, "dvoc", t_end=-1.0)
    with pytest.raises(InputError, match="unknown option"):
        gf.simulate(case, "dvoc", t_end=1.0, solver_options={"max_stpes": 3})
    with pytest.raises(InputError, match='unknown case "nope"'):
        gf.load_case("nope")


def test_overloaded_slack_rejected():
    """An island whose slack converter would carry 4x its rating is not an acceptable dispatch."""
    b = CaseBuilder("isl", 1.0, 50.0)
    b.bus("1", 1.0).bus("2", 1.0)
    b.line("l12", "1", "2", 0.001, 0.01)
    b.load("ld2", "2", 4.0, 0.0)
    b.converter("big", "1", 1.0, 0.01j, mode="slack")
    with pytest.raises(PowerFlowError, match='converter "big" would deliver'):
        gf.dispatch(b.build())


def test_solver_and_network_combinations_rejected():
    case = gf.dispatch(small().build())
    with pytest.raises(InputError, match="does not have"):
        gf.simulate(case, "ph-lvoc", {"gradient": "network"}, t_end=0.1, solver="rodas4")
    with pytest.raises(InputError, match='network must be "algebraic" or "dynamic"'):
        gf.simulate(case, "dvoc", t_end=0.1, network="emt")


def test_divergence_stops_the_run_and_keeps_earlier_samples(monkeypatch):
    """A state beyond simulate.DIVERGENCE_BOUND (here injected into the solver's output from
    t = 0.3 s on) ends the run as failed, names the state and keeps every sample before it."""
    import sys

    from gridforming.solvers import Dopri5

    orig = Dopri5.integrate

    def blow_up(self, problem, t0, t1, x0, t_out, h0=0.0):
        seg = orig(self, problem, t0, t1, x0, t_out, h0)
        late = np.asarray(t_out[:seg.n_filled]) >= 0.3 - 1e-9
        seg.x_out[late, 1] = 1e9
        if t1 >= 0.3:
            seg.x_end = seg.x_end.copy()
            seg.x_end[1] = 1e9
        return seg

    monkeypatch.setattr(Dopri5, "integrate", blow_up)
    case = gf.load_case("paper-smib")
    with pytest.raises(gf.SimulationError, match="diverged") as info:
        gf.simulate(case, "dvoc", t_end=0.5, solver="dopri5", rtol=1e-6, atol=1e-8, dt_out=0.01)
    run = info.value.run
    assert run.status == "failed"
    name = run.state_names[1]
    assert name in str(info.value) and "t = 0.3" in str(info.value)
    assert abs(run.t[-1] - 0.3) < 1e-9 and run.x[-1, 1] == 1e9  # the first bad sample is kept
    bound = sys.modules["gridforming.simulate"].DIVERGENCE_BOUND
    assert np.all(np.abs(run.x[:-1]) < bound) and len(run.t) == 31


def test_divergence_check_finds_the_first_large_state_past_nans():
    """The divergence scan ignores NaN (NaN is not "large") but must not let a NaN hide a large
    finite value elsewhere; it reports the first row beyond the bound, and whether every output
    row is finite (the end state aside)."""
    from gridforming.routine.model import DIVERGENCE_BOUND as B
    from gridforming.routine.model import _scan

    X = np.zeros((6, 4))
    assert _scan(X, np.zeros(4)) == (None, True)
    X[2, 2] = 0.999 * B  # large but inside the bound: neither divergence nor non-finite
    assert _scan(X, np.zeros(4)) == (None, True)
    X[1, 0] = np.nan
    assert _scan(X, np.zeros(4)) == (None, False)
    X[4, 3], X[5, 1] = -2 * B, 3 * B
    assert _scan(X, np.zeros(4)) == ((4, 3, -2 * B), False)
    X[1, 0] = np.inf  # inf is beyond the bound: the first such row
    assert _scan(X, np.zeros(4)) == ((1, 0, np.inf), False)
    X[:] = 0.0
    assert _scan(X, np.array([np.nan, 0.0, 1.5 * B, 0.0])) == ((6, 2, 1.5 * B), True)
    assert _scan(X, np.array([np.nan, 0.0, 0.0, 0.0])) == (None, True)
    assert _scan(X[:0], np.zeros(4)) == (None, True)
