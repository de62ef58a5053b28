"""Controller kernels reached by address: a system's tables hold the kernels of the controllers
it uses only, Jacobian slots stay poisoned until a Jacobian is needed, and the kernels never
raise through numba's C wrapper (numpy's error model)."""

from __future__ import annotations

import numpy as np
import pytest

from gridforming import controllers as ctl
from gridforming.controllers import base, dvoc, ph15, ph_lvoc
from gridforming.controllers.tables import kernels_in
from gridforming.system import System, system_blocks

_dispatchers = kernels_in


def test_tables_hold_only_the_system_s_controllers(rand_case):
    case = rand_case(41, n_bus=8, n_conv=4)
    names = case.converters.names
    s = System(case, {names[0]: "dvoc", names[1]: "ph15", names[2]: "dvoc", names[3]: "ph15"})
    sa = s.sa
    assert len(sa.k_rhs) == len(ctl.CODES)
    assert _dispatchers(sa.k_rhs) == {dvoc.rhs, ph15.rhs}
    assert _dispatchers(sa.k_rhs[[ctl.CODES["dvoc"]]]) == {dvoc.rhs}
    assert _dispatchers(sa.k_rhs[[ctl.CODES["ph15"]]]) == {ph15.rhs}
    assert _dispatchers(sa.k_energy) == {dvoc.energy, ph15.energy}
    # no adjoint controller: the cotangent slots are the contract's default
    assert _dispatchers(sa.k_cot) == {base.no_cotangent}


def test_network_gradient_gets_its_cotangent_kernel():
    import gridforming as gf

    s = System(gf.load_case("paper-smib"), "ph-lvoc", {"gradient": "network"})
    assert bool(s.sa.adj) and _dispatchers(s.sa.k_cot) == {ph_lvoc.cotangent}


def test_jacobian_slots_are_poisoned_until_enabled(rand_case):
    case = rand_case(42, n_bus=6, n_conv=3)
    s = System(case, "dvoc")
    assert _dispatchers(s.sa.k_jac) == {base.jac_unset}
    nc = int(s.sa.nc)
    arrs = [np.zeros((nc, 2, 2)) for _ in range(5)]
    system_blocks(0.0, s.x0, s.net.arrays, s.sa, s.buf, *arrs)  # bypassing enable_jacobians
    assert np.all(np.isnan(arrs[0])) and np.all(np.isnan(arrs[1]))  # loud, not stale zeros
    Fv, Fi, *_ = s.blocks(0.0, s.x0)  # the System path enables them first
    assert _dispatchers(s.sa.k_jac) == {dvoc.jac}
    assert np.all(np.isfinite(Fv)) and np.all(np.isfinite(Fi)) and np.any(Fv != 0.0)


def test_kernels_use_numpy_division_semantics():
    """A zero divisor gives inf/NaN (reported by the solvers as a non-finite state) instead of an
    exception, which numba's C wrapper could not pass on."""
    P = np.zeros((1, 40))
    P[0, dvoc.C_ETA] = 1.0
    P[0, dvoc.C_COS] = 1.0
    P[0, dvoc.C_V] = 0.0  # v* = 0: 1 / v*^2 divides by zero
    x = np.array([1.0, 0.0])
    dx = np.zeros(2)
    idx = np.array([0])
    one = np.array([1.0 + 0j])
    dvoc.rhs(x, dx, idx, np.array([0]), one, one * 0, one * 0, P)
    assert not np.all(np.isfinite(dx))


def test_kernel_table_rejects_unknown_kinds_and_missing_kernels(monkeypatch):
    with pytest.raises(ValueError, match="unknown kernel kind 'rhss'"):
        ctl.kernel_table("rhss", [0])
    monkeypatch.delattr(dvoc, "energy")
    with pytest.raises(TypeError, match="has no kernel 'energy'"):
        ctl.kernel_table("energy", [ctl.CODES["dvoc"]])
    # an optional kernel falls back on the contract's default
    assert _dispatchers(ctl.kernel_table("jac_extra", [ctl.CODES["dvoc"]])) == {base.no_jac_extra}


def test_a_compiled_caller_runs_the_kernel_at_the_table_s_address():
    """The caller compiled once serves any controller: the same compiled loop, two tables."""
    import numba as nb

    from gridforming.controllers.tables import call_rhs

    @nb.njit
    def one_group(tab, code, x, dx, idx, off, v, i, w, P):
        call_rhs(tab[code], x, dx, idx, off, v, i, w, P)

    case_rows = {}
    for name, m in (("dvoc", dvoc), ("ph15", ph15)):
        P = np.zeros((1, 60))
        P[0, :m.NCOL] = 0.3 + 0.1 * np.arange(m.NCOL)
        case_rows[name] = (m, P)
    x = np.array([1.0, 0.1] + [0.05] * 6)
    idx = np.array([0])
    off = np.array([0])
    v = np.array([1.0 + 0.1j])
    i = np.array([0.2 - 0.1j])
    w = np.zeros(1, complex)
    for name, (m, P) in case_rows.items():
        code = ctl.CODES[name]
        ref = np.zeros(len(x))
        m.rhs(x, ref, idx, off, v, i, w, P)  # the kernel called directly
        got = np.zeros(len(x))
        one_group(ctl.kernel_table("rhs", [code]), code, x, got, idx, off, v, i, w, P)
        assert np.array_equal(got, ref) and np.any(ref != 0.0)


def test_a_system_refuses_pickling(rand_case):
    """Its tables hold this process's addresses: pickled into another process they would point
    anywhere, so it says so instead."""
    import pickle

    s = System(rand_case(43, n_bus=5, n_conv=2), "dvoc")
    with pytest.raises(TypeError, match="cannot be pickled"):
        pickle.dumps(s)
