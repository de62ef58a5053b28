"""Rodas4 and ROS34PW2 (compiled Rosenbrock): order, stiff stability, DAEs, dense output, counters,
failures, and the W-method property (order kept with a wrong Jacobian).

All problems share one kernel pair (``_f``, ``_j``) dispatched on a problem code, so the generic
entry is compiled once for the whole file.
"""

from __future__ import annotations

import numba as nb
import numpy as np
import pytest
import scipy.sparse as sp
from scipy.integrate import solve_ivp

from gridforming.errors import InputError
from gridforming.solvers.base import Problem
from gridforming.solvers.rosenbrock import TABLEAU, TABLEAU_ROS34PW2, Rodas4, Ros34pw2

LINEAR, RICCATI, VDP, DAE, SINGULAR, HEAT, WRONGJ = range(7)


@nb.njit
def _f(t, x, dx, args):
    code, p = args
    if code == LINEAR or code == WRONGJ:  # x' = A x, A row-major in p
        dx[0] = p[0] * x[0] + p[1] * x[1]
        dx[1] = p[2] * x[0] + p[3] * x[1]
    elif code == RICCATI:  # x' = -x^2
        dx[0] = -x[0] * x[0]
    elif code == VDP:  # y'' - mu (1 - y^2) y' + y = 0
        dx[0] = x[1]
        dx[1] = p[0] * (1.0 - x[0] * x[0]) * x[1] - x[0]
    elif code == DAE:  # x' = -x + y, 0 = y - sin t
        dx[0] = -x[0] + x[1]
        dx[1] = x[1] - np.sin(t)
    elif code == SINGULAR:  # x' = -x, 0 = x - 1 (y appears nowhere)
        dx[0] = -x[0]
        dx[1] = x[0] - 1.0
    else:  # HEAT: x' = D lap(x) - x^3 + 1 + sin(10 t + i / 10) on an m x m grid, zero boundary
        m = int(p[0])
        for a in range(m):
            for b in range(m):
                i = a * m + b
                s = -4.0 * x[i]
                if a > 0:
                    s += x[i - m]
                if a < m - 1:
                    s += x[i + m]
                if b > 0:
                    s += x[i - 1]
                if b < m - 1:
                    s += x[i + 1]
                dx[i] = p[1] * s - x[i] ** 3 + 1.0 + np.sin(10.0 * t + 0.1 * i)


@nb.njit
def _j(t, x, vals, args):
    code, p = args
    if code == LINEAR:  # dense, column-major
        vals[0] = p[0]
        vals[1] = p[2]
        vals[2] = p[1]
        vals[3] = p[3]
    elif code == WRONGJ:  # a deliberately wrong "Jacobian": p[4] * A
        vals[0] = p[4] * p[0]
        vals[1] = p[4] * p[2]
        vals[2] = p[4] * p[1]
        vals[3] = p[4] * p[3]
    elif code == RICCATI:
        vals[0] = -2.0 * x[0]
    elif code == VDP:  # dense, column-major
        vals[0] = 0.0
        vals[1] = -2.0 * p[0] * x[0] * x[1] - 1.0
        vals[2] = 1.0
        vals[3] = p[0] * (1.0 - x[0] * x[0])
    elif code == DAE:  # pattern: col 0 rows [0], col 1 rows [0, 1]
        vals[0] = -1.0
        vals[1] = 1.0
        vals[2] = 1.0
    elif code == SINGULAR:  # pattern: col 0 rows [0, 1], col 1 empty
        vals[0] = -1.0
        vals[1] = 1.0
    else:  # HEAT, pattern of _grid_pattern
        m = int(p[0])
        k = 0
        for j in range(m * m):
            a, b = j // m, j % m
            if a > 0:
                vals[k] = p[1]
                k += 1
            if b > 0:
                vals[k] = p[1]
                k += 1
            vals[k] = -4.0 * p[1] - 3.0 * x[j] ** 2
            k += 1
            if b < m - 1:
                vals[k] = p[1]
                k += 1
            if a < m - 1:
                vals[k] = p[1]
                k += 1


def _grid_pattern(m):
    """CSC pattern of the 5-point stencil, rows sorted (the order _j fills)."""
    indptr, indices = [0], []
    for j in range(m * m):
        a, b = divmod(j, m)
        rows = [j - m] * (a > 0) + [j - 1] * (b > 0) + [j] + [j + 1] * (b < m - 1) + [j + m] * (a < m - 1)
        indices += rows
        indptr.append(len(indices))
    return np.array(indptr), np.array(indices), m * m


DENSE2 = (np.array([0, 2, 4]), np.array([0, 1, 0, 1]), 2)
PATTERNS = {LINEAR: DENSE2, WRONGJ: DENSE2, RICCATI: (np.array([0, 1]), np.array([0]), 1), VDP: DENSE2,
            DAE: (np.array([0, 1, 3]), np.array([0, 0, 1]), 2),
            SINGULAR: (np.array([0, 2, 2]), np.array([0, 1]), 2), HEAT: _grid_pattern(10)}


def _problem(code, p=(0.0,), mass_diag=None, autonomous=True, mass=None):
    args = (code, np.asarray(p, float))
    pat = PATTERNS[code]
    return Problem(rhs=None, n=pat[2], kernel=(_f, args), jac_kernel=(_j, args), jac_pattern=pat,
                   mass=mass, mass_diag=None if mass_diag is None else np.asarray(mass_diag, float),
                   autonomous=autonomous)


def _fixed(h, cls=Rodas4, **kw):
    """Huge tolerances and max_step = first_step = h: constant steps."""
    return cls(rtol=1e6, atol=1e6, max_step=h, first_step=h, **kw)


def _orders(errs):
    return np.log2(np.array(errs[:-1]) / np.array(errs[1:]))


_V = np.array([[1.0, 1.0], [1.0, 2.0]])


def _linear(lam2):
    """x' = A x with eigenvalues -1 (slow) and lam2 (stiff), eigenvectors the columns of _V."""
    A = _V @ np.diag([-1.0, lam2]) @ np.linalg.inv(_V)
    return _problem(LINEAR, A.ravel()), _V @ np.ones(2)


def test_order_four_on_stiff_linear_ode():
    prob, x0 = _linear(-1e4)
    hs = [0.2, 0.1, 0.05, 0.025]
    errs = []
    for h in hs:
        res = _fixed(h).integrate(prob, 0.0, 2.0, x0, np.array([2.0]))
        assert res.status == 0 and res.counters["rejected"] == 0
        assert res.counters["accepted"] == round(2.0 / h)
        w = np.linalg.solve(_V, res.x_end)  # modal coordinates
        errs.append(abs(w[0] - np.exp(-2.0)))  # the non-stiff component
        assert abs(w[1]) < 1e-12  # the stiff one is damped (L-stable)
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(orders > 3.5) and np.all(orders < 4.7), orders


def test_no_blow_up_when_very_stiff():
    prob, x0 = _linear(-1e6)
    res = _fixed(0.1).integrate(prob, 0.0, 5.0, x0, np.linspace(0.5, 5.0, 10))
    assert res.status == 0 and np.all(np.isfinite(res.x_out))
    exact = np.exp(-5.0) * _V[:, 0]
    assert np.max(np.abs(res.x_end - exact)) < 1e-5
    assert np.max(np.abs(res.x_out)) < 5.0  # no growth on the way


def test_nonlinear_closed_form_order_and_tolerance():
    prob = _problem(RICCATI)
    errs = [abs(_fixed(h).integrate(prob, 0.0, 2.0, np.ones(1), np.zeros(0)).x_end[0] - 1 / 3)
            for h in (0.2, 0.1, 0.05)]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(orders > 3.5) and np.all(orders < 4.7), orders
    prev = None
    for tol in (1e-5, 1e-8):
        res = Rodas4(tol, tol).integrate(prob, 0.0, 10.0, np.ones(1), np.array([10.0]))
        err = abs(res.x_end[0] - 1 / 11)
        assert res.status == 0 and err < 10 * tol
        if prev is not None:
            assert err < prev / 30  # tolerance proportionality (error ~ tol^(4/5) at worst)
        prev = err


def test_van_der_pol_stiff_against_scipy_radau():
    mu = 1e3
    prob = _problem(VDP, [mu])
    x0 = np.array([2.0, 0.0])
    t_out = np.linspace(50.0, 1000.0, 20)  # slow phase, the jump near t = 807, slow phase again

    def rhs(t, x):
        return np.array([x[1], mu * (1 - x[0] ** 2) * x[1] - x[0]])

    def jac(t, x):
        return np.array([[0.0, 1.0], [-2 * mu * x[0] * x[1] - 1, mu * (1 - x[0] ** 2)]])

    ref = solve_ivp(rhs, (0.0, 1000.0), x0, method="Radau", jac=jac, rtol=1e-10, atol=1e-12,
                    t_eval=t_out).y.T
    rtol = 1e-7
    res = Rodas4(rtol, 1e-9).integrate(prob, 0.0, 1000.0, x0, t_out)
    assert res.status == 0 and res.n_filled == len(t_out)
    rel = np.abs(res.x_out - ref) / np.abs(ref)
    assert np.max(rel[:, 0]) < 10 * rtol, rel[:, 0]
    # y' (tiny on the slow manifold, steep just before the jump) is more sensitive
    assert np.max(rel[:, 1]) < 100 * rtol, rel[:, 1]
    assert res.counters["steps"] < 5000


def _radau_reference(prob, x0, t_out):
    """scipy Radau at rtol 1e-10 on the same kernels (sparse Jacobian), at t_out, from t = 0."""
    n = prob.n

    def rhs(t, x):
        dx = np.empty_like(x)
        _f(t, x, dx, prob.kernel[1])
        return dx

    def jac(t, x):
        vals = np.empty(len(prob.jac_pattern[1]))
        _j(t, x, vals, prob.kernel[1])
        return sp.csc_matrix((vals, prob.jac_pattern[1], prob.jac_pattern[0]), shape=(n, n))

    return solve_ivp(rhs, (0.0, float(t_out[-1])), x0, method="Radau", jac=jac, rtol=1e-10, atol=1e-12,
                     t_eval=t_out).y.T


def test_sparse_stiff_system_with_fill_in_against_radau():
    """A 10 x 10 grid (n = 100): the static LU has fill-in; compare with scipy Radau (sparse J)."""
    m, D = 10, 500.0
    prob = _problem(HEAT, [m, D], autonomous=False)
    s = Rodas4(1e-6, 1e-8)
    st = s.structure(prob)
    assert len(st.Li) > (len(prob.jac_pattern[1]) - m * m) // 2  # more than the lower pattern
    t_out = np.linspace(0.01, 1.0, 12)
    x0 = np.zeros(m * m)
    res = s.integrate(prob, 0.0, 1.0, x0, t_out)
    assert res.status == 0

    ref = _radau_reference(prob, x0, t_out)
    assert np.max(np.abs(res.x_out - ref)) < 1e-5 * np.max(np.abs(ref))
    # explicit methods need h < 2.8 / (8 D): > 1400 steps
    assert res.counters["steps"] < 400 and res.counters["rejected"] < 10


def _dae_exact(t, x0=1.0):
    return (x0 + 0.5) * np.exp(-t) + 0.5 * (np.sin(t) - np.cos(t)), np.sin(t)


@pytest.mark.parametrize("how", ["mass_diag", "mass"])
def test_index1_dae_meets_constraint(how):
    """x' = -x + y, 0 = y - sin t: needs df/dt (finite difference) for the algebraic row."""
    kw = ({"mass_diag": [1.0, 0.0]} if how == "mass_diag" else {"mass": sp.diags([1.0, 0.0])})
    prob = _problem(DAE, autonomous=False, **kw)
    t_out = np.linspace(0.05, 5.0, 100)
    res = Rodas4(1e-6, 1e-8).integrate(prob, 0.0, 5.0, np.array([1.0, 0.0]), t_out)
    assert res.status == 0 and res.n_filled == len(t_out)
    xe, ye = _dae_exact(t_out)
    assert np.max(np.abs(res.x_out[:, 1] - np.sin(t_out))) < 1e-5  # constraint at output times
    assert abs(res.x_end[1] - np.sin(5.0)) < 1e-6  # and at the step ends (stiffly accurate)
    assert np.max(np.abs(res.x_out[:, 0] - xe)) < 1e-5


def test_index1_dae_order():
    prob = _problem(DAE, mass_diag=[1.0, 0.0], autonomous=False)
    errs = []
    for h in (0.2, 0.1, 0.05):
        res = _fixed(h).integrate(prob, 0.0, 2.0, np.array([1.0, 0.0]), np.zeros(0))
        xe, ye = _dae_exact(2.0)
        errs.append(max(abs(res.x_end[0] - xe), abs(res.x_end[1] - ye)))
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(orders > 3.5), orders


def test_dense_output():
    prob = _problem(RICCATI)
    t_out = np.arange(0.013, 2.0, 0.037)
    exact = 1.0 / (1.0 + t_out)
    errs = []
    for h in (0.1, 0.05):
        res = _fixed(h).integrate(prob, 0.0, 2.0, np.ones(1), t_out)
        assert res.n_filled == len(t_out)
        errs.append(np.max(np.abs(res.x_out[:, 0] - exact)))
    assert np.log2(errs[0] / errs[1]) > 3.0  # continuous extension of order 3
    res = Rodas4(1e-7, 1e-9).integrate(prob, 0.0, 2.0, np.ones(1), t_out)
    assert np.max(np.abs(res.x_out[:, 0] - exact)) < 1e-6
    assert res.counters["accepted"] < len(t_out)  # outputs really come from the interpolant


def test_counters_and_restarts():
    prob = _problem(VDP, [1e3])
    x0 = np.array([2.0, 0.0])
    s = Rodas4(1e-6, 1e-8)
    one = s.integrate(prob, 0.0, 900.0, x0, np.zeros(0))
    c = one.counters
    assert c["steps"] == c["accepted"] + c["rejected"] and c["rejected"] > 0
    assert 0 < c["jac"] <= c["steps"] + c["rejected"] and c["jac"] <= c["accepted"] + 1
    assert c["lu"] >= c["steps"]
    assert c["rhs"] >= 6 * c["accepted"]
    # restart in two segments, the driver way (h0 = last step)
    a = s.integrate(prob, 0.0, 450.0, x0, np.zeros(0))
    b = s.integrate(prob, 450.0, 900.0, a.x_end, np.zeros(0), h0=a.h_last)
    assert b.status == 0 and abs(b.x_end[0] - one.x_end[0]) < 1e-4 * abs(one.x_end[0])
    # Jacobian reuse across accepted steps: fewer Jacobians, same accuracy class
    r = Rodas4(1e-6, 1e-8, jac_reuse=True).integrate(prob, 0.0, 900.0, x0, np.zeros(0))
    assert r.status == 0 and r.counters["jac"] < c["jac"]
    assert abs(r.x_end[0] - one.x_end[0]) < 1e-4 * abs(one.x_end[0])
    # the step budget
    m = Rodas4(1e-6, 1e-8, max_steps=20).integrate(prob, 0.0, 900.0, x0, np.zeros(0))
    assert m.status == 1 and "maximum number of steps" in m.message and m.t_end < 900.0


def test_singular_iteration_matrix_fails_cleanly():
    prob = _problem(SINGULAR, mass_diag=[1.0, 0.0])
    res = Rodas4(1e-6, 1e-8).integrate(prob, 0.0, 1.0, np.array([1.0, 0.0]), np.array([0.5]))
    assert res.status == 4 and "singular" in res.message and "state 1" in res.message
    assert res.n_filled == 0 and res.t_end == 0.0 and res.counters["lu"] > 1


def test_options_and_inputs():
    with pytest.raises(InputError, match='unknown option "foo"'):
        Rodas4(1e-6, 1e-8, foo=1)
    with pytest.raises(InputError, match="atol must be > 0"):
        Rodas4(1e-6, 0.0)
    s = Rodas4(1e-6, 1e-8, max_step=0.1, max_steps=10, first_step=1e-3, jac_reuse=True)
    assert s.describe()["name"] == "rodas4"
    with pytest.raises(TypeError, match="jac_kernel"):
        s.integrate(Problem(rhs=None, n=1, kernel=(_f, (1, np.zeros(1)))), 0.0, 1.0, np.ones(1),
                    np.zeros(0))
    with pytest.raises(ValueError, match="diagonal mass"):
        Rodas4(1e-6, 1e-8).integrate(_problem(DAE, mass=np.ones((2, 2))), 0.0, 1.0, np.zeros(2),
                                     np.zeros(0))


def test_empty_segment_and_bad_first_step():
    prob = _problem(RICCATI)
    res = Rodas4(1e-6, 1e-8).integrate(prob, 1.0, 1.0, np.ones(1), np.array([1.0]))
    assert res.status == 0 and res.n_filled == 1 and np.isfinite(res.h_last)
    assert res.x_out[0, 0] == 1.0
    res = Rodas4(1e-6, 1e-8).integrate(prob, 0.0, 1.0, np.ones(1), np.zeros(0), h0=float("nan"))
    assert res.status == 0 and abs(res.x_end[0] - 0.5) < 1e-5


# ---------------------------------------------------------------------------------------------
# ROS34PW2 (Rang & Angermann 2005): a Rosenbrock-W method of order 3
# ---------------------------------------------------------------------------------------------


def test_ros34pw2_tableau_conditions():
    """The transformed tableau reproduces the standard-form order conditions (Hairer & Wanner II,
    Table IV.7.1) up to order 3 for the solution and order 2 for the embedded one, and stiff
    accuracy (b = the last row of alpha + Gamma), from the coefficients alone."""
    T = TABLEAU_ROS34PW2
    s = 4
    a, C, m, e = T[0:s, 0:s], T[6:6 + s, 0:s], T[14, :s], T[15, :s]
    g = T[18, 0]
    Gi = np.diag(np.full(s, 1 / g)) - C  # Gamma^-1
    G = np.linalg.inv(Gi)
    alpha = a @ G
    b = m @ G
    bh = b - e @ G
    beta = alpha + G  # alpha_ij + gamma_ij
    one = np.ones(s)
    c = alpha @ one
    bet = (beta - np.diag(np.diag(beta))) @ one  # beta'_i = sum_{j<i} beta_ij
    for w in (b, bh):
        assert abs(w @ one - 1) < 1e-14
        assert abs(w @ (beta @ one) - 0.5) < 1e-14
    assert abs(b @ c**2 - 1 / 3) < 1e-14
    assert abs(b @ (beta @ (beta @ one)) - 1 / 6) < 1e-14
    assert np.allclose(b, alpha[-1] + G[-1], atol=1e-14)  # stiffly accurate
    assert np.allclose(T[12, :s], c)
    assert np.max(np.abs(bet)) > 0  # non-trivial stage coupling


def test_ros34pw2_order_three_on_stiff_linear_ode():
    prob, x0 = _linear(-1e4)
    errs = []
    for h in (0.2, 0.1, 0.05, 0.025):
        res = _fixed(h, Ros34pw2).integrate(prob, 0.0, 2.0, x0, np.array([2.0]))
        assert res.status == 0 and res.counters["accepted"] == round(2.0 / h)
        w = np.linalg.solve(_V, res.x_end)
        errs.append(abs(w[0] - np.exp(-2.0)))
        assert abs(w[1]) < 1e-12  # L-stable: the stiff component is damped
    o = _orders(errs)
    assert np.all(o > 2.6) and np.all(o < 3.6), o


def test_w_method_keeps_its_order_with_a_wrong_jacobian():
    """x' = A x integrated with 0.5 A in place of J: ROS34PW2 (a W-method) stays of order 3,
    Rodas4 (order conditions that assume the exact J) drops below it."""
    A = _V @ np.diag([-1.0, -3.0]) @ np.linalg.inv(_V)
    prob = _problem(WRONGJ, np.r_[A.ravel(), 0.5])
    x0 = _V @ np.ones(2)
    exact = _V @ np.exp(np.array([-2.0, -6.0]))
    hs = (0.1, 0.05, 0.025, 0.0125)
    o_w = _orders([np.max(np.abs(_fixed(h, Ros34pw2).integrate(prob, 0.0, 2.0, x0, np.zeros(0)).x_end
                                 - exact)) for h in hs])
    o_r = _orders([np.max(np.abs(_fixed(h).integrate(prob, 0.0, 2.0, x0, np.zeros(0)).x_end - exact))
                   for h in hs])
    assert np.all(o_w > 2.7), o_w
    assert o_r[-1] < 2.5, o_r


def test_ros34pw2_index1_dae_and_dense_output():
    prob = _problem(DAE, mass_diag=[1.0, 0.0], autonomous=False)
    errs = []
    for h in (0.2, 0.1, 0.05):
        res = _fixed(h, Ros34pw2).integrate(prob, 0.0, 2.0, np.array([1.0, 0.0]), np.zeros(0))
        xe, ye = _dae_exact(2.0)
        errs.append(max(abs(res.x_end[0] - xe), abs(res.x_end[1] - ye)))
    assert np.all(_orders(errs) > 2.6), _orders(errs)
    # adaptive: the constraint holds at the step ends (stiffly accurate)
    t_out = np.linspace(0.05, 5.0, 100)
    res = Ros34pw2(1e-6, 1e-8).integrate(prob, 0.0, 5.0, np.array([1.0, 0.0]), t_out)
    xe, _ = _dae_exact(t_out)
    assert res.status == 0 and abs(res.x_end[1] - np.sin(5.0)) < 1e-6
    assert np.max(np.abs(res.x_out[:, 0] - xe)) < 1e-5
    # Hermite dense output on an ODE: order 3 globally, outputs really interpolated
    prob = _problem(RICCATI)
    t_out = np.arange(0.013, 2.0, 0.037)
    exact = 1.0 / (1.0 + t_out)
    errs = [np.max(np.abs(_fixed(h, Ros34pw2).integrate(prob, 0.0, 2.0, np.ones(1), t_out).x_out[:, 0]
                          - exact)) for h in (0.1, 0.05)]
    assert np.log2(errs[0] / errs[1]) > 2.6
    res = Ros34pw2(1e-5, 1e-7).integrate(prob, 0.0, 2.0, np.ones(1), t_out)
    assert np.max(np.abs(res.x_out[:, 0] - exact)) < 1e-5 and res.counters["accepted"] < len(t_out)


def test_ros34pw2_reuses_jacobian_and_lu_on_a_sparse_stiff_system():
    """The 10 x 10 heat grid against scipy Radau: within tolerance, with fewer Jacobians and LU
    factorizations than steps (h held while the controller allows)."""
    m, D = 10, 500.0
    prob = _problem(HEAT, [m, D], autonomous=False)
    t_out = np.linspace(0.01, 1.0, 12)
    x0 = np.zeros(m * m)
    res = Ros34pw2(1e-6, 1e-8).integrate(prob, 0.0, 1.0, x0, t_out)
    assert res.status == 0

    ref = _radau_reference(prob, x0, t_out)
    assert np.max(np.abs(res.x_out - ref)) < 1e-5 * np.max(np.abs(ref))
    c = res.counters
    assert c["lu"] < 0.8 * c["steps"] and c["jac"] < 0.8 * c["steps"], c


def test_ros34pw2_van_der_pol_against_radau():
    mu = 1e3
    prob = _problem(VDP, [mu])
    x0 = np.array([2.0, 0.0])
    t_out = np.linspace(50.0, 1000.0, 20)

    def rhs(t, x):
        return np.array([x[1], mu * (1 - x[0] ** 2) * x[1] - x[0]])

    ref = solve_ivp(rhs, (0.0, 1000.0), x0, method="Radau", rtol=1e-10, atol=1e-12, t_eval=t_out).y.T
    res = Ros34pw2(1e-7, 1e-9).integrate(prob, 0.0, 1000.0, x0, t_out)
    assert res.status == 0 and res.n_filled == len(t_out)
    assert np.max(np.abs(res.x_out[:, 0] - ref[:, 0]) / np.abs(ref[:, 0])) < 1e-5


def test_rodas4_tableau_metadata():
    assert TABLEAU[18, 1] == 6 and TABLEAU[18, 3] == 0 and TABLEAU_ROS34PW2[18, 1] == 4
