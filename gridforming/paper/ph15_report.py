"""The report and figures of the [15] study (``studies/ph15_smib.py``): one figure per scenario,
REPORT.md of one fidelity (:func:`report`) and of the ideal-vs-lc comparison (:func:`report_both`),
all computed from the summary dicts of :mod:`.ph15`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .common import cell, figures_and_timing, opt_fmt
from .ph15 import (
    CONV,
    F0,
    GAINS,
    OFFREF_SCALE,
    PROBE_T_MAX_S,
    SETTLED_AFTER_S,
    SPIKE_DT_S,
    SPIKE_HZ,
    SPIKE_WINDOW_S,
    TOL_H_REL,
    TOL_P2_PU,
    VARIANTS,
    ClosedForm,
    Scenario,
)


def figure(sc: Scenario, runs: dict, res: dict, cf: ClosedForm, fidelity: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(5, 1, figsize=(8.5, 11.0), sharex=True)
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
        axs[4].plot(run.t, run.signal("i_conv", CONV), **kw)
    t_end = sc.t_end
    ts = [r[0] for r in sc.refs] + [t_end]
    tr = np.repeat(ts, 2)[1:-1]
    axs[0].plot(tr, np.repeat([r[1] for r in sc.refs], 2), "k--", lw=0.9, label="P_ref")
    axs[1].plot(tr, np.repeat([r[2] for r in sc.refs], 2), "k--", lw=0.9, label="Q_ref")
    qn = [cf.q_net(r[1]) for r in sc.refs]
    axs[1].plot(tr, np.repeat(qn, 2), color="0.5", ls="-.", lw=0.9,
                label="network Q at |v| = v_ref, P = P_ref")
    axs[2].axhline(cf.v_ref, color="k", ls="--", lw=0.9, label="v_ref")
    if fidelity != "ideal":  # the event spikes (tens to hundreds of Hz, ~1-2 ms) would hide the rest
        lim = 1.5 * max(res[n]["peak_df_after_5ms_Hz"] for n in runs)
        axs[3].set_ylim(-lim, lim)
        axs[3].text(0.01, 0.95, "clipped: spikes right after the events (see REPORT.md)",
                    transform=axs[3].transAxes, fontsize=7, va="top")
    for ax, lab in zip(axs, ("P [MW]", "Q [Mvar]", "|v| [pu]", "Δf [Hz]",
                             "|i_conv| [pu]" if fidelity != "ideal" else "|i| [pu]")):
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
    fig.suptitle(f"[15] (ph15, reconstruction) on paper-smib, fidelity {fidelity}: {sc.title}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --------------------------------------------------------------------------- report
def _hyst_verdict(vd: dict) -> str:
    if vd["P_over_v2_tracked_hysteresis"]:
        return "yes"
    if (vd["P_over_v2_tracked_hysteresis_relay_holding"]
            and vd["P_over_v2_hysteresis_relay_cycling_checkpoints"]):
        return "**no** where the relay cycles; yes where it holds"
    return "**no**"


def _yes(v) -> str:
    return "not claimed (finding)" if v is None else ("yes" if v else "**no**")


RECON = ("> **This controller is a reconstruction, not a verified implementation of [15].** The published"
         " paper of [15] (Kong, Xue, Qiao, Wang, IEEE TPEL 39(1), 2024) is not available to us;"
         " docs/model.md 3.3 reconstructs it from the paper's summary (its Table I, column [15]) and"
         " the abstract of [15]. The"
         " assumptions are listed in the module docstring of `gridforming/controllers/ph15.py`"
         " (\"Assumptions (reconstruction)\"), in short: (1) only Table I / docs/model.md 3.3 is known;"
         " (2) reduced `ideal` version, the oscillator voltage v is the only state; at `lc` the auxiliary"
         " current loop of docs/model.md 3.3 is a PI inductor-current controller with capacitor-voltage"
         " feed-forward ([15]'s own is unknown); no H_P or port input, the energy reported is H_C alone;"
         " (3) Table I's amplitude term read as C_f dv/dt; (4) the frequency law w = w0 + ξ3 P̃ is the dVOC"
         " (κ = π/2) channel, not from Table I; (5) C_f = 0.05 pu is a placeholder (5 % reactive-power"
         " rule) at `ideal`, the filter's b_f at `lc`; (6) ε = 1 placeholder (scales H_C only);"
         " (7) instantaneous P, Q, no outer dispatch loop; (8) S_Q realized as a boundary layer"
         " (δ = 1e-4) or a hysteresis relay state (h = 1e-4, τ = 1 ms), both our choices; (9) constant gains"
         " ξ2 = ξ3 = 1.4, ξ1 = α_d / v_ref² with α_d = 5 (the dVOC mapping with the platform's dVOC defaults,"
         " not values of [15]); (10) undefined at v = 0.\n")


def report(s: dict) -> str:
    L: list[str] = []
    w = L.append
    cf = s["closed_form"]
    vd = s["verdicts"]
    lc = s["fidelity"] != "ideal"
    sv = s["solver"]
    w("# Study: the PH-based controller of reference [15] (`ph15`) on `paper-smib`,"
      f" fidelity `{s['fidelity']}`\n")
    w(RECON)
    w(f"Generated by `studies/ph15_smib.py`{' --quick (shorter runs)' if s['quick'] else ''}"
      f" (fidelity `{s['fidelity']}`) in {s['timing']['total_s']:.1f} s. Case `paper-smib`: one"
      f" converter (6 MVA, 0.69 kV) behind X = {cf['X_pu']:.4f} pu (L_g = 0.2 mH, SCR 1.26) to a"
      f" {cf['Vg_pu']:g} pu grid; dispatch 2 MW / 0.5 Mvar. Solver {sv['name']}, rtol = {sv['rtol']:g},"
      f" atol = {sv['atol']:g}, 1 ms samples (spike probes {SPIKE_DT_S * 1e6:g} µs). Gains passed:"
      f" {s['gains']}; C_f in effect: {s['C_f_effective_pu']:g} pu. |v| is the"
      + (" capacitor voltage (the oscillator state, behind X)" if lc else
         " converter voltage (the oscillator state, behind X)") + ", in pu of 0.69 kV.\n")
    if lc:
        inn = s.get("inner", {})
        ic_pk = max([e["i_conv_max_window_pu"] for sp in s["spikes"].values() for e in sp["events"]]
                    + [r["max_i_conv_pu"] for r in s["results"].values()], default=None)
        r_ = s["C_f_effective_pu"] / GAINS["C_f"]
        w("## The `lc` fidelity\n")
        w(f"- States per converter: {', '.join(inn.get('state_names', []))}. The capacitor voltage is the"
          " oscillator state; the auxiliary current loop (PI on the inductor current, capacitor-voltage"
          " feed-forward) tracks i_L* = i_o + j b_f v + (b_f/w0)·(desired dv/dt). Nothing corrects v"
          " towards the law's trajectory, so the current-tracking error integrates into v.")
        w(f"- C_f = b_f = {s['C_f_effective_pu']:g} pu (Pogaku 2007), not the {GAINS['C_f']:g} pu passed and"
          " used"
          f" at `ideal`: a factor {r_:.2f}. It scales Φ = C_f(|v|² − v_ref²)/2 by {r_:.2f} and H_C by"
          f" {r_**2:.1f}; at fixed δ = h = {GAINS['delta']:g} the boundary layer / hysteresis band is"
          f" {r_:.2f}× narrower in |v|² − v_ref² (edge at |Q̃| = 0.1 pu:"
          f" {cf['boundary_layer_dv2_at_Qtil_0.1']:.4f} instead of"
          f" {2 * GAINS['delta'] / (GAINS['C_f'] * 0.1):.4f})"
          f" and the in-band radial rate ξ2 Q̃² C_f v_ref²/δ is {r_:.2f}× larger. H_C at the off-reference"
          f" start: {cf['H_C_at_offref_start_pu']:.3e} pu.")
        w("- Current limit: the runs use the default limiter \"none\""
          f" (i_max = {inn.get('i_max_pu', 1.2):g} pu"
          " only normalizes i_ratio); `limiter=\"saturation\"` would saturate i_L* circularly at i_max"
          " (virtual impedance is not available for ph15 at `lc`). max |i_conv| is in the tables;"
          + (f" the largest value, including the 10 µs spike probes, is {ic_pk:.3f} pu ="
             f" {ic_pk / inn.get('i_max_pu', 1.2):.2f} i_max"
             + (", so the saturation would not act in these scenarios." if ic_pk < inn.get("i_max_pu", 1.2)
                else ".") if ic_pk is not None else ""))
        sc_ = s.get("solver_check")
        if sc_:
            d = sc_["max_abs_diff"]
            w(f"- Solver: {sv['name']} (lc is stiff: filter and current loop at 1e3–1e4 1/s)."
              " Cross-check against"
              f" dopri5 at the same tolerances on {sc_['scenario']} (boundary, 0–1 s, 0.1 ms samples): max"
              f" differences |v| {d['v']:.1e} pu, P {d['P']:.1e} MW, Q {d['Q']:.1e} Mvar, Δf {d['f']:.1e} Hz,"
              f" |i_conv| {d['i_conv']:.1e} pu ({sc_['accepted_steps'][sv['name']]} vs"
              f" {sc_['accepted_steps']['dopri5']} accepted steps, wall {sc_['wall_s'][sv['name']]:.2f} s vs"
              f" {sc_['wall_s']['dopri5']:.2f} s).")
        w("- The closed forms below are those of the ideal law; the `lc` port equilibrium equals the"
          " ideal one (gridforming/inner.py), so they hold for its steady states and slow dynamics.\n")
    w("## Closed forms (lossless SMIB, |v| = v_ref, ideal law)\n")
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
    w("| claim (docs/model.md 3.3 / ph15.py) | verdict | evidence |")
    w("|---|---|---|")
    rows = (("P tracked in steady state (boundary layer): P̃ = 0 and |v| = v_ref give P = P_ref",
             "P_tracked_boundary"),
            ("Q_ref NOT tracked in steady state (boundary layer): Q is the network's Q at |v| = v_ref",
             "Q_not_tracked_boundary"),
            ("|v| slides to v_ref (boundary layer)", "v_slides_to_v_ref_boundary"),
            ("H_C never increases between events (boundary layer: dH_C/dt ≤ 0 for the ideal law)",
             "H_C_nonincreasing_boundary"))
    for claim, key in rows:
        w(f"| {cell(claim)} | {_yes(vd[key])} | {cell(vd[key + '_evidence'])} |")
    w(f"| H_C non-increasing with the hysteresis relay (not claimed: only while S_Q z ≤ 0) |"
      f" {'yes' if vd['H_C_nonincreasing_hysteresis'] else 'no (as expected)'} | worst relative increase"
      f" {opt_fmt(vd['H_C_hysteresis_worst_rel_increase'], '{:.2e}')} |")
    w(f"| hysteresis: P/\\|v\\|² = P_ref/v_ref² at settled checkpoints (P̃ = 0 steady state) | "
      f"{_hyst_verdict(vd)} | {cell(vd['P_over_v2_tracked_hysteresis_evidence'])} |")
    w("")
    w("## Results\n")
    w("Checkpoint t: the end of the plateau shown (for `p_step` and `fig5_steps` the end of the 2.5 MW"
      " plateau; otherwise the end of the run). Q_net: the network's Q at |v| = v_ref, P = P_ref"
      " (closed form). Peak |Δf|: over the run / after the first 5 ms following each event (closed"
      " form of the ideal law at the event instant). ΔH/max H: the largest increase of H_C between"
      " consecutive samples inside event-free intervals [t_event, t_next), relative to max H_C"
      " (meaningless where max H_C is round-off, marked ‡).\n")
    w("| scenario | variant | t [s] | P [MW] | P_ref | Q [Mvar] | Q_ref | Q_net | \\|v\\|−v_ref [pu] |"
      " peak \\|Δf\\| [Hz] | after 5 ms (closed form) | min \\|v\\| [pu] | max \\|i\\| [pu] |"
      " max \\|i_conv\\| [pu] | max H_C | ΔH/max H | relay switches |")
    w("|" + "---|" * 17)
    for r in s["results"].values():
        for c in r["checkpoints"]:
            if not c["primary"]:
                continue
            cfp = r["peak_df_closed_form_Hz"] if r["variant"] == "boundary" else None
            unset = "" if c["settled"] else " (unsettled)"
            w(f"| {r['scenario']} | {r['variant']} | {c['t_s']:g}{unset} | {c['P_MW']:.5f} |"
              f" {c['P_ref_MW']:g} | {c['Q_Mvar']:.5f} | {c['Q_ref_Mvar']:g} |"
              f" {c['Q_net_at_v_ref_Mvar']:.4f} |"
              f" {c['v_minus_v_ref_pu']:.2e} | {r['peak_df_Hz']:.4g} | {r['peak_df_after_5ms_Hz']:.4f}"
              f"{'' if cfp is None else f' ({cfp:.4f})'} | {r['min_v_pu']:.4f} | {r['max_i_pu']:.3f} |"
              f" {r['max_i_conv_pu']:.3f} |"
              f" {r['H_max_pu']:.2e} | {r['H_increase_rel']:.1e}{' ‡' if r['H_roundoff_only'] else ''} |"
              f" {r.get('relay_sign_changes', '—')} |")
    w("\nFinal values of the step scenarios (set-points back at 2 MW / 0.5 Mvar):\n")
    for key, r in s["results"].items():
        for c in r["checkpoints"]:
            if not c["primary"]:
                w(f"- {key}: t = {c['t_s']:g} s, P = {c['P_MW']:.5f} MW, Q = {c['Q_Mvar']:.5f} Mvar,"
                  f" |v| − v_ref = {c['v_minus_v_ref_pu']:.2e} pu")
    w("\n## Frequency right after the events (spike probes)\n")
    w(f"Boundary variant from the dispatch, sampled every {SPIKE_DT_S * 1e6:g} µs, events up to"
      f" {PROBE_T_MAX_S:g} s. Δf = d(arg v)/dt − f0. Spike duration: from the event to the first sample"
      f" after which |Δf| stays ≤ {SPIKE_HZ:g} Hz (window {SPIKE_WINDOW_S * 1e3:g} ms or up to the next"
      " event).\n")
    w("| scenario | event t [s] | peak \\|Δf\\| first 5 ms [Hz] | at t [s] | duration \\|Δf\\| > 1 Hz [ms] |"
      " peak \\|Δf\\| 5 ms – window end [Hz] | closed form (ideal law) [Hz] | angle change / max excursion"
      " in 5 ms [°] | \\|v\\| range in 5 ms [pu] | H_C at event → max in window [pu] |")
    w("|---|---|---|---|---|---|---|---|---|---|")
    for name, sp in s["spikes"].items():
        for e in sp["events"]:
            w(f"| {name} | {e['t_event_s']:g} | {e['peak_df_first_5ms_Hz']:.4g} | {e['t_peak_s']:.5f} |"
              f" {e['spike_duration_s'] * 1e3:.2f} | {opt_fmt(e['peak_df_5ms_to_window_end_Hz'])} |"
              f" {sp['closed_form_peak_df_Hz']:.4f} | {e['angle_change_first_5ms_deg']:+.3f} /"
              f" {e['max_abs_angle_excursion_first_5ms_deg']:.3f} | {e['v_range_first_5ms_pu'][0]:.4f} –"
              f" {e['v_range_first_5ms_pu'][1]:.4f} | {e['H_at_event_pu']:.1e} →"
              f" {e['H_max_window_pu']:.1e} |")
    w("\n## Observations\n")
    res = s["results"]
    bd = res.get("sag_depth_0.8/boundary")
    spk = [(n, e) for n, sp in s["spikes"].items() for e in sp["events"]]
    if lc and spk:
        big = max(spk, key=lambda ne: ne[1]["peak_df_first_5ms_Hz"])
        dmax = max(spk, key=lambda ne: ne[1]["spike_duration_s"])
        grid = [(n, e) for n, e in spk if n.startswith(("sag", "phase"))]
        big_ang = max(e["max_abs_angle_excursion_first_5ms_deg"] for _, e in spk)
        net_ang = big[1]["angle_change_first_5ms_deg"]
        w(f"- Frequency spikes at the grid events: the capacitor voltage is a state, so when the grid"
          " steps the port current jumps and, until the current loop has moved i_L, the difference flows"
          " into the capacitor: v (and its angle) moves within about 1 ms. The largest spike is"
          f" {big[1]['peak_df_first_5ms_Hz']:.1f} Hz ({big[0]}, t = {big[1]['t_event_s']:g} s, at the first"
          f" post-event sample); |Δf| > {SPIKE_HZ:g} Hz lasts at most"
          f" {dmax[1]['spike_duration_s'] * 1e3:.2f} ms"
          f" ({dmax[0]}, t = {dmax[1]['t_event_s']:g} s)"
          + (f"; at the grid events the durations are {min(e['spike_duration_s'] for _, e in grid) * 1e3:.2f}"
             f" – {max(e['spike_duration_s'] for _, e in grid) * 1e3:.2f} ms" if grid else "")
          + f". The capacitor-voltage angle moves by at most {big_ang:.2f}° in the first 5 ms (net"
            f" {net_ang:+.2f}° at the largest spike). After the first 5 ms the peak |Δf| is that of the"
            " outer law (tables above; compare the closed form). The spikes are this fast phase transient"
            " of v, which d(arg v)/dt shows; the outer law's frequency w0 + ξ3 P̃ does not spike.")
        ps = s["spikes"].get("p_step")
        if ps:
            e = ps["events"][0]
            w(f"- Set-point steps move no port quantity instantly: at the P step |Δf| rises from 0 within"
              f" {1e3 * (e['t_peak_s'] - e['t_event_s']):.2f} ms to {e['peak_df_first_5ms_Hz']:.4f} Hz"
              " (closed form of the"
              f" ideal law {ps['closed_form_peak_df_Hz']:.4f} Hz, reached there at the step instant).")
    if bd:
        if not lc:
            w(f"- Boundary layer from the dispatch: Φ = 0 is invariant, so |v| stays at v_ref through every"
              f" disturbance, including the depth-0.8 sag (min |v| = {bd['min_v_pu']:.4f} pu = v_ref): the"
              f" converter voltage behaves as a stiff amplitude source and the sag shows entirely in the"
              f" current (max |i| = {bd['max_i_pu']:.2f} pu). No current limiter acts in these runs (default"
              " limiter \"none\"; the options are `limiter=\"virtual-impedance\"` at `ideal` and"
              " `limiter=\"saturation\"` of the inductor-current reference at `lc`). H_C stays at round-off"
              f" there, so the monotonicity check is made on the runs started at |v| = {OFFREF_SCALE} v_ref.")
        else:
            sp_ = s["spikes"].get("sag_depth_0.8", {}).get("events", [])
            sag_v = ([min(e["v_range_first_5ms_pu"][0] for e in sp_),
                      max(e["v_range_first_5ms_pu"][1] for e in sp_)] if sp_ else None)
            w(f"- Boundary layer from the dispatch: at `lc` Φ = 0 is no longer invariant, because the current"
              f" loop realizes dv/dt only approximately: in the depth-0.8 sag |v| ranges over"
              f" {bd['min_v_pu']:.4f} – {bd['max_v_pu']:.4f} pu at 1 ms samples"
              + (f" ({sag_v[0]:.4f} – {sag_v[1]:.4f} pu in the 10 µs probe)" if sag_v else "")
              + f" (v_ref = {cf['v_ref_pu']:.4f}) before sliding back; max |i| = {bd['max_i_pu']:.2f} pu at"
              f" the port, max |i_conv| = {bd['max_i_conv_pu']:.2f} pu"
              f" at the bridge (no limiter in these runs; `limiter=\"saturation\"` caps i_L* at i_max,"
              f" i_ratio max {bd['max_i_ratio']:.2f}). H_C therefore rises above round-off at the events"
              " also in the dispatch-start runs.")
        hr = [r["H_at_first_event_rel"] for r in res.values()
              if r["variant"] == "boundary-offref" and r["H_at_first_event_rel"] is not None]
        if hr and not lc:
            w(f"- In those runs H_C has decayed to {min(hr):.1e} – {max(hr):.1e} of its start by the first"
              " event (0.5 s or 1 s), so here the check covers mainly the initial slide; the test suite"
              " (tests/test_ph15_study.py) repeats it with the P step and the sags at 0.05 / 0.1 s, while"
              " H_C is still large.")
    if lc:
        offr = [r for r in res.values() if r["variant"] == "boundary-offref"]
        if offr:
            wr = max(offr, key=lambda r: r["H_increase_rel"])
            hp = max(spk, key=lambda ne: ne[1]["H_max_window_pu"]) if spk else None
            w("- H_C (a finding, not a failed claim: dH_C/dt ≤ 0 is a property of the ideal law). In the runs"
              f" started at {OFFREF_SCALE} v_ref (H_C(0) = {cf['H_C_at_offref_start_pu']:.2e} pu) the worst"
              f" increase between consecutive 1 ms samples inside event-free intervals is"
              f" {wr['H_increase_rel']:.2e} of max H_C ({wr['scenario']}; {wr['H_increase_abs_pu']:.2e} pu)"
              f" (ideal law: round-off, ≤ {TOL_H_REL:g}). The increases occur right after the grid events,"
              " where the current-tracking error pushes |v| off v_ref; afterwards the slide back brings"
              " H_C down again (final |v| − v_ref in the tables). From the dispatch H_C starts at round-off"
              " and rises at the events (relative increase ≈ 1 of its own max, so only the absolute values"
              " mean something there)."
              + (f" Resolved at 10 µs (spike probes) H_C peaks at {hp[1]['H_max_window_pu']:.2e} pu within"
                 f" {SPIKE_WINDOW_S * 1e3:g} ms of an event ({hp[0]}, t = {hp[1]['t_event_s']:g} s),"
                 f" {hp[1]['H_max_window_pu'] / cf['H_C_at_offref_start_pu']:.2f} of H_C at the off-reference"
                 " start; the 1 ms samples miss that peak." if hp else ""))
    # one observation per run, from its first checkpoint (r: the run's results, c: the checkpoint)
    first_checkpoint = (
        ("q_step/boundary-offref", lambda r, c: (
            f"- Started at {OFFREF_SCALE} v_ref, the amplitude slides to v_ref (|v| − v_ref ="
            f" {c['v_minus_v_ref_pu']:.1e} pu at {c['t_s']:g} s) and Q settles at the network's"
            f" {c['Q_Mvar']:.4f} Mvar although Q_ref = {c['Q_ref_Mvar']:g} Mvar.")),
        ("p_step/boundary", lambda r, c: (
            f"- P step: at the end of the 2.5 MW plateau P = {c['P_MW']:.5f} MW and Q = {c['Q_Mvar']:.4f}"
            f" Mvar (Q_ref 0.5 Mvar unchanged): the P step moves Q to the network's value at v_ref"
            f" ({c['Q_net_at_v_ref_Mvar']:.4f} Mvar).")),
        ("fig5_steps/boundary", lambda r, c: (
            f"- Fig. 5 timing (1.5 s plateau ≈ {1.5 / cf['tau_P_s']['2.5MW']:.1f} τ_P): P reaches only"
            f" {c['P_MW']:.4f} MW by 2.499 s; the peak |Δf| is {r['peak_df_Hz']:.4f} Hz"
            f" ({r['peak_df_after_5ms_Hz']:.4f} Hz after the first 5 ms), about ξ3 ΔP̃/2π with ξ3 = 1.4"
            " (the paper reports about 0.15 Hz for its PH-LVOC controller).")),
    )
    for key, note in first_checkpoint:
        if res.get(key):
            w(note(res[key], res[key]["checkpoints"][0]))
    h1, hm = res.get("p_step/hysteresis+1"), res.get("p_step/hysteresis-1")
    if h1 and hm:
        a, b = h1["checkpoints"][0], hm["checkpoints"][0]
        w(f"- Hysteresis: the decided relay holds its sign for small |Q̃| and the amplitude settles inside"
          f" the band off v_ref (in-band equilibria, ph15.py): on the 2.5 MW plateau Q = {a['Q_Mvar']:.4f}"
          f" Mvar with s_Q = +1 and {b['Q_Mvar']:.4f} Mvar with s_Q = −1, |v| − v_ref ="
          f" {a['v_minus_v_ref_pu']:.1e} / {b['v_minus_v_ref_pu']:.1e} pu; P/|v|² (not P) is tracked:"
          f" {vd['P_over_v2_tracked_hysteresis_evidence']}."
          " H_C can increase while S_Q z > 0 (inside the band), as the docstring says.")
        for key in ("q_step/hysteresis+1",):
            r = res.get(key)
            c = next((c for c in r["checkpoints"] if c["primary"]), None) if r else None
            if c and "inband_ratio" in c:
                cyc = c["relay_switches_last_1s"] > 0
                w(f"- Hysteresis in `q_step` (Q_ref 0): ξ2 Q̃² C_f/(2 ξ1 h) = {c['inband_ratio']:.2f} at the"
                  f" boundary-layer equilibrium (C_f = {s['C_f_effective_pu']:g} pu): "
                  + (f"> 1, no in-band equilibrium, the relay limit-cycles ({c['relay_switches_last_1s']}"
                     f" switches in the last second, i.e. ≈ {c['relay_switches_last_1s'] / 2:g} Hz;"
                     " closed form"
                     f" f_sw ≈ {c['f_sw_closed_form_Hz']:.1f} Hz), so P/|v|² oscillates about its reference"
                     f" (mean error over the last 1 s {c['P_over_v2_err_mean_last_1s_pu']:.1e} pu,"
                     " instantaneous"
                     f" {c['P_over_v2_err_pu']:.1e} pu)." if cyc else
                     f"< 1, the relay holds its sign (in-band equilibrium, |v| − v_ref ="
                     f" {c['v_minus_v_ref_pu']:.1e} pu)."))
    pr = s["hysteresis_s0_zero_probe"]
    w(f"- Relay started at s_Q = 0 (the assembler's default, its unstable middle equilibrium): decided at"
      f" t = {opt_fmt(pr['relay_decided_at_s'], '{:.3f}')} s to"
      f" {opt_fmt(pr['relay_sign_after'], '{:+.0f}')} by"
      " round-off; therefore the hysteresis variants start decided (x0 with s_Q = ±1).")
    if s.get("engine_numba_cache_errors"):
        w(f"- numba cache errors caught and retried once: {s['engine_numba_cache_errors']}")
    w("")
    return "\n".join(L + figures_and_timing(s)) + "\n"


def report_both(s: dict, subs: dict) -> str:
    L: list[str] = []
    w = L.append
    w("# Study: the PH-based controller of reference [15] (`ph15`) on `paper-smib`: `ideal` vs `lc`\n")
    w(RECON)
    fi, fl = s["fidelities"]["ideal"], s["fidelities"]["lc"]
    w(f"Generated by `studies/ph15_smib.py --fidelity both`{' --quick' if s['quick'] else ''} in"
      f" {s['timing']['total_s']:.1f} s. Full reports: [ideal/REPORT.md](ideal/REPORT.md) (solver"
      f" {fi['solver']['name']}), [lc/REPORT.md](lc/REPORT.md) (solver {fl['solver']['name']}); both with"
      f" rtol = {fi['solver']['rtol']:g}, atol = {fi['solver']['atol']:g}. C_f in effect:"
      f" {fi['C_f_effective_pu']:g} pu (ideal, placeholder) vs {fl['C_f_effective_pu']:g} pu (lc: the"
      f" filter's b_f), so Φ, δ- and h-relative amplitude scales and H_C differ between the columns"
      f" (H_C × {(fl['C_f_effective_pu'] / fi['C_f_effective_pu'])**2:.1f}).\n")
    w("## Comparison (boundary variant from the dispatch)\n")
    w("Checkpoint: the end of the 2.5 MW plateau (`p_step`, `fig5_steps`) or of the run. Peak |Δf| after"
      " 5 ms: excluding the first 5 ms after each event (the `lc` spikes, last column: the longest"
      f" |Δf| > {SPIKE_HZ:g} Hz from the spike probe). max |i_conv|: the bridge current (at ideal the"
      " port current).\n")
    w("| scenario | t [s] | P [MW] ideal / lc | Q [Mvar] ideal / lc | \\|v\\|−v_ref [pu] ideal / lc |"
      " peak \\|Δf\\| after 5 ms [Hz] ideal / lc | max \\|i_conv\\| [pu] ideal / lc |"
      " lc: peak \\|Δf\\| [Hz] / spike > 1 Hz [ms] |")
    w("|---|---|---|---|---|---|---|---|")
    for row in s["comparison"]:
        a, b = row["ideal"], row["lc"]
        w(f"| {row['scenario']} | {a['t_s']:g} | {a['P_MW']:.5f} / {b['P_MW']:.5f} |"
          f" {a['Q_Mvar']:.5f} / {b['Q_Mvar']:.5f} |"
          f" {a['v_minus_v_ref_pu']:.1e} / {b['v_minus_v_ref_pu']:.1e} |"
          f" {a['peak_df_after_5ms_Hz']:.4f} / {b['peak_df_after_5ms_Hz']:.4f} |"
          f" {a['max_i_conv_pu']:.3f} / {b['max_i_conv_pu']:.3f} |"
          f" {b['peak_df_Hz']:.3g} / {b['max_spike_duration_s'] * 1e3:.2f} |")
    w("\n## Verdicts\n")
    w("| claim | ideal | lc |")
    w("|---|---|---|")
    for key, lab in (("P_tracked_boundary", "P tracked (boundary layer)"),
                     ("Q_not_tracked_boundary", "Q_ref not tracked (boundary layer)"),
                     ("v_slides_to_v_ref_boundary", "|v| slides to v_ref (boundary layer)"),
                     ("H_C_nonincreasing_boundary", "H_C non-increasing (boundary layer; claimed for the"
                      " ideal law only)")):
        w(f"| {cell(lab)} | {_yes(fi['verdicts'][key])} | {_yes(fl['verdicts'][key])} |")
    w(f"| H_C: worst relative increase between 1 ms samples, runs from {OFFREF_SCALE} v_ref (tol"
      f" {TOL_H_REL:g} for the ideal law) |"
      f" {opt_fmt(fi['verdicts']['H_C_offref_worst_rel_increase'], '{:.2e}')} |"
      f" {opt_fmt(fl['verdicts']['H_C_offref_worst_rel_increase'], '{:.2e}')} |")
    w(f"| hysteresis: P/\\|v\\|² tracked | {_hyst_verdict(fi['verdicts'])} |"
      f" {_hyst_verdict(fl['verdicts'])} |")
    w(f"| hysteresis: max \\|P/\\|v\\|² − P_ref/v_ref²\\| [pu], all settled / relay holding (tol"
      f" {TOL_P2_PU:.2e}) |"
      f" {opt_fmt(fi['verdicts']['P_over_v2_hysteresis_max_err_pu'], '{:.2e}')} /"
      f" {opt_fmt(fi['verdicts']['P_over_v2_hysteresis_max_err_relay_holding_pu'], '{:.2e}')} |"
      f" {opt_fmt(fl['verdicts']['P_over_v2_hysteresis_max_err_pu'], '{:.2e}')} /"
      f" {opt_fmt(fl['verdicts']['P_over_v2_hysteresis_max_err_relay_holding_pu'], '{:.2e}')} |")
    qi = subs["ideal"]["results"].get("q_step/hysteresis+1")
    ql = subs["lc"]["results"].get("q_step/hysteresis+1")
    if qi and ql:
        ci, cl = qi["checkpoints"][0], ql["checkpoints"][0]
        w(f"| hysteresis in q_step: ξ2 Q̃² C_f/(2 ξ1 h) (> 1: no in-band equilibrium) / relay switches in"
          f" the last 1 s | {ci['inband_ratio']:.2f} / {ci['relay_switches_last_1s']} |"
          f" {cl['inband_ratio']:.2f} / {cl['relay_switches_last_1s']} |")
    w("")
    w("## Timing\n")
    w(", ".join(f"{fid} {sub['timing']['total_s']:.1f} s" for fid, sub in subs.items())
      + f", total {s['timing']['total_s']:.1f} s\n")
    return "\n".join(L) + "\n"
