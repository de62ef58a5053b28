"""The compiled Rosenbrock path on networks with lossless buses (issue 12, item 3).

At a bus whose every branch has r = 0 (no load, no shunt) the real 2x2 block [[G, -B], [B, G]]
of its network equation has a zero diagonal, and the static no-pivot LU of W = M/(h gamma) - J
met a zero pivot at t = 0 ("the iteration matrix ... is singular").  The solver now swaps the
two rows of such algebraic 2x2 blocks once per segment (gridforming/solvers/_lu.py).  Here:
the row pairing on a small DAE (against the reduced ODE), a genuine singularity still ending
with status 4, a gridforming network with lossless buses (ideal and lc, a load step, a bus fault
on both network forms) against dopri5, and pandapower's case39 and case300 when they import.
"""

from __future__ import annotations

import warnings

import numba as nb
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import gridforming as gf
from gridforming.case import CaseBuilder
from gridforming.dae import DaeForm
from gridforming.network.powerflow import dispatch
from gridforming.network.sparse_lu import _numeric
from gridforming.solvers._lu import PIVOT_TOL, SWAP_U, Structure, _build_w, choose_rows
from gridforming.solvers.base import Problem
from gridforming.solvers.rosenbrock import Rodas4, Ros34pw2
from gridforming.system import System

LOSSLESS = ("b3", "b5", "b6", "b7")


def lossless_case():
    """7 + 1 buses, 3 converters, a Thevenin grid; b3, b5, b6 and the leaf b7 are lossless
    (every branch r = 0, no load, no shunt, no line charging)."""
    b = CaseBuilder("lossless", 1.0, 50.0)
    for j in range(8):
        b.bus(f"b{j}", 1.0)
    b.line("l01", "b0", "b1", 0.01, 0.05)
    b.line("l12", "b1", "b2", 0.012, 0.06)
    b.line("l24", "b2", "b4", 0.01, 0.04)
    b.line("l13", "b1", "b3", 0.0, 0.05)
    b.line("l34", "b3", "b4", 0.0, 0.04)
    b.line("l35", "b3", "b5", 0.0, 0.03)
    b.line("l56", "b5", "b6", 0.0, 0.03)
    b.line("l62", "b6", "b2", 0.0, 0.05)
    b.line("l67", "b6", "b7", 0.0, 0.02)
    for j in (1, 2, 4):
        b.load(f"ld{j}", f"b{j}", 0.3, 0.05)
    b.converter("c0", "b0", 1.0, 0.005 + 0.1j, p=0.3, q=0.0)
    b.converter("c1", "b2", 1.5, 0.005 + 0.1j, p=0.3, q=0.02)
    b.converter("c2", "b4", 1.0, 0.005 + 0.1j, p=0.2, q=0.0)
    b.source("grid", "b0", v=1.0, z=complex(0.002, 0.02))
    return dispatch(b.build())


@pytest.fixture(scope="module")
def case():
    return lossless_case()


# ----------------------------------------------------------------------------- the solver alone
# x' = -x + y1;  0 = Re / Im of (G + jB)(y1 + j y2) - x (1 + 0.5j) + j sin t  (one complex
# algebraic equation in real form: its 2x2 block [[G, -B], [B, G]] has a zero diagonal at G = 0)
@nb.njit
def _f(t, z, dz, a):
    G, B = a[0], a[1]
    dz[0] = -z[0] + z[1]
    dz[1] = G * z[1] - B * z[2] - z[0]
    dz[2] = B * z[1] + G * z[2] - 0.5 * z[0] + np.sin(t)


@nb.njit
def _j(t, z, v, a):
    G, B = a[0], a[1]
    v[0] = -1.0  # column 0: rows 0, 1, 2
    v[1] = -1.0
    v[2] = -0.5
    v[3] = 1.0  # column 1: rows 0, 1, 2
    v[4] = G
    v[5] = B
    v[6] = -B  # column 2: rows 1, 2 (explicit entries even when G = 0: the block pattern is full)
    v[7] = G


_PATTERN = (np.array([0, 3, 6, 8]), np.array([0, 1, 2, 0, 1, 2, 1, 2]), 3)


def _block_problem(G, B):
    a = np.array([G, B])
    return Problem(rhs=None, n=3, kernel=(_f, a), jac_kernel=(_j, a), jac_pattern=_PATTERN,
                   mass_diag=np.array([1.0, 0.0, 0.0]), autonomous=False)


def _reduced(G, B, t_out):
    """The same problem with y eliminated: y = (x (1 + 0.5j) - j sin t) / (G + jB)."""
    def rhs(t, x):
        y = (x[0] * (1 + 0.5j) - 1j * np.sin(t)) / (G + 1j * B)
        return [-x[0] + y.real]
    return solve_ivp(rhs, (0.0, 1.0), [1.0], t_eval=t_out, rtol=1e-12, atol=1e-14).y[0]


@pytest.mark.parametrize("solver", [Rodas4, Ros34pw2])
@pytest.mark.parametrize("G", [0.0, 1e-3, 2.0])
def test_zero_diagonal_block_factors(solver, G):
    """G = 0 (and G << B) failed with status 4 at t = 0; now the rows are paired."""
    B = 3.0
    y0 = (1 + 0.5j) / (G + 1j * B)
    t_out = np.linspace(0.1, 1.0, 10)
    res = solver(1e-8, 1e-10).integrate(_block_problem(G, B), 0.0, 1.0,
                                        np.array([1.0, y0.real, y0.imag]), t_out)
    assert res.status == 0, res.message
    assert np.max(np.abs(res.x_out[:, 0] - _reduced(G, B, t_out))) < 1e-6


def test_genuine_singularity_still_ends_with_status_4():
    """G = B = 0: the algebraic block is singular, no row order helps; the safety net stays."""
    res = Rodas4(1e-8, 1e-10).integrate(_block_problem(0.0, 0.0), 0.0, 1.0,
                                        np.array([1.0, 0.0, 0.0]), np.array([1.0]))
    assert res.status == 4 and "singular" in res.message and "small pivot" in res.message


def _pairing(form, z, h=1e-3):
    """(candidate pairs, swaps chosen, first bad pivot without / with the pairing) of a form's W."""
    indptr, indices, n = form.pattern
    st = Structure(indptr, indices, n)
    q, jmap, dpos, Wp, Wi, Lp, Li, Up, Ui, pr, swp, swa, swb = st.core_arrays(form.mass_diag)
    J = np.zeros(len(indices))
    form.python_kernels()[1](0.0, z, J, form.args)
    Wx, rs, mq = np.zeros(len(Wi)), np.ones(n), form.mass_diag[q]

    def bad_pivot(jm):
        _build_w(n, h, 0.25, J, jm, dpos, mq, Wp, Wi, Wx, rs)
        return _numeric(n, Wp, Wi, Wx, Lp, Li, Up, Ui, np.zeros(len(Li)), np.zeros(len(Ui)),
                        np.zeros(n), np.zeros(n), PIVOT_TOL)

    _build_w(n, h, 0.25, J, jmap, dpos, mq, Wp, Wi, Wx, rs)
    jm, qr = jmap.copy(), q.copy()
    nsw = choose_rows(pr, swp, swa, swb, Wx, jmap, jm, qr, SWAP_U)
    return len(pr), nsw, bad_pivot(jmap), bad_pivot(jm)


def test_pairing_only_where_needed(case, rand_case):
    """The DAE form of the lossless case: every bus a candidate pair, only the buses below the
    threshold swapped, and W then factors; a lossy random case (X/R <= 10) swaps nothing, so its
    factorization (and every result) is exactly what it was without the pairing."""
    s = System(case, "dvoc")
    n_pairs, nsw, bad_before, bad_after = _pairing(DaeForm(s), s.dae_state(0.0, s.x0))
    assert n_pairs == len(case.buses) and nsw >= len(LOSSLESS)
    assert bad_before >= 0 and bad_after == -1
    s = System(rand_case(17, n_bus=8, n_conv=3), "dvoc")
    n_pairs, nsw, bad_before, bad_after = _pairing(DaeForm(s), s.dae_state(0.0, s.x0))
    assert n_pairs == 8 and nsw == 0 and bad_before == bad_after == -1


# ----------------------------------------------------------------------------- gridforming runs
def _run(case, solver, **kw):
    opts = {"rtol": 1e-9, "atol": 1e-11} if solver == "dopri5" else {"rtol": 1e-7, "atol": 1e-9}
    return gf.simulate(case, "dvoc", solver=solver, dt_out=0.005, raise_on_failure=False,
                       **opts, **kw)


def test_lossless_case_is_lossless(case):
    br = case.branches
    for name in LOSSLESS:
        k = case.bus_index(name)
        at = (br.f == k) | (br.t == k)
        assert at.any() and np.all(br.r[at] == 0) and np.all(br.b[at] == 0)
        assert k not in set(case.loads.bus) and k not in set(case.shunts.bus)


@pytest.mark.parametrize("fidelity", ["ideal", "lc"])
def test_rosenbrock_on_lossless_buses_matches_dopri5(case, fidelity):
    """From the equilibrium (it stalled at t = 0 before), then a load step at 0.05 s."""
    quiet = _run(case, "rodas4", t_end=0.2, fidelity=fidelity)
    assert quiet.status == "complete", quiet.message
    assert np.max(np.abs(quiet.x - quiet.x[0])) < 1e-8  # an equilibrium stays put
    ev = [gf.LoadChange(0.05, scale=1.3)]
    ref = _run(case, "dopri5", t_end=0.2, events=ev, fidelity=fidelity)
    assert ref.status == "complete"
    for solver in ("rodas4", "ros34pw2"):
        run = _run(case, solver, t_end=0.2, events=ev, fidelity=fidelity)
        assert run.status == "complete", run.message
        assert np.max(np.abs(run.x - ref.x)) < 1e-5
        assert np.max(np.abs(run.x[-1] - run.x[0])) > 1e-3  # the load step moved the states


def test_bus_fault_at_a_lossless_leaf(case):
    """A reactive fault (r = 0) at the lossless leaf b7: on the DAE form against dopri5; on the
    dynamic network (b7 uncharged: the fault is its static shunt -j/x on an algebraic node, whose
    pivot was exactly zero) Rodas4 and ROS34PW2 complete and agree, near the algebraic run."""
    ev = [gf.BusFault(0.05, "b7", r=0.0, x=0.01, duration=0.05)]
    ref = _run(case, "dopri5", t_end=0.2, events=ev)
    dae = _run(case, "rodas4", t_end=0.2, events=ev)
    assert ref.status == dae.status == "complete", dae.message
    assert np.max(np.abs(dae.x - ref.x)) < 1e-5
    dyn = _run(case, "rodas4", t_end=0.2, events=ev, network="dynamic")
    dyn2 = _run(case, "ros34pw2", t_end=0.2, events=ev, network="dynamic")
    assert dyn.status == dyn2.status == "complete", dyn.message + dyn2.message
    assert np.max(np.abs(dyn.x - dyn2.x)) < 1e-4
    nx = ref.x.shape[1]  # the controller states: the quasi-static run is close (line transients)
    dev = np.abs(dyn.x[:, :nx] - ref.x)
    assert np.max(dev) < 0.05 and np.max(dev[-1]) < 1e-2


@pytest.mark.parametrize("name", ["case39", "case300"])
def test_pandapower_cases(name):
    """pandapower's case39 and case300, every generator a converter: the stiff path runs and
    agrees with dopri5 after a load step (skipped when the case does not import).  case300 stopped
    at t = 0 before the row pairing; case39 factored already (a regression check)."""
    pytest.importorskip("pandapower.networks")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            net = gf.load_case(f"pp:{name}")
    except Exception as exc:  # the importers are not this test's subject
        pytest.skip(f"{name} does not import: {exc}")
    ev = [gf.LoadChange(0.05, scale=1.05)]
    ref = _run(net, "dopri5", t_end=0.2, events=ev)
    run = _run(net, "rodas4", t_end=0.2, events=ev)
    assert ref.status == "complete" and run.status == "complete", run.message
    assert np.max(np.abs(run.x - ref.x)) < 1e-5
