"""Every event kind in a simulation, each with an effect that could be false."""

from __future__ import annotations

import numpy as np
import pytest

import gridforming as gf


@pytest.fixture(scope="module")
def smib():
    return gf.load_case("paper-smib")


def _at(run, t):
    return int(np.searchsorted(run.t, t))


def test_grid_frequency_step_is_followed(smib):
    """After a +0.2 Hz grid step the converter settles at the grid frequency (both controllers)."""
    for ctrl, prm in (("ph-lvoc", {"alpha_kVMW": 0.04}), ("dvoc", {"eta": 5.0})):
        run = gf.simulate(smib, ctrl, prm, t_end=8.0, events=[gf.GridFrequencyStep(0.5, df=0.2)],
                          dt_out=0.01)
        f = run.signal("f", "vsc")
        assert abs(f[_at(run, 0.4)] - 50.0) < 1e-9
        assert f[-1] == pytest.approx(50.2, abs=1e-3)


def test_phase_jump_shifts_the_angle(smib):
    run = gf.simulate(smib, "ph-lvoc", {"alpha_kVMW": 0.04}, t_end=4.0,
                      events=[gf.GridPhaseJump(0.5, deg=15.0)], dt_out=0.01)
    ang = np.unwrap(run.signal("angle", "vsc"))
    assert np.rad2deg(ang[-1] - ang[0]) == pytest.approx(15.0, abs=0.01)
    # P and Q return to the set-points (2 MW, 0.5 Mvar)
    assert run.signal("P", "vsc", unit="phys")[-1] == pytest.approx(2.0, abs=1e-3)


@pytest.mark.parametrize("kw,mag", [({"residual": 0.8}, 0.8), ({"depth": 0.8}, 0.2)])
def test_sag_depth_and_residual(smib, kw, mag):
    run = gf.simulate(smib, "ph-lvoc", {"alpha_kVMW": 0.04}, t_end=3.0,
                      events=[gf.GridSag(0.5, duration=0.2, **kw)], dt_out=0.005)
    sysm = gf.System(smib, "ph-lvoc", {"alpha_kVMW": 0.04})
    # the sag is stored as two primitive magnitude changes: to the residual and back
    mags = [e["mag"] for e in run.events if e["kind"] == "source_magnitude"]
    assert mags == pytest.approx([mag, 1.0], abs=1e-12)
    v = run.signal("v", "vsc")
    assert v[_at(run, 0.69)] < v[0] - 0.01
    assert v[-1] == pytest.approx(abs(sysm.x0[0] + 1j * sysm.x0[1]), abs=1e-3)


def test_load_change_moves_island_frequency(rand_case):
    case = rand_case(12, n_bus=6, n_conv=3, grid=False)
    run = gf.simulate(case, "dvoc", t_end=6.0, events=[gf.LoadChange(0.5, scale=1.3)], dt_out=0.01)
    f = run.signal("f")
    assert np.all(np.abs(f[_at(run, 0.4)] - 50) < 1e-8)
    assert np.all(f[-1] < 50 - 1e-3)  # more load: lower common frequency (droop)
    # the new load is drawn: total converter P rises by about the extra load
    Ps = run.signal("P", unit="sys").sum(axis=1)
    extra = 0.3 * case.loads.s.real.sum()
    assert Ps[-1] - Ps[0] == pytest.approx(extra, rel=0.1)


def test_branch_trip_and_reclose(rand_case):
    case = rand_case(33, n_bus=8, n_conv=3)
    br = case.branches.names[-1]  # a chord: the network stays connected
    run = gf.simulate(case, "ph-lvoc", t_end=6.0, dt_out=0.01,
                      events=[gf.BranchTrip(0.5, br, reclose_after=1.0)])
    i = run.signal("i")
    assert np.max(np.abs(i[_at(run, 0.51)] - i[0])) > 1e-5  # the trip changed the currents
    kinds = [(e["kind"], e.get("closed")) for e in run.events]
    assert kinds == [("branch_switch", False), ("branch_switch", True)]
    assert np.allclose(run.x[-1], run.x[0], atol=1e-4)  # back to the dispatch after the reclose
    assert run.stats["network_factorizations"] == 3


def test_bus_fault_and_clearing(rand_case):
    case = rand_case(34, n_bus=8, n_conv=3)
    bus = case.buses.names[case.converters.bus[0]]
    run = gf.simulate(case, "dvoc", t_end=4.0, dt_out=0.005,
                      events=[gf.BusFault(0.5, bus, r=0.0, x=1e-3, duration=0.15)])
    v = run.signal("v", case.converters.names[0])
    i = run.signal("i", case.converters.names[0])
    assert i[_at(run, 0.6)] > 2 * i[0]  # fault current
    assert v[-1] == pytest.approx(v[0], abs=1e-3)  # recovery after clearing


def test_converter_trip_freezes_and_zeroes_current(rand_case):
    case = rand_case(35, n_bus=8, n_conv=3)
    name = case.converters.names[1]
    run = gf.simulate(case, "dvoc", t_end=2.0, dt_out=0.01, events=[gf.ConverterTrip(0.5, name)])
    assert run.signal("i", name)[_at(run, 0.6)] == 0.0
    j = case.converter_index(name)
    after = run.x[_at(run, 0.6):, 2 * j: 2 * j + 2]
    assert np.ptp(after, axis=0).max() == 0.0  # states frozen
    assert run.signal("i", case.converters.names[0])[-1] > 0.0


def test_event_text_form_round_trip():
    e = gf.parse_event("fault@1.5:bus=b3,x=0.002,duration=0.1")
    assert isinstance(e, gf.BusFault) and e.t == 1.5 and e.bus == "b3" and e.x == 0.002
    assert gf.parse_event("sag@0.5:residual=0.2,duration=0.2").residual == 0.2
    with pytest.raises(gf.InputError, match='unknown field "dept"'):
        gf.parse_event("sag@0.5:dept=0.2")
    with pytest.raises(gf.InputError, match='unknown kind "flood"'):
        gf.parse_event("flood@1")


@pytest.mark.parametrize("shared", [False, True])
@pytest.mark.parametrize("kw", [{"scale": 1.3}, {"load": 1, "p_mw": 0.7}, {"load": 0, "q_mvar": -0.2},
                                {"scale": 0.0}])
def test_a_load_change_adds_each_load_s_shunt_at_its_bus_as_a_load_by_load_update(kw, shared):
    """The vectorized update of every load equals the constant-impedance shunt change
    conj(s_new - s_old) / |v_dispatch|^2 of each load added at its bus one load at a time (twice:
    the second change starts from the first's loads), to the bit; with loads sharing a bus (the
    case as it is) and with one load per bus."""
    from types import SimpleNamespace

    from gridforming.network.algebraic import initial_network_state

    case = gf.load_case("cigre-mv-der-island")
    if not shared:  # the case has buses with several loads; keep the first load of each bus
        import dataclasses

        _, first = np.unique(case.loads.bus, return_index=True)
        keep = np.sort(first)
        case.loads = dataclasses.replace(case.loads, names=[case.loads.names[k] for k in keep],
                                         bus=case.loads.bus[keep], s=case.loads.s[keep])
    ld, vd = case.loads, case.dispatch.v_bus
    assert (len(np.unique(ld.bus)) < len(ld)) == shared
    if "load" in kw:  # two loads on one bus would also be added in order
        kw = {**kw, "load": ld.names[kw["load"]]}
    ev = gf.LoadChange(0.1, **kw)
    sysm = gf.System(case, "dvoc")
    ns = initial_network_state(case)
    ctx = SimpleNamespace(case=case, system=sysm, net_state=ns, refactor=False)
    shunt, cur = ns.bus_shunt.copy(), ld.s.astype(complex).copy()
    for _ in range(2):
        ev.apply(ctx)
        for j in range(len(ld)):
            if "load" in kw and ld.names[j] != kw["load"]:
                continue
            sb = case.s_base_mva
            new = ld.s[j] * kw["scale"] if "scale" in kw else complex(
                kw["p_mw"] / sb if "p_mw" in kw else cur[j].real,
                kw["q_mvar"] / sb if "q_mvar" in kw else cur[j].imag)
            shunt[ld.bus[j]] += np.conj(new - cur[j]) / abs(vd[ld.bus[j]]) ** 2
            cur[j] = new
        assert ctx.refactor
        assert np.array_equal(sysm.load_state, cur)
        assert np.array_equal(ns.bus_shunt, shunt)
