"""Static-ordering sparse LU: factors, refactorization after events, pivot fallback."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp

from gridforming.network.algebraic import (
    AlgebraicNetwork,
    initial_network_state,
    lu_solve,
    lu_solve_t,
)
from gridforming.network.sparse_lu import Symbolic, _etree, _heapsort, _row_patterns, factorize


def _solve(net, b):
    x = b.astype(complex).copy()
    lu_solve(net.arrays, x, np.zeros(len(b), complex))
    return x


@pytest.mark.parametrize("shift_deg", [0.0, 10.0])
def test_factors_solve_random_network(rand_case, shift_deg):
    """A complex symmetric Y_BB is factored as L D L^T (U not stored), a phase shifter's
    unsymmetric one as L U; both solve A x = b and A^T x = b, after a load change too."""
    case = rand_case(31, n_bus=30, n_conv=8)
    case.branches.shift[0] = np.deg2rad(shift_deg)
    st = initial_network_state(case)
    net = AlgebraicNetwork(case, st)
    A = net.Ybb.toarray()
    assert np.array_equal(A, A.T) == (shift_deg == 0)
    assert net.factor_method == ("static-ordering LDL^T" if shift_deg == 0 else "static-ordering LU")
    assert bool(net.arrays.sym) == (shift_deg == 0)
    assert len(net.arrays.Ux) == (0 if shift_deg == 0 else len(net.arrays.Lx))
    st2 = st.copy()
    st2.bus_shunt[3] += 0.5 - 0.2j  # the diagonal refactorization keeps the kind of factors
    net2 = net.with_shunts(st2)
    assert net2 is not None and bool(net2.arrays.sym) == (shift_deg == 0)
    rng = np.random.default_rng(0)
    for nt in (net, net2):
        A = nt.Ybb.toarray()
        b = rng.normal(size=len(A)) + 1j * rng.normal(size=len(A))
        assert np.allclose(A @ _solve(nt, b), b, atol=1e-11)
        x = b.copy()
        lu_solve_t(nt.arrays, x, np.zeros(len(b), complex))
        assert np.allclose(A.T @ x, b, atol=1e-11)


def test_heapsort_sorts_any_segment_in_place():
    rng = np.random.default_rng(3)
    for m in (0, 1, 2, 3, 7, 64, 501):
        a = rng.integers(-50, 50, size=m + 10)  # repeated values too
        ref = a.copy()
        ref[4:4 + m] = np.sort(ref[4:4 + m])
        _heapsort(a, 4, 4 + m)
        assert np.array_equal(a, ref)  # sorted inside, untouched outside


def test_row_patterns_are_the_sorted_rows_of_the_factor():
    """L's row patterns against the structure of a dense LU of a random pattern (no cancellation:
    positive entries, diagonally dominant)."""
    rng = np.random.default_rng(5)
    n = 40
    M = sp.random(n, n, density=0.08, random_state=6, data_rvs=lambda k: rng.random(k) + 0.1)
    S = ((M + M.T) + sp.diags(np.full(n, 2.0 * n))).tocsc()
    S.sort_indices()
    parent = _etree(n, S.indptr.astype(np.int64), S.indices.astype(np.int64))
    rp, ri = _row_patterns(n, S.indptr.astype(np.int64), S.indices.astype(np.int64), parent)
    _, L, _ = sla.lu(S.toarray())
    for k in range(n):
        expect = np.flatnonzero(np.abs(L[k, :k]) > 0)
        assert np.array_equal(ri[rp[k]:rp[k + 1]], expect)


def test_symbolic_reused_after_trip_and_fault(rand_case):
    case = rand_case(32, n_bus=25, n_conv=6)
    st = initial_network_state(case)
    net = AlgebraicNetwork(case, st)
    st2 = st.copy()
    st2.branch_on[len(case.branches) - 1] = False  # a chord: stays connected
    st2.bus_shunt[3] += 1.0 / complex(0.0, 1e-3)  # a fault
    net2 = AlgebraicNetwork(case, st2, symbolic=net.symbolic)
    assert net2.symbolic is net.symbolic  # pattern only lost entries: structure reused
    A = net2.Ybb.toarray()
    b = np.arange(len(A)) + 1j
    assert np.allclose(A @ _solve(net2, b), b, atol=1e-9 * np.abs(A).max())


def test_shunt_fast_path_equals_a_full_build(rand_case):
    """with_shunts (a load change and a fault: diagonal changes only) gives the Y_BB of a network
    built from scratch for the same state, and factors that solve it; a second change starts
    from the first's base, and the base network keeps its own Y_BB."""
    case = rand_case(31, n_bus=30, n_conv=8)
    st = initial_network_state(case)
    net = AlgebraicNetwork(case, st)
    A0 = net.Ybb.toarray()
    b = np.arange(len(A0)) + 1j
    for bus, dy in ((4, 0.3 - 0.1j), (7, 1.0 / complex(0.0, 1e-3))):
        st2 = st.copy()
        st2.bus_shunt[bus] += dy
        fast = net.with_shunts(st2)
        assert fast is not None
        full = AlgebraicNetwork(case, st2).Ybb.toarray()
        assert np.array_equal(fast.Ybb.toarray(), full)
        assert np.allclose(full @ _solve(fast, b), b, atol=1e-9 * np.abs(full).max())
        assert not np.array_equal(full, A0)
    assert np.array_equal(net.Ybb.toarray(), A0)


def test_small_pivot_returns_none():
    # a zero leading pivot whatever the symmetric ordering: no-pivoting LU must refuse
    B = sp.csc_matrix(np.array([[0.0, 1.0], [1.0, 0.0]], complex))
    sym = Symbolic.of(B)
    assert factorize(sym, B) is None
