"""The PH-based controller of the paper's reference [15] (``ph15``, a reconstruction, docs/model.md
3.3) on ``paper-smib``: the study's constants, controller variants and scenarios, the closed forms of
the lossless SMIB, the engine, the measurements of a run, the spike probes, the solver cross-check,
the verdicts computed from the measurements and the ideal-vs-lc comparison.

Used by ``studies/ph15_smib.py``; the report and the figures are in :mod:`.ph15_report`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

import gridforming as gf

from ..controllers import ph15 as ph15_mod
from .common import h_increase, opt_fmt, simulate_retrying

S_B, V_B, F0 = 6.0, 0.69, 50.0  # MVA, kV, Hz (paper Table II; the case's rating)
CONV = "vsc"
# the controller's documented defaults (ph15.py), passed explicitly so the study does not move with them
# (at lc, System replaces C_f by the filter's b_f)
GAINS = {"xi2": 1.4, "xi3": 1.4, "alpha_d": 5.0, "C_f": 0.05, "eps": 1.0, "delta": 1e-4,
         "hyst_h": 1e-4, "hyst_tau": 1e-3}
RTOL, ATOL = 1e-9, 1e-11
# lc is stiff (current loop, filter: eigenvalues of 1e3-1e4 1/s): the compiled Rosenbrock solver with the
# same tolerances (0.4 s per 11 s run instead of ~10 s with dopri5)
SOLVER = {"ideal": "dopri5", "lc": "rodas4"}
FIDELITY_CHOICES = ("ideal", "lc", "both")
P0_MW, Q0_MVAR = 2.0, 0.5  # dispatch of paper-smib
OFFREF_SCALE = 0.97
SETTLED_AFTER_S = 4.5  # a checkpoint this long after the last event is "settled" (about 7 tau_P)
TOL_P_MW = 1e-3  # P tracked: |P - P_ref| below this at settled checkpoints (0.05 % of 2 MW)
TOL_P2_PU = TOL_P_MW / S_B  # hysteresis: |P/|v|^2 - P_ref/v_ref^2| (pu) below the same 1e-3 MW / S_B
TOL_Q_NET_MVAR = 1e-3  # Q equals the network's Q at |v| = v_ref, P = P_ref
TOL_V_PU = 1e-6  # | |v| - v_ref | at settled checkpoints (boundary layer)
TOL_H_REL = 1e-9  # relative H_C increase (boundary layer, ideal law)
H_ROUNDOFF = 1e-18  # max H_C below this: |v| never left v_ref (H_C is round-off only)
AFTER_S = 5e-3  # "peak |Delta f| after the first 5 ms" following each event
SPIKE_HZ = 1.0  # spike: |Delta f| above 1 Hz (the outer law's |Delta f| here is <= 0.07 Hz)
SPIKE_DT_S = 1e-5  # sampling of the spike probes
SPIKE_WINDOW_S = 0.02  # window after each event examined by the probes
PROBE_T_MAX_S = 3.0  # probes include the events up to this time (p_step: the up-step only)


@dataclass(frozen=True)
class Variant:
    name: str
    label: str
    params: dict
    scale: float = 1.0  # |v|(0) / v_ref
    s0: float | None = None  # initial relay state (hysteresis)


VARIANTS = (
    Variant("boundary", "boundary layer (default), from the dispatch", {"s_q_mode": "boundary"}),
    Variant("boundary-offref", f"boundary layer, |v|(0) = {OFFREF_SCALE} v_ref", {"s_q_mode": "boundary"},
            scale=OFFREF_SCALE),
    Variant("hysteresis+1", "hysteresis, relay s_Q(0) = +1", {"s_q_mode": "hysteresis"}, s0=1.0),
    Variant("hysteresis-1", "hysteresis, relay s_Q(0) = -1", {"s_q_mode": "hysteresis"}, s0=-1.0),
)


@dataclass
class Scenario:
    name: str
    title: str
    events: list
    t_end: float
    # checkpoints: (t, P_ref MW, Q_ref Mvar, primary?) with the set-points in force at t
    checkpoints: list = field(default_factory=list)
    # (t, P_ref, Q_ref) piecewise-constant set-point history for the figures
    refs: list = field(default_factory=list)
    grid_mag: float = 1.0  # grid magnitude during a sag (closed-form peak df)
    jump_deg: float = 0.0
    dP_step_MW: float = 0.0


def scenarios(quick: bool) -> list[Scenario]:
    t_back = 6.0 if quick else 9.0
    t_end_step = 2 * t_back - 1.0
    t_end = 6.0 if quick else 10.0
    out = [
        Scenario("p_step", f"P_ref 2 -> 2.5 MW at 1 s, back at {t_back:g} s (Q_ref 0.5 Mvar)",
                 [gf.SetPoint(1.0, CONV, p_mw=2.5), gf.SetPoint(t_back, CONV, p_mw=2.0)], t_end_step,
                 [(t_back - 1e-3, 2.5, 0.5, True), (t_end_step, 2.0, 0.5, False)],
                 [(0.0, 2.0, 0.5), (1.0, 2.5, 0.5), (t_back, 2.0, 0.5)], dP_step_MW=0.5),
        Scenario("fig5_steps", "Fig. 5: (2.5 MW, 0 Mvar) at 1 s, back to (2 MW, 0.5 Mvar) at 2.5 s",
                 [gf.SetPoint(1.0, CONV, p_mw=2.5, q_mvar=0.0), gf.SetPoint(2.5, CONV, p_mw=2.0, q_mvar=0.5)],
                 4.0, [(2.499, 2.5, 0.0, True), (4.0, 2.0, 0.5, False)],
                 [(0.0, 2.0, 0.5), (1.0, 2.5, 0.0), (2.5, 2.0, 0.5)], dP_step_MW=0.5),
        Scenario("q_step", "Q_ref 0.5 -> 0 Mvar at 1 s (held)", [gf.SetPoint(1.0, CONV, q_mvar=0.0)], t_end,
                 [(t_end, 2.0, 0.0, True)], [(0.0, 2.0, 0.5), (1.0, 2.0, 0.0)]),
        Scenario("sag_residual_0.8", "200 ms grid sag at 0.5 s, residual 0.8 pu (depth 0.2)",
                 [gf.GridSag(0.5, duration=0.2, residual=0.8)], t_end, [(t_end, 2.0, 0.5, True)],
                 [(0.0, 2.0, 0.5)], grid_mag=0.8),
        Scenario("sag_depth_0.8", "200 ms grid sag at 0.5 s, depth 0.8 pu (residual 0.2)",
                 [gf.GridSag(0.5, duration=0.2, depth=0.8)], t_end, [(t_end, 2.0, 0.5, True)],
                 [(0.0, 2.0, 0.5)], grid_mag=0.2),
        Scenario("phase_jump_15deg", "+15 degree grid phase jump at 0.5 s", [gf.GridPhaseJump(0.5, deg=15.0)],
                 t_end, [(t_end, 2.0, 0.5, True)], [(0.0, 2.0, 0.5)], jump_deg=15.0),
    ]
    return out


# --------------------------------------------------------------------------- closed forms
class ClosedForm:
    """Lossless SMIB: converter voltage v behind X = z_c to a 1 pu grid (paper-smib), per unit."""

    def __init__(self, case, gains: dict):
        self.X = float(case.converters.z[0].imag)
        self.Vg = float(abs(case.sources.v[0]))
        self.xi3 = gains["xi3"]
        P, Q = P0_MW / S_B, Q0_MVAR / S_B
        # (|v|^2 - Q X)^2 + (P X)^2 = |v|^2 Vg^2, high root in r = |v|^2
        b = 2 * Q * self.X + self.Vg**2
        c = (Q * self.X) ** 2 + (P * self.X) ** 2
        self.v_ref = float(np.sqrt(0.5 * (b + np.sqrt(b * b - 4 * c))))
        self.delta0 = self.angle(P)

    def angle(self, P_pu: float) -> float:
        """Power angle at |v| = v_ref: P = v_ref Vg sin(delta) / X."""
        return float(np.arcsin(P_pu * self.X / (self.v_ref * self.Vg)))

    def q_net(self, P_MW: float) -> float:
        """The Q (Mvar) the network gives at |v| = v_ref and P = P_MW."""
        d = self.angle(P_MW / S_B)
        return float((self.v_ref**2 - self.v_ref * self.Vg * np.cos(d)) / self.X * S_B)

    def tau_p(self, P_MW: float) -> float:
        """Time constant (s) of the linearized frequency loop d(delta)/dt = xi3 Ptil at |v| = v_ref."""
        d = self.angle(P_MW / S_B)
        lam = self.xi3 * self.Vg * np.cos(d) / (self.X * self.v_ref)
        return float(1.0 / lam)

    def inband_ratio(self, P_MW: float, Q_ref_MVAR: float, c_f: float, gains: dict) -> float:
        """xi2 Qtil^2 C_f / (2 xi1 h) at the boundary-layer equilibrium (|v| = v_ref, Q = Q_net):
        below 1 the hysteresis relay has in-band equilibria (it holds its sign), above 1 it cycles
        (ph15.py, f_sw = xi2 Qtil^2 C_f v_ref^2 / (4 h))."""
        qt = (Q_ref_MVAR - self.q_net(P_MW)) / S_B / self.v_ref**2
        xi1 = gains["alpha_d"] / self.v_ref**2
        return float(gains["xi2"] * qt**2 * c_f / (2 * xi1 * gains["hyst_h"]))

    def f_sw(self, P_MW: float, Q_ref_MVAR: float, c_f: float, gains: dict) -> float:
        """Relay limit-cycle frequency (Hz) for large |Qtil|: xi2 Qtil^2 C_f v_ref^2 / (4 h) (ph15.py)."""
        qt = (Q_ref_MVAR - self.q_net(P_MW)) / S_B / self.v_ref**2
        return float(gains["xi2"] * qt**2 * c_f * self.v_ref**2 / (4 * gains["hyst_h"]))

    def peak_df(self, sc: Scenario) -> float:
        """|Delta f| (Hz) right after the event with |v| = v_ref (the peak if Ptil then decays)."""
        k = self.xi3 / (2 * np.pi * self.v_ref**2)
        P0 = P0_MW / S_B
        if sc.dP_step_MW:
            return float(k * sc.dP_step_MW / S_B)
        if sc.grid_mag != 1.0:
            return float(k * P0 * (1.0 - sc.grid_mag))
        if sc.jump_deg:
            P1 = self.v_ref * self.Vg * np.sin(self.delta0 - np.deg2rad(sc.jump_deg)) / self.X
            return float(k * (P0 - P1))
        return 0.0


# --------------------------------------------------------------------------- helpers
def _at(run, t: float, sig: str, unit: str = "pu") -> float:
    j = min(int(np.searchsorted(run.t, t - 1e-12)), len(run.t) - 1)
    return float(run.signal(sig, CONV, unit=unit)[j])


def _fid_kw(fidelity: str) -> dict:
    return {} if fidelity == "ideal" else {"fidelity": fidelity}


def effective_c_f(case, prm: dict, fidelity: str) -> float:
    """The C_f the controller uses (at lc System sets it to the filter's b_f)."""
    sysm = gf.System(case, "ph15", prm, **_fid_kw(fidelity))
    return float(sysm.sa.P[0, ph15_mod.C_CF])


def initial_state(case, prm: dict, var: Variant, fidelity: str):
    """x0 of a variant (None: the dispatch).

    |v| scaled at the dispatch angle; the port current the network then gives and all inner states
    at their steady state for that port operating point (System.equilibrium_states: at lc
    i_L = i_o + j b_f v, gamma = r_f i_L / ki_i); then the relay state set (found by name)."""
    if var.scale == 1.0 and var.s0 is None:
        return None
    sysm = gf.System(case, "ph15", prm, **_fid_kw(fidelity))
    x0 = np.array(sysm.x0, float).copy()
    names = list(sysm.state_names)
    if var.scale != 1.0:
        for nm in ("v_d", "v_q"):
            x0[names.index(f"{CONV}.{nm}")] *= var.scale
        v, i, _, _ = sysm.ports(0.0, x0)  # the port voltage is the (scaled) oscillator state
        x0 = sysm.equilibrium_states(v, v * np.conj(i))
    if var.s0 is not None:
        x0[names.index(f"{CONV}.s_Q")] = var.s0
    return x0


class Engine:
    """gf.simulate on paper-smib with the ph15 controller (one retry on numba cache errors)."""

    def __init__(self, fidelity: str):
        self.case = gf.load_case("paper-smib")
        self.fidelity = fidelity
        self.solver = SOLVER[fidelity]
        self.cache_errors: list[str] = []

    def run(self, run_id: str, prm: dict, t_end: float, events=(), x0=None, dt_out=None):
        kw = {"t_end": t_end, "events": list(events), "x0": x0, "rtol": RTOL, "atol": ATOL,
              "solver": self.solver, "run_id": run_id, "progress": False, "dt_out": dt_out,
              **_fid_kw(self.fidelity)}
        return simulate_retrying(self.cache_errors, self.case, "ph15", prm, **kw)


def _after_mask(t: np.ndarray, ev_t: list[float]) -> np.ndarray:
    """Samples not within the first AFTER_S after an event."""
    m = np.ones(len(t), bool)
    for e in ev_t:
        m &= ~((t >= e - 1e-12) & (t < e + AFTER_S - 1e-12))
    return m


def measure(run, sc: Scenario, var: Variant, cf: ClosedForm, c_f: float) -> dict:
    """The recorded quantities of one run (``c_f``: the C_f in effect)."""
    t = run.t
    V = run.signal("v", CONV)
    f = run.signal("f", CONV) - F0
    I = run.signal("i", CONV)
    Ic = run.signal("i_conv", CONV)
    H = run.signal("H", CONV)
    dH, dH_rel = h_increase(run)
    ev_t = sorted({float(e["t"]) for e in run.events})
    hyst = var.s0 is not None and f"{CONV}.s_Q" in run.state_names
    if hyst:
        sq = run.state(f"{CONV}.s_Q")
        p2 = run.signal("P", CONV) / V**2
    cps = []
    for (tc, pref, qref, primary) in sc.checkpoints:
        last = max([e for e in ev_t if e <= tc + 1e-12], default=0.0)
        P, Q, v = _at(run, tc, "P", "phys"), _at(run, tc, "Q", "phys"), _at(run, tc, "v")
        cps.append({"t_s": tc, "primary": primary, "P_MW": P, "P_ref_MW": pref, "P_err_MW": P - pref,
                    "Q_Mvar": Q, "Q_ref_Mvar": qref, "Q_err_Mvar": Q - qref,
                    "Q_net_at_v_ref_Mvar": cf.q_net(pref), "v_pu": v, "v_minus_v_ref_pu": v - cf.v_ref,
                    "P_over_v2_err_pu": P / S_B / v**2 - pref / S_B / cf.v_ref**2,
                    "time_since_last_event_s": tc - last,
                    "settled": bool(tc - last >= SETTLED_AFTER_S)})
        if hyst:  # the relay over the last second before the checkpoint, and the in-band condition
            w1 = (t >= tc - 1.0 - 1e-12) & (t <= tc + 1e-12)
            cps[-1].update({
                "relay_switches_last_1s": int(np.sum(np.diff(np.sign(sq[w1])) != 0)),
                "P_over_v2_err_mean_last_1s_pu": float(np.mean(p2[w1]) - pref / S_B / cf.v_ref**2),
                "inband_ratio": cf.inband_ratio(pref, qref, c_f, {**GAINS, **var.params}),
                "f_sw_closed_form_Hz": cf.f_sw(pref, qref, c_f, {**GAINS, **var.params})})
    after = _after_mask(t, ev_t)
    fa = np.abs(f[after])
    out = {"scenario": sc.name, "variant": var.name, "status": run.status,
           "checkpoints": cps,
           "peak_df_Hz": float(np.max(np.abs(f))), "t_peak_df_s": float(t[np.argmax(np.abs(f))]),
           "peak_df_after_5ms_Hz": float(np.max(fa)), "t_peak_df_after_5ms_s": float(t[after][np.argmax(fa)]),
           "peak_df_closed_form_Hz": cf.peak_df(sc),
           "min_v_pu": float(np.min(V)), "max_v_pu": float(np.max(V)),
           "max_i_pu": float(np.max(I)), "max_i_conv_pu": float(np.max(Ic)),
           "max_i_ratio": float(np.max(run.signal("i_ratio", CONV))),
           "max_sat": float(np.max(run.signal("sat", CONV))),
           "max_abs_v_minus_v_ref_after_1s_pu": float(np.max(np.abs(V[t >= 1.0] - cf.v_ref))),
           "H_max_pu": float(np.max(H)), "H_increase_abs_pu": dH, "H_increase_rel": dH_rel,
           "H_roundoff_only": bool(np.max(H) < H_ROUNDOFF),
           "H_at_first_event_rel": float(H[min(int(np.searchsorted(t, ev_t[0])), len(t) - 1)]
                                         / max(float(np.max(H)), 1e-300)) if ev_t else None,
           "steps": run.stats.get("accepted"), "wall_s": run.wall_time_s}
    if hyst:
        out["relay_sign_changes"] = int(np.sum(np.diff(np.sign(sq)) != 0))
        out["relay_final"] = float(sq[-1])
    return out


def solver_check(eng: Engine, cf: ClosedForm) -> dict:
    """rodas4 against dopri5 (same tolerances) on the depth-0.8 sag, boundary variant, 0.1 ms samples."""
    sc = next(sc for sc in scenarios(True) if sc.name == "sag_depth_0.8")
    prm = {**GAINS, "s_q_mode": "boundary"}
    kw = {"t_end": 1.0, "events": list(sc.events), "rtol": RTOL, "atol": ATOL, "progress": False,
          "dt_out": 1e-4, **_fid_kw(eng.fidelity)}
    runs, wall = {}, {}
    for name in (eng.solver, "dopri5"):
        t0 = time.perf_counter()
        runs[name] = gf.simulate(eng.case, "ph15", prm, solver=name, run_id=f"solver-check-{name}", **kw)
        wall[name] = time.perf_counter() - t0
    a, b = runs[eng.solver], runs["dopri5"]
    d = {sig: float(np.max(np.abs(a.signal(sig, CONV, unit=u) - b.signal(sig, CONV, unit=u))))
         for sig, u in (("v", "pu"), ("P", "phys"), ("Q", "phys"), ("f", "phys"), ("i_conv", "pu"))}
    return {"scenario": sc.name, "variant": "boundary", "t_end_s": 1.0, "dt_out_s": 1e-4,
            "solvers": [eng.solver, "dopri5"], "rtol": RTOL, "atol": ATOL, "max_abs_diff": d,
            "units": "v pu, P MW, Q Mvar, f Hz, i_conv pu", "wall_s": wall,
            "accepted_steps": {k: r.stats.get("accepted") for k, r in runs.items()}}


def spike_probe(eng: Engine, sc: Scenario, prm: dict, cf: ClosedForm) -> dict:
    """The boundary variant from the dispatch, sampled at SPIKE_DT_S, up to SPIKE_WINDOW_S after the
    last event at or before PROBE_T_MAX_S; per (primitive) event: the peak |Delta f| in the first
    AFTER_S, the spike duration (from the event to the first sample after which |Delta f| stays
    <= SPIKE_HZ in the window) and the peak |Delta f| from AFTER_S to the end of the window."""
    evs = [e for e in sc.events if e.t <= PROBE_T_MAX_S]
    times = sorted({float(p.t) for e in evs for p in e.expand()})
    t_end = times[-1] + SPIKE_WINDOW_S
    r = eng.run(f"probe-spike-{sc.name}", prm, t_end, evs, dt_out=SPIKE_DT_S)
    t = r.t
    f = r.signal("f", CONV) - F0
    ang = np.unwrap(r.signal("angle", CONV))
    V = r.signal("v", CONV)
    H = r.signal("H", CONV)
    Ic = r.signal("i_conv", CONV)
    out = []
    for k, te in enumerate(times):
        t_stop = min(te + SPIKE_WINDOW_S, times[k + 1] if k + 1 < len(times) else np.inf)
        sel = np.flatnonzero((t >= te - 1e-12) & (t < t_stop - 1e-12))
        fs, ts = np.abs(f[sel]), t[sel]
        early = ts < te + AFTER_S - 1e-12
        above = np.flatnonzero(fs > SPIKE_HZ)
        dur = float(ts[above[-1] + 1] - te) if len(above) and above[-1] + 1 < len(ts) else (
            float(t_stop - te) if len(above) else 0.0)
        a0 = ang[sel[0]]
        out.append({"t_event_s": te, "peak_df_first_5ms_Hz": float(np.max(fs[early])),
                    "angle_change_first_5ms_deg": float(np.rad2deg(ang[sel][early][-1] - a0)),
                    "max_abs_angle_excursion_first_5ms_deg":
                        float(np.rad2deg(np.max(np.abs(ang[sel][early] - a0)))),
                    "v_range_first_5ms_pu": [float(np.min(V[sel][early])), float(np.max(V[sel][early]))],
                    "H_at_event_pu": float(H[sel[0]]), "H_max_window_pu": float(np.max(H[sel])),
                    "i_conv_max_window_pu": float(np.max(Ic[sel])),
                    "t_peak_s": float(ts[np.argmax(fs)]),
                    "spike_duration_s": dur, "spike_threshold_Hz": SPIKE_HZ,
                    "peak_df_5ms_to_window_end_Hz": float(np.max(fs[~early])) if np.any(~early) else None,
                    "window_end_s": float(t_stop)})
    return {"scenario": sc.name, "variant": "boundary", "dt_out_s": SPIKE_DT_S, "t_end_s": t_end,
            "closed_form_peak_df_Hz": cf.peak_df(sc), "events": out, "status": r.status}


# --------------------------------------------------------------------------- verdicts
def verdicts(results: dict, fidelity: str = "ideal") -> dict:
    """Verdict fields from the measurements (boundary-layer claims of docs/model.md 3.3 / ph15.py).

    The H_C claim (dH_C/dt <= 0) is a property of the ideal law; at lc the current loop realizes
    the desired dv/dt only approximately, so there the worst increase is a finding (value None)."""
    bnd = [r for r in results.values() if r["variant"] in ("boundary", "boundary-offref")]
    hys = [r for r in results.values() if r["variant"].startswith("hysteresis")]
    settled = [(r, c) for r in bnd for c in r["checkpoints"] if c["settled"]]
    p_ok = all(abs(c["P_err_MW"]) < TOL_P_MW for _, c in settled)
    qdiff = [(r, c) for r, c in settled if abs(c["Q_net_at_v_ref_Mvar"] - c["Q_ref_Mvar"]) > 0.1]
    q_not = bool(qdiff) and all(abs(c["Q_err_Mvar"]) > 0.1
                                and abs(c["Q_Mvar"] - c["Q_net_at_v_ref_Mvar"]) < TOL_Q_NET_MVAR
                                for _, c in qdiff)
    v_ok = all(abs(c["v_minus_v_ref_pu"]) < TOL_V_PU for _, c in settled)
    meaningful = [r for r in bnd if not r["H_roundoff_only"]]
    h_ok = bool(meaningful) and all(r["H_increase_rel"] <= TOL_H_REL for r in meaningful)
    hys_settled = [(r, c) for r in hys for c in r["checkpoints"] if c["settled"]]
    p_err = max(abs(c["P_err_MW"]) for _, c in settled)
    v_err = max(abs(c["v_minus_v_ref_pu"]) for _, c in settled)
    q_ev = "none"
    if qdiff:
        q_min = min(abs(c["Q_err_Mvar"]) for _, c in qdiff)
        q_net = max(abs(c["Q_Mvar"] - c["Q_net_at_v_ref_Mvar"]) for _, c in qdiff)
        q_ev = (f"{len(qdiff)} settled checkpoints where Q_ref differs from the network's Q at |v| = v_ref:"
                f" min |Q - Q_ref| = {q_min:.4f} Mvar, max |Q - Q_net| = {q_net:.2e} Mvar"
                f" (tol {TOL_Q_NET_MVAR:g} Mvar)")
    worst = max(meaningful, key=lambda r: r["H_increase_rel"]) if meaningful else None
    h_worst = worst["H_increase_rel"] if worst else None
    offr = [r for r in bnd if r["variant"] == "boundary-offref"]
    wo = max(offr, key=lambda r: r["H_increase_rel"]) if offr else None
    disp = [r for r in bnd if r["variant"] == "boundary"]
    if fidelity == "ideal":
        h_claim = h_ok
        h_ev = (f"worst relative increase {h_worst:.2e} ({worst['scenario']}/{worst['variant']}) over"
                f" {len(meaningful)} boundary runs with H_C above round-off (tol {TOL_H_REL:g}); the"
                f" {len(bnd) - len(meaningful)} dispatch-start runs keep max H_C < {H_ROUNDOFF:g}"
                " (|v| = v_ref)" if meaningful else "no boundary run with H_C above round-off")
    else:
        h_claim = None
        dm = max(disp, key=lambda r: r["H_max_pu"]) if disp else None
        h_ev = ("not claimed at this fidelity (dH_C/dt <= 0 holds for the ideal law; the current loop"
                " realizes the desired dv/dt only approximately). Finding: "
                + (f"worst relative increase between 1 ms samples in the off-reference runs"
                   f" {wo['H_increase_rel']:.2e}"
                   f" of max H_C ({wo['scenario']}; absolute {wo['H_increase_abs_pu']:.2e} pu, max H_C"
                   f" {wo['H_max_pu']:.2e} pu); " if wo else "")
                + (f"in the dispatch-start runs H_C starts at round-off and rises at the events to"
                   f" {dm['H_max_pu']:.2e} pu at 1 ms samples ({dm['scenario']}; relative increase"
                   f" {dm['H_increase_rel']:.2f} of max H_C)" if dm else ""))
    p2 = max((abs(c["P_over_v2_err_pu"]) for _, c in hys_settled), default=None)
    hold = [(r, c) for r, c in hys_settled if c["relay_switches_last_1s"] == 0]
    cyc = [(r, c) for r, c in hys_settled if c["relay_switches_last_1s"] > 0]
    p2_hold = max((abs(c["P_over_v2_err_pu"]) for _, c in hold), default=None)
    p2_ev = "no settled hysteresis checkpoint"
    if p2 is not None:
        p2_ev = (f"max |P/|v|^2 - P_ref/v_ref^2| = {p2:.2e} pu over {len(hys_settled)} settled hysteresis"
                 f" checkpoints (tol {TOL_P2_PU:.2e} pu = {TOL_P_MW:g} MW / {S_B:g} MVA); relay holding its"
                 f" sign over the last 1 s at {len(hold)} of them: max {opt_fmt(p2_hold, '{:.2e}')} pu")
        if cyc:
            scn = sorted({r["scenario"] for r, _ in cyc})
            p2c = max(abs(c["P_over_v2_err_pu"]) for _, c in cyc)
            p2m = max(abs(c["P_over_v2_err_mean_last_1s_pu"]) for _, c in cyc)
            rat = [c["inband_ratio"] for _, c in cyc]
            p2_ev += (f"; relay cycling (limit cycle, no steady state) at {len(cyc)} ({', '.join(scn)}):"
                      f" instantaneous error up to {p2c:.2e} pu, its mean over the last 1 s up to"
                      f" {p2m:.2e} pu;"
                      f" there ξ2 Q̃² C_f/(2 ξ1 h) = {min(rat):.2f} – {max(rat):.2f} > 1 (no in-band"
                      " equilibrium, ph15.py)")
    return {
        "P_tracked_boundary": p_ok,
        "P_tracked_boundary_evidence": f"max |P - P_ref| = {p_err:.2e} MW over {len(settled)} settled "
                                       f"checkpoints (tol {TOL_P_MW:g} MW)",
        "Q_not_tracked_boundary": q_not,
        "Q_not_tracked_boundary_evidence": q_ev,
        "v_slides_to_v_ref_boundary": v_ok,
        "v_slides_to_v_ref_boundary_evidence": f"max | |v| - v_ref | = {v_err:.2e} pu at settled checkpoints "
                                               f"(tol {TOL_V_PU:g})",
        "H_C_nonincreasing_boundary": h_claim,
        "H_C_nonincreasing_boundary_evidence": h_ev,
        "H_C_boundary_worst_rel_increase": h_worst,
        "H_C_nonincreasing_hysteresis": all(r["H_increase_rel"] <= TOL_H_REL for r in hys),
        "H_C_hysteresis_worst_rel_increase": max(r["H_increase_rel"] for r in hys) if hys else None,
        "H_C_offref_worst_rel_increase": wo["H_increase_rel"] if wo else None,
        "P_over_v2_tracked_hysteresis": p2 is not None and p2 < TOL_P2_PU,
        "P_over_v2_tracked_hysteresis_evidence": p2_ev,
        "P_over_v2_tracked_hysteresis_relay_holding": p2_hold is not None and p2_hold < TOL_P2_PU,
        "P_over_v2_hysteresis_relay_cycling_checkpoints": [f"{r['scenario']}/{r['variant']}@{c['t_s']:g}"
                                                           for r, c in cyc],
        "P_over_v2_hysteresis_max_err_pu": p2,
        "P_over_v2_hysteresis_max_err_relay_holding_pu": p2_hold,
        "P_over_v2_hysteresis_tol_pu": TOL_P2_PU,
    }


def comparison(s_ideal: dict, s_lc: dict) -> list[dict]:
    """Ideal vs lc per scenario: the boundary variant from the dispatch, primary checkpoint."""
    rows = []
    for sc in s_ideal["scenarios"]:
        row = {"scenario": sc}
        for fid, s in (("ideal", s_ideal), ("lc", s_lc)):
            r = s["results"][f"{sc}/boundary"]
            c = next(c for c in r["checkpoints"] if c["primary"])
            sp = s["spikes"][sc]["events"]
            row[fid] = {"t_s": c["t_s"], "P_MW": c["P_MW"], "Q_Mvar": c["Q_Mvar"],
                        "v_minus_v_ref_pu": c["v_minus_v_ref_pu"], "peak_df_Hz": r["peak_df_Hz"],
                        "peak_df_after_5ms_Hz": r["peak_df_after_5ms_Hz"],
                        "max_i_conv_pu": r["max_i_conv_pu"],
                        "max_spike_duration_s": max(e["spike_duration_s"] for e in sp)}
        rows.append(row)
    return rows
