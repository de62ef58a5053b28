"""The Section IV reproduction study (studies/paper_smib.py) in its --quick form."""

from __future__ import annotations

import importlib.util
import json
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from gridforming.paper.smib_report import claims
from gridforming.store import list_runs

STUDY = Path(__file__).resolve().parents[1] / "studies" / "paper_smib.py"
FIGURES = ("fig1_amplitude_landscape", "fig2_power_landscape", "fig3_shaped_landscape",
           "fig4a_contours_alpha0.06", "fig4b_contours_alpha0.04", "fig5_dispatch_steps",
           "fig6_grid_sag", "fig7_phase_jump")
KEYS = ("v_h_kV", "v_l_kV", "rho_h_kV", "alpha_cr_kVMW", "alpha_cr_pu", "stationary_points",
        "unique_alpha_intervals_kVMW", "step_peak_df_Hz", "sag_min_v_pu", "jump_peak_df_Hz",
        "eq30_gains")


def _load_study():
    spec = importlib.util.spec_from_file_location("paper_smib_study", STUDY)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper_smib")
    t0 = time.perf_counter()
    summary = _load_study().run_study(out, quick=True)
    return out, summary, time.perf_counter() - t0


def test_outputs_exist(study):
    out, summary, _ = study
    for name in FIGURES:
        p = out / f"{name}.png"
        assert p.exists(), p
        assert p.stat().st_size > 20_000, p  # a real figure, not an empty canvas
    assert set(summary["figures"]) == set(FIGURES)
    on_disk = json.loads((out / "summary.json").read_text())
    for k in KEYS:
        assert k in on_disk, k
    assert set(on_disk["sag_min_v_pu"]) == {"residual_0.8", "depth_0.8"}
    for pts in on_disk["stationary_points"].values():
        for p in pts:
            assert len(p["v_kV"]) == 2 and p["kind"] in ("minimum", "saddle", "maximum", "degenerate")
    # every engine run in one store
    runs = list_runs(out / "runs.h5")
    assert {r["run_id"] for r in runs} == set(on_disk["engine_runs"])
    assert all(r["status"] == "complete" and r["complete"] for r in runs)


def test_report_has_both_tables_and_figures(study):
    out, _, _ = study
    rep = (out / "REPORT.md").read_text()
    assert "## (a) Numbers" in rep and "| quantity | paper | reproduced | match | tolerance |" in rep
    assert "## (b) Claims" in rep and "| # | claim of the paper | verdict | evidence |" in rep
    for name in FIGURES:
        assert f"]({name}.png)" in rep
    # the paper's v_l = 0.002 is flagged against the exact low root 0.00255
    assert "0.00255" in rep and "flagged" in rep


def test_paper_numbers(study):
    _, s, _ = study
    assert s["alpha_cr_kVMW"] == pytest.approx(0.0537, abs=5e-4)
    assert s["alpha_cr_pu"] == pytest.approx(s["alpha_cr_kVMW"] * 36 / 0.69**2, rel=1e-12)
    assert s["alpha_cr_pu_direct"] == pytest.approx(s["alpha_cr_pu"], rel=1e-6)
    assert round(s["v_h_kV"][0], 3) == 0.687 and round(s["v_h_kV"][1], 3) == 0.182
    assert round(s["v_l_kV"][1], 3) == 0.182
    assert s["v_l_kV"][0] == pytest.approx(0.00255, abs=1e-5)  # the paper prints 0.002
    assert round(s["rho_h_kV"], 3) == 0.711


def test_census_and_sweep(study):
    _, s, _ = study
    sp = s["stationary_points"]
    assert sorted(p["kind"] for p in sp["0.06"]) == ["minimum", "minimum", "saddle"]
    assert [p["kind"] for p in sp["0.04"]] == ["minimum"]
    alphas = s["sweep_alphas_kVMW"]
    assert min(alphas) <= 0.005 + 1e-12 and max(alphas) >= 0.2 - 1e-12
    for a in alphas:
        assert f"{a:.6g}" in sp
    (lo, hi), = s["unique_alpha_intervals_kVMW"]
    assert hi == pytest.approx(s["alpha_cr_kVMW"], rel=1e-6)
    assert lo == pytest.approx(s["alpha_0_kVMW"], rel=1e-4)


def test_dynamics_checks(study):
    _, s, _ = study
    assert max(s["H_monotone_all_runs"].values()) <= 1e-9
    for k in ("design", "paper"):
        assert s["eq30_gains"]["decay_check_engine"][k]["passes"]
        assert s["eq30_gains"]["decay_check_analysis"][k]["passes"]
    assert s["sag"]["residual_0.8"]["recovered"] and s["sag"]["depth_0.8"]["recovered"]
    assert s["jump"]["recovered"]
    assert s["jump"]["angle_change_deg"] == pytest.approx(15.0, abs=0.05)
    assert np.isfinite(s["step_peak_df_Hz"]) and s["step_peak_df_Hz"] > 0


# --------------------------------------------------------------------------- computed verdicts
def _verdict(claims: list[dict], start: str) -> str:
    found = [c["verdict"] for c in claims if c["claim"].startswith(start)]
    assert len(found) == 1, start
    return found[0]


INVARIANCE, EQ30, FIG5, PEAK = ("Sec. III-E: D = R²∖{0} is forward invariant", "Eq. (30):", "Fig. 5:",
                                "Sec. IV-B: peak frequency")


def test_claims_are_recomputed_from_the_summary(study):
    """The claims are a function of the numbers in summary.json, and the quick run's verdicts are
    the ones the study has always reported."""
    _, s, _ = study
    assert claims(s) == s["claims"]
    assert _verdict(s["claims"], INVARIANCE) == "not reproduced (for α > α_0, incl. 0.04)"
    assert _verdict(s["claims"], EQ30) == "partly"
    assert _verdict(s["claims"], FIG5) == "reproduced"
    assert _verdict(s["claims"], PEAK) == "not reproduced"


def test_verdicts_follow_the_evidence_they_cite(study):
    """Each of the four verdicts that used to be fixed strings changes when the numbers it quotes
    change (before: the same text whatever the numbers)."""
    import copy

    _, s0, _ = study

    def verdict(start, edit):
        s = copy.deepcopy(s0)
        edit(s)
        return _verdict(claims(s), start)

    # peak frequency: within 0.15 +- 0.03 Hz
    assert verdict(PEAK, lambda s: s["step"].update(peak_df_Hz=0.16)) == "reproduced"
    assert verdict(PEAK, lambda s: s["step"].update(peak_df_Hz=0.19)) == "not reproduced"
    # Fig. 5: set-points, overshoot, |v|
    def v_off(s):
        s["step"]["v_kV_at_2.499"] = s["step"]["v_h_for_2.5MW_0Mvar_kV"] + 0.01

    assert verdict(FIG5, lambda s: s["step"]["P_MW_at"].update({"2.499": 2.4})) == \
        "not reproduced (set-points)"
    assert verdict(FIG5, lambda s: s["step"].update(P_max_MW_after_first_step=2.6)) == \
        "not reproduced (overshoot)"
    assert verdict(FIG5, v_off) == "not reproduced (|v|)"

    # eq. (30): the design's decay check and the paper's gains against the bounds
    def gains_ok(s):
        s["eq30_gains"]["paper_gains"].update(satisfies_eta_bound=True, satisfies_k_bound=True)

    def design_fails(s):
        s["eq30_gains"]["decay_check_engine"]["design"]["passes"] = False

    assert verdict(EQ30, gains_ok) == "reproduced"
    assert verdict(EQ30, design_fails) == "not reproduced"
    # forward invariance: |c| against rho_h* and the probe's min |v|
    key = "0.04"

    def outward(s):
        oi = s["origin_inflow"][key]
        oi.update(c_norm_kV=0.5 * oi["rho_ref_kV"], probe_min_abs_v_kV=0.5 * oi["rho_ref_kV"])

    def no_curve(s):
        s["origin_inflow"][key] = None

    assert verdict(INVARIANCE, outward) == "reproduced"
    assert verdict(INVARIANCE, no_curve) == "reproduced"
    assert verdict(INVARIANCE, lambda s: s["origin_inflow"][key].update(probe_min_abs_v_kV=1.0)).startswith(
        "unclear")
    text = [c for c in claims(s0) if c["claim"].startswith(INVARIANCE)][0]["evidence"]
    oi = s0["origin_inflow"][key]
    assert f"{oi['c_norm_kV']:.4f} kV > ρ_h* = {oi['rho_ref_kV']:.4f} kV" in text
