#!/usr/bin/env python3
"""Study of the PH-based controller of the paper's reference [15] (``ph15``) on ``paper-smib``.

    python studies/ph15_smib.py [--out DIR] [--quick] [--fidelity ideal|lc]

The controller is a RECONSTRUCTION (MODEL.md 3.3) from the paper's summary of
[15] (its Table I and the abstract of [15]); the published paper of [15] is not
available to us.  Its assumptions are listed in the module docstring of
``gridforming/controllers/ph15.py`` ("Assumptions (reconstruction)", items 1-10).

Scenarios (the disturbances of the paper's Section IV, as in
``studies/paper_smib.py``), each run with four variants of the controller:

* ``boundary``: default boundary-layer S_Q = -sat(Qtil Phi / delta), started
  from the dispatch;
* ``boundary-offref``: the same, started with |v|(0) = 0.97 v_ref (so that H_C
  is above round-off and the amplitude has something to slide);
* ``hysteresis+1`` / ``hysteresis-1``: s_q_mode="hysteresis" with the relay
  state started decided at s_Q = +1 (dVOC droop side) / -1 (anti-droop side);
  the relay started at s_Q = 0 sits on its unstable middle equilibrium and is
  decided by round-off (see the probe in summary.json), so it is not a variant.

and the scenarios

* ``p_step``: P_ref 2 -> 2.5 MW at 1 s and back, with long plateaus (Q_ref 0.5 Mvar);
* ``fig5_steps``: the paper's Fig. 5 dispatch steps, (2 MW, 0.5 Mvar) ->
  (2.5 MW, 0 Mvar) at 1 s and back at 2.5 s;
* ``q_step``: Q_ref 0.5 -> 0 Mvar at 1 s (held): the non-tracking of Q;
* ``sag_residual_0.8`` / ``sag_depth_0.8``: the 200 ms grid sag at 0.5 s in
  both readings of the paper's "0.8 pu";
* ``phase_jump_15deg``: +15 degree grid phase jump at 0.5 s.

For each run: P and Q against their set-points at checkpoints (end of a
plateau), |v| - v_ref, peak |f - f0|, min |v|, max |i|, and the largest
increase of H (= H_C of [15]) between consecutive samples inside event-free
intervals, relative to max H.  Closed forms for the lossless SMIB (grid
1 pu behind X) are computed alongside: v_ref from the dispatch, the network's
Q at |v| = v_ref and P = P_ref, the peak frequency deviation at the event
instant, and the time constant of the frequency (P) loop.

Outputs in ``--out`` (default data/results/ph15_smib): REPORT.md,
summary.json, one figure per scenario (P, Q, |v|, Delta f).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import gridforming as gf

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_OUT = ROOT / "data" / "results" / "ph15_smib"

S_B, V_B, F0 = 6.0, 0.69, 50.0  # MVA, kV, Hz (paper Table II; the case's rating)
CONV = "vsc"
# the controller's documented defaults (ph15.py), passed explicitly so the study does not move with them
GAINS = {"xi2": 1.4, "xi3": 1.4, "alpha_d": 5.0, "C_f": 0.05, "eps": 1.0, "delta": 1e-4,
         "hyst_h": 1e-4, "hyst_tau": 1e-3}
RTOL, ATOL = 1e-9, 1e-11
P0_MW, Q0_MVAR = 2.0, 0.5  # dispatch of paper-smib
OFFREF_SCALE = 0.97
SETTLED_AFTER_S = 4.5  # a checkpoint this long after the last event is "settled" (about 7 tau_P)
TOL_P_MW = 1e-3  # P tracked: |P - P_ref| below this at settled checkpoints (0.05 % of 2 MW)
TOL_Q_NET_MVAR = 1e-3  # Q equals the network's Q at |v| = v_ref, P = P_ref
TOL_V_PU = 1e-6  # | |v| - v_ref | at settled checkpoints (boundary layer)
TOL_H_REL = 1e-9  # relative H_C increase (boundary layer)
H_ROUNDOFF = 1e-18  # max H_C below this: |v| never left v_ref (H_C is round-off only)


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
def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.bool_ | bool):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating | float):
        return float(obj) if np.isfinite(obj) else None
    return obj


def h_increase(run) -> tuple[float, float]:
    """(largest increase of H between consecutive samples inside event-free pieces, the same / max H)."""
    H = run.signal("H", run.converters[0])
    t = run.t
    cuts = [0.0] + sorted({float(e["t"]) for e in run.events}) + [float(t[-1])]
    worst = -np.inf
    for a, b in zip(cuts[:-1], cuts[1:]):
        sel = (t > a + 1e-9) & (t < b - 1e-9)
        if np.count_nonzero(sel) > 1:
            worst = max(worst, float(np.max(np.diff(H[sel]))))
    return worst, worst / max(float(np.max(H)), 1e-300)


def _at(run, t: float, sig: str, unit: str = "pu") -> float:
    j = min(int(np.searchsorted(run.t, t - 1e-12)), len(run.t) - 1)
    return float(run.signal(sig, CONV, unit=unit)[j])


def _fid_kw(fidelity: str) -> dict:
    return {} if fidelity == "ideal" else {"fidelity": fidelity}


def initial_state(case, prm: dict, var: Variant, fidelity: str):
    """x0 of a variant (None: the dispatch); v_d, v_q scaled, the relay state set, found by name."""
    if var.scale == 1.0 and var.s0 is None:
        return None
    sysm = gf.System(case, "ph15", prm, **_fid_kw(fidelity))
    x0 = np.array(sysm.x0, float).copy()
    names = list(sysm.state_names)
    for nm in ("v_d", "v_q"):
        x0[names.index(f"{CONV}.{nm}")] *= var.scale
    if var.s0 is not None:
        x0[names.index(f"{CONV}.s_Q")] = var.s0
    return x0


class Engine:
    """gf.simulate on paper-smib with the ph15 controller (one retry on numba cache errors)."""

    def __init__(self, fidelity: str):
        self.case = gf.load_case("paper-smib")
        self.fidelity = fidelity
        self.cache_errors: list[str] = []

    def run(self, run_id: str, prm: dict, t_end: float, events=(), x0=None, dt_out=None):
        kw = {"t_end": t_end, "events": list(events), "x0": x0, "rtol": RTOL, "atol": ATOL,
              "run_id": run_id, "progress": False, "dt_out": dt_out, **_fid_kw(self.fidelity)}
        try:
            return gf.simulate(self.case, "ph15", prm, **kw)
        except ReferenceError as exc:  # numba on-disk cache index (see studies/paper_smib.py)
            self.cache_errors.append(f"{run_id}: {exc}")
            return gf.simulate(self.case, "ph15", prm, **kw)


def measure(run, sc: Scenario, var: Variant, cf: ClosedForm) -> dict:
    """The recorded quantities of one run."""
    t = run.t
    V = run.signal("v", CONV)
    f = run.signal("f", CONV) - F0
    I = run.signal("i", CONV)
    H = run.signal("H", CONV)
    dH, dH_rel = h_increase(run)
    ev_t = sorted({float(e["t"]) for e in run.events})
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
    out = {"scenario": sc.name, "variant": var.name, "status": run.status,
           "checkpoints": cps,
           "peak_df_Hz": float(np.max(np.abs(f))), "t_peak_df_s": float(t[np.argmax(np.abs(f))]),
           "peak_df_closed_form_Hz": cf.peak_df(sc),
           "min_v_pu": float(np.min(V)), "max_v_pu": float(np.max(V)),
           "max_i_pu": float(np.max(I)),
           "max_abs_v_minus_v_ref_after_1s_pu": float(np.max(np.abs(V[t >= 1.0] - cf.v_ref))),
           "H_max_pu": float(np.max(H)), "H_increase_abs_pu": dH, "H_increase_rel": dH_rel,
           "H_roundoff_only": bool(np.max(H) < H_ROUNDOFF),
           "H_at_first_event_rel": float(H[min(int(np.searchsorted(t, ev_t[0])), len(t) - 1)]
                                         / max(float(np.max(H)), 1e-300)) if ev_t else None,
           "steps": run.stats.get("accepted"), "wall_s": run.wall_time_s}
    if var.s0 is not None and f"{CONV}.s_Q" in run.state_names:
        s = run.state(f"{CONV}.s_Q")
        out["relay_sign_changes"] = int(np.sum(np.diff(np.sign(s)) != 0))
        out["relay_final"] = float(s[-1])
    return out


# --------------------------------------------------------------------------- figures
def figure(sc: Scenario, runs: dict, cf: ClosedForm, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(4, 1, figsize=(8.5, 9.5), sharex=True)
    styles = {"boundary": ("C0", "-"), "boundary-offref": ("C1", "--"), "hysteresis+1": ("C2", "-"),
              "hysteresis-1": ("C3", ":")}
    labels = {v.name: v.label for v in VARIANTS}
    for name, run in runs.items():
        c, ls = styles.get(name, ("k", "-"))
        kw = {"color": c, "ls": ls, "lw": 1.3, "label": labels.get(name, name)}
        axs[0].plot(run.t, run.signal("P", CONV, unit="phys"), **kw)
        axs[1].plot(run.t, run.signal("Q", CONV, unit="phys"), **kw)
        axs[2].plot(run.t, run.signal("v", CONV), **kw)
        axs[3].plot(run.t, run.signal("f", CONV) - F0, **kw)
    t_end = sc.t_end
    ts = [r[0] for r in sc.refs] + [t_end]
    tr = np.repeat(ts, 2)[1:-1]
    axs[0].plot(tr, np.repeat([r[1] for r in sc.refs], 2), "k--", lw=0.9, label="P_ref")
    axs[1].plot(tr, np.repeat([r[2] for r in sc.refs], 2), "k--", lw=0.9, label="Q_ref")
    qn = [cf.q_net(r[1]) for r in sc.refs]
    axs[1].plot(tr, np.repeat(qn, 2), color="0.5", ls="-.", lw=0.9,
                label="network Q at |v| = v_ref, P = P_ref")
    axs[2].axhline(cf.v_ref, color="k", ls="--", lw=0.9, label="v_ref")
    for ax, lab in zip(axs, ("P [MW]", "Q [Mvar]", "|v| [pu]", "Δf [Hz]")):
        ax.set_ylabel(lab)
        ax.grid(True, alpha=0.3)
    for e in sorted({float(e["t"]) for r in runs.values() for e in r.events}):
        for ax in axs:
            ax.axvline(e, color="0.6", ls=":", lw=0.8)
    axs[0].legend(fontsize=7, loc="best")
    for ax in axs[1:3]:  # the reference lines only (the runs are named in the first panel)
        hs = [h for h in ax.get_lines() if h.get_label() in ("Q_ref", "v_ref")
              or h.get_label().startswith("network Q")]
        ax.legend(handles=hs, fontsize=7, loc="best")
    axs[-1].set_xlabel("t [s]")
    fig.suptitle(f"[15] (ph15, reconstruction) on paper-smib: {sc.title}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --------------------------------------------------------------------------- the study
def verdicts(results: dict) -> dict:
    """Verdict fields from the measurements (boundary-layer claims of MODEL.md 3.3 / ph15.py)."""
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
    hys_settled = [c for r in hys for c in r["checkpoints"] if c["settled"]]
    p_err = max(abs(c["P_err_MW"]) for _, c in settled)
    v_err = max(abs(c["v_minus_v_ref_pu"]) for _, c in settled)
    q_ev = "none"
    if qdiff:
        q_min = min(abs(c["Q_err_Mvar"]) for _, c in qdiff)
        q_net = max(abs(c["Q_Mvar"] - c["Q_net_at_v_ref_Mvar"]) for _, c in qdiff)
        q_ev = (f"{len(qdiff)} settled checkpoints where Q_ref differs from the network's Q at |v| = v_ref:"
                f" min |Q - Q_ref| = {q_min:.4f} Mvar, max |Q - Q_net| = {q_net:.2e} Mvar")
    return {
        "P_tracked_boundary": p_ok,
        "P_tracked_boundary_evidence": f"max |P - P_ref| = {p_err:.2e} MW over {len(settled)} settled "
                                       f"checkpoints (tol {TOL_P_MW:g} MW)",
        "Q_not_tracked_boundary": q_not,
        "Q_not_tracked_boundary_evidence": q_ev,
        "v_slides_to_v_ref_boundary": v_ok,
        "v_slides_to_v_ref_boundary_evidence": f"max | |v| - v_ref | = {v_err:.2e} pu at settled checkpoints "
                                               f"(tol {TOL_V_PU:g})",
        "H_C_nonincreasing_boundary": h_ok,
        "H_C_nonincreasing_boundary_evidence": (
            f"worst relative increase {max(r['H_increase_rel'] for r in meaningful):.2e} over "
            f"{len(meaningful)} boundary runs with H_C above round-off (tol {TOL_H_REL:g}); the "
            f"{len(bnd) - len(meaningful)} dispatch-start runs keep max H_C < {H_ROUNDOFF:g} (|v| = v_ref)"
            if meaningful else "no boundary run with H_C above round-off"),
        "H_C_nonincreasing_hysteresis": all(r["H_increase_rel"] <= TOL_H_REL for r in hys),
        "H_C_hysteresis_worst_rel_increase": max(r["H_increase_rel"] for r in hys) if hys else None,
        "P_over_v2_tracked_hysteresis": all(abs(c["P_over_v2_err_pu"]) < TOL_P_MW / S_B for c in hys_settled),
    }


def run_study(out_dir, quick: bool = False, fidelity: str = "ideal") -> dict:
    """Run the study into ``out_dir``; return the summary (also written to summary.json)."""
    wall0 = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    eng = Engine(fidelity)
    cf = ClosedForm(eng.case, GAINS)
    v_disp = float(abs(eng.case.dispatch.v_conv[0]))
    scs = scenarios(quick)
    s: dict = {"quick": quick, "fidelity": fidelity, "controller": "ph15", "case": "paper-smib",
               "reconstruction": True, "gains": GAINS,
               "solver": {"name": "dopri5", "rtol": RTOL, "atol": ATOL},
               "variants": {v.name: v.label for v in VARIANTS},
               "units": "P MW, Q Mvar, |v| pu (0.69 kV), f Hz, i pu (6 MVA), H pu",
               "closed_form": {
                   "X_pu": cf.X, "Vg_pu": cf.Vg, "v_ref_pu": cf.v_ref, "v_ref_dispatch_pu": v_disp,
                   "delta0_deg": float(np.rad2deg(cf.delta0)),
                   "Q_net_at_v_ref_Mvar": {"2.0MW": cf.q_net(2.0), "2.5MW": cf.q_net(2.5)},
                   "tau_P_s": {"2.0MW": cf.tau_p(2.0), "2.5MW": cf.tau_p(2.5)},
                   "peak_df_Hz": {sc.name: cf.peak_df(sc) for sc in scs}},
               "scenarios": {sc.name: sc.title for sc in scs}}
    results: dict = {}
    figs: dict = {}
    t0 = time.perf_counter()
    for sc in scs:
        runs = {}
        for var in VARIANTS:
            prm = {**GAINS, **var.params}
            x0 = initial_state(eng.case, prm, var, fidelity)
            r = eng.run(f"{sc.name}-{var.name}", prm, sc.t_end, sc.events, x0)
            runs[var.name] = r
            results[f"{sc.name}/{var.name}"] = measure(r, sc, var, cf)
        figure(sc, runs, cf, out / f"fig_{sc.name}.png")
        figs[sc.name] = f"fig_{sc.name}.png"
    # the relay started at its unstable middle equilibrium s_Q = 0: decided by round-off
    prm = {**GAINS, "s_q_mode": "hysteresis"}
    r0 = eng.run("probe-hysteresis-s0", prm, scs[0].t_end, scs[0].events)
    sq = r0.state(f"{CONV}.s_Q")
    dec = np.flatnonzero(np.abs(sq) > 0.5)
    s["hysteresis_s0_zero_probe"] = {
        "scenario": scs[0].name, "relay_decided_at_s": float(r0.t[dec[0]]) if len(dec) else None,
        "relay_sign_after": float(np.sign(sq[dec[0]])) if len(dec) else None,
        "relay_sign_changes": int(np.sum(np.diff(np.sign(sq)) != 0)),
        "note": "s_Q(0) = 0 is the relay's unstable middle equilibrium (rate 1/tau): round-off decides it"}
    s["timing"] = {"runs_s": time.perf_counter() - t0}
    s["results"] = results
    s["verdicts"] = verdicts(results)
    s["figures"] = figs
    s["engine_numba_cache_errors"] = eng.cache_errors
    s["timing"]["total_s"] = time.perf_counter() - wall0
    s = _jsonable(s)
    (out / "summary.json").write_text(json.dumps(s, indent=1))
    (out / "REPORT.md").write_text(report(s))
    return s


# --------------------------------------------------------------------------- report
def _f(x, fmt="{:.4f}") -> str:
    return "—" if x is None else fmt.format(x)


def _cell(x: str) -> str:
    """A markdown table cell (pipes escaped)."""
    return x.replace("|", "\\|")


def report(s: dict) -> str:
    L: list[str] = []
    w = L.append
    cf = s["closed_form"]
    vd = s["verdicts"]
    w("# Study: the PH-based controller of reference [15] (`ph15`) on `paper-smib`\n")
    w("> **This controller is a reconstruction, not a verified implementation of [15].** The published"
      " paper of [15] (Kong, Xue, Qiao, Wang, IEEE TPEL 39(1), 2024) is not available to us; MODEL.md 3.3"
      " reconstructs it from the paper's summary (its Table I, column [15]) and the abstract of [15]. The"
      " assumptions are listed in the module docstring of `gridforming/controllers/ph15.py`"
      " (\"Assumptions (reconstruction)\"), in short: (1) only Table I / MODEL.md 3.3 is known;"
      " (2) reduced `ideal` version, the oscillator voltage v is the only state (no H_P, port input or"
      " auxiliary current loop), the energy reported is H_C alone; (3) Table I's amplitude term read as"
      " C_f dv/dt; (4) the frequency law w = w0 + ξ3 P̃ is the dVOC (κ = π/2) channel, not from Table I;"
      " (5) C_f = 0.05 pu is a placeholder (5 % reactive-power rule); (6) ε = 1 placeholder (scales H_C"
      " only); (7) instantaneous P, Q, no outer dispatch loop; (8) S_Q realized as a boundary layer"
      " (δ = 1e-4) or a hysteresis relay state (h = 1e-4, τ = 1 ms), both our choices; (9) constant gains"
      " ξ2 = ξ3 = 1.4, ξ1 = α_d / v_ref² with α_d = 5 (the dVOC mapping with the platform's dVOC defaults,"
      " not values of [15]); (10) undefined at v = 0.\n")
    w(f"Generated by `studies/ph15_smib.py`{' --quick (shorter runs)' if s['quick'] else ''}"
      f" (fidelity `{s['fidelity']}`) in {s['timing']['total_s']:.1f} s. Case `paper-smib`: one"
      f" converter (6 MVA, 0.69 kV) behind X = {cf['X_pu']:.4f} pu (L_g = 0.2 mH, SCR 1.26) to a"
      f" {cf['Vg_pu']:g} pu grid; dispatch 2 MW / 0.5 Mvar. Solver dopri5, rtol = {s['solver']['rtol']:g},"
      f" atol = {s['solver']['atol']:g}, 1 ms samples. Gains: {s['gains']}. |v| is the converter voltage"
      " (the oscillator state, behind X), in pu of 0.69 kV.\n")
    w("## Closed forms (lossless SMIB, |v| = v_ref)\n")
    w(f"- v_ref = dispatch |v| = {cf['v_ref_pu']:.6f} pu (power-flow closed form; dispatch"
      f" {cf['v_ref_dispatch_pu']:.6f}), power angle δ0 = {cf['delta0_deg']:.3f}°.")
    w(f"- Network Q at |v| = v_ref and P = P_ref: {cf['Q_net_at_v_ref_Mvar']['2.0MW']:.4f} Mvar at 2 MW,"
      f" {cf['Q_net_at_v_ref_Mvar']['2.5MW']:.4f} Mvar at 2.5 MW. With the boundary layer |v| slides to"
      " v_ref, so this (not Q_ref) is the steady-state Q.")
    w(f"- Frequency (P) loop time constant 1/(ξ3 V_g cos δ /(X v_ref)): {cf['tau_P_s']['2.0MW']:.3f} s at"
      f" 2 MW, {cf['tau_P_s']['2.5MW']:.3f} s at 2.5 MW; a checkpoint ≥ {SETTLED_AFTER_S:g} s after the"
      " last event counts as settled.")
    w("- Peak |Δf| at the event instant, ξ3 ΔP̃ / 2π: "
      + ", ".join(f"{k} {v:.4f} Hz" for k, v in cf["peak_df_Hz"].items()) + ".\n")
    w("## Verdicts\n")
    w("| claim (MODEL.md 3.3 / ph15.py) | verdict | evidence |")
    w("|---|---|---|")
    rows = (("P tracked in steady state (boundary layer): P̃ = 0 and |v| = v_ref give P = P_ref",
             "P_tracked_boundary"),
            ("Q_ref NOT tracked in steady state (boundary layer): Q is the network's Q at |v| = v_ref",
             "Q_not_tracked_boundary"),
            ("|v| slides to v_ref (boundary layer)", "v_slides_to_v_ref_boundary"),
            ("H_C never increases between events (boundary layer: dH_C/dt ≤ 0)",
             "H_C_nonincreasing_boundary"))
    for claim, key in rows:
        w(f"| {_cell(claim)} | {'yes' if vd[key] else '**no**'} | {_cell(vd[key + '_evidence'])} |")
    w(f"| H_C non-increasing with the hysteresis relay (not claimed: only while S_Q z ≤ 0) |"
      f" {'yes' if vd['H_C_nonincreasing_hysteresis'] else 'no (as expected)'} | worst relative increase"
      f" {_f(vd['H_C_hysteresis_worst_rel_increase'], '{:.2e}')} |")
    w(f"| hysteresis: P/\\|v\\|² = P_ref/v_ref² at settled checkpoints | "
      f"{'yes' if vd['P_over_v2_tracked_hysteresis'] else '**no**'} | see the table (P̃ = 0 steady state) |")
    w("")
    w("## Results\n")
    w("Checkpoint t: the end of the plateau shown (for `p_step` and `fig5_steps` the end of the 2.5 MW"
      " plateau; otherwise the end of the run). Q_net: the network's Q at |v| = v_ref, P = P_ref"
      " (closed form). ΔH/max H: the largest increase of H_C between consecutive samples inside"
      " event-free intervals, relative to max H_C (meaningless where max H_C is round-off, marked ‡).\n")
    w("| scenario | variant | t [s] | P [MW] | P_ref | Q [Mvar] | Q_ref | Q_net | \\|v\\|−v_ref [pu] |"
      " peak \\|Δf\\| [Hz] (closed form) | min \\|v\\| [pu] | max \\|i\\| [pu] | max H_C | ΔH/max H |"
      " relay switches |")
    w("|" + "---|" * 15)
    for r in s["results"].values():
        for c in r["checkpoints"]:
            if not c["primary"]:
                continue
            cfp = r["peak_df_closed_form_Hz"] if r["variant"] == "boundary" else None
            unset = "" if c["settled"] else " (unsettled)"
            w(f"| {r['scenario']} | {r['variant']} | {c['t_s']:g}{unset} | {c['P_MW']:.5f} |"
              f" {c['P_ref_MW']:g} | {c['Q_Mvar']:.5f} | {c['Q_ref_Mvar']:g} |"
              f" {c['Q_net_at_v_ref_Mvar']:.4f} |"
              f" {c['v_minus_v_ref_pu']:.2e} | {r['peak_df_Hz']:.4f}"
              f"{'' if cfp is None else f' ({cfp:.4f})'} | {r['min_v_pu']:.4f} | {r['max_i_pu']:.3f} |"
              f" {r['H_max_pu']:.2e} | {r['H_increase_rel']:.1e}{' ‡' if r['H_roundoff_only'] else ''} |"
              f" {r.get('relay_sign_changes', '—')} |")
    w("\nFinal values of the step scenarios (set-points back at 2 MW / 0.5 Mvar):\n")
    for key, r in s["results"].items():
        for c in r["checkpoints"]:
            if not c["primary"]:
                w(f"- {key}: t = {c['t_s']:g} s, P = {c['P_MW']:.5f} MW, Q = {c['Q_Mvar']:.5f} Mvar,"
                  f" |v| − v_ref = {c['v_minus_v_ref_pu']:.2e} pu")
    w("\n## Observations\n")
    res = s["results"]
    bd = res.get("sag_depth_0.8/boundary")
    if bd:
        w(f"- Boundary layer from the dispatch: Φ = 0 is invariant, so |v| stays at v_ref through every"
          f" disturbance, including the depth-0.8 sag (min |v| = {bd['min_v_pu']:.4f} pu = v_ref): the"
          f" converter voltage behaves as a stiff amplitude source and the sag shows entirely in the"
          f" current (max |i| = {bd['max_i_pu']:.2f} pu; no current limit is modelled in the `ideal`"
          " fidelity). H_C stays at round-off there, so the monotonicity check is made on the runs"
          f" started at |v| = {OFFREF_SCALE} v_ref.")
        hr = [r["H_at_first_event_rel"] for r in res.values()
              if r["variant"] == "boundary-offref" and r["H_at_first_event_rel"] is not None]
        if hr:
            w(f"- In those runs H_C has decayed to {min(hr):.1e} – {max(hr):.1e} of its start by the first"
              " event (0.5 s or 1 s), so here the check covers mainly the initial slide; the test suite"
              " (tests/test_ph15_study.py) repeats it with the P step and the sags at 0.05 / 0.1 s, while"
              " H_C is still large.")
    off = res.get("q_step/boundary-offref")
    if off:
        c = off["checkpoints"][0]
        w(f"- Started at {OFFREF_SCALE} v_ref, the amplitude slides to v_ref (|v| − v_ref ="
          f" {c['v_minus_v_ref_pu']:.1e} pu at {c['t_s']:g} s) and Q settles at the network's"
          f" {c['Q_Mvar']:.4f} Mvar although Q_ref = {c['Q_ref_Mvar']:g} Mvar.")
    ps = res.get("p_step/boundary")
    if ps:
        c = ps["checkpoints"][0]
        w(f"- P step: at the end of the 2.5 MW plateau P = {c['P_MW']:.5f} MW and Q = {c['Q_Mvar']:.4f}"
          f" Mvar (Q_ref 0.5 Mvar unchanged): the P step moves Q to the network's value at v_ref"
          f" ({c['Q_net_at_v_ref_Mvar']:.4f} Mvar).")
    f5 = res.get("fig5_steps/boundary")
    if f5:
        c = f5["checkpoints"][0]
        w(f"- Fig. 5 timing (1.5 s plateau ≈ {1.5 / cf['tau_P_s']['2.5MW']:.1f} τ_P): P reaches only"
          f" {c['P_MW']:.4f} MW by 2.499 s; the peak |Δf| is {f5['peak_df_Hz']:.4f} Hz, i.e."
          " ξ3 ΔP̃/2π with ξ3 = 1.4 (the paper reports about 0.15 Hz for its PH-LVOC controller).")
    h1, hm = res.get("p_step/hysteresis+1"), res.get("p_step/hysteresis-1")
    if h1 and hm:
        a, b = h1["checkpoints"][0], hm["checkpoints"][0]
        w(f"- Hysteresis: the decided relay holds its sign for small |Q̃| and the amplitude settles inside"
          f" the band off v_ref (in-band equilibria, ph15.py): on the 2.5 MW plateau Q = {a['Q_Mvar']:.4f}"
          f" Mvar with s_Q = +1 and {b['Q_Mvar']:.4f} Mvar with s_Q = −1, |v| − v_ref ="
          f" {a['v_minus_v_ref_pu']:.1e} / {b['v_minus_v_ref_pu']:.1e} pu; P/|v|² (not P) is tracked."
          " H_C can increase while S_Q z > 0 (inside the band), as the docstring says.")
    pr = s["hysteresis_s0_zero_probe"]
    w(f"- Relay started at s_Q = 0 (the assembler's default, its unstable middle equilibrium): decided at"
      f" t = {_f(pr['relay_decided_at_s'], '{:.3f}')} s to {_f(pr['relay_sign_after'], '{:+.0f}')} by"
      " round-off; therefore the hysteresis variants start decided (x0 with s_Q = ±1).")
    if s.get("engine_numba_cache_errors"):
        w(f"- numba cache errors caught and retried once: {s['engine_numba_cache_errors']}")
    w("\n## Figures\n")
    for name, fn in s["figures"].items():
        w(f"![{name}]({fn})\n")
    w("## Timing\n")
    w(", ".join(f"{k} {v:.1f} s" for k, v in s["timing"].items()) + "\n")
    return "\n".join(L) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Command line: run the study and print the verdicts."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(DEFAULT_OUT), help="output folder (default: %(default)s)")
    ap.add_argument("--quick", action="store_true", help="shorter runs (a few seconds)")
    ap.add_argument("--fidelity", default="ideal", choices=("ideal", "lc"),
                    help="converter model for gf.simulate (default: %(default)s; passed only if not ideal)")
    args = ap.parse_args(argv)
    try:
        s = run_study(args.out, quick=args.quick, fidelity=args.fidelity)
    except TypeError as exc:
        if args.fidelity != "ideal" and "fidelity" in str(exc):
            print(f"ph15_smib: this gridforming version does not support fidelity={args.fidelity!r}: {exc}",
                  file=sys.stderr)
            return 2
        raise
    print(f"ph15_smib study: {s['timing']['total_s']:.1f} s -> {args.out}")
    for k, v in s["verdicts"].items():
        if not k.endswith("_evidence"):
            print(f"  {k}: {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
