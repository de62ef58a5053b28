"""Small-signal analysis (gridforming.smallsignal): closed form, decay rates, forms, participations.

Participation factors as in Kundur, Power System Stability and Control (1994), ch. 12:
p_ki = phi_ki psi_ik with Psi = Phi^-1, sum_k p_ki = 1 and p_ki = d lambda_i / d a_kk.
"""

from __future__ import annotations

from contextlib import nullcontext

import numpy as np
import pytest

import gridforming as gf
from gridforming.case import CaseBuilder
from gridforming.errors import InputError
from gridforming.smallsignal import eigen, linearize, plot_eigenvalues, small_signal
from gridforming.system import System

S_BASE, S_RATED, X_C = 10.0, 5.0, 0.12  # system base, converter rating (MVA); X on the rating
ETA, ALPHA_D = 2.0, 3.0


def smib_dvoc_case(p_c: float, q_c: float):
    """One converter (ratings differ from the system base) behind jX to an ideal grid bus."""
    b = CaseBuilder("smib-dvoc", S_BASE, 50.0)
    b.bus("grid", 1.0)
    b.source("g", "grid", 1.0, 0.0)
    b.converter("vsc", "grid", S_RATED, z=1j * X_C, p=p_c * S_RATED / S_BASE, q=q_c * S_RATED / S_BASE,
                mode="pq")
    return gf.dispatch(b.build())


def hand_jacobian(v: complex, p: float, q: float, eta: float, ad: float, x: float):
    """A of dv/dt = eta e^{j kappa}((p - jq) v / v*^2 - i) + ad Phi(v) v, i = (v - 1)/(jX), kappa = pi/2.

    Phi = (v*^2 - |v|^2) / v*^2 vanishes at the dispatch (v* = |v|), so
    dF = L dv - (2 ad / v*^2) v Re(conj(v) dv) with L = eta j ((p - jq) / v*^2 + j / X):
    A = [[Re L, -Im L], [Im L, Re L]] - (2 ad / v*^2) w w^T, w = (Re v, Im v).
    trace = 2 Re L - 2 ad, det = |L|^2 - 2 ad Re L, so lambda = Re L - ad +- sqrt(ad^2 - Im L^2).
    """
    vs2 = abs(v) ** 2
    L = eta * 1j * ((p - 1j * q) / vs2 + 1j / x)
    w = np.array([v.real, v.imag])
    A = np.array([[L.real, -L.imag], [L.imag, L.real]]) - (2 * ad / vs2) * np.outer(w, w)
    disc = np.sqrt(complex(ad**2 - L.imag**2))
    lam = np.array([L.real - ad + disc, L.real - ad - disc])
    return A, lam


@pytest.mark.parametrize("p_c,q_c", [(0.6, 0.2), (0.3, -0.1), (0.0, 0.25)])
def test_closed_form_single_dvoc(p_c, q_c):
    case = smib_dvoc_case(p_c, q_c)
    v = complex(case.dispatch.v_conv[0])
    # the dispatch solves the power-flow equation on the converter's rating
    assert abs(v * np.conj((v - 1.0) / (1j * X_C)) - complex(p_c, q_c)) < 1e-9
    sysm = System(case, "dvoc", {"eta": ETA, "alpha_d": ALPHA_D})
    lin = linearize(sysm, form="ode")
    A, lam = hand_jacobian(v, p_c, q_c, ETA, ALPHA_D, X_C)
    assert np.max(np.abs(lin.A - A)) < 1e-6 * np.max(np.abs(A))
    assert np.max(np.abs(linearize(sysm, form="dae").A - A)) < 1e-6 * np.max(np.abs(A))
    ss = eigen(lin)
    assert np.max(np.abs(ss.eigenvalues - lam)) < 1e-6 * np.max(np.abs(lam))
    assert ss.stable and not ss.rotation_symmetric and len(ss.rotational) == 0
    assert ss.state_names == ["vsc.v_d", "vsc.v_q"]
    # participations: signed p_ki = d lambda_i / d a_kk; for 2x2, p_1i = (a_11 - l_j) / (l_i - l_j)
    for i, j in ((0, 1), (1, 0)):
        l_i, l_j = ss.eigenvalues[i], ss.eigenvalues[j]
        expect = np.array([(A[0, 0] - l_j) / (l_i - l_j), (A[1, 1] - l_j) / (l_i - l_j)])
        assert np.allclose(ss.participation_complex[:, i], expect, atol=1e-9)
        assert np.allclose(ss.participation[:, i], np.abs(expect) / np.abs(expect).sum(), atol=1e-9)
    if p_c == 0.0:
        # v is in phase with the grid (real): a pure phase mode (v_q, slow, lambda = Re L) and a pure
        # amplitude mode (v_d, fast, lambda = Re L - 2 alpha_d)
        assert abs(v.imag) < 1e-12
        re_l = ETA * (q_c / abs(v) ** 2 - 1 / X_C)
        assert np.allclose(ss.eigenvalues, [re_l, re_l - 2 * ALPHA_D], rtol=1e-9)
        assert np.allclose(ss.participation, [[0, 1], [1, 0]], atol=1e-12)
        assert ss.dominant_states(0) == [("vsc.v_q", 1.0)]
        assert ss.dominant_states(1) == [("vsc.v_d", 1.0)]
        assert np.allclose(ss.damping, 1.0)


def _decay_rate(case, controller, params, t_rel=(0.5, 6.0), eps=1e-4):
    """Fitted slope of log|x - x*| from x* + eps r_slow, and the slowest eigenvalue."""
    sysm = System(case, controller, params)
    ss = small_signal(sysm)
    i = ss.slowest()
    lam = ss.eigenvalues[i]
    assert ss.kind[i] == "real"  # the cases below have a real dominant mode
    r = ss.right[:, i].real
    sigma = lam.real
    t_end = t_rel[1] / abs(sigma)
    run = gf.simulate(case, controller, params, t_end=t_end, x0=sysm.x0 + eps * r, rtol=1e-11, atol=1e-14,
                      dt_out=t_end / 400)
    dev = np.linalg.norm(run.x - sysm.x0[None, :], axis=1)
    sel = run.t >= t_rel[0] / abs(sigma)
    slope = np.polyfit(run.t[sel], np.log(dev[sel]), 1)[0]
    return slope, sigma, ss


def test_decay_rate_ph_lvoc_paper_smib():
    case = gf.load_case("paper-smib")
    slope, sigma, ss = _decay_rate(case, "ph-lvoc", {"alpha_kVMW": 0.04})
    assert sigma == pytest.approx(-4.9923, abs=1e-3)
    assert abs(slope / sigma - 1) < 0.05
    assert abs(slope / sigma - 1) < 1e-3  # in fact much closer


def test_decay_rate_dvoc_random_network(rand_case):
    case = rand_case(0, n_bus=6, n_conv=3)
    slope, sigma, ss = _decay_rate(case, "dvoc", {})
    gap = sorted(ss.real)[-2]
    assert gap < 2 * sigma  # well separated from the next mode
    assert abs(slope / sigma - 1) < 0.05
    assert abs(slope / sigma - 1) < 1e-3


@pytest.mark.parametrize("ctrl,prm", [("dvoc", {"phi": "quadratic"}), ("dvoc", {"phi": "linear"}),
                                      ("ph-lvoc", {"gradient": "local"})])
@pytest.mark.parametrize("seed,grid", [(8, True), (21, True), (3, False)])
def test_ode_and_dae_forms_agree(rand_case, ctrl, prm, seed, grid):
    case = rand_case(seed, n_bus=7, n_conv=3, grid=grid)
    sysm = System(case, ctrl, prm)
    x = sysm.x0 + 0.02 * np.random.default_rng(seed).normal(size=sysm.nx)  # off-equilibrium too
    for xx in (None, x):
        with pytest.warns(RuntimeWarning) if xx is not None else nullcontext():
            lo = linearize(sysm, xx, 0.3, form="ode")
            ld = linearize(sysm, xx, 0.3, form="dae")
        assert sysm.dae_size()[1] > 0 and lo.form == "ode" and ld.form == "dae"
        assert np.max(np.abs(lo.A - ld.A)) < 1e-9 * np.max(np.abs(lo.A))
    la = np.sort_complex(eigen(lo).eigenvalues)
    assert np.allclose(la, np.sort_complex(eigen(ld).eigenvalues), rtol=1e-8, atol=1e-8)
    assert linearize(sysm, form="auto").form == "ode"


def test_network_gradient_mode_uses_ode(rand_case):
    case = rand_case(8, n_bus=7, n_conv=3)
    sysm = System(case, "ph-lvoc", {"gradient": "network"})
    assert linearize(sysm).form == "ode"
    with pytest.raises(InputError, match="network"):
        linearize(sysm, form="dae")
    with pytest.raises(InputError, match="form"):
        linearize(sysm, form="dense")


def test_participation_factors_kundur(rand_case):
    """Columns sum to 1; complex p_ki = d lambda_i / d a_kk (finite differences); psi phi = I."""
    case = rand_case(5, n_bus=6, n_conv=3)
    lin = linearize(System(case, "ph-lvoc", {}))
    ss = eigen(lin)
    A = lin.A
    n = ss.n
    assert np.allclose(ss.participation.sum(axis=0), 1.0, atol=1e-12)
    assert np.all(ss.participation >= 0)
    assert np.allclose(ss.participation_complex.sum(axis=0), 1.0, atol=1e-9)
    assert np.allclose(ss.left @ ss.right, np.eye(n), atol=1e-9)
    assert np.allclose(ss.left @ A, ss.eigenvalues[:, None] * ss.left, atol=1e-8)
    assert np.allclose(A @ ss.right, ss.right * ss.eigenvalues[None, :], atol=1e-8)
    # sensitivity: d lambda_i / d a_kk by central differences (modes tracked by nearest eigenvalue)
    h = 1e-6
    for k in range(n):
        E = np.zeros_like(A)
        E[k, k] = h
        lp = np.linalg.eigvals(A + E)
        lm = np.linalg.eigvals(A - E)
        for i in range(n):
            lam = ss.eigenvalues[i]
            d = (lp[np.argmin(abs(lp - lam))] - lm[np.argmin(abs(lm - lam))]) / (2 * h)
            assert abs(d - ss.participation_complex[k, i]) < 1e-5
    # table: sorted by real part, rightmost first, dominant states named
    df = ss.to_pandas()
    assert list(df.index) == list(range(n))
    assert np.all(np.diff(df["real_1/s"].to_numpy()) <= 1e-9)
    for i, row in enumerate(df["dominant"]):
        first = row.split(", ")[0].rsplit(" ", 1)[0]
        assert first == lin.state_names[int(np.argmax(ss.participation[:, i]))]
    assert set(ss.participations(0)) == set(lin.state_names)


@pytest.mark.parametrize("ctrl", ["dvoc", "ph-lvoc"])
@pytest.mark.parametrize("seed", [0, 3])
def test_island_rotational_mode(rand_case, ctrl, seed):
    case = rand_case(seed, n_bus=6, n_conv=3, grid=False)
    sysm = System(case, ctrl, {})
    ss = small_signal(sysm)
    assert ss.rotation_symmetric
    rot = ss.rotational
    assert len(rot) == 1 and ss.kind.count("zero") == 0
    i = int(rot[0])
    assert abs(ss.eigenvalues[i]) < 1e-10
    # eigenvector = the common rotation J v_k of every converter voltage
    g = ss.lin.rotation
    r = ss.right[:, i].real
    assert abs(abs(r @ g) / np.linalg.norm(g) - 1) < 1e-9
    assert np.isnan(ss.damping[i]) and np.isinf(ss.time_constant[i])
    # reported as the rotational mode, not as an instability
    assert ss.stable and ss.slowest() != i and ss.real[ss.slowest()] < -1.0
    assert "rotational" in ss.table() and "rotational zero mode" in ss.summary()
    # the same network tied to a grid has no such mode
    ss_g = small_signal(System(rand_case(seed, n_bus=6, n_conv=3, grid=True), ctrl, {}))
    assert not ss_g.rotation_symmetric and len(ss_g.rotational) == 0 and ss_g.stable


def test_plot_eigenvalues(tmp_path, rand_case):
    ss = small_signal(System(rand_case(3, n_bus=6, n_conv=3, grid=False), "dvoc", {}))
    path = tmp_path / "eig.png"
    fig = plot_eigenvalues(ss, path)
    ax = fig.axes[0]
    assert path.stat().st_size > 1000
    assert "1/s" in ax.get_xlabel() and "rad/s" in ax.get_ylabel()
    assert any("rotational" in t.get_text() for t in ax.get_legend().get_texts())

