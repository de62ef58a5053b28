"""Integrators: convergence order, dense output, agreement with scipy, failure reporting."""

from __future__ import annotations

import numba as nb
import numpy as np
import pytest

import gridforming as gf
from gridforming.errors import InputError
from gridforming.solvers import Dopri5, Problem, make_solver


@nb.njit
def _riccati(t, x, dx, args):
    # x' = -x^2 + cos(t) * 0 ... plus a rotation: known solution below
    dx[0] = -x[0] * x[0]
    dx[1] = args[0] * x[2]
    dx[2] = -args[0] * x[1]


def _exact(t, w):
    return np.array([1.0 / (1.0 + t), np.sin(w * t), np.cos(w * t)])


def _problem(w=3.0):
    args = (w,)

    def rhs(t, x):
        dx = np.zeros(3)
        _riccati(t, x, dx, args)
        return dx

    return Problem(rhs=rhs, n=3, kernel=(_riccati, args))


def test_dopri5_fifth_order_convergence():
    """Fixed steps (huge tolerance, max_step = h): global error ~ h^5."""
    x0 = _exact(0.0, 3.0)
    errs = []
    hs = [0.1, 0.05, 0.025]
    for h in hs:
        s = Dopri5(rtol=1e6, atol=1e6, max_step=h, first_step=h)
        res = s.integrate(_problem(), 0.0, 2.0, x0, np.array([2.0]))
        errs.append(np.max(np.abs(res.x_end - _exact(2.0, 3.0))))
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(orders > 4.6) and np.all(orders < 5.6), orders


def test_dopri5_dense_output_fourth_order():
    """Dense output between steps is accurate to O(h^5) locally (order 4 interpolant)."""
    x0 = _exact(0.0, 3.0)
    errs = []
    for h in (0.1, 0.05):
        s = Dopri5(rtol=1e6, atol=1e6, max_step=h, first_step=h)
        t_out = np.arange(0.013, 2.0, 0.037)
        res = s.integrate(_problem(), 0.0, 2.0, x0, t_out)
        assert res.n_filled == len(t_out)
        ex = np.array([_exact(t, 3.0) for t in t_out])
        errs.append(np.max(np.abs(res.x_out - ex)))
    assert np.log2(errs[0] / errs[1]) > 3.6


def test_dopri5_tolerance_proportionality():
    x0 = _exact(0.0, 3.0)
    errs = []
    for tol in (1e-5, 1e-8):
        res = Dopri5(rtol=tol, atol=tol).integrate(_problem(), 0.0, 5.0, x0, np.array([5.0]))
        errs.append(np.max(np.abs(res.x_end - _exact(5.0, 3.0))))
        assert errs[-1] < 50 * tol
    assert errs[1] < errs[0] / 100


def test_platform_matches_scipy_bdf_on_network(rand_case):
    case = rand_case(9, n_bus=7, n_conv=3)
    ev = [gf.LoadChange(0.1, scale=1.3)]
    a = gf.simulate(case, "ph-lvoc", {}, t_end=1.0, events=ev, rtol=1e-9, atol=1e-11, dt_out=0.01)
    b = gf.simulate(case, "ph-lvoc", {}, t_end=1.0, events=ev, solver="bdf", rtol=1e-9,
                    atol=1e-11, dt_out=0.01)
    assert a.x.shape == b.x.shape
    assert np.max(np.abs(a.x - b.x)) < 1e-6
    assert b.stats["jac"] > 0 and b.stats["lu"] > 0


def test_solver_options_rejected():
    with pytest.raises(InputError, match='unknown option "foo"'):
        make_solver("dopri5", 1e-6, 1e-8, foo=1)
    with pytest.raises(InputError, match="rtol must be > 0"):
        make_solver("dopri5", 0.0, 1e-8)
    with pytest.raises(InputError, match='unknown solver "euler"'):
        make_solver("euler", 1e-6, 1e-8)


def test_failed_run_keeps_partial_data(tmp_path):
    """max_steps exhausted: the run is saved as failed with the samples computed so far."""
    case = gf.load_case("paper-smib")
    out = tmp_path / "r.h5"
    with pytest.raises(gf.SimulationError, match="maximum number of steps") as ei:
        gf.simulate(case, "ph-lvoc", {"alpha_kVMW": 0.04}, t_end=4.0,
                    events=[gf.SetPoint(1.0, "vsc", p_mw=2.5, q_mvar=0.0)],
                    solver_options={"max_steps": 5}, out=out, run_id="short")
    run = ei.value.run
    assert run.status == "failed" and 0 < run.t[-1] < 4.0
    back = gf.open_run(out, "short")
    assert back.status == "failed" and "maximum number of steps" in back.message
    assert np.array_equal(back.x, run.x)


def test_rodas4_on_the_dae_form_matches_dopri5(rand_case):
    """The compiled stiff solver integrates states + node voltages with the sparse Jacobian."""
    case = rand_case(17, n_bus=8, n_conv=3)
    ev = [gf.LoadChange(0.2, scale=1.3), gf.BusFault(0.5, case.buses.names[2], x=0.01, duration=0.1),
          gf.SetPoint(0.9, case.converters.names[0], P=0.1)]  # parameters change: the form follows
    a = gf.simulate(case, "dvoc", t_end=1.5, events=ev, rtol=1e-9, atol=1e-11, dt_out=0.01)
    b = gf.simulate(case, "dvoc", t_end=1.5, events=ev, solver="rodas4", rtol=1e-7, atol=1e-9,
                    dt_out=0.01)
    assert b.solver["name"] == "rodas4" and b.stats["jac"] > 0 and b.stats["lu"] >= b.stats["jac"]
    assert np.max(np.abs(a.x - b.x)) < 1e-5


def test_numba_cache_guard(tmp_path, monkeypatch):
    """A source change anywhere in the package deletes the package's numba cache files."""
    from gridforming import _numba_cache as nc

    pkg = tmp_path / "pkg"
    (pkg / "__pycache__").mkdir(parents=True)
    (pkg / "a.py").write_text("import numba\nx = 1\n")
    monkeypatch.setattr(nc, "PKG", pkg)
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    nc.ensure_consistent()
    cached = pkg / "__pycache__" / "a.f-1.py311.nbi"
    cached.write_text("stale")
    assert nc.ensure_consistent() is False and cached.exists()  # nothing changed
    (pkg / "a.py").write_text("import numba\nx = 2\n")
    assert nc.ensure_consistent() is True and not cached.exists()
