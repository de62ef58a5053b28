#!/usr/bin/env python3
"""Reproduce Section IV of the paper (Table II, Figs. 1-7) on the platform.

    python studies/paper_smib.py [--out DIR] [--quick]

Computes, with the analysis module (:mod:`gridforming.analysis`) and the
simulation engine (``gf.simulate`` on the ``paper-smib`` case):

* the power-flow solutions v_h, v_l, rho_h* and alpha_cr (bifurcation system
  of eqs. 28-29, confirmed by the exact census on both sides), in (kV, MW)
  and per unit;
* the stationary-point census at alpha = 0.04 and 0.06 and over a sweep
  alpha in [0.005, 0.2] kV^2/MW^2, with the alpha-intervals on which v_h is
  the unique stationary point (as computed by ``alpha_sweep``);
* the eq. (30) design on the certified region (lambda_d = 1 1/s,
  omega_max = 100 rad/s), the decay bound H(t) <= exp(-2 eta m t) H(0) on the
  analysis field and on engine runs started on the region boundary;
* almost-global convergence from a grid of initial points (analysis field);
* the engine runs of Figs. 4-7 (one HDF5 file ``runs.h5``), the figures, a
  ``summary.json`` and ``REPORT.md`` comparing every number and claim with
  the paper.  Nothing is tuned to match the paper.

Units: voltages in kV (line-to-line RMS), powers in MW/Mvar, H in kV^2, alpha
in kV^2/MW^2 ("(kV, MW) units") unless a name says pu.  Engine states are
per unit of 0.69 kV on the 6 MVA rating.
"""


from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

import gridforming as gf
from gridforming.analysis import (
    SMIBEnergy,
    alpha_sweep,
    certified_region,
    critical_alpha,
    decay_check,
    design_gains,
    high_voltage_solution,
    origin_alpha,
    stationary_points,
    winding_check,
)
from gridforming.paper.common import jsonable
from gridforming.paper.smib import (
    ALPHA_DESIGN,
    ALPHA_SUPER,
    F0,
    FIG4_STARTS_KV,
    FIG5_STEPS,
    FULL,
    GAINS,
    LAMBDA_D,
    OMEGA_MAX,
    QUICK,
    S_B,
    V_B,
    Engine,
    alpha_key,
    census_kinds,
    census_points,
    current_frequency,
    grid_convergence,
    h_monotone,
    origin_inflow,
    power_part_stationary,
    ratio_after,
    recovery,
    value_at,
)
from gridforming.paper.smib_report import claims, numbers, report, write_figures

STUDY = "paper-smib"  # gridforming study paper-smib (see gridforming_studies.available)

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_OUT = ROOT / "data" / "results" / "paper_smib"


# --------------------------------------------------------------------------- the study
def run_study(out_dir, quick: bool = False) -> dict:
    """Run the whole reproduction into ``out_dir``; return the summary (also in summary.json)."""
    wall0 = time.perf_counter()
    res = QUICK if quick else FULL
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    h5 = out / "runs.h5"
    if h5.exists():
        h5.unlink()
    model = SMIBEnergy.paper(ALPHA_DESIGN, **GAINS)
    s: dict = {"quick": quick, "resolution": res.__dict__, "gains": GAINS,
               "units": "kV (line-to-line RMS), MW, Mvar, H in kV^2, alpha in kV^2/MW^2 unless *_pu"}
    timing: dict = {}

    # ---- Table II / text numbers ---------------------------------------------------
    t0 = time.perf_counter()
    vh, vl = model.solutions()
    s["X_ohm"] = model.X
    s["scr"] = float(V_B**2 / S_B / model.X)
    s["v_h_kV"] = vh.tolist()
    s["v_l_kV"] = vl.tolist()
    s["rho_h_kV"] = float(model.rho_ref)
    crit = critical_alpha(model)
    crit_pu = critical_alpha(model.to_pu())
    a_cr = float(crit["alpha_cr"])
    s["alpha_cr_kVMW"] = a_cr
    s["alpha_cr_pu"] = float(model.with_alpha(a_cr).to_pu().alpha)
    s["alpha_cr_pu_direct"] = float(crit_pu["alpha_cr"])
    s["alpha_cr_detail"] = {
        "v_bif_kV": crit["v_bif"].tolist(), "census_bracket_kVMW": list(crit["bracket"]),
        "census_below": census_points(model, crit["census_below"]),
        "census_above": census_points(model, crit["census_above"]),
        "alpha_of_v_at_v_bif_eq28": float(model.with_alpha(a_cr).alpha_of_v(crit["v_bif"])),
        "hessian_eigenvalues_at_v_bif": np.linalg.eigvalsh(
            model.with_alpha(a_cr).hessian(crit["v_bif"])).tolist(),
    }
    s["alpha_0_kVMW"] = float(origin_alpha(model))
    s["alpha_0_pu"] = float(model.with_alpha(origin_alpha(model)).to_pu().alpha)
    # eq. (29) read literally (min of eq. 28 over D without the stationarity constraint) is 0:
    # alpha(v) vanishes on the circle |v| = rho_ref
    ring = model.rho_ref * np.array([np.cos(1.0), np.sin(1.0)])
    s["eq29_literal_alpha_on_ring"] = float(model.alpha_of_v(ring))
    timing["numbers_s"] = time.perf_counter() - t0

    # ---- census at 0.04 / 0.06, power part ------------------------------------------
    t0 = time.perf_counter()
    census = {}
    for a in (ALPHA_DESIGN, ALPHA_SUPER):
        ma = model.with_alpha(a)
        pts = stationary_points(ma)
        census[alpha_key(a)] = pts
        s.setdefault("winding_check", {})[alpha_key(a)] = {
            k: v for k, v in winding_check(ma, pts).items()}
    s["power_part_stationary_points"] = power_part_stationary(model)

    # ---- sweep ---------------------------------------------------------------------
    alphas = np.linspace(0.005, 0.2, res.n_sweep)
    sw = alpha_sweep(model, alphas)
    for a, pts in zip(sw["alphas"], sw["census"]):
        census.setdefault(alpha_key(a), pts)
    s["stationary_points"] = {k: census_points(model, v) for k, v in census.items()}
    s["sweep_alphas_kVMW"] = [float(a) for a in sw["alphas"]]
    s["sweep_range_kVMW"] = [float(alphas[0]), float(alphas[-1])]
    s["unique_alpha_intervals_kVMW"] = [[float(lo), float(hi)] for lo, hi in sw["unique_intervals"]]
    s["sweep_transitions"] = [{"bracket_kVMW": [float(t.a_lo), float(t.a_hi)], "below": list(t.below),
                               "above": list(t.above), "kind": t.kind,
                               "alpha_bif_kVMW": None if t.alpha_bif is None else float(t.alpha_bif),
                               "v_bif_kV": None if t.v_bif is None else t.v_bif.tolist()}
                              for t in sw["transitions"]]
    s["sweep_winding_consistent"] = bool(all(
        winding_check(model.with_alpha(a), pts)["consistent"] for a, pts in zip(sw["alphas"], sw["census"])))
    if res.extended_sweep:
        ext = alpha_sweep(model, np.geomspace(1e-3, 100.0, res.extended_sweep))
        s["extended_sweep"] = {
            "range_kVMW": [1e-3, 100.0], "n": res.extended_sweep,
            "unique_intervals_kVMW": [[float(lo), float(hi)] for lo, hi in ext["unique_intervals"]],
            "signatures": {alpha_key(a): census_kinds(c) for a, c in zip(ext["alphas"], ext["census"])},
            "low_minimum_at_alpha_100_kV": [p.v.tolist() for p in ext["census"][-1]
                                            if p.kind == "minimum" and np.linalg.norm(p.v - vh) > 1e-6]}
    timing["census_sweep_s"] = time.perf_counter() - t0

    # ---- eq. (30) design -------------------------------------------------------------
    t0 = time.perf_counter()
    reg = certified_region(model, n_r=res.n_r, n_phi=res.n_phi)
    des = design_gains(model, LAMBDA_D, OMEGA_MAX, region=reg)
    eta_d, k_d = float(des["eta_min"]), 0.5 * float(des["k_max_at_eta_min"])
    k_max_paper_eta = float(des["k_max"](GAINS["eta"]))
    s["eq30_gains"] = {
        "lambda_d_per_s": LAMBDA_D, "omega_max_rad_per_s": OMEGA_MAX,
        "certified_region": {"definition": "{|v - v_h| <= r_d, H <= c*}, r_d: lambda_min(hess H) >= "
                             "0.05 lambda_min(hess H(v_h)) on the disk (gridforming.analysis.design)",
                             "r_disk_kV": reg.r_disk, "level_kV2": reg.level},
        "m": reg.m, "M": reg.M, "rho_max_kV": reg.rho_max, "eta_min_per_s": eta_d,
        "k_max_at_eta_min_per_s": float(des["k_max_at_eta_min"]), "feasible": des["feasible"],
        "design_used": {"eta": eta_d, "k": k_d, "note": "eta = eta_min, k = k_max(eta_min) / 2"},
        "paper_gains": {**GAINS, "satisfies_eta_bound": GAINS["eta"] >= eta_d,
                        "k_max_at_paper_eta": k_max_paper_eta,
                        "satisfies_k_bound": 0 < GAINS["k"] < k_max_paper_eta,
                        "implied_lambda_d_per_s": GAINS["eta"] * reg.m,
                        "implied_min_omega_max_rad_per_s":
                            reg.M * (GAINS["eta"] + GAINS["k"] * reg.rho_max / model.rho_ref)},
    }
    # unit check: H_pu = H_kV / V_b^2 and the Hessian is the same number in both systems
    pu = model.to_pu()
    probe = np.vstack([reg.boundary[:: max(1, len(reg.boundary) // 8)], [vh]])
    hs_kv = np.array([np.linalg.eigvalsh(model.hessian(p)) for p in probe])
    hs_pu = np.array([np.linalg.eigvalsh(pu.hessian(p / V_B)) for p in probe])
    s["eq30_gains"]["units_check"] = {
        "max_rel_diff_hessian_eigs_kV_vs_pu": float(np.max(np.abs(hs_kv - hs_pu) / np.abs(hs_kv))),
        "max_rel_diff_H_pu_times_Vb2_vs_H_kV": float(np.max(
            np.abs(pu.H(probe / V_B) * V_B**2 - model.H(probe)) / np.maximum(model.H(probe), 1e-30)))}
    decay = {}
    for name, (eta, k) in {"design": (eta_d, k_d), "paper": (GAINS["eta"], GAINS["k"])}.items():
        chk = decay_check(SMIBEnergy.paper(ALPHA_DESIGN, eta=eta, k=k), reg, t_end=3.0, n_start=res.n_decay)
        after = max(ratio_after(t, H, eta, reg.m, H[0]) for t, _, H in chk["trajectories"])
        decay[name] = {"eta": eta, "k": k, "n_starts": res.n_decay, "worst_ratio": chk["worst_ratio"],
                       "worst_ratio_t_ge_10ms": after, "passes": chk["passes"]}
    s["eq30_gains"]["decay_check_analysis"] = decay
    # local linearization: slowest rate of -R hess H at v_h (H decays as exp(-2 rate t) near v_h)
    lin = np.linalg.eigvals(-model.R(vh) @ model.hessian(vh))
    s["eq30_gains"]["linearization_eigs_at_v_h_paper_gains"] = sorted(lin.real.tolist())
    s["eq30_gains"]["linearization_is_real"] = bool(np.all(np.abs(lin.imag) < 1e-12))
    timing["design_s"] = time.perf_counter() - t0

    # ---- engine runs -----------------------------------------------------------------
    t0 = time.perf_counter()
    eng = Engine(h5)
    # eq. (30) on the engine: starts on the boundary of Omega_c, x0 in pu
    idx = np.linspace(0, len(reg.boundary) - 1, res.n_engine_decay, endpoint=False).round().astype(int)
    eng_decay = {}
    for name, (eta, k) in {"design": (eta_d, k_d), "paper": (GAINS["eta"], GAINS["k"])}.items():
        worst, after, h0_err = 0.0, 0.0, 0.0
        for j in idx:
            v0 = reg.boundary[j] * (1 - 1e-9) + vh * 1e-9
            r = eng.run(f"eq30-{name}-b{j}", ALPHA_DESIGN, 3.0, x0=v0 / V_B, eta=eta, k=k)
            H = r.signal("H", "vsc")
            h0_err = max(h0_err, abs(H[0] * V_B**2 - model.H(v0)) / model.H(v0))
            bound = np.exp(-2 * eta * reg.m * r.t) * H[0]
            sel = H > 1e-12 * H[0]
            worst = max(worst, float(np.max(H[sel] / bound[sel])))
            after = max(after, ratio_after(r.t, H, eta, reg.m, H[0]))
        eng_decay[name] = {"eta": eta, "k": k, "n_starts": len(idx), "worst_ratio": worst,
                           "worst_ratio_t_ge_10ms": after,
                           "passes": worst <= 1 + 1e-6, "rel_err_H0_pu_vs_kV": h0_err}
    s["eq30_gains"]["decay_check_engine"] = eng_decay

    # Fig. 4 trajectories on the engine
    fig4 = {}
    for a, tag in ((ALPHA_SUPER, "fig4a"), (ALPHA_DESIGN, "fig4b")):
        ma = model.with_alpha(a)
        mins = [p for p in census[alpha_key(a)] if p.kind == "minimum"]
        for lab, v0 in FIG4_STARTS_KV.items():
            rid = f"{tag}-{lab.replace(' ', '')}"
            r = eng.run(rid, a, 15.0, x0=np.array(v0) / V_B)
            end = r.x[-1] * V_B
            m_end = min(mins, key=lambda p: np.linalg.norm(p.v - end))
            ref = solve_ivp(lambda t, v, mm=ma: mm.field(v), (0, 15.0), np.array(v0, float), t_eval=r.t,
                            rtol=1e-10, atol=1e-13)
            fig4[rid] = {"alpha_kVMW": a, "start_kV": list(v0), "end_kV": end.tolist(),
                         "ends_at": "v_h" if np.linalg.norm(m_end.v - vh) < 1e-9 else "low-voltage minimum",
                         "distance_to_that_minimum_kV": float(np.linalg.norm(end - m_end.v)),
                         "max_diff_engine_vs_analysis_field_kV": float(np.max(np.abs(r.x * V_B - ref.y.T))),
                         "H_monotone_max_rel_increase": h_monotone(r)}
    s["fig4_trajectories"] = fig4

    # Fig. 5: dispatch steps
    steps = [gf.SetPoint(t, "vsc", p_mw=p, q_mvar=q) for t, p, q in FIG5_STEPS]
    r5 = eng.run("fig5-steps", ALPHA_DESIGN, 4.0, steps)
    f5 = r5.signal("f", "vsc") - F0
    t5 = r5.t
    vh25, _ = high_voltage_solution(model.X, model.Vg, 2.5, 0.0)
    P5 = r5.signal("P", "vsc", unit="phys")
    s["step_peak_df_Hz"] = float(np.max(np.abs(f5)))
    s["step"] = {
        "peak_df_Hz": float(np.max(np.abs(f5))), "t_peak_s": float(t5[np.argmax(np.abs(f5))]),
        "peak_df_first_step_Hz": float(np.max(np.abs(f5[(t5 >= 1.0) & (t5 < 2.5)]))),
        "peak_df_second_step_Hz": float(np.max(np.abs(f5[t5 >= 2.5]))),
        "P_MW_at": {"0.999": value_at(r5, 0.999, "P"), "2.499": value_at(r5, 2.499, "P"),
                    "3.999": value_at(r5, 3.999, "P")},
        "Q_Mvar_at": {"0.999": value_at(r5, 0.999, "Q"), "2.499": value_at(r5, 2.499, "Q"),
                      "3.999": value_at(r5, 3.999, "Q")},
        "v_kV_at_2.499": value_at(r5, 2.499, "v"), "v_h_for_2.5MW_0Mvar_kV": abs(vh25),
        "P_max_MW_after_first_step": float(np.max(P5[(t5 > 1.0) & (t5 < 2.5)])),
        "H_monotone_max_rel_increase": h_monotone(r5),
    }
    # frequency hypotheses (diagnostics, not fixes)
    fi = current_frequency(r5) - F0
    rh = eng.run("hyp-alpha-0.04pu-steps", None, 4.0, steps, alpha=0.04)
    fih = current_frequency(rh) - F0
    s["frequency_hypotheses"] = {
        "ours_f_from_d_arg_v_dt_Hz": s["step_peak_df_Hz"],
        "f_of_converter_current_Hz": float(np.nanmax(np.abs(fi))),
        "f_of_power_angle_Hz": "identical to ours here: P = |v| Vg sin(arg v)/X with the grid angle fixed",
        "alpha_read_as_0.04_pu": {
            "alpha_kVMW_equivalent": 0.04 * V_B**2 / S_B**2,
            "peak_df_ours_Hz": float(np.max(np.abs(rh.signal("f", "vsc") - F0))),
            "peak_df_current_Hz": float(np.nanmax(np.abs(fih))),
            "P_MW_at_2.499": value_at(rh, 2.499, "P"), "Q_Mvar_at_2.499": value_at(rh, 2.499, "Q"),
            "H_monotone_max_rel_increase": h_monotone(rh)},
    }

    # Fig. 6: sag, both readings; Fig. 7: phase jump
    sags = {"residual_0.8": gf.GridSag(0.5, duration=0.2, residual=0.8),
            "depth_0.8": gf.GridSag(0.5, duration=0.2, depth=0.8)}
    r6 = {k: eng.run(f"fig6-sag-{k}", ALPHA_DESIGN, 3.0, [ev]) for k, ev in sags.items()}
    r7 = eng.run("fig7-phase-jump", ALPHA_DESIGN, 3.0, [gf.GridPhaseJump(0.5, deg=15.0)])
    rho_pu = model.rho_ref / V_B

    s["sag"] = {k: recovery(r, 0.5, rho_pu) for k, r in r6.items()}
    s["sag_min_v_pu"] = {k: v["min_v_pu"] for k, v in s["sag"].items()}
    s["jump"] = recovery(r7, 0.5, rho_pu)
    ang = np.rad2deg(np.unwrap(r7.signal("angle", "vsc")))
    s["jump"]["angle_change_deg"] = float(ang[-1] - ang[0])
    s["jump_peak_df_Hz"] = s["jump"]["peak_df_Hz"]
    s["H_monotone_all_runs"] = {rid: h_monotone(r) for rid, r in eng.runs.items()}
    s["engine_runs"] = {rid: {"status": r.status, "wall_s": r.wall_time_s, "steps": r.stats.get("steps")}
                        for rid, r in eng.runs.items()}
    s["engine_numba_cache_errors"] = eng.cache_errors
    timing["engine_s"] = time.perf_counter() - t0

    # ---- almost-global convergence (analysis field) ----------------------------------
    t0 = time.perf_counter()
    s["convergence_grid"] = {alpha_key(a): grid_convergence(model.with_alpha(a), res.n_grid)
                             for a in (ALPHA_DESIGN, ALPHA_SUPER)}
    inflow = {a: origin_inflow(model.with_alpha(a)) for a in (ALPHA_DESIGN, ALPHA_SUPER)}
    orig = {}
    for a, cur in inflow.items():
        if cur is None:
            orig[alpha_key(a)] = None
            continue
        ma = model.with_alpha(a)
        v0 = cur[len(cur) // 2]
        fw = solve_ivp(lambda t, v, mm=ma: mm.field(v), (0, 2.0), v0, rtol=1e-11, atol=1e-15, max_step=1e-3)
        orig[alpha_key(a)] = {"curve_start_kV": cur[-1].tolist(), "probe_start_kV": v0.tolist(),
                         "probe_min_abs_v_kV": float(np.min(np.hypot(*fw.y))),
                         "c_norm_kV": float(ma.alpha * ma.Vg / ma.X * np.hypot(ma.P_ref, ma.Q_ref)),
                         "rho_ref_kV": ma.rho_ref}
    s["origin_inflow"] = orig
    timing["convergence_s"] = time.perf_counter() - t0

    # ---- figures ---------------------------------------------------------------------
    t0 = time.perf_counter()
    s["figures"] = write_figures(out, res, model, s, census, inflow, eng.runs, r5, r6, r7)
    timing["figures_s"] = time.perf_counter() - t0

    timing["total_s"] = time.perf_counter() - wall0
    s["timing"] = timing
    s["claims"] = claims(s)
    s["numbers"] = numbers(s)
    (out / "summary.json").write_text(json.dumps(jsonable(s), indent=1))
    (out / "REPORT.md").write_text(report(s))
    return jsonable(s)



def main(argv: list[str] | None = None) -> int:
    """Command line: run the study and print where the results went."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(DEFAULT_OUT), help="output folder (default: %(default)s)")
    ap.add_argument("--quick", action="store_true", help="reduced resolution (about 10 s)")
    args = ap.parse_args(argv)
    s = run_study(args.out, quick=args.quick)
    print(f"paper_smib study: {s['timing']['total_s']:.1f} s -> {args.out}")
    print(f"  alpha_cr = {s['alpha_cr_kVMW']:.6f} kV^2/MW^2 ({s['alpha_cr_pu']:.4f} pu); unique intervals "
          f"{s['unique_alpha_intervals_kVMW']}; step peak df = {s['step_peak_df_Hz']:.4f} Hz")
    for c in s["claims"]:
        print(f"  [{c['verdict']}] {c['claim']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
