"""Small-signal analysis at the lc fidelity and on the dynamic network (issue 4, item 6).

References: the two algebraic-network forms must give the same A; the slowest eigenvalue
must match the decay rate of a small simulated perturbation along its eigenvector (a
simulation is an independent computation of the same dynamics).
"""

from __future__ import annotations

import numpy as np
import pytest

import gridforming as gf
from gridforming.smallsignal import eigen, linearize, small_signal
from gridforming.system import System


def _decay(case, ctrl, fid, form, network, eps=1e-5, t_rel=(1.0, 5.0)):
    """(fitted slope of log|z - z*|, slowest eigenvalue) for a perturbation along its eigenvector."""
    sysm = System(case, ctrl, fidelity=fid)
    ss = small_signal(sysm, form=form)
    i = ss.slowest()
    lam = ss.eigenvalues[i]
    r = ss.right[:, i]
    if abs(lam.imag) > 0:
        r = r + np.conj(r)
    r = np.real(r) / np.max(np.abs(r))
    if network == "dynamic":
        from gridforming.dynamic import DynamicForm

        dyn = DynamicForm(sysm)
        zs = dyn.initial_state(sysm.x0)
        d = np.flatnonzero(dyn.mass_diag != 0.0)
        z0 = zs.copy()
        z0[d] += eps * r
    else:
        zs = sysm.x0
        z0 = zs + eps * r
    t_end = t_rel[1] / abs(lam.real)
    run = gf.simulate(case, ctrl, fidelity=fid, network=network, solver="rodas4", t_end=t_end, x0=z0,
                      rtol=1e-10, atol=1e-13, dt_out=t_end / 500)
    dev = np.linalg.norm(run.x - zs[None, :], axis=1)
    sel = run.t >= t_rel[0] / abs(lam.real)
    if abs(lam.imag) > 0:  # an oscillating mode: fit the envelope through the local maxima
        t, y = run.t[sel], np.log(dev[sel])
        pk = np.flatnonzero((y[1:-1] > y[:-2]) & (y[1:-1] >= y[2:])) + 1
        slope = np.polyfit(t[pk], y[pk], 1)[0]
    else:
        slope = np.polyfit(run.t[sel], np.log(dev[sel]), 1)[0]
    return slope, lam, ss


@pytest.mark.parametrize("ctrl", ["dvoc", "ph-lvoc", "ph15"])
def test_lc_ode_and_dae_forms_agree(rand_case, ctrl):
    case = rand_case(8, n_bus=7, n_conv=3)
    sysm = System(case, ctrl, fidelity="lc")
    lo = linearize(sysm, form="ode")
    ld = linearize(sysm, form="dae")
    assert np.max(np.abs(lo.A - ld.A)) < 1e-9 * np.max(np.abs(lo.A))
    ev = eigen(lo)
    if ctrl == "ph15":  # s_Q is inert (ds/dt = 0) in the boundary mode: one zero mode per converter
        zero = [i for i in range(ev.n) if abs(ev.eigenvalues[i]) < 1e-9]
        assert len(zero) == case.n_conv
        assert all(ev.dominant_states(i)[0][0].endswith(".s_Q") for i in zero)
        assert np.all(np.delete(ev.real, zero) < 0)
    else:
        assert ev.stable
    # the fast filter/inner-loop modes are present: 1e3-1e4 1/s (Pogaku gains)
    assert np.max(np.abs(ev.eigenvalues)) > 1e3


def test_lc_slowest_mode_is_the_ideal_outer_mode(rand_case):
    """The inner loops are ~1e3 faster than the outer loop: the slow spectrum of lc is the ideal one."""
    case = rand_case(0, n_bus=6, n_conv=3)
    si = small_signal(System(case, "dvoc"))
    sl = small_signal(System(case, "dvoc", fidelity="lc"))
    lam_i = np.sort_complex(si.eigenvalues)[-2:]
    slow = sl.eigenvalues[np.argsort(-sl.real)][:2]
    assert np.allclose(np.sort_complex(slow), lam_i, rtol=0.02)


@pytest.mark.parametrize("fid", ["ideal", "lc"])
def test_decay_rate_algebraic_network(rand_case, fid):
    slope, lam, _ = _decay(rand_case(0, n_bus=6, n_conv=3), "dvoc", fid, "auto", "algebraic")
    assert abs(slope / lam.real - 1) < 0.05


@pytest.mark.parametrize("fid", ["ideal", "lc"])
def test_decay_rate_dynamic_network(rand_case, fid):
    case = rand_case(0, n_bus=6, n_conv=3)
    slope, lam, ss = _decay(case, "dvoc", fid, "dynamic", "dynamic")
    assert ss.stable
    assert abs(slope / lam.real - 1) < 0.05
    # the network states are in the dynamic linearization
    assert any(n.startswith("branch ") for n in ss.state_names)


def test_dynamic_island_rotational_mode(rand_case):
    case = rand_case(3, n_bus=6, n_conv=3, grid=False)
    ss = small_signal(System(case, "dvoc", fidelity="lc"), form="dynamic")
    assert list(ss.kind).count("rotational") == 1 and ss.stable
