"""The ``lc`` fidelity and current limiting (gridforming.inner, docs/model.md 3).

References: the filter's steady state in closed form (capacitor current j b_f v, inductor drop),
finite-difference Jacobians of every form, the ideal fidelity's equilibrium and trajectory,
and the current limit i_max itself.
"""

from __future__ import annotations

import numpy as np
import pytest
from tests_helpers import fd_jac, rel_err

import gridforming as gf
from gridforming import events as ev
from gridforming.dae import DaeForm
from gridforming.dynamic import DynamicForm
from gridforming.errors import InputError

CONTROLLERS = ("ph-lvoc", "dvoc", "ph15", "droop")
LIMITERS = {"ph-lvoc": ("none", "saturation", "saturation+virtual-impedance"),
            "dvoc": ("none", "saturation", "saturation+virtual-impedance"),
            "ph15": ("none", "saturation"),
            "droop": ("none", "saturation", "saturation+virtual-impedance")}
# Pogaku et al. 2007, Table I, in pu on 10 kVA / 220 V phase (independent of the module's rounding)
ZB = 3 * 220.0**2 / 10e3
W0 = 2 * np.pi * 50


@pytest.fixture(scope="module")
def smib():
    return gf.load_case("paper-smib")


@pytest.fixture(scope="module")
def mv():
    return gf.load_case("cigre-mv-der")


def states(sysm, k, names):
    cn = sysm.case.converters.names[k]
    return np.array([sysm.x0[sysm.state_names.index(f"{cn}.{n}")] for n in names])


def cplx(sysm, x, k, name):
    cn = sysm.case.converters.names[k]
    i = sysm.state_names.index(f"{cn}.{name}_d")
    return x[i] + 1j * x[i + 1]


def test_defaults_are_pogaku_per_unit(smib):
    s = gf.System(smib, "dvoc", fidelity="lc")
    r = s.P[0, gf.inner.ICOL0:]
    assert r[gf.inner.I_LF] == pytest.approx(W0 * 1.35e-3 / ZB, rel=1e-4)
    assert r[gf.inner.I_BF] == pytest.approx(W0 * 50e-6 * ZB, rel=1e-4)
    assert r[gf.inner.I_KPV] == pytest.approx(0.05 * ZB, rel=1e-3)
    assert r[gf.inner.I_KII] == pytest.approx(16e3 / ZB, rel=1e-3)
    assert r[gf.inner.I_FFV] == 0.0 and r[gf.inner.I_FFI] == 0.75


@pytest.mark.parametrize("case_name", ["paper-smib", "cigre-mv-der"])
@pytest.mark.parametrize("ctrl", CONTROLLERS)
def test_lc_equilibrium_is_ideal_plus_filter_drop(case_name, ctrl):
    """Port voltages equal the ideal fidelity's; i_L = i_o + j b_f v, bridge e = v + z_f i_L."""
    case = gf.load_case(case_name)
    si = gf.System(case, ctrl)
    sl = gf.System(case, ctrl, fidelity="lc", params={"l_f": 0.05, "r_f": 0.01, "b_f": 0.1})
    assert np.max(np.abs(sl.rhs(0.0, sl.x0))) < 1e-9
    v_i, i_i, _, _ = si.ports(0.0, si.x0)
    v_l, i_l, _, _ = sl.ports(0.0, sl.x0)
    assert np.max(np.abs(v_l - v_i)) < 1e-12 and np.max(np.abs(i_l - i_i)) < 1e-12
    for k in range(case.n_conv):
        iL = cplx(sl, sl.x0, k, "iL")
        assert abs(iL - (i_i[k] + 0.1j * v_i[k])) < 1e-12
        # the bridge voltage from the current loop's steady state: e = v + (r_f + j l_f) i_L
        gi = cplx(sl, sl.x0, k, "gi")
        e = sl.P[k, gf.inner.ICOL0 + gf.inner.I_FFV] * v_i[k] + 0.05j * iL + \
            sl.P[k, gf.inner.ICOL0 + gf.inner.I_KII] * gi
        assert abs(e - (v_i[k] + (0.01 + 0.05j) * iL)) < 1e-12
    # and it stays there (all states)
    run = gf.simulate(case, ctrl, {"l_f": 0.05, "r_f": 0.01, "b_f": 0.1}, fidelity="lc", t_end=0.2,
                      solver="rodas4", rtol=1e-8, atol=1e-10)
    assert np.max(np.abs(run.x[-1] - sl.x0)) < 1e-7


@pytest.mark.parametrize("ctrl", CONTROLLERS)
@pytest.mark.parametrize("fid", ["ideal", "lc"])
def test_dynamic_network_equilibrium_equals_algebraic(mv, ctrl, fid):
    s = gf.System(mv, ctrl, fidelity=fid)
    dyn = DynamicForm(s)
    z = dyn.initial_state(s.x0)
    assert np.max(np.abs(dyn.residual(0.0, z))) < 1e-6
    v_a, i_a, _, _ = s.ports(0.0, s.x0)
    S = dyn.signals(np.zeros(1), z[None])[0]
    assert np.max(np.abs(S[5] - np.abs(i_a))) < 1e-6  # port currents of both network forms


@pytest.mark.parametrize("case_name", ["paper-smib", "cigre-mv-der"])
@pytest.mark.parametrize("ctrl", CONTROLLERS)
def test_jacobians_all_forms_with_limiters_active(case_name, ctrl):
    """ODE, algebraic-DAE and dynamic-DAE Jacobians against central differences, at states where
    the saturation and the virtual impedance are active (i_max = 0.3, i_th = 0.15)."""
    case = gf.load_case(case_name)
    rng = np.random.default_rng(7)
    combos = [("lc", lim, 0.0) for lim in LIMITERS[ctrl]]
    if ctrl != "ph15":  # the virtual impedance on the instantaneous and on the low-passed current
        combos += [("ideal", "virtual-impedance", 0.0), ("ideal", "virtual-impedance", 0.01),
                   ("lc", "saturation+virtual-impedance", 0.01)]
    for fid, lim, tau_vi in combos:
        s = gf.System(case, ctrl, params={"limiter": lim, "i_max": 0.3, "i_th": 0.15, "tau_vi": tau_vi},
                      fidelity=fid)
        assert any(n.endswith(".ivi_d") for n in s.state_names) == (tau_vi > 0)
        x = s.x0 * (1 + 0.2 * rng.standard_normal(s.nx)) + 0.05 * rng.standard_normal(s.nx)
        sig = s.signals(np.zeros(1), x[None])[0]
        if "saturation" in lim:
            assert sig[9].max() > 0  # saturation active somewhere
        if "virtual" in lim:
            assert sig[10].max() > 0
        assert rel_err(s.jac_ode(0.0, x), fd_jac(lambda y, s=s: s.rhs(0.0, y), x)) < 1e-5, (fid, lim, tau_vi)
        f = DaeForm(s)
        z = s.dae_state(0.0, x)
        assert rel_err(f.jacobian(0.0, z).toarray(), fd_jac(lambda y, f=f: f.residual(0.0, y), z)) < 1e-5
        d = DynamicForm(s)
        z = d.initial_state(x) + 0.01 * rng.standard_normal(d.n)
        assert rel_err(d.jacobian(0.0, z).toarray(), fd_jac(lambda y, d=d: d.residual(0.0, y), z)) < 1e-5


@pytest.mark.parametrize("ctrl", CONTROLLERS)
def test_lc_p_step_follows_ideal(smib, ctrl):
    """With inner loops three orders faster than the outer loop, lc tracks the ideal trajectory."""
    out = {}
    for fid in ("ideal", "lc"):
        run = gf.simulate(smib, ctrl, fidelity=fid, t_end=3.0, solver="rodas4", rtol=1e-7, atol=1e-9,
                          events=[ev.SetPoint(t=0.5, p_mw=2.5)])
        out[fid] = run.signal("P", unit="phys")[:, 0]
    assert np.max(np.abs(out["lc"] - out["ideal"])) < 0.01 * 2.5  # MW
    assert abs(out["lc"][-1] - out["ideal"][-1]) < 1e-3


@pytest.mark.parametrize("ctrl", ["dvoc", "ph-lvoc"])
def test_bus_fault_limited_lc(mv, ctrl):
    """Bolted fault (x = 1e-4 pu, 150 ms) at bus 5 of cigre-mv-der, sampled every 10 us: with the
    saturation and the virtual-impedance limiter the bridge currents exceed i_max only in the
    first 2 ms after the onset and the first 0.5 ms after the clearing (the current loop's
    bandwidth, no limiter bounds the first instant), for a shorter time than with saturation
    alone; the run records that overcurrent.  Without a limiter the run reports the overcurrent as
    the i_ratio signal (> 1) and in its summary."""
    fault = [ev.BusFault(t=0.2, bus="5", x=1e-4, duration=0.15)]

    def limited(limiter):
        return gf.simulate(mv, ctrl, {"limiter": limiter}, fidelity="lc", t_end=0.4, solver="rodas4",
                           rtol=1e-5, atol=1e-7, events=fault, dt_out=1e-5)

    def over(r):  # instants at which some bridge current exceeds its i_max
        i_max = r.params[:, gf.inner.ICOL0 + gf.inner.I_IMAX]
        return r.t[np.any(r.signal("i_conv") > i_max * (1 + 1e-6), axis=1)]

    run = limited("saturation+virtual-impedance")
    t_over = over(run)
    assert len(t_over) and t_over.min() >= 0.2
    assert np.all(((t_over > 0.2) & (t_over < 0.202)) | ((t_over > 0.35) & (t_over < 0.3505)))
    assert run.signal("i_ratio").max() < 1.8
    assert set(run.meta["overcurrent"]) <= set(mv.converters.names) and run.meta["overcurrent"]
    t_sat = over(limited("saturation"))
    assert t_sat[t_sat < 0.35].max() > t_over[t_over < 0.35].max() + 1e-3  # VI shortens it
    sat, during = run.signal("sat"), (run.t > 0.2) & (run.t < 0.35)
    assert run.signal("z_vi").max() > 0
    assert sat[run.t < 0.2].max() == 0.0  # not saturated before the fault ...
    assert np.all(sat.max(axis=0) > 0) and sat[during].max() > 0.1  # ... every converter saturates
    free = gf.simulate(mv, ctrl, fidelity="lc", t_end=1.0, solver="rodas4", rtol=1e-5, atol=1e-7,
                       events=fault)
    ratio = free.signal("i_ratio")
    assert ratio.max() > 2.0  # a bolted fault without limiter: several times the rating
    assert set(free.meta["overcurrent"]) <= set(mv.converters.names) and free.meta["overcurrent"]
    assert "overcurrent" in free.summary()


def test_filtered_virtual_impedance_rides_through_on_the_dynamic_network():
    """mesh(30) with cable charging on the dynamic network, lc, saturation + virtual impedance acting
    on the output current low-passed with tau_vi = 10 ms: after a near-bolted 150 ms fault every
    converter leaves saturation and its port voltage returns to the pre-fault value.  (On the
    instantaneous current, tau_vi = 0, the same case stays saturated at the end: README, known
    problems.)"""
    case = gf.load_case("mesh", n=30, seed=0, c_nf_per_km=273)
    xy = np.asarray(case.meta["xy_km"], float)
    bus = case.buses.names[int(np.argmin(((xy - xy.mean(axis=0)) ** 2).sum(axis=1)))]
    run = gf.simulate(case, "dvoc", {"limiter": "saturation+virtual-impedance", "tau_vi": 0.01},
                      network="dynamic", fidelity="lc", solver="rodas4", rtol=1e-4, atol=1e-6, t_end=1.0,
                      dt_out=1e-3, events=[ev.BusFault(0.2, bus, r=1e-3, x=1e-3, duration=0.15)])
    assert run.status == "complete"
    t = run.t
    during = (t > 0.25) & (t < 0.35)
    assert run.signal("z_vi")[during].max() > 0.1  # the limiter acted during the fault
    assert run.signal("sat")[-1].max() == 0.0
    v = run.signal("v")
    assert np.max(np.abs(v[-1] - v[0])) < 0.01


def test_layout_parameters_cannot_change_in_place(smib):
    s = gf.System(smib, "dvoc", params={"limiter": "saturation+virtual-impedance"}, fidelity="lc")
    P = s.P.copy()
    P[:, gf.inner.ICOL0 + gf.inner.I_TAUI] = 0.01  # would add the filter states
    with pytest.raises(InputError, match="state layout"):
        s.set_params(P)
    P = s.P.copy()
    P[:, gf.inner.ICOL0 + gf.inner.I_KVI] *= 2  # a value: fine
    s.set_params(P)


def test_ideal_virtual_impedance_settles_within_limit(mv):
    """An ideal converter cannot limit the current at the fault instant (i = (v - u)/z_c with v a
    state); its virtual impedance brings it within i_max after a few tau_v."""
    run = gf.simulate(mv, "dvoc", {"limiter": "virtual-impedance", "tau_v": 1e-3}, t_end=0.6,
                      solver="rodas4", rtol=1e-6, atol=1e-8,
                      events=[ev.BusFault(t=0.2, bus="5", x=1e-4, duration=0.15)])
    t = run.t
    during = (t > 0.2 + 0.02) & (t < 0.35)
    assert run.signal("i_ratio")[t > 0.2].max() > 1.5  # the unlimitable first instant
    assert run.signal("i_ratio")[during].max() <= 1.0 + 1e-6


def test_errors_name_the_element(smib):
    with pytest.raises(InputError, match="tau_vi"):  # a filter for a limiter that is not there
        gf.System(smib, "dvoc", fidelity="lc", params={"limiter": "saturation", "tau_vi": 0.01})
    with pytest.raises(InputError, match="fidelity must be one of"):
        gf.System(smib, "dvoc", fidelity="rlc")
    with pytest.raises(InputError, match="needs the lc fidelity"):
        gf.System(smib, "dvoc", params={"limiter": "saturation"})
    with pytest.raises(InputError, match="limiter=\"saturation\""):
        gf.System(smib, "ph15", fidelity="lc", params={"limiter": "virtual-impedance"})
    with pytest.raises(InputError, match='converter "vsc": l_f must be > 0, got -0.1'):
        gf.System(smib, "dvoc", fidelity="lc", params={"l_f": -0.1})
    with pytest.raises(InputError, match="`network` gradient mode"):
        gf.System(smib, "ph-lvoc", fidelity="lc", params={"gradient": "network"})
    with pytest.raises(InputError, match="i_th must be < i_max"):
        gf.System(smib, "dvoc", fidelity="lc", params={"limiter": "virtual-impedance", "i_th": 2.0})
    with pytest.raises(InputError, match='unknown parameter "lf"'):
        gf.System(smib, "dvoc", fidelity="lc", params={"lf": 0.1})


def test_per_converter_fidelity(mv):
    names = mv.converters.names
    fid = {names[0]: "lc", names[3]: "lc"}
    s = gf.System(mv, "dvoc", fidelity=fid)
    assert s.nx == 2 * mv.n_conv + 2 * 8
    assert np.max(np.abs(s.rhs(0.0, s.x0))) < 1e-9
    assert f"{names[0]}.iL_d" in s.state_names and f"{names[1]}.iL_d" not in s.state_names
    with pytest.raises(InputError, match='unknown converter|converter "nope"'):
        gf.System(mv, "dvoc", fidelity={"nope": "lc"})


@pytest.mark.parametrize("case_name", ["paper-smib", "cigre-mv-der"])
@pytest.mark.parametrize("ctrl", CONTROLLERS)
@pytest.mark.parametrize("fid", ["ideal", "lc"])
def test_matrix_runs_on_both_networks(case_name, ctrl, fid):
    """Every controller at both fidelities on both network forms: the same equilibrium (1e-6 pu)
    and a P set-point step that both forms follow alike over 0.3 s.

    (paper-smib's lossless tie line as an RL state makes a 50 Hz line mode unstable for all but
    [15] at lc (+10.3 1/s for PH-LVOC): over 0.3 s after a 1 % step the two forms still agree to
    a few 1e-3 pu, the growth shows later.)"""
    case = gf.load_case(case_name)
    k = case.n_conv - 1
    p0 = case.dispatch.s_conv[k].real * case.s_base_mva
    step = [ev.SetPoint(t=0.05, converter=case.converters.names[k], p_mw=1.01 * p0)]
    runs = {}
    for network in ("algebraic", "dynamic"):
        runs[network] = gf.simulate(case, ctrl, fidelity=fid, network=network, solver="rodas4",
                                    t_end=0.3, rtol=1e-7, atol=1e-9, events=step, dt_out=1e-3)
    a, d = runs["algebraic"], runs["dynamic"]
    assert a.status == d.status == "complete"
    for name in ("v", "P", "Q"):
        assert np.max(np.abs(a.signal(name)[0] - d.signal(name)[0])) < 1e-6
    assert np.max(np.abs(a.signal("P")[-1] - d.signal("P")[-1])) < 5e-3
