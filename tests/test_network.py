"""Algebraic network: compiled LU solves and Kron reduction against dense linear algebra."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from gridforming.network.algebraic import (
    AlgebraicNetwork,
    initial_network_state,
    lu_solve,
    lu_solve_t,
    net_adjoint,
)
from gridforming.network.ybus import NodeMap, build_augmented, load_admittance
from gridforming.system import System


def _dense_reduction(case, state):
    """Independent Kron reduction of the augmented Y (dense), converter ports vs sources."""
    nm = NodeMap.of(case)
    Y = build_augmented(case, bus_shunt=state.bus_shunt, nodes=nm).toarray()
    C = nm.conv_node
    S = nm.src_node
    B = np.setdiff1d(np.arange(nm.n), np.concatenate([C, S]))
    Ybb = Y[np.ix_(B, B)]
    Yred = Y[np.ix_(C, C)] - Y[np.ix_(C, B)] @ np.linalg.solve(Ybb, Y[np.ix_(B, C)])
    Ysrc = Y[np.ix_(C, S)] - Y[np.ix_(C, B)] @ np.linalg.solve(Ybb, Y[np.ix_(B, S)])
    return Yred, Ysrc


def test_lu_solves_match_dense(rand_case):
    case = rand_case(3, n_bus=12, n_conv=4)
    net = AlgebraicNetwork(case, initial_network_state(case))
    A = net.Ybb.toarray()
    rng = np.random.default_rng(0)
    b = rng.normal(size=len(A)) + 1j * rng.normal(size=len(A))
    work = np.zeros(len(A), complex)
    x = b.copy()
    lu_solve(net.arrays, x, work)
    assert np.allclose(A @ x, b, atol=1e-12)
    x = b.copy()
    lu_solve_t(net.arrays, x, work)
    assert np.allclose(A.T @ x, b, atol=1e-12)


def test_phase_shifter_transpose_solve(rand_case):
    """A phase-shifting transformer makes Y_BB unsymmetric: the transpose solve must notice."""
    case = rand_case(5, n_bus=8, n_conv=3)
    case.branches.shift[0] = np.deg2rad(10.0)
    net = AlgebraicNetwork(case, initial_network_state(case))
    A = net.Ybb.toarray()
    assert not np.allclose(A, A.T)
    b = np.arange(len(A)) + 1j
    x = b.astype(complex)
    lu_solve_t(net.arrays, x, np.zeros(len(A), complex))
    assert np.allclose(A.T @ x, b)


def test_converter_currents_equal_dense_kron(rand_case):
    case = rand_case(7, n_bus=10, n_conv=4)
    state = initial_network_state(case)
    net = AlgebraicNetwork(case, state)
    Yred, Ysrc = _dense_reduction(case, state)
    rng = np.random.default_rng(1)
    v = 1 + 0.1 * (rng.normal(size=4) + 1j * rng.normal(size=4))
    _, i = net.solve(v)
    i_ref = Yred @ v + Ysrc @ case.sources.v
    assert np.allclose(i, i_ref, atol=1e-12)
    # adjoint: w = Y_red^T h
    h = rng.normal(size=4) + 1j * rng.normal(size=4)
    w = np.zeros(4, complex)
    nB = int(net.arrays.nB)
    net_adjoint(net.arrays, h, w, np.zeros(nB, complex), np.zeros(nB, complex))
    assert np.allclose(w, Yred.T @ h, atol=1e-12)


def test_dispatch_is_network_solution(rand_case):
    """At the dispatch the algebraic network (loads as impedances) reproduces the power flow."""
    for seed in range(4):
        case = rand_case(seed, n_bus=9, n_conv=3, grid=seed % 2 == 0)
        sysm = System(case, "dvoc")
        v, i, VB, _ = sysm.ports(0.0, sysm.x0)
        vs = np.asarray(case.sources.v, complex)
        Vbus = sysm.net.bus_voltages(VB, vs)
        assert np.allclose(Vbus, case.dispatch.v_bus, atol=1e-9)
        # converter powers equal the dispatch (system pu)
        s_sys = v * np.conj(i) / case.conv_scale()
        assert np.allclose(s_sys, case.dispatch.s_conv, atol=1e-9)


def test_powerflow_kirchhoff(rand_case):
    """Independent check of the dispatch: S = V conj(Y V) at every node of the augmented net."""
    case = rand_case(11, n_bus=10, n_conv=4)
    nm = NodeMap.of(case)
    Y = build_augmented(case, nodes=nm)
    d = case.dispatch
    V = np.zeros(nm.n, complex)
    V[: nm.nb] = d.v_bus
    V[nm.conv_node] = d.v_conv
    V[nm.src_node] = d.v_bus[case.sources.bus] if np.all(case.sources.z == 0) else V[nm.src_node]
    S = V * np.conj(Y @ V)
    load = np.zeros(nm.nb, complex)
    np.add.at(load, case.loads.bus, case.loads.s)
    pq_buses = np.setdiff1d(np.arange(nm.nb), case.sources.bus)
    assert np.allclose(S[pq_buses], -load[pq_buses], atol=1e-9)
    assert np.allclose(S[nm.conv_node], case.converters.p + 1j * case.converters.q, atol=1e-9)
    # loads as impedances draw their power at the dispatch voltage
    y = load_admittance(case, d.v_bus)
    assert np.allclose(np.conj(y) * np.abs(d.v_bus) ** 2, load, atol=1e-12)
    assert sp.issparse(Y)


def test_source_output_includes_local_load():
    """An ideal source's output covers the load on its own bus (balance over the whole case)."""
    from gridforming.case import CaseBuilder
    from gridforming.network.powerflow import dispatch

    b = CaseBuilder("s", 1.0, 50.0)
    b.bus("1", 1.0).bus("2", 1.0)
    b.line("l", "1", "2", 0.01, 0.05)
    b.source("g", "1", 1.0, 0.0)
    b.load("l1", "1", 0.5, 0.1)
    b.load("l2", "2", 0.2, 0.05)
    b.converter("c", "2", 1.0, 0.1j, p=0.1, q=0.0)
    d = dispatch(b.build()).dispatch
    losses = 0.01 * abs((d.v_bus[0] - d.v_bus[1]) / (0.01 + 0.05j)) ** 2
    assert d.s_src[0].real + d.s_conv[0].real == pytest.approx(0.7 + losses + 0.0, abs=1e-3)
    assert d.s_src[0].real > 0.5  # the local load is included
