"""Metrics on synthetic signals with closed-form answers (gridforming.metrics)."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from gridforming import metrics as m
from gridforming.errors import InputError
from gridforming.results import SIGNALS

F0 = 50.0


def wrap(x):
    return np.angle(np.exp(1j * x))


def fake_run(t, f, v=None, *, angle=None, P=None, s_mva=None, events=(), status="complete", message="",
             sources=None, i_ratio=None, sat=None):
    """A light stand-in for gridforming.results.Run with the attributes metrics reads."""
    t = np.asarray(t, float)
    f = np.atleast_2d(np.asarray(f, float).T).T
    nt, nc = f.shape
    sig = np.zeros((nt, len(SIGNALS), nc))
    cols = {"f": f, "v": np.ones((nt, nc)) if v is None else v, "P": P, "i_ratio": i_ratio, "sat": sat,
            "angle": wrap(2 * np.pi * np.cumsum(np.vstack([np.zeros(nc), np.diff(t)[:, None] * (f[1:] - F0)]),
                                                axis=0)) if angle is None else angle}
    for name, val in cols.items():
        if val is not None:
            sig[:, SIGNALS.index(name), :] = np.asarray(val, float).reshape(nt, nc)
    conv = SimpleNamespace(names=[f"c{k}" for k in range(nc)],
                           s_mva=np.ones(nc) if s_mva is None else np.asarray(s_mva, float))
    case = SimpleNamespace(converters=conv, f0_hz=F0, sources=Sources([], []) if sources is None else sources)
    return SimpleNamespace(run_id="fake", case=case, t=t, signals=sig, signal_names=SIGNALS,
                           events=list(events), status=status, message=message, meta={})


class Sources(list):
    """Grid sources: names and internal EMFs (only what grid_reference reads)."""

    def __init__(self, names, v):
        super().__init__(names)
        self.names, self.v = list(names), np.asarray(v, complex)


# --------------------------------------------------------------------------- frequency

def test_coi_weighted_by_rating_and_trip():
    f = np.tile([50.1, 50.0], (5, 1))
    assert np.allclose(m.coi_frequency(f, [1.0, 9.0]), 50.01)
    act = np.ones((5, 2), bool)
    act[3:, 1] = False
    fc = m.coi_frequency(f, [1.0, 9.0], act)
    assert np.allclose(fc[:3], 50.01) and np.allclose(fc[3:], 50.1)
    assert np.isnan(m.coi_frequency(f, [1.0, 9.0], [False, False])).all()
    with pytest.raises(InputError, match="s_rating"):
        m.coi_frequency(f, [1.0, -9.0])


def exp_dip(A=0.2, tau=0.5, T=3.0, dt=1e-3, t_event=1.0):
    t = np.arange(0.0, T + dt / 2, dt)
    fc = F0 - A * (1 - np.exp(-np.clip(t - t_event, 0, None) / tau))
    return t, fc


def test_nadir_of_exponential_is_at_the_end():
    A, tau, T, te = 0.2, 0.5, 3.0, 1.0
    t, fc = exp_dip(A, tau, T, t_event=te)
    nad = m.frequency_nadir(t, fc, F0, te)
    assert nad["df_max_hz"] == pytest.approx(A * (1 - np.exp(-(T - te) / tau)), rel=1e-9)
    assert nad["t_s"] == pytest.approx(T) and nad["sign"] == -1
    z = m.frequency_nadir(t, 2 * F0 - fc, F0, te)
    assert z["sign"] == 1 and z["f_hz"] == pytest.approx(F0 + nad["df_max_hz"])
    with pytest.raises(InputError, match="t_event"):
        m.frequency_nadir(t, fc, F0, 5.0)


def test_rocof_trailing_average_of_exponential():
    # F = trailing mean over W; dF/dt = (f(t) - f(t - W)) / W = -(A/W) e^{-(t-te)/tau} (e^{W/tau} - 1)
    # for t - W >= te, and -(A/W)(1 - e^{-(t-te)/tau}) before: largest at t = te + W
    A, tau, W, te = 0.2, 0.5, 0.1, 1.0
    t, fc = exp_dip(A, tau, t_event=te)
    expect = A / W * (1 - np.exp(-W / tau))
    assert m.rocof(t, fc, te, window=W) == pytest.approx(expect, rel=1e-4)
    assert m.rocof(t, fc, te, window=W) < A / tau  # the average is smoother than the signal
    # non-uniform grid: same answer within the linear interpolation error
    tn = np.unique(np.concatenate([t[::7], t[::3], [t[-1]]]))
    assert m.rocof(tn, np.interp(tn, t, fc), te, window=W) == pytest.approx(expect, rel=2e-3)
    with pytest.raises(InputError, match="window"):
        m.rocof(t, fc, te, window=0.0)


def test_rocof_of_linear_ramp_is_exact():
    t = np.sort(np.random.default_rng(1).uniform(0, 2, 300))
    c = -0.37
    assert m.rocof(t, F0 + c * t, 0.5, window=0.2) == pytest.approx(abs(c), rel=1e-10)


def test_spread_and_sync_time():
    tau, te = 0.3, 0.5
    t = np.linspace(0, 3, 3001)
    d = np.where(t < te, 0.1, 0.1 * np.exp(-(t - te) / tau))
    f = np.column_stack([F0 + d / 2, F0 - d / 2, np.full_like(t, F0)])
    sp = m.frequency_spread(f)
    assert np.allclose(sp, d)
    ts = m.sync_time(t, sp, te, threshold=0.01)
    assert ts == pytest.approx(te + tau * np.log(0.1 / 0.01), abs=1e-5)
    assert np.isnan(m.sync_time(t, sp, te, threshold=1e-6))  # never below within the run
    assert m.sync_time(t, sp, te, threshold=0.5) == pytest.approx(te)  # always below
    act = np.ones_like(f, bool)
    act[:, 0] = False
    assert np.allclose(m.frequency_spread(f, act), d / 2)
    with pytest.raises(InputError, match="threshold"):
        m.sync_time(t, sp, te, threshold=-1)


# --------------------------------------------------------------------------- angles

# a common rotation of nearly pi per sample: unwrapping each converter's angle alone would alias
# the converters differently (steps just below and just above pi); their differences do not
@pytest.mark.parametrize("w_common", [2 * np.pi * 1.0, (np.pi - 5e-5) / 1e-3])
def test_max_angle_difference_wrapped_linear_angles(w_common):
    t = np.arange(0, 10.0005, 1e-3)
    w = w_common + np.array([0.0, 0.2, -0.1])
    phi = np.array([0.0, 0.5, -0.4]) + 2.0  # initial differences within (-pi, pi]
    ang = wrap(w[None, :] * t[:, None] + phi[None, :])
    # difference at t: (0.5 + 0.2 t) - (-0.4 - 0.1 t) = 0.9 + 0.3 t
    assert m.max_angle_difference(t, ang) == pytest.approx(0.9 + 0.3 * 10, abs=1e-9)
    act = np.ones(ang.shape, bool)
    act[t >= 5.0, 2] = False  # tripped at 5 s: max(0.9 + 0.3 * 5, 0.5 + 0.2 * 10)
    assert m.max_angle_difference(t, ang, active=act) == pytest.approx(2.5, abs=1e-9)
    assert m.max_angle_difference(t[:2001], ang[:2001], t_event=1.0) == pytest.approx(1.5, abs=1e-9)


# --------------------------------------------------------------------------- power

def test_power_sharing_in_mw():
    s = np.array([2.0, 3.0, 5.0])
    w = np.array([0.5, 0.3, 0.2])
    dP_mw = 1.7 * w
    pb = np.array([0.1, 0.2, 0.3])
    sh = m.power_sharing(pb, pb + dP_mw / s, s, expected=w)
    assert np.allclose(sh["share"], w) and sh["error"] == pytest.approx(0, abs=1e-12)
    assert np.allclose(sh["dP"], dP_mw)
    eps = np.array([0.03, -0.01, -0.02])  # a perturbation of the shares (sums to 0)
    sh = m.power_sharing(pb, pb + 1.7 * (w + eps) / s, s, expected=2 * w)  # weights are normalized
    assert sh["error"] == pytest.approx(0.03, abs=1e-12)
    sh = m.power_sharing(pb, pb + 0.1, s)  # equal pu step: shares = rating shares
    assert np.allclose(sh["share"], s / s.sum()) and sh["error"] == pytest.approx(0, abs=1e-12)
    with pytest.raises(InputError, match="P_after"):
        m.power_sharing(pb, pb[:2], s)


def test_peak_loading_after_event():
    t = np.linspace(0, 2, 201)
    P = np.column_stack([np.where(t < 1, 1.5, 0.8 + 0.1 * np.sin(t)), -0.5 * t])
    assert np.allclose(m.peak_loading(P, t, 1.0), [0.8 + 0.1 * np.sin(np.pi / 2), 1.0])
    assert np.allclose(m.peak_loading(P), [1.5, 1.0])


# --------------------------------------------------------------------------- voltage

def test_voltage_dip_time_outside_band():
    t = np.arange(0, 2.0, 1e-4)
    v = np.where((t >= 1.0 - 1e-9) & (t < 1.15 - 1e-9), 0.8, 1.0)
    v = np.column_stack([v, np.full_like(t, 1.02)])
    vm = m.voltage_metrics(t, v, 0.5)
    assert vm["t_outside_s"][0] == pytest.approx(0.15, abs=1e-4) and vm["t_outside_s"][1] == 0
    assert np.allclose(vm["v_min"], [0.8, 1.02]) and np.allclose(vm["v_max"], [1.0, 1.02])
    assert np.allclose(vm["deviation"], 0)


def test_voltage_ramp_on_coarse_grid():
    # v = 1.2 - 0.4 |t - 1| on [0, 2]: below 0.9 for |t - 1| > 0.75 (0.5 s), above 1.1 for |t - 1| < 0.25
    t = np.linspace(0, 2, 9)
    v = 1.2 - 0.4 * np.abs(t - 1)
    vm = m.voltage_metrics(t, v, 0.0, band=(0.9, 1.1))
    assert vm["t_outside_s"][0] == pytest.approx(0.5 + 0.5, abs=1e-12)
    assert vm["deviation"][0] == pytest.approx(0.0)
    assert m.voltage_metrics(t, v, 0.0, band=(0.9, 1.3))["t_outside_s"][0] == pytest.approx(0.5, abs=1e-12)
    assert m.voltage_metrics(t, v, 0.0, v_ref=1.0)["deviation"][0] == pytest.approx(0.2)
    with pytest.raises(InputError, match="band"):
        m.voltage_metrics(t, v, 0.0, band=(1.1, 0.9))


def test_settling_of_first_order_step():
    tau, T, te = 0.5, 5.0, 1.0
    t = np.arange(0, T + 5e-4, 1e-3)
    y = np.where(t < te, 0.0, 1 - np.exp(-(t - te) / tau))
    y_end = 1 - np.exp(-(T - te) / tau)
    # |y - y_end| = e^{-s/tau} - e^{-(T-te)/tau} = 0.02 y_end  ->  s = -tau ln(0.02 y_end + e^{-(T-te)/tau})
    exact = -tau * np.log(0.02 * y_end + np.exp(-(T - te) / tau))
    ts = m.settling_time(t, np.column_stack([y, 2 * y, np.ones_like(t)]), te)
    assert ts[0] == pytest.approx(exact, abs=1e-6) and ts[0] == pytest.approx(tau * np.log(50), abs=1e-2)
    assert ts[1] == pytest.approx(exact, abs=1e-6)  # relative band: scale-free
    assert ts[2] == 0.0  # no step: settled at once (absolute floor)
    # an excursion with no net step: absolute band 0.02 x SETTLING_FLOOR = 1e-3 around y_end
    a, S = 0.1, T - te
    z = np.where(t < te, 1.0, 1.0 + a * np.exp(-(t - te) / tau))
    exact = -tau * np.log(0.02 * m.SETTLING_FLOOR / a + np.exp(-S / tau))
    assert m.settling_time(t, z, te)[0] == pytest.approx(exact, abs=1e-6)
    # a ramp enters its 2 % band only at 98 % of the time: dwell < 10 % -> not settled
    assert np.isnan(m.settling_time(t, t, te)[0])
    y_pre = t[t < te][-1]  # y(t_event^-): the last sample before the event
    assert m.settling_time(t, t, te, min_dwell=0.0)[0] == pytest.approx(T - 0.02 * (T - y_pre) - te, abs=1e-9)


# --------------------------------------------------------------------------- current

def test_current_limiting_intervals():
    t = np.linspace(0, 1, 1001)
    t = t[(t <= 0.3 + 1e-9) | (t >= 0.31 - 1e-9)]  # a 10 ms sample interval after 0.3 s
    ir = np.column_stack([1 + 0.5 * np.sin(2 * np.pi * t), np.full_like(t, 0.7)])
    sat = np.column_stack([np.where((t > 0.2 - 1e-9) & (t < 0.3 + 1e-9), 0.1, 0.0), np.zeros_like(t)])
    cl = m.current_limiting(t, ir, sat)
    assert cl["t_above_1_s"][0] == pytest.approx(0.5, abs=1e-9) and cl["t_above_1_s"][1] == 0
    assert np.allclose(cl["peak_i_ratio"], [1.5, 0.7], atol=1e-6) and cl["t_peak_s"][0] == pytest.approx(0.25)
    # trapezoid of the indicator: + half the 1 ms interval before 0.2 s and half the 10 ms one after 0.3 s
    assert cl["t_saturated_s"][0] == pytest.approx(0.1 + 0.0005 + 0.005, abs=1e-9)
    assert m.current_limiting(t, ir, sat, t_event=0.35)["t_above_1_s"][0] == pytest.approx(0.15, abs=1e-9)
    with pytest.raises(InputError, match="sat"):
        m.current_limiting(t, ir, sat[:, :1])


# --------------------------------------------------------------------------- small signal

def test_dominant_mode_skips_rotational():
    from gridforming.smallsignal import Linearization, eigen

    # states: a.v_d, a.v_q (rotating with the frame, x = (1, 0) -> phase direction (0, 1)), m1, m2
    A = np.zeros((4, 4))
    A[0, 0] = -3.0
    A[2:, 2:] = [[-0.5, 4.0], [-4.0, -0.5]]
    x = np.array([1.0, 0.0, 0.0, 0.0])
    G = np.array([[0.0], [1.0], [0.0], [0.0]])
    lin = Linearization(A=A, state_names=["a.v_d", "a.v_q", "m1", "m2"], state_units=["pu"] * 4, x=x,
                        t=0.0, form="ode", residual=0.0, phase_dirs=G, converters=["a"])
    dm = m.dominant_mode(eigen(lin))
    assert dm["eigenvalue"] == pytest.approx(complex(-0.5, 4.0))
    assert dm["damping_ratio"] == pytest.approx(0.5 / np.hypot(0.5, 4.0))
    assert dm["freq_hz"] == pytest.approx(4 / (2 * np.pi)) and dm["decay_rate"] == pytest.approx(0.5)


def test_dominant_mode_of_paper_smib_matches_numpy():
    import gridforming as gf

    system = gf.System(gf.load_case("paper-smib"), "dvoc")
    lam = np.linalg.eigvals(np.asarray(system.jac_ode(0.0, system.x0), float))
    ref = lam[np.argmax(lam.real)]
    dm = m.dominant_mode(gf.small_signal(system, form="ode"))
    assert dm["eigenvalue"].real == pytest.approx(ref.real, rel=1e-8)
    assert dm["freq_hz"] == pytest.approx(abs(ref.imag) / (2 * np.pi), abs=1e-9)
    assert dm["decay_rate"] == pytest.approx(-ref.real, rel=1e-8) and dm["decay_rate"] > 0


# --------------------------------------------------------------------------- verdict

T_V = np.arange(0, 5.0005, 1e-3)


def two(f1, f2=None):
    return np.column_stack([f1, f1 if f2 is None else f2])


@pytest.mark.parametrize("label, f, v, kw", [
    ("settled", two(F0 + 0.5 * np.exp(-T_V) * np.sin(2 * np.pi * 2 * T_V)), None, {}),
    ("oscillating", two(F0 + 0.05 * np.sin(2 * np.pi * 2 * T_V)), None, {}),
    ("lost synchronism", two(F0 + 0.02 * np.exp(T_V), F0 - 0.02 * np.exp(T_V)), None, {}),
    ("voltage collapse", two(np.full_like(T_V, F0)), two(0.3 + 0.7 * np.exp(-5 * T_V)), {}),
    ("diverged", two(np.full_like(T_V, F0)), None, {"status": "failed", "message": "the run diverged: x"}),
    ("solver failure", two(np.full_like(T_V, F0)), None, {"status": "failed", "message": "step size"}),
])
def test_verdict_labels(label, f, v, kw):
    got, reason = m.verdict_of_run(fake_run(T_V, f, v, **kw))
    assert got == label, reason
    assert m.verdict(T_V, f, np.ones_like(f) if v is None else v, **kw)[0] == label


def test_verdict_reasons_cite_numbers():
    lab, why = m.verdict(T_V, two(F0 + 0.05 * np.exp(T_V / 2), np.full_like(T_V, F0)), np.ones((len(T_V), 2)))
    assert lab == "lost synchronism" and "Hz > 0.01 Hz over the last 0.5 s" in why
    f = two(F0 + 0.05 * np.sin(2 * np.pi * 2 * T_V))
    assert m.verdict(T_V, f, np.ones_like(f), P=0.1 * f - 5)[0] == "oscillating"
    nan_v = np.ones_like(f)
    nan_v[100, 1] = np.nan
    assert m.verdict(T_V, np.full_like(f, F0), nan_v) == ("diverged", "non-finite v of converter #1 at "
                                                          "t = 0.1 s")
    # a slow monotone drift of f_COI is not an oscillation; a slow decay of P is not either
    drift = two(F0 - 0.1 * (1 - np.exp(-T_V / 20)))
    assert m.verdict(T_V, drift, np.ones_like(drift), P=drift - F0)[0] == "settled"
    # a sustained inter-converter oscillation (spread > threshold, angle < pi) is oscillating
    osc = two(F0 + 0.05 * np.sin(2 * np.pi * 2 * T_V), F0 - 0.05 * np.sin(2 * np.pi * 2 * T_V))
    assert m.verdict(T_V, osc, np.ones_like(osc))[0] == "oscillating"
    # slow modes (0.7 Hz: the windows stretch to one period): sustained vs decaying at 0.6 1/s
    slow = two(F0 + 0.05 * np.sin(2 * np.pi * 0.7 * T_V))
    assert m.verdict(T_V, slow, np.ones_like(slow))[0] == "oscillating"
    slow = two(F0 + 0.5 * np.exp(-0.6 * T_V) * np.sin(2 * np.pi * 0.7 * T_V))
    assert m.verdict(T_V, slow, np.ones_like(slow))[0] == "settled"


def test_verdict_persistent_offset_trips_and_bad_input():
    # a constant 0.03 Hz offset: the angle grows only to 2 pi 0.03 5 = 0.94 rad < pi, but steadily
    off = two(np.full_like(T_V, F0 + 0.03), np.full_like(T_V, F0))
    lab, why = m.verdict(T_V, off, np.ones_like(off))
    assert lab == "lost synchronism" and "not decreasing" in why
    assert m.verdict(T_V, off, np.ones_like(off), sync_threshold=0.05)[0] == "settled"
    # a converter tripped at 2 s whose |v| and f then go anywhere is left out
    f = two(np.full_like(T_V, F0), np.where(T_V < 2, F0, F0 + 3 * T_V))
    v = two(np.ones_like(T_V), np.where(T_V < 2, 1.0, 0.0))
    act = np.ones(f.shape, bool)
    act[T_V >= 2, 1] = False
    assert m.verdict(T_V, f, v, active=act)[0] == "settled"
    assert m.verdict(T_V, f, v)[0] == "voltage collapse"
    act[T_V >= 3, 0] = False
    assert m.verdict(T_V, f, v, active=act) == ("voltage collapse", "no converter in service over the last "
                                                "0.5 s")
    with pytest.raises(InputError, match=r"v must have shape \(5001, 2\)"):
        m.verdict(T_V, f, v[:, :1])
    with pytest.raises(InputError, match="sync_threshold must be a number > 0, got 0"):
        m.verdict(T_V, f, v, sync_threshold=0)
    with pytest.raises(InputError, match="non-decreasing"):
        m.verdict(T_V[::-1], f, v)


def test_verdict_single_converter_against_grid():
    f = F0 + 0.2 * (1 - np.exp(-T_V))  # keeps slipping against the 50 Hz grid
    src = Sources(["grid"], [1.0])
    lab, why = m.verdict_of_run(fake_run(T_V, f, sources=src))
    assert lab == "lost synchronism", why
    assert m.verdict_of_run(fake_run(T_V, f))[0] == "settled"  # no grid: nothing to lose sync with
    # the grid steps to f0 + 0.2 Hz at 0: the converter follows it
    ev = [{"kind": "freq", "t": 0.0, "df": 0.2, "source": None}]
    assert m.verdict_of_run(fake_run(T_V, f, sources=src, events=ev))[0] == "settled"


def test_grid_reference_replays_phase_and_freq():
    t = np.linspace(0, 2, 201)
    ev = [{"kind": "freq", "t": 0.5, "df": 0.1, "source": "g"}, {"kind": "phase", "t": 1.0, "deg": 30.0,
                                                                  "source": None}]
    run = fake_run(t, np.full(len(t), F0), sources=Sources(["g"], [np.exp(0.2j)]), events=ev)
    f, ang = m.grid_reference(run)
    assert np.allclose(f[:, 0], np.where(t >= 0.5, F0 + 0.1, F0))
    expect = 0.2 + 2 * np.pi * 0.1 * np.clip(t - 0.5, 0, None) + np.where(t >= 1.0, np.pi / 6, 0)
    assert np.allclose(ang[:, 0], expect)


# --------------------------------------------------------------------------- runs

def test_run_metrics_json_and_trip():
    t = np.arange(0, 3.0005, 1e-3)
    te = 1.0
    d = np.where(t < te, 0.0, 0.1 * (1 - np.exp(-(t - te) / 0.2)))
    f = np.column_stack([F0 - d, F0 - d, F0 - d])
    P = np.column_stack([0.5 + d, 0.5 + d, np.where(t < 2.0, 0.5, 0.0)])
    ev = [{"kind": "load", "t": te, "load": "L"}, {"kind": "convtrip", "t": 2.0, "converter": "c2"}]
    run = fake_run(t, f, P=P, s_mva=[1.0, 3.0, 2.0], events=ev,
                   i_ratio=np.full((len(t), 3), 0.5), sat=np.zeros((len(t), 3)))
    out = m.run_metrics(run)
    json.dumps(out)
    assert out["t_event_s"] == te and out["verdict"] == "settled"
    assert out["f_coi_df_max_hz"] == pytest.approx(0.1 * (1 - np.exp(-10)), rel=1e-9)
    assert out["sync_time_s"] == pytest.approx(te)
    assert out["power_share"][:2] == pytest.approx([0.25, 0.75]) and np.isnan(out["power_share"][2])
    assert out["peak_loading"] == pytest.approx([0.6, 0.6, 0.5], abs=1e-4)
    assert np.isnan(out["settling_time_P_s"][2]) and out["peak_i_ratio"] == pytest.approx([0.5] * 3)
    assert out["settling_time_P_s"][0] == pytest.approx(0.2 * np.log(50), abs=2e-3)
    bad = m.run_metrics(fake_run(t[:1], f[:1], status="failed", message="the run diverged"))
    assert bad["verdict"] == "diverged" and np.isnan(bad["rocof_hz_s"])


# --------------------------------------------------------------------------- critical clearing time

def test_critical_clearing_time_bisection():
    res = m.critical_clearing_time(lambda d: d < 0.1234, 0.0, 0.5, tol=1e-3)
    assert 0.1234 - 1e-3 <= res["cct_s"] < 0.1234 <= res["hi_s"] and res["hi_s"] - res["lo_s"] <= 1e-3
    assert res["n_runs"] == 2 + int(np.ceil(np.log2(0.5 / 1e-3))) == len(res["evaluations"])
    assert all(ok == (d < 0.1234) for d, ok in res["evaluations"])


def test_critical_clearing_time_edges():
    always = m.critical_clearing_time(lambda d: True, 0.05, 0.3)
    assert always["cct_s"] == np.inf and always["n_runs"] == 2 and "stable" in always["note"]
    never = m.critical_clearing_time(lambda d: False, 0.05, 0.3)
    assert np.isnan(never["cct_s"]) and never["hi_s"] == 0.05 and never["n_runs"] == 1
    with pytest.raises(InputError, match="tol"):
        m.critical_clearing_time(lambda d: True, 0.0, 0.3, tol=0)
    with pytest.raises(InputError, match="hi"):
        m.critical_clearing_time(lambda d: True, 0.3, 0.1)


def test_verdict_voltage_out_of_band_and_judged_after_the_event():
    """A synchronized run resting at 0.8 pu (a depressed island) is not settled; one that dips to
    0.8 pu during a disturbance and recovers is.  Oscillation windows do not reach back before the
    event: a fault that ends at the event time is not taken for an oscillation after it."""
    f = two(np.full_like(T_V, F0))
    low = two(np.where(T_V < 1, 1.0, 0.8))
    lab, why = m.verdict(T_V, f, low, t_event=1.0)
    assert lab == "voltage out of band" and "[0.8, 0.8] pu" in why and "outside [0.9, 1.1]" in why
    dip = two(np.where((T_V > 1) & (T_V < 1.2), 0.8, 1.0))
    assert m.verdict(T_V, f, dip, t_event=1.0)[0] == "settled"
    # dispatched at 1.15 pu (outside the band from the start): judged against its start
    high = two(np.full_like(T_V, 1.15))
    assert m.verdict(T_V, f, high, t_event=1.0)[0] == "settled"
    higher = two(np.where(T_V < 1, 1.15, 1.17))  # 0.02 pu farther than it started: out of band
    lab, why = m.verdict(T_V, f, higher, t_event=1.0)
    assert lab == "voltage out of band" and "[1.17, 1.17] pu" in why
    assert m.verdict(T_V, f, two(np.where(T_V < 1, 1.15, 1.155)), t_event=1.0)[0] == "settled"
    # P flat during a "fault" until t = 4 s, then a decaying 1.5 Hz ring (e^{-0.5 t}): less than
    # two periods after the clearing, no growth can be judged (settled); a window reaching back
    # into the flat fault would see growth
    ring = np.where(T_V < 4, 0.0, np.exp(-0.5 * (T_V - 4)) * np.sin(2 * np.pi * 1.5 * (T_V - 4)))
    P = two(0.3 + ring)
    assert m.verdict(T_V, f, np.ones_like(f), P=P, t_event=4.0)[0] == "settled"
    assert m.verdict(T_V, f, np.ones_like(f), P=P, t_event=0.0)[0] == "oscillating"


def _zigzag_every_sample(t, y, h):
    """The zigzag of verdict._turning_points run over every sample (the reference its reduction to
    the samples where the direction changes must reproduce exactly)."""
    out, d, hi, lo, khi, klo = [], 0, y[0], y[0], 0, 0
    for k in range(1, len(y)):
        hi, khi = (y[k], k) if y[k] > hi else (hi, khi)
        lo, klo = (y[k], k) if y[k] < lo else (lo, klo)
        if d >= 0 and y[k] < hi - h:
            out += [t[khi]] if d > 0 else []
            d, lo, klo = -1, y[k], k
        elif d <= 0 and y[k] > lo + h:
            out += [t[klo]] if d < 0 else []
            d, hi, khi = 1, y[k], k
    return np.array(out)


@pytest.mark.parametrize("seed", range(6))
def test_turning_points_equal_the_zigzag_over_every_sample(seed):
    from gridforming.metrics.verdict import _turning_points

    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 3.0, 600)
    y = (np.sin(2 * np.pi * rng.uniform(0.5, 5) * t) * np.exp(-rng.uniform(0, 1) * t)
         + rng.normal(0, 0.05, len(t)))
    y[rng.integers(0, 600, 40)] = y[0]  # plateaus and repeated values
    y[100:110] = y[99]
    if seed % 2:
        y = np.round(y, 1)  # many exact ties
    for h in (0.0, 0.01, 0.1, 0.5):
        ref = _zigzag_every_sample(t, y, h)
        assert np.array_equal(_turning_points(t, y, h), ref)
    assert len(_zigzag_every_sample(t, y, 0.1)) >= 2  # the signals do reverse
