"""The computed report of the Section IV reproduction (``studies/paper_smib.py``): the numbers table,
each claim of the paper with a verdict computed from the evidence it cites, REPORT.md and the
figures (Figs. 1-7).  Everything but the figures is a function of the summary dict alone.
"""

from __future__ import annotations

import numpy as np

from ..analysis import plots
from .common import figures_and_timing, table_row
from .smib import (
    ALPHA_DESIGN,
    ALPHA_SUPER,
    ATOL,
    FIG4_STARTS_KV,
    FIG5_TARGETS,
    FIG5_TOL_MW,
    FIG5_TOL_V_KV,
    GAINS,
    INFLOW_REACH,
    LAMBDA_D,
    OMEGA_MAX,
    PAPER,
    PEAK_DF_TOL_HZ,
    RTOL,
    V_B,
    alpha_key,
    cfmt,
)


def numbers(s: dict) -> list[dict]:
    """Rows (quantity, paper, reproduced, match, tolerance, note) of the numbers table."""
    rows = []

    def row(q, paper, ours, tol, fmt="{:.5f}", note=""):
        ok = None if paper is None else abs(ours - paper) <= tol
        rows.append({"quantity": q, "paper": "—" if paper is None else f"{paper:g}",
                     "reproduced": fmt.format(ours),
                     "match": "—" if ok is None else ("yes" if ok else "**no**"),
                     "tolerance": "—" if tol is None else f"± {tol:g}", "note": note})

    det = s["alpha_cr_detail"]
    row("Re v_h [kV]", PAPER["v_h"][0], s["v_h_kV"][0], 5e-4)
    row("Im v_h [kV]", PAPER["v_h"][1], s["v_h_kV"][1], 5e-4)
    row("Re v_l [kV]", PAPER["v_l"][0], s["v_l_kV"][0], 5e-4,
        note="FLAG: the exact low root is 0.00255 kV (rounds to 0.003); the paper's 0.002 "
        "looks truncated")
    row("Im v_l [kV]", PAPER["v_l"][1], s["v_l_kV"][1], 5e-4)
    row("ρ_h* = |v_h| [kV]", PAPER["rho_h"], s["rho_h_kV"], 5e-4)
    row("SCR = Z_b / X", PAPER["scr"], s["scr"], 5e-3, "{:.4f}")
    lo, hi = det["census_bracket_kVMW"]
    row("α_cr [kV²/MW²] (bifurcation system, eqs. 28-29)", PAPER["alpha_cr"], s["alpha_cr_kVMW"], 5e-5,
        "{:.6f}", note=f"census: 1 point just below, 3 just above; bracket [{lo:.7f}, {hi:.7f}]")
    row("α_cr [pu on 6 MVA / 0.69 kV]", None, s["alpha_cr_pu"], None, "{:.4f}",
        note=f"converted; computed directly on the pu model: {s['alpha_cr_pu_direct']:.4f} "
        "(docs/model.md: about 4.06)")
    row("α_0 = ρ_h* X / (V_g |S_ref|) [kV²/MW²] (not in the paper)", None, s["alpha_0_kVMW"], None,
        "{:.5f}", note=f"= {s['alpha_0_pu']:.4f} pu; below it a saddle exists (uniqueness fails)")
    row("peak |Δf| in the step test [Hz]", PAPER["peak_df_Hz"], s["step_peak_df_Hz"], PEAK_DF_TOL_HZ,
        "{:.4f}",
        note="paper: 'approximately 0.15 Hz'; tolerance 20 %; see the frequency hypotheses")
    for a, paper, want in ((ALPHA_DESIGN, "target only", ["minimum"]),
                           (ALPHA_SUPER, "target, low-voltage minimum, saddle",
                            ["minimum", "minimum", "saddle"])):
        kinds = [p["kind"] for p in s["stationary_points"][alpha_key(a)]]
        rows.append({"quantity": f"stationary points at α = {a:g}", "paper": paper,
                     "reproduced": ", ".join(kinds),
                     "match": "yes" if sorted(kinds) == want else "**no**",
                     "tolerance": "exact census", "note": ""})
    return rows


def _claim(claim: str, verdict: str, *evidence: str) -> dict:
    return {"claim": claim, "verdict": verdict, "evidence": " ".join(evidence)}


def _invariance_claim(oi: dict | None, a0: float) -> dict:
    """Sec. III-E forward invariance, judged from |c| against rho_h* near 0 at alpha = 0.04 (the
    field's direction there) and from the probe of the inflow curve (its min |v| against
    INFLOW_REACH rho_h*)."""
    claim = "Sec. III-E: D = R²∖{0} is forward invariant (the field points outward near the origin)"
    if oi is None:
        return _claim(claim, "reproduced", f"At α = {ALPHA_DESIGN:g} no initial point reaching v = 0 was",
                      "found (the field points outwards near 0).")
    inward = oi["c_norm_kV"] > oi["rho_ref_kV"]
    reached = oi["probe_min_abs_v_kV"] < INFLOW_REACH * oi["rho_ref_kV"]
    if inward and reached:
        verdict = "not reproduced (for α > α_0" + (f", incl. {ALPHA_DESIGN:g})" if ALPHA_DESIGN > a0 else ")")
    elif not inward and not reached:
        verdict = "reproduced"
    else:
        verdict = "unclear (the field's direction and the probe disagree)"
    return _claim(
        claim, verdict,
        f"Near 0, ∇H → c − ρ_h* v̂ with |c| = αV_g|S_ref|/X = {oi['c_norm_kV']:.4f} kV",
        f"{'>' if inward else '≤'} ρ_h* = {oi['rho_ref_kV']:.4f} kV at α = {ALPHA_DESIGN:g}, so the field",
        f"points {'inwards' if inward else 'outwards'} along v̂ = c/|c|: a curve of initial points (from",
        f"{cfmt(oi['curve_start_kV'], 3)} kV to 0, dotted in fig4b)",
        "reaches" if reached else "does not reach",
        "v = 0, where the field is undefined, in finite time (a probe from its middle gets to",
        f"|v| = {oi['probe_min_abs_v_kV']:.1e} kV {'<' if reached else '≥'} {INFLOW_REACH:g} ρ_h*,",
        f"limited by the integrator). Outward pointing holds only for α < α_0 = {a0:.5f}, where",
        "uniqueness fails: no α has both.")


def _eq30_claim(e: dict) -> dict:
    """Eq. (30), judged from the decay checks of the design (analysis and engine) and from the
    paper's gains against the bounds eta >= eta_min and 0 < k < k_max(eta)."""
    pg = e["paper_gains"]
    da, de = e["decay_check_analysis"], e["decay_check_engine"]
    design_ok = bool(da["design"]["passes"] and de["design"]["passes"])
    eta_ok, k_ok = bool(pg["satisfies_eta_bound"]), bool(pg["satisfies_k_bound"])
    verdict = ("reproduced" if design_ok and eta_ok and k_ok else "partly" if design_ok
               else "not reproduced")
    eta_txt = (f"its η = {pg['eta']:g} ≥ η_min" if eta_ok else
               f"its η = {pg['eta']:g} < η_min (it meets eq. 30 only for λ_d ≤ ηm = "
               f"{pg['implied_lambda_d_per_s']:.3f} 1/s)")
    k_rel = "<" if pg["k"] < pg["k_max_at_paper_eta"] else "≥"
    k_rel += "" if pg["k"] > 0 else " (but not > 0)"
    return _claim(
        "Eq. (30): η ≥ λ_d/m, 0 < k < (ρ*/ρ_max)(ω_max/M − η) give the prescribed rate and bandwidth",
        verdict,
        f"Our choice λ_d = {LAMBDA_D:g} 1/s, ω_max = {OMEGA_MAX:g} rad/s: m = {e['m']:.4f},",
        f"M = {e['M']:.3f}, ρ_max = {e['rho_max_kV']:.4f} kV → η_min = {e['eta_min_per_s']:.4f} 1/s,",
        f"k_max(η_min) = {e['k_max_at_eta_min_per_s']:.3f} 1/s; the design (η_min, k_max/2)",
        f"{'passes' if design_ok else 'fails'} the decay check. The paper states no λ_d, ω_max or Ω_c:",
        f"{eta_txt}, k = {pg['k']:g} {k_rel} k_max({pg['eta']:g}) =",
        f"{pg['k_max_at_paper_eta']:.3f} 1/s (ω_max ≥ {pg['implied_min_omega_max_rad_per_s']:.1f} rad/s).",
        "m and M depend on our definition of Ω_c (gridforming/analysis/design.py).")


def _fig5_claim(st: dict) -> dict:
    """Fig. 5, judged from P and Q at the sampled instants against the set-points in force
    (FIG5_TARGETS, ± FIG5_TOL_MW), the overshoot of P after the first step (≤ FIG5_TOL_MW) and
    |v| against the 2.5 MW / 0 Mvar high-voltage root (± FIG5_TOL_V_KV)."""
    P, Q = st["P_MW_at"], st["Q_Mvar_at"]
    err = max(max(abs(P[k] - p), abs(Q[k] - q)) for k, (p, q) in FIG5_TARGETS.items())
    over = st["P_max_MW_after_first_step"] - FIG5_TARGETS["2.499"][0]
    dv = abs(st["v_kV_at_2.499"] - st["v_h_for_2.5MW_0Mvar_kV"])
    checks = {"set-points": err <= FIG5_TOL_MW, "overshoot": over <= FIG5_TOL_MW, "|v|": dv <= FIG5_TOL_V_KV}
    verdict = ("reproduced" if all(checks.values()) else
               "not reproduced (" + ", ".join(k for k, ok in checks.items() if not ok) + ")")
    return _claim(
        "Fig. 5: P and Q converge smoothly to the new set-points without sustained oscillation; "
        "|v| moves to the new high-voltage solution",
        verdict,
        f"P = {P['0.999']:.4f}, {P['2.499']:.4f}, {P['3.999']:.4f} MW and Q = {Q['0.999']:.4f},",
        f"{Q['2.499']:.4f}, {Q['3.999']:.4f} Mvar at 0.999 / 2.499 / 3.999 s (set-points",
        " / ".join(f"{p:g}, {q:g}" for p, q in FIG5_TARGETS.values()) + f": largest deviation {err:.1e},",
        f"tolerance {FIG5_TOL_MW:g}); max P after the first step {st['P_max_MW_after_first_step']:.4f} MW",
        f"({'no overshoot' if over <= FIG5_TOL_MW else f'overshoot {over:.4f} MW'}); |v| at 2.499 s =",
        f"{st['v_kV_at_2.499']:.5f} kV vs the 2.5 MW / 0 Mvar root {st['v_h_for_2.5MW_0Mvar_kV']:.5f} kV",
        f"(difference {dv:.1e} kV, tolerance {FIG5_TOL_V_KV:g}). fig5_dispatch_steps.png")


def claims(s: dict) -> list[dict]:
    """Each claim of the paper with the platform's verdict and the evidence."""
    c = []
    a_cr, a0 = s["alpha_cr_kVMW"], s["alpha_0_kVMW"]
    sp = s["stationary_points"]
    vh = s["v_h_kV"]

    # Fig. 2
    pw = s["power_part_stationary_points"]
    ok = sorted(p["kind"] for p in pw) == ["minimum", "minimum", "saddle"]
    c.append(_claim(
        "Fig. 2: the power potential α/2(P̃²+Q̃²) has two valleys (v_h, v_l) separated by a saddle",
        "reproduced" if ok else "not reproduced",
        "closed form (zeros of P̃, Q̃ and the line v_x = V_g/2):",
        "; ".join(f"{p['kind']} at {cfmt(p['v_kV'])} kV" for p in pw) + ".",
        "fig2_power_landscape.png"))

    # uniqueness interval
    iv = s["unique_alpha_intervals_kVMW"]
    small = {tuple(sorted(p["kind"] for p in sp[k])) for k in sp if float(k) < a0}
    c.append(_claim(
        "Sec. III-F: for every 0 < α < α_cr the target v_h is the unique stationary point on D",
        "partly" if iv else "not reproduced",
        f"alpha_sweep on [{s['sweep_range_kVMW'][0]:g}, {s['sweep_range_kVMW'][1]:g}]",
        f"({len(s['sweep_alphas_kVMW'])} points, exact census; winding check consistent:",
        f"{s['sweep_winding_consistent']}): unique only on",
        ", ".join(f"({lo:.5f}, {hi:.5f})" for lo, hi in iv) + ".",
        f"Below α_0 = ρ_h* X/(V_g|S_ref|) = {a0:.5f} the census gives {sorted(small)}: a saddle",
        "that tends to the origin as α ↑ α_0 (for α → 0, H → ½ρ̃², whose ring of minima breaks",
        "into a minimum and a saddle). The paper's interval misses this lower bound; the design",
        "value 0.04 lies inside the computed interval."))

    # alpha > alpha_cr
    ext = s.get("extended_sweep")
    above = [k for k in sp if float(k) > a_cr]
    ok = all(sorted(p["kind"] for p in sp[k]) == ["minimum", "minimum", "saddle"] for k in above)
    low = [p for p in sp[alpha_key(ALPHA_SUPER)]
           if p["kind"] == "minimum" and abs(p["v_kV"][0] - vh[0]) > 1e-6][0]
    det = s["alpha_cr_detail"]
    c.append(_claim(
        "Sec. IV-A / Fig. 4(a): for α > α_cr (0.06) a low-voltage local minimum and a saddle appear",
        "reproduced" if ok else "not reproduced",
        f"α_cr = {a_cr:.6f} from the bifurcation system (det ∇²H = 0 at {cfmt(det['v_bif_kV'])} kV;",
        f"eq. 28 there gives {det['alpha_of_v_at_v_bif_eq28']:.6f}); census minimum + minimum +",
        f"saddle at all {len(above)} sweep points above α_cr"
        + (" and on a log sweep up to α = 100 (unique on "
           + ", ".join(f"({lo:.5f}, {hi:.5f})" for lo, hi in ext["unique_intervals_kVMW"]) + ")"
           if ext else "") + ".",
        f"The low-voltage minimum at 0.06 is {cfmt(low['v_kV'])} kV: a stationary point of H,",
        "not the power-flow root v_l (it tends to v_l as α → ∞). fig4a_contours_alpha0.06.png"))

    # eq. 27
    hm = s["H_monotone_all_runs"]
    worst = max(hm.values())
    c.append(_claim(
        "Eq. (27): H is non-increasing along the closed loop",
        "reproduced" if worst <= 1e-9 else "not reproduced",
        f"{len(hm)} engine runs (set-point steps, sags, phase jump, Fig. 4, eq. 30 starts): the",
        "largest increase of H between consecutive 1 ms samples inside event-free intervals is",
        f"{worst:.2e} × max H (round-off). H jumps only at events (set-point or grid changes)."))

    # forward invariance of D
    c.append(_invariance_claim(s["origin_inflow"][alpha_key(ALPHA_DESIGN)], a0))

    # almost-global convergence
    g4, g6 = s["convergence_grid"][alpha_key(ALPHA_DESIGN)], s["convergence_grid"][alpha_key(ALPHA_SUPER)]
    c.append(_claim(
        "Sec. III-E / Fig. 4(b): almost-global convergence to v_h at α = 0.04",
        "reproduced (with caveat)" if g4["n_to_v_h"] == g4["n_starts"] else "partly",
        f"{g4['n_starts']} starts on a {g4['n_per_axis']}² grid over [{g4['box_kV'][0]},",
        f"{g4['box_kV'][1]}]² kV (analysis field, eq. 24): {g4['n_to_v_h']} reach v_h (max final",
        f"distance {g4['max_final_distance_to_a_minimum_kV']:.1e} kV). Caveat: the measure-zero",
        "curve of the previous row runs into the singular origin; for α < α_0 the stable manifold",
        f"of the extra saddle does not reach v_h. At α = 0.06, {g6['n_to_other_minimum']} of",
        f"{g6['n_starts']} starts go to the low-voltage minimum. fig4b_contours_alpha0.04.png"))

    # Fig. 4
    f4 = s["fig4_trajectories"]
    ok = (f4["fig4a-startA"]["ends_at"] != f4["fig4a-startB"]["ends_at"]
          and all(f4[k]["ends_at"] == "v_h" for k in ("fig4b-startA", "fig4b-startB")))
    diff = max(v["max_diff_engine_vs_analysis_field_kV"] for v in f4.values())
    c.append(_claim(
        "Fig. 4: at 0.06 one trajectory enters each basin, separated by the separatrix; at 0.04 "
        "both converge to v_h",
        "reproduced" if ok else "not reproduced",
        "; ".join(f"{k} from {cfmt(v['start_kV'], 2)} kV → {v['ends_at']}" for k, v in f4.items())
        + f" (engine runs; analysis field agrees to {diff:.0e} kV). Separatrix = stable manifold",
        "of the saddle (backward integration from saddle ± ε e_s).",
        "fig4a_contours_alpha0.06.png, fig4b_contours_alpha0.04.png"))

    # local exponential rate
    e = s["eq30_gains"]
    da, de = e["decay_check_analysis"], e["decay_check_engine"]
    ok = all(v["passes"] for v in list(da.values()) + list(de.values()))
    lin = ", ".join(f"{x:.3f}" for x in e["linearization_eigs_at_v_h_paper_gains"])
    c.append(_claim(
        "Sec. III-E: local exponential convergence, H(t) ≤ exp(−2ηm t) H(0)",
        "reproduced" if ok else "not reproduced",
        f"On the certified region (m = {e['m']:.4f}, r_d = {e['certified_region']['r_disk_kV']:.4f} kV),",
        "worst H(t)/(exp(−2ηmt)H(0)) from boundary starts, analysis / engine:",
        ", ".join(f"{k} gains (η = {da[k]['eta']:.4g}, k = {da[k]['k']:.4g}) {da[k]['worst_ratio']:.3f}"
                  f" / {de[k]['worst_ratio']:.3f}" for k in da),
        "(attained at t = 0; over t ≥ 10 ms:",
        ", ".join(f"{k} {da[k]['worst_ratio_t_ge_10ms']:.3f} / {de[k]['worst_ratio_t_ge_10ms']:.3f}"
                  for k in da) + ";",
        f"≤ 1 passes; {da['design']['n_starts']} analysis and {de['design']['n_starts']} engine starts",
        "per gain set; engine x0 in pu, H_pu·0.69² = H_kV to",
        f"{max(v['rel_err_H0_pu_vs_kV'] for v in de.values()):.0e}, Hessian eigenvalues equal in kV",
        f"and pu to {e['units_check']['max_rel_diff_hessian_eigs_kV_vs_pu']:.0e}). Linearization at",
        f"v_h: eigenvalues {lin} 1/s, real: {e['linearization_is_real']} (no oscillation)."))

    # eq. (30)
    c.append(_eq30_claim(e))

    # Fig. 5
    st = s["step"]
    c.append(_fig5_claim(st))

    # peak frequency
    fh = s["frequency_hypotheses"]
    hp = fh["alpha_read_as_0.04_pu"]
    peak_ok = abs(st["peak_df_Hz"] - PAPER["peak_df_Hz"]) <= PEAK_DF_TOL_HZ
    c.append(_claim(
        "Sec. IV-B: peak frequency deviation about 0.15 Hz in the step test",
        "reproduced" if peak_ok else "not reproduced",
        f"Our f = f0 + d(arg v)/dt/2π (docs/model.md 1) peaks at {st['peak_df_Hz']:.4f} Hz",
        f"({'within' if peak_ok else 'outside'} {PAPER['peak_df_Hz']:g} ± {PEAK_DF_TOL_HZ:g} Hz; t =",
        f"{st['t_peak_s']:.3f} s; first step {st['peak_df_first_step_Hz']:.4f} Hz, second",
        f"{st['peak_df_second_step_Hz']:.4f} Hz). Hypotheses, not fixes: frequency of the converter",
        f"current {fh['f_of_converter_current_Hz']:.3f} Hz; α read as 0.04 pu gives",
        f"{hp['peak_df_ours_Hz']:.4f} Hz (ours) / {hp['peak_df_current_Hz']:.4f} Hz (current) but then",
        f"P = {hp['P_MW_at_2.499']:.3f} MW at 2.499 s (no convergence, contradicting Fig. 5).",
        "Unmodelled inner loops, filter and a PLL-based measurement in the paper's simulation are",
        "a plausible cause. fig5_dispatch_steps.png"))

    # Fig. 6
    for key, lab in (("residual_0.8", "residual 0.8 pu (depth 0.2)"),
                     ("depth_0.8", "depth 0.8 pu (residual 0.2)")):
        r = s["sag"][key]
        end = r["end"]
        c.append(_claim(
            "Fig. 6: bounded transient and recovery after the 200 ms '0.8 pu' sag at SCR 1.26, "
            f"read as {lab}",
            "reproduced" if r["recovered"] else "not reproduced",
            f"min |v| = {r['min_v_pu']:.4f} pu, peak |Δf| = {r['peak_df_Hz']:.4f} Hz; |v| back within",
            f"1 % of ρ_h* {r['v_within_1pct_after_s']:.3f} s after the sag start; at 3 s |v| =",
            f"{end['v_pu']:.5f} pu, P = {end['P_MW']:.4f} MW, Q = {end['Q_Mvar']:.4f} Mvar;",
            f"peak-to-peak of P over the last 0.5 s {r['tail_0.5s_ptp']['P_MW']:.1e} MW.",
            "fig6_grid_sag.png"))

    # Fig. 7
    j = s["jump"]
    ok = j["recovered"] and abs(j["angle_change_deg"] - 15) < 0.05
    c.append(_claim(
        "Fig. 7: after a +15° grid phase jump the voltage angle follows the grid and P, Q, f return",
        "reproduced" if ok else "not reproduced",
        f"arg v changes by {j['angle_change_deg']:.3f}°; peak |Δf| = {j['peak_df_Hz']:.4f} Hz; at 3 s",
        f"P = {j['end']['P_MW']:.4f} MW, Q = {j['end']['Q_Mvar']:.4f} Mvar, |v| =",
        f"{j['end']['v_pu']:.5f} pu. fig7_phase_jump.png"))
    return c


def report(s: dict) -> str:
    """REPORT.md text."""
    L: list[str] = []
    w = L.append
    w("# Paper reproduction: PH Logistic-VOC on one converter (Section IV, Table II)\n")
    w(f"Generated by `studies/paper_smib.py`{' --quick (reduced resolution)' if s['quick'] else ''}"
      f" in {s['timing']['total_s']:.1f} s. Case `paper-smib` (6 MVA, 0.69 kV, 50 Hz, L_g = 0.2 mH,"
      f" SCR {s['scr']:.3f}), PH-LVOC with η = {GAINS['eta']} 1/s, k = {GAINS['k']} 1/s. α is in the"
      " paper's (kV, MW) units, kV²/MW², unless marked pu (α_pu = α · 6² / 0.69²). Engine runs:"
      f" `gf.simulate`, dopri5, rtol = {RTOL:g}, atol = {ATOL:g}, all stored in `runs.h5`. Fig. 4"
      " trajectories are engine runs (checked against the analysis field); the convergence grid"
      " uses the analysis field of eq. (24). Nothing was tuned to match the paper.\n")
    w("## (a) Numbers\n")
    w("| quantity | paper | reproduced | match | tolerance | note |")
    w("|---|---|---|---|---|---|")
    for r in s["numbers"]:
        w(table_row([r["quantity"], r["paper"], r["reproduced"], r["match"], r["tolerance"], r["note"]]))
    w("\nTolerances: half a unit of the paper's last printed digit (three decimals in kV, four in"
      " α_cr); 20 % for the 'approximately 0.15 Hz' peak. The low power-flow root is"
      f" v_l = {cfmt(s['v_l_kV'], 5)} kV: **the paper's Re v_l = 0.002 is flagged** (0.00255"
      " rounds to 0.003; the printed value looks truncated).\n")
    w("## (b) Claims\n")
    w("| # | claim of the paper | verdict | evidence |")
    w("|---|---|---|---|")
    for j, c in enumerate(s["claims"], 1):
        w(table_row([str(j), c["claim"], c["verdict"], c["evidence"]]))
    w("\n## Stationary points (exact census, kV)\n")
    for a in (ALPHA_DESIGN, ALPHA_SUPER):
        wc = s["winding_check"][alpha_key(a)]
        pts = "; ".join(f"{p['kind']} {cfmt(p['v_kV'], 5)}" for p in s["stationary_points"][alpha_key(a)])
        w(f"- α = {a:g}: {pts} (index sum {wc['index_sum']}, winding {wc['winding_outer']} −"
          f" {wc['winding_inner']}: consistent {wc['consistent']})")
    w(f"- unique-target α intervals from the sweep: {s['unique_alpha_intervals_kVMW']}")
    for t in s["sweep_transitions"]:
        lo, hi = t["bracket_kVMW"]
        bif = f", α_bif = {t['alpha_bif_kVMW']:.7f}" if t["alpha_bif_kVMW"] else ""
        w(f"- transition '{t['kind']}' in [{lo:.7f}, {hi:.7f}]: {t['below']} → {t['above']}{bif}")
    w("- eq. (29) read literally (the minimum of eq. 28 over D∖{v_h} without the stationarity"
      f" condition) is 0: α(v) = {abs(s['eq29_literal_alpha_on_ring']):.1e} on |v| = ρ_h*. It is"
      " meaningful only together with the stationarity and Hessian-singularity conditions, which"
      " is how the platform solves it.\n")
    w("## Frequency of the step test: hypotheses\n")
    fh = s["frequency_hypotheses"]
    hp = fh["alpha_read_as_0.04_pu"]
    w(f"- ours, f0 + d(arg v)/dt/2π from the state derivative: {fh['ours_f_from_d_arg_v_dt_Hz']:.4f} Hz")
    w(f"- frequency of the converter current i = (v − v_g)/(jX): {fh['f_of_converter_current_Hz']:.4f} Hz")
    w(f"- power angle: {fh['f_of_power_angle_Hz']}")
    w(f"- α = 0.04 read as pu (= {hp['alpha_kVMW_equivalent']:.3g} kV²/MW²): {hp['peak_df_ours_Hz']:.4f}"
      f" Hz (ours), {hp['peak_df_current_Hz']:.4f} Hz (current), but P = {hp['P_MW_at_2.499']:.3f} MW"
      f" and Q = {hp['Q_Mvar_at_2.499']:.3f} Mvar at 2.499 s (set-points 2.5 / 0): this reading"
      " contradicts Fig. 5.")
    w("- None of these is adopted; the platform keeps docs/model.md 1. The paper's simulation may include"
      " inner loops, filters and a PLL that the `ideal` fidelity does not model.\n")
    if s.get("engine_numba_cache_errors"):
        w("## Engine notes\n")
        w("numba cache errors caught and retried once (see `gridforming.paper.smib.Engine.run`):"
          f" {s['engine_numba_cache_errors']}\n")
    return "\n".join(L + figures_and_timing(s)) + "\n"


def write_figures(out, res, model, s: dict, census: dict, inflow: dict, runs: dict, r5, r6: dict,
                  r7) -> dict:
    """Figs. 1-7 as PNG files in ``out``; returns {name: file}.  Sets ``s["separatrix_0.06"]``.

    ``res``: the :class:`~.smib.Resolution`; ``model``: the kV model at the design alpha;
    ``census``: {alpha key: census points}; ``inflow``: {alpha: inflow curve or None}; ``runs``:
    the engine runs by id (Fig. 4 trajectories); ``r5``, ``r6`` (by sag reading), ``r7``: the runs
    of Figs. 5-7."""
    figs = {}
    import matplotlib.pyplot as plt

    def keep(name: str, fig) -> None:
        figs[name] = f"{name}.png"
        plt.close(fig)

    fig4 = s["fig4_trajectories"]
    zoom = (-0.5, 1.2, -0.6, 0.9)  # kV: both power-flow roots and the saddle of the power part
    sad_pw = {f"saddle of the power part ({p['v_kV'][0]:.3f} + j{p['v_kV'][1]:.3f} kV)": p["v_kV"]
              for p in s["power_part_stationary_points"] if p["kind"] == "saddle"}
    for name, part, kw in (
            ("fig1_amplitude_landscape", "amplitude", {}),
            ("fig2_power_landscape", "power",
             {"extent": zoom, "zmax": 0.25, "view": (35, -100), "marks": sad_pw}),
            ("fig3_shaped_landscape", "total", {"extent": zoom, "zmax": 0.4, "view": (35, -100)})):
        keep(name, plots.plot_landscape(model, part, n=res.n_land, path=out / f"{name}.png", **kw))
    m06 = model.with_alpha(ALPHA_SUPER)
    sad = [p for p in census[alpha_key(ALPHA_SUPER)] if p.kind == "saddle"]
    sep = plots.separatrix(m06, sad[0]) if sad else None
    s["separatrix_0.06"] = None if sep is None else {"n_points": len(sep), "ends_kV": [sep[0].tolist(),
                                                                                       sep[-1].tolist()]}
    for a, tag, sp in ((ALPHA_SUPER, "fig4a", sep), (ALPHA_DESIGN, "fig4b", None)):
        ma = model.with_alpha(a)
        trajs = {}
        for lab in FIG4_STARTS_KV:
            rid = f"{tag}-{lab.replace(' ', '')}"
            d = fig4[rid]
            trajs[f"{lab} (engine) -> {d['ends_at']}"] = runs[rid].x * V_B
        extra = {}
        if inflow[a] is not None:
            extra["initial points reaching v = 0 in finite time (measure zero)"] = inflow[a]
        keep(f"{tag}_contours_alpha{a:g}", plots.plot_contours(
            ma, trajs, census[alpha_key(a)], sp, n=res.n_cont, extra_curves=extra,
            path=out / f"{tag}_contours_alpha{a:g}.png"))
    tref = np.array([0, 1, 1, 2.5, 2.5, 4.0])
    keep("fig5_dispatch_steps", plots.plot_time_response(
        [r5], ("P", "Q", "v", "f"), ["PH-LVOC (engine)"],
        refs={"P": (tref, [2, 2, 2.5, 2.5, 2, 2]), "Q": (tref, [0.5, 0.5, 0, 0, 0.5, 0.5])},
        title=f"Fig. 5: P/Q dispatch steps, paper-smib; {plots.run_alpha_label(r5)}",
        path=out / "fig5_dispatch_steps.png"))
    keep("fig6_grid_sag", plots.plot_time_response(
        [r6["residual_0.8"], r6["depth_0.8"]], ("P", "Q", "v", "f"),
        ["'0.8 pu' read as residual 0.8 pu (depth 0.2)", "'0.8 pu' read as depth 0.8 pu (residual 0.2)"],
        title=f"Fig. 6: 200 ms grid sag at 0.5 s, SCR 1.26; {plots.run_alpha_label(r6['depth_0.8'])}",
        path=out / "fig6_grid_sag.png"))
    keep("fig7_phase_jump", plots.plot_time_response(
        [r7], ("P", "Q", "v", "f", "angle"), ["+15° grid phase jump at 0.5 s"],
        refs={"angle": (np.array([0, 0.5, 0.5, 3.0]), [0, 0, 15, 15], "grid voltage angle")},
        title=f"Fig. 7: +15° grid phase jump, SCR 1.26; {plots.run_alpha_label(r7)}",
        path=out / "fig7_phase_jump.png"))
    return figs
