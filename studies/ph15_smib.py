#!/usr/bin/env python3
"""Study of the PH-based controller of the paper's reference [15] (``ph15``) on ``paper-smib``.

    python studies/ph15_smib.py [--out DIR] [--quick] [--fidelity ideal|lc|both] [--both]

The controller is a RECONSTRUCTION (docs/model.md 3.3) from the paper's summary of
[15] (its Table I and the abstract of [15]); the published paper of [15] is not
available to us.  Its assumptions are listed in the module docstring of
``gridforming/controllers/ph15.py`` ("Assumptions (reconstruction)", items 1-10).

Fidelities (``gridforming/inner.py``):

* ``ideal``: the oscillator voltage is the port voltage (the desired dv/dt is
  realized exactly); solver dopri5.
* ``lc``: LC filter; the capacitor voltage is the oscillator state and the
  auxiliary inductor-current PI loop (capacitor-voltage feed-forward) tracks
  i_L* = i_o + j b_f v + (b_f / w0) (desired dv/dt) (docs/model.md 3.3).  C_f of
  ph15 is set to the filter's b_f (0.228 pu, Pogaku 2007) instead of the
  0.05 pu passed here.  Stiff (current loop ~1e3 1/s): solver rodas4.
* ``both`` (the default, also ``--both``): both, into ``DIR/ideal`` and
  ``DIR/lc``, and ``DIR/REPORT.md`` with an ideal-vs-lc comparison table.

Scenarios (the disturbances of the paper's Section IV, as in
``studies/paper_smib.py``), each run with four variants of the controller:

* ``boundary``: default boundary-layer S_Q = -sat(Qtil Phi / delta), started
  from the dispatch;
* ``boundary-offref``: the same, started with |v|(0) = 0.97 v_ref (so that H_C
  is above round-off and the amplitude has something to slide); at ``lc`` the
  inner states (i_L, current-loop integrals) are put at their steady state for
  that port operating point (System.equilibrium_states);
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
plateau), |v| - v_ref, peak |f - f0| (and the peak after the first 5 ms
following each event), min |v|, max |i|, max bridge current |i_conv|, and the
largest increase of H (= H_C of [15]) between consecutive samples inside
event-free intervals [t_event, t_next_event), relative to max H.  Per
scenario a short probe run of the ``boundary`` variant sampled at 10 us
resolves the frequency spike right after each event (peak, duration above
1 Hz, peak after 5 ms).  Closed forms for the lossless SMIB (grid 1 pu behind
X) are computed alongside: v_ref from the dispatch, the network's Q at
|v| = v_ref and P = P_ref, the peak frequency deviation at the event instant of
the ideal law, and the time constant of the frequency (P) loop.

Outputs in ``--out`` (default data/results/ph15_smib): REPORT.md,
summary.json, one figure per scenario (P, Q, |v|, Delta f, |i_conv|).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

import gridforming as gf
from gridforming import inner as gf_inner
from gridforming.paper.common import jsonable
from gridforming.paper.ph15 import (
    ATOL,
    CONV,
    FIDELITY_CHOICES,
    GAINS,
    OFFREF_SCALE,
    RTOL,
    SOLVER,
    VARIANTS,
    ClosedForm,
    Engine,
    comparison,
    effective_c_f,
    initial_state,
    measure,
    scenarios,
    solver_check,
    spike_probe,
    verdicts,
)
from gridforming.paper.ph15_report import figure, report, report_both

STUDY = "ph15-smib"  # gridforming study ph15-smib (see gridforming_studies.available)

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_OUT = ROOT / "data" / "results" / "ph15_smib"


# --------------------------------------------------------------------------- the study
def run_study(out_dir, quick: bool = False, fidelity: str = "ideal") -> dict:
    """Run the study at one fidelity into ``out_dir``; return the summary (also in summary.json)."""
    if fidelity not in SOLVER:
        raise ValueError(f"fidelity must be one of {sorted(SOLVER)}, got {fidelity!r} (use run_both)")
    wall0 = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    eng = Engine(fidelity)
    cf = ClosedForm(eng.case, GAINS)
    v_disp = float(abs(eng.case.dispatch.v_conv[0]))
    c_f = effective_c_f(eng.case, GAINS, fidelity)
    scs = scenarios(quick)
    s: dict = {"quick": quick, "fidelity": fidelity, "controller": "ph15", "case": "paper-smib",
               "reconstruction": True, "gains": GAINS, "C_f_effective_pu": c_f,
               "solver": {"name": eng.solver, "rtol": RTOL, "atol": ATOL},
               "variants": {v.name: v.label for v in VARIANTS},
               "units": "P MW, Q Mvar, |v| pu (0.69 kV), f Hz, i pu (6 MVA), H pu",
               "closed_form": {
                   "X_pu": cf.X, "Vg_pu": cf.Vg, "v_ref_pu": cf.v_ref, "v_ref_dispatch_pu": v_disp,
                   "delta0_deg": float(np.rad2deg(cf.delta0)),
                   "Q_net_at_v_ref_Mvar": {"2.0MW": cf.q_net(2.0), "2.5MW": cf.q_net(2.5)},
                   "tau_P_s": {"2.0MW": cf.tau_p(2.0), "2.5MW": cf.tau_p(2.5)},
                   "peak_df_Hz": {sc.name: cf.peak_df(sc) for sc in scs},
                   # |v|^2 - v_ref^2 at the edge |z| = delta of the boundary layer for |Qtil| = 0.1 pu
                   "boundary_layer_dv2_at_Qtil_0.1": 2 * GAINS["delta"] / (c_f * 0.1),
                   "H_C_at_offref_start_pu": (0.5 * c_f * (OFFREF_SCALE**2 - 1) * cf.v_ref**2) ** 2
                   / (2 * GAINS["eps"] ** 2)},
               "scenarios": {sc.name: sc.title for sc in scs}}
    if fidelity != "ideal":
        sysm = gf.System(eng.case, "ph15", GAINS, fidelity=fidelity)
        s["inner"] = {"state_names": list(sysm.state_names),
                      "limiter": "none (default); limiter=\"saturation\" saturates i_L* at i_max",
                      "i_max_pu": float(sysm.sa.P[0, gf_inner.ICOL0 + gf_inner.I_IMAX])}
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
            results[f"{sc.name}/{var.name}"] = measure(r, sc, var, cf, c_f)
        figure(sc, runs, {n: results[f"{sc.name}/{n}"] for n in runs}, cf, fidelity,
               out / f"fig_{sc.name}.png")
        figs[sc.name] = f"fig_{sc.name}.png"
    s["timing"] = {"runs_s": time.perf_counter() - t0}
    if fidelity != "ideal":
        s["solver_check"] = solver_check(eng, cf)
    t1 = time.perf_counter()
    s["spikes"] = {sc.name: spike_probe(eng, sc, {**GAINS, "s_q_mode": "boundary"}, cf) for sc in scs}
    s["timing"]["spike_probes_s"] = time.perf_counter() - t1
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
    s["results"] = results
    s["verdicts"] = verdicts(results, fidelity)
    s["figures"] = figs
    s["engine_numba_cache_errors"] = eng.cache_errors
    s["timing"]["total_s"] = time.perf_counter() - wall0
    s = jsonable(s)
    (out / "summary.json").write_text(json.dumps(s, indent=1))
    (out / "REPORT.md").write_text(report(s))
    return s



def run_both(out_dir, quick: bool = False) -> dict:
    """Both fidelities into ``out_dir``/ideal and ``out_dir``/lc, plus the comparison report."""
    wall0 = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    subs = {fid: run_study(out / fid, quick=quick, fidelity=fid) for fid in ("ideal", "lc")}
    s = {"quick": quick, "fidelity": "both", "controller": "ph15", "case": "paper-smib",
         "reconstruction": True,
         "fidelities": {fid: {"dir": fid, "solver": sub["solver"],
                              "C_f_effective_pu": sub["C_f_effective_pu"],
                              "verdicts": sub["verdicts"], "timing": sub["timing"]}
                        for fid, sub in subs.items()},
         "comparison": comparison(subs["ideal"], subs["lc"]),
         "timing": {"total_s": time.perf_counter() - wall0}}
    s = jsonable(s)
    (out / "summary.json").write_text(json.dumps(s, indent=1))
    (out / "REPORT.md").write_text(report_both(s, subs))
    s["runs"] = subs
    return s



def main(argv: list[str] | None = None) -> int:
    """Command line: run the study and print the verdicts."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(DEFAULT_OUT), help="output folder (default: %(default)s)")
    ap.add_argument("--quick", action="store_true", help="shorter runs (a few seconds per fidelity)")
    ap.add_argument("--fidelity", default="both", choices=FIDELITY_CHOICES,
                    help="converter model for gf.simulate; both: ideal and lc into OUT/ideal, OUT/lc and a "
                         "comparison in OUT (default: %(default)s)")
    ap.add_argument("--both", action="store_true", help="same as --fidelity both")
    args = ap.parse_args(argv)
    fid = "both" if args.both else args.fidelity
    try:
        s = run_both(args.out, quick=args.quick) if fid == "both" else run_study(
            args.out, quick=args.quick, fidelity=fid)
    except TypeError as exc:
        if fid != "ideal" and "fidelity" in str(exc):
            print(f"ph15_smib: this gridforming version does not support fidelity={fid!r}: {exc}",
                  file=sys.stderr)
            return 2
        raise
    print(f"ph15_smib study ({fid}): {s['timing']['total_s']:.1f} s -> {args.out}")
    vds = ({f: sub["verdicts"] for f, sub in s["fidelities"].items()} if fid == "both"
           else {fid: s["verdicts"]})
    for f, vd in vds.items():
        for k, v in vd.items():
            if not k.endswith("_evidence"):
                print(f"  [{f}] {k}: {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
