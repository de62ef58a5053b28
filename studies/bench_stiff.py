#!/usr/bin/env python
"""Stiff benchmark: dynamic-network mesh(N) with ``lc`` converters through a bus fault, compiled Rodas4
vs. scipy Radau and BDF.

Scenario (per N in ``--sizes``): ``gridforming.load_case("mesh", n=N, seed=--seed,
c_nf_per_km=--c-nf-per-km)``, every converter ``--controller`` (default dvoc) at the ``lc``
fidelity (LC filter + cascaded PI loops, :mod:`gridforming.inner`) with ``params={"limiter":
--limiter}``, the dynamic network (RL branch currents and bus voltages as states,
:mod:`gridforming.dynamic`), simulated for ``--t-end`` s with a bus fault
``BusFault(--t-fault, bus, r=--fault-r, x=--fault-x, duration=--fault-duration)`` at the bus
nearest the centroid of the mesh (``case.meta["xy_km"]``).

Why these defaults (each was measured with this code base, see the notes printed at the end):

* ``--c-nf-per-km 273``: mesh's line impedance 0.16 + 0.11j ohm/km is the cable NA2XS2Y 1x185
  RM/25 12/20 kV, whose datasheet capacitance is 273 nF/km (pandapower std type).  ``mesh`` builds
  cables *without* charging by default (``c_nf_per_km = 0``): then every node has zero capacitance,
  ``DynamicForm.mass_diag`` has 2 zeros per node and the model is an index-1 DAE, which scipy's
  ``solve_ivp`` (no mass matrix) cannot take.  With charging every node has C_j > 0 and every
  series element x > 0, so ``mass_diag`` is all ones except the fault element's current while no
  fault is applied (out of service: the row 0 = -i) and during the fault the DAE is the ODE
  z' = F(t, z): scipy gets exactly Rodas4's right-hand side and Jacobian.  Outside the fault, and
  with ``--c-nf-per-km 0``, the scipy methods integrate the ODE with the algebraic components
  eliminated exactly (their rows are linear with constant coefficients: z_a = S z_d, checked
  numerically; see ``_bench_stiff_scipy.Reduced``), a slightly smaller system than Rodas4's.
* ``--limiter saturation``: with ``saturation+virtual-impedance`` (and ``tau_vi = 0``, the default:
  the virtual impedance on the instantaneous current) the dynamic-network run does not
  survive the fault (measured at N = 100: dvoc at rtol 1e-4 and 1e-6 with line charging and at 1e-4
  without, ph-lvoc at 1e-4 with charging): after the fault every converter stays saturated until
  t_end, |v_c| between 0.2 and 2.2 pu, frequency signals off by ~1.8 kHz; the same case on the
  algebraic network recovers, and ``virtual-impedance`` alone fails at t = 0.2015 s (step size
  below the minimum, |v_c| at 28 pu).  The Jacobian agrees with finite differences in these states
  (saturation and virtual impedance active), so this is the model's behaviour, not the solver's.
  Circular current-reference saturation alone recovers (all converters out of saturation, |v_c|
  within 1e-2 pu of the pre-fault values).  So does ``saturation+virtual-impedance`` with the
  current low-passed, ``tau_vi = 0.01`` (README, current limiting).  The table's ``recov`` column
  checks every run.
* ``--fault-r 1e-3 --fault-x 1e-3`` (|z_f| = 1.4e-3 pu on the 1 MVA base: a near-bolted fault).
  On the dynamic network the fault is an RL element to ground with its own current
  (:mod:`gridforming.dynamic`, ``fault_buses``).  It used to be a static shunt -j/x, which at a
  node with capacitance C_j gave an undamped mode near w0 / (x C_j), about 1e7 1/s; resolving it
  took Rodas4 11.7k of 13.6k steps at N = 100 with r = 0, hence r = x here.  With the RL element a
  reactance-only fault costs about the same as r = x (N = 100: 2309 steps at r = 0, x = 1e-3;
  2421 at x = 1e-4; 2201 at r = x = 1e-3).  The default is kept so the numbers stay comparable.

Methods (same ``--rtol`` / ``--atol`` for all; default 1e-4 / 1e-6: states are pu of order 1, the
output-grid differences against the reference are printed in the table, so the accuracy reached
is measured, not assumed):

(a) ``rodas4``: ``gf.simulate(case, ctrl, params, network="dynamic", solver="rodas4",
    fidelity="lc", events, rtol, atol, dt_out)``.  Timed end to end (``e2e``) and by parts, by
    wrapping (from this script, the library is not changed) the solver's ``integrate`` and
    ``structure`` (ordering + symbolic LU, once per run), ``System``, ``DynamicForm`` (build,
    ``initial_state``/``consistent``, ``signals``).  ``integ`` = integrate calls less the one-off
    symbolic structure.
(b) ``Radau`` and (c) ``BDF``: scipy.integrate's ``Radau`` / ``BDF`` (the ``OdeSolver`` classes
    stepped as ``solve_ivp`` does, so the steps can be counted; outputs from their dense output at
    the same grid) with ``fun = form.residual`` and ``jac = form.jacobian`` (sparse CSC, the same
    values Rodas4 uses; scipy then factorizes with SuperLU ``splu``).  The benchmark's segment
    driver (``drive`` in ``_bench_stiff_scipy.py``) repeats ``gridforming.simulate``'s event
    handling: segments [0, t_f], [t_f, t_f + d], [t_f + d, t_end], at each event time
    ``EventContext`` + ``apply`` + ``set_params`` + ``set_network`` + a new ``DynamicForm`` +
    ``consistent`` (a fresh solver restart per segment).  Check: at the smallest N the same driver
    with Rodas4 reproduces ``simulate``'s trajectory (difference printed).  ``integ`` = time inside
    the solver objects; ``e2e`` = the whole driver (System, forms, integration).
(ref) the compiled method at ``--ref-rtol`` / ``--ref-atol`` (default 1e-7 / 1e-9) through
    ``simulate``, for N <= ``--ref-max-n``; ``max|dz|`` = largest difference of any state (pu;
    integrator states in pu s) against it over all common output times (the grid ``--dt-out``
    plus the event instants).  At the smallest N the reference is checked against a 10x tighter
    run.  ``rodas4 x0.1 tol``: the compiled method also at 10x tighter tolerances (``--rodas-extra``),
    for N <= ``--ref-max-n``: at the common tolerance scipy's Radau is the more accurate, so this row
    shows the speed at (about) Radau's accuracy.

Reported per N and method: states, wall seconds per simulated second (integration and end to
end), the ratio (time of the better scipy method) / (time of the method), steps (accepted; Rodas4
also counts rejected ones), RHS / Jacobian / LU counts, max|dz|, peak |i_L|/i_max over the output
samples (bridge-current ratio, from the states; for (a) checked against simulate's ``i_ratio``
signal) and ``recov`` (at t_end no converter saturated and every |v| within 0.05 pu of its
pre-fault value).  scipy runs are stopped once they have used ``--scipy-budget`` s, and a scipy
method is skipped at an N where the estimate from the smaller sizes exceeds the budget
("skipped (estimated X s)": time at the previous N times (states ratio)^alpha, alpha fitted from
the two previous sizes when both were measured, else 1).  Where the time goes: the compiled
kernels of one Rodas4 step timed one by one at each N (RHS, Jacobian, building W, numeric LU, one
LU solve) times the run's counts, against the measured integration time; for scipy the time in
fun, jac, splu, LU solves and the rest (scipy's Python).

Timings exclude numba compilation (a warm-up run at N = 20 comes first).  OpenBLAS threads are
limited to ``--blas-threads`` (default 1; SuperLU calls BLAS) before numpy is imported.

Run: ``python studies/bench_stiff.py`` (about 20 minutes on 2 cores with the default scipy budget of
300 s; BDF at N = 100 and Radau at N = 10000 use most of it), ``--quick`` (N = 100, 1000, t_end
0.5 s, scipy budget 120 s: about 6 minutes).  Results:
``data/results/bench_stiff/bench_stiff.{json,md}``.
"""

from __future__ import annotations

import argparse
import os
import sys

_PRE = argparse.ArgumentParser(add_help=False)
_PRE.add_argument("--blas-threads", default="1")
_BLAS_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
_PRE_NS = _PRE.parse_known_args()[0]
if _PRE_NS.blas_threads != "default":
    for _var in _BLAS_VARS:
        os.environ[_var] = str(_PRE_NS.blas_threads)

import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from gridforming import inner  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))  # studies/, also when this file is loaded by path
import _bench_common as bc  # noqa: E402
from _bench_common import fmt  # noqa: E402
from _bench_stiff_profile import kernel_profile, rodas_breakdown  # noqa: E402
from _bench_stiff_report import markdown, report, targets  # noqa: E402
from _bench_stiff_scenario import (  # noqa: E402
    COMPILED,
    Observables,
    build_case,
    central_bus,
    dynamic_form,
    make_system,
    recovered,
    run_rodas,
)
from _bench_stiff_scipy import SCIPY_METHODS, drive  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
OUT_DIR = REPO / "data" / "results" / "bench_stiff"


# ---------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------


def max_diff(a: dict, ref: dict | None):
    """(max |z - z_ref| over the common output times and all states, index of the state)."""
    if ref is None or not len(a["T"]):
        return None, None
    ia, ib = bc.common_samples(a["T"], ref["T"])
    if not len(ia):
        return None, None
    D = np.abs(a["X"][ia] - ref["X"][ib])
    j = int(np.argmax(np.max(D, axis=0)))
    return float(D[:, j].max()), j


def summarize(r: dict, obs: Observables, ref: dict | None, names) -> dict:
    """Drop the trajectories, keep the numbers."""
    d, j = max_diff(r, ref)
    out = {k: v for k, v in r.items() if k not in ("T", "X", "sig0", "sig1")}
    out["max_diff"] = d
    out["max_diff_state"] = names[j] if j is not None else None
    out["peak_ratio"] = obs.peak_ratio(r["X"])
    out["recovered"] = (recovered(r["sig0"], r["sig1"]) if r["status"] == "complete"
                        and "sig0" in r else False)
    return out


# ---------------------------------------------------------------------------
# main
# ---------------------------------------------------------------------------


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="Results: data/results/bench_stiff/bench_stiff.{json,md}")
    p.add_argument("--sizes", default=None, help="mesh sizes N, comma separated (default 100,1000,10000)")
    p.add_argument("--quick", action="store_true",
                   help="N = 100, 1000, t_end 0.5 s, scipy budget 120 s (unless given explicitly)")
    p.add_argument("--controller", default="dvoc", help="outer controller of every converter")
    p.add_argument("--limiter", default="saturation", choices=inner.LIMITERS,
                   help="current limiter of the lc converters (see the module docstring)")
    p.add_argument("--seed", type=int, default=0, help="mesh seed")
    p.add_argument("--c-nf-per-km", type=float, default=273.0,
                   help="cable capacitance (nF/km; 0 = mesh's default without charging: a DAE)")
    p.add_argument("--line-dynamics", default="all",
                   help="the dynamic network's line dynamics: all (default), none or cutoff:HZ (a branch "
                        "whose own LC resonance lies above HZ is quasi-static); targets: all: N = 1000 "
                        ">= 10x scipy; otherwise N = 10000 <= 20 s per simulated s")
    p.add_argument("--t-end", type=float, default=None, help="simulated time, s (default 1, --quick 0.5)")
    p.add_argument("--t-fault", type=float, default=0.2, help="fault time, s")
    p.add_argument("--fault-duration", type=float, default=0.15, help="fault duration, s")
    p.add_argument("--fault-r", type=float, default=1e-3, help="fault resistance, pu (system base)")
    p.add_argument("--fault-x", type=float, default=1e-3, help="fault reactance, pu (system base)")
    p.add_argument("--fault-bus", default=None, help="faulted bus (default: nearest the centroid)")
    p.add_argument("--rtol", type=float, default=1e-4)
    p.add_argument("--atol", type=float, default=1e-6)
    p.add_argument("--ref-rtol", type=float, default=1e-7, help="reference run (compiled Rodas4) rtol")
    p.add_argument("--ref-atol", type=float, default=1e-9, help="reference run atol")
    p.add_argument("--ref-max-n", type=int, default=1000, help="largest N with a reference run")
    p.add_argument("--no-ref-check", action="store_true",
                   help="skip the 10x tighter check of the reference at the smallest N")
    p.add_argument("--compiled", default="rodas4,rodas4+reuse,ros34pw2",
                   help="compiled variants besides rodas4: rodas4+reuse (jac_reuse: J and the LU kept "
                        "while h is held), ros34pw2 (the W-method)")
    p.add_argument("--rodas-extra", default="0.1",
                   help="also run rodas4 at rtol, atol times these factors (N <= --ref-max-n; empty: none)")
    p.add_argument("--dt-out", type=float, default=1e-3, help="output grid step, s (all methods)")
    p.add_argument("--scipy", default="Radau,BDF", help="scipy methods (Radau, BDF; empty: none)")
    p.add_argument("--scipy-budget", type=float, default=None,
                   help="wall-time budget per scipy run, s (default 300, --quick 120)")
    p.add_argument("--repeats", type=int, default=3, help="best of this many for fast Rodas4 runs")
    p.add_argument("--repeat-below", type=float, default=5.0, help="repeat Rodas4 runs shorter than this, s")
    p.add_argument("--no-profile", action="store_true", help="skip the per-kernel timing of Rodas4")
    p.add_argument("--blas-threads", default="1",
                   help="OpenBLAS/OMP/MKL threads, set before numpy is imported ('default': leave)")
    p.add_argument("--out", type=Path, default=OUT_DIR, help="output folder")
    a = p.parse_args(argv)
    if a.sizes is None:
        a.sizes = "100,1000" if a.quick else "100,1000,10000"
    a.sizes = sorted(int(s) for s in a.sizes.split(",") if s.strip())
    if a.t_end is None:
        a.t_end = 0.5 if a.quick else 1.0
    if a.scipy_budget is None:
        a.scipy_budget = 120.0 if a.quick else 300.0
    a.scipy = [s.strip() for s in a.scipy.split(",") if s.strip()]
    a.rodas_extra = [float(s) for s in a.rodas_extra.split(",") if s.strip()]
    a.compiled = [s.strip() for s in a.compiled.split(",") if s.strip()]
    for s in a.compiled:
        if s not in COMPILED:
            p.error(f"--compiled: unknown variant {s!r} (known: {', '.join(COMPILED)})")
    for s in a.scipy:
        if s not in SCIPY_METHODS:
            p.error(f"--scipy: unknown method {s!r} (known: {', '.join(SCIPY_METHODS)})")
    if not 0 < a.t_fault < a.t_fault + a.fault_duration < a.t_end:
        p.error("need 0 < t_fault < t_fault + fault_duration < t_end")
    return a


def estimate(hist: list, n_states: int):
    """Wall-time estimate at n_states from [(states, seconds, measured?)] of the smaller sizes."""
    if not hist:
        return None, ""
    n1, t1, ok1 = hist[-1]
    alpha = 1.0
    if len(hist) >= 2 and ok1 and hist[-2][2]:
        n0, t0, _ = hist[-2]
        alpha = max(1.0, float(np.log(t1 / t0) / np.log(n1 / n0)))
    est = t1 * (n_states / n1) ** alpha
    how = (f"{t1:.3g} s at {n1} states x ({n_states}/{n1})^{alpha:.2f}"
           + ("" if ok1 else " (that run was stopped at the budget: a lower bound)"))
    return est, how


def main(argv=None) -> int:
    args = parse_args(argv)
    mon_all = bc.CpuMonitor()
    info = bc.machine_info(_BLAS_VARS)
    print("== gridforming stiff benchmark (dynamic network, lc converters, bus fault) ==")
    print(f"machine: {info['cpu_count']} CPUs, {info['cpu_model']}; python {info['python']}, numpy "
          f"{info['numpy']}, scipy {info['scipy']}, numba {info['numba']}, "
          f"gridforming {info['gridforming']}; "
          f"BLAS threads {_PRE_NS.blas_threads}; load average {info['loadavg_start']}")
    print(f"scenario: mesh(N, seed={args.seed}, c_nf_per_km={args.c_nf_per_km:g}), controller "
          f"{args.controller}, fidelity lc, limiter {args.limiter}; BusFault(t={args.t_fault}, central bus, "
          f"r={args.fault_r:g}, x={args.fault_x:g}, duration={args.fault_duration}); t_end {args.t_end} s; "
          f"rtol {args.rtol:g}, atol {args.atol:g} (reference {args.ref_rtol:g}/{args.ref_atol:g} for "
          f"N <= {args.ref_max_n}); output every {args.dt_out:g} s; scipy budget {args.scipy_budget:g} s")
    sys.stdout.flush()

    # warm-up: numba compilation / cache load, scipy paths
    t0 = time.perf_counter()
    cw = build_case(20, args)
    bw = central_bus(cw)
    run_rodas(cw, args, bw, args.rtol, args.atol)
    for m in args.scipy:
        drive(cw, args, bw, m, 1e-2, 1e-4, budget_s=20.0)
    warm = time.perf_counter() - t0
    print(f"warm-up (mesh(20), compile or cache load): {warm:.1f} s")
    sys.stdout.flush()

    rows, blocks, notes_run = [], [], []
    hist = {m: [] for m in args.scipy}
    for n in args.sizes:
        mon = bc.CpuMonitor()
        t0 = time.perf_counter()
        case = build_case(n, args)
        t_case = time.perf_counter() - t0
        bus = args.fault_bus or central_bus(case)
        system = make_system(case, args)
        form = dynamic_form(system, args, [bus])
        obs = Observables(system)
        names = form.names
        block = {"N": n, "states": form.n, "nx": form.nx, "elements": form.n_elements,
                 "nodes": form.n_nodes, "fault_bus": bus, "case_build_s": t_case,
                 "mass_all_ones": bool(np.all(form.mass_diag == 1.0)),
                 "mass_zeros": int(np.sum(form.mass_diag == 0.0)),
                 "c_min": float(form.capacitance.min()) if form.n_nodes else None,
                 "regularized_nodes": int(len(form.regularized))}
        del system, form
        print(f"\nN = {n}: {block['states']} states ({block['nx']} converter, {2 * block['elements']} "
              f"element-current, {2 * block['nodes']} node-voltage); fault at bus {bus}; mass_diag "
              + ("all ones: an ODE, scipy gets z' = F(t, z) directly" if block["mass_all_ones"] else
                 f"has {block['mass_zeros']} zeros (nodes without capacitance, elements out of "
                 "service such as the fault element before the fault): a DAE; scipy gets the ODE with "
                 "these algebraic components eliminated"))
        sys.stdout.flush()
        # (a)
        a = bc.best_of(lambda case=case, bus=bus: run_rodas(case, args, bus, args.rtol, args.atol),
                       args.repeats, args.repeat_below)
        print(f"  rodas4   {a['total']:.3g} s e2e, {a['integrate']:.3g} s integration, {a['steps']} steps "
              f"({a['status']})")
        others = []  # the other compiled variants (--compiled)
        for v in args.compiled:
            if v == "rodas4":
                continue
            b = bc.best_of(lambda case=case, bus=bus, v=v: run_rodas(case, args, bus, args.rtol,
                                                                     args.atol, v),
                           args.repeats, args.repeat_below)
            print(f"  {v:<12} {b['total']:.3g} s e2e, {b['integrate']:.3g} s integration, {b['steps']} "
                  f"steps, {b['lu']} LU ({b['status']})")
            others.append(b)
        sys.stdout.flush()
        sys.stdout.flush()
        # reference
        ref = None
        if n <= args.ref_max_n:
            ref = run_rodas(case, args, bus, args.ref_rtol, args.ref_atol)
            print(f"  ref      {ref['total']:.3g} s, {ref['steps']} steps ({ref['status']})")
            if ref["status"] != "complete":
                notes_run.append(f"N = {n}: the reference run failed ({ref['message']}); no max|dz|")
                ref = None
            sys.stdout.flush()
            if ref is not None and n == args.sizes[0] and not args.no_ref_check:
                chk = run_rodas(case, args, bus, args.ref_rtol / 10, args.ref_atol / 10)
                d, j = max_diff(ref, chk)
                block["ref_check"] = {"rtol": args.ref_rtol / 10, "atol": args.ref_atol / 10,
                                      "max_diff": d, "state": names[j] if j is not None else None,
                                      "steps": chk["steps"], "total": chk["total"]}
                print(f"  ref check: rtol {args.ref_rtol / 10:g} vs {args.ref_rtol:g}: max|dz| = {fmt(d)}")
                # the driver reproduces simulate (same segments, events, consistent states)
                drv = drive(case, args, bus, "rodas4", args.rtol, args.atol)
                d2, _ = max_diff(drv, a)
                block["driver_check"] = {"max_diff": d2, "steps_driver": drv["steps"],
                                         "steps_simulate": a["steps"]}
                print(f"  driver check: this script's segment driver with Rodas4 vs simulate: max|dz| = "
                      f"{fmt(d2)}, steps {drv['steps']} vs {a['steps']}")
                del chk, drv
        ra = summarize(a, obs, ref, names)
        ra["signal_peak_ratio"] = a.get("signal_peak_ratio")
        ra["N"], ra["states"] = n, block["states"]
        rows.append(ra)
        for b in others:
            rb = summarize(b, obs, ref, names)
            rb["N"], rb["states"] = n, block["states"]
            rows.append(rb)
        del others
        if ref is not None:
            rr = summarize(ref, obs, None, names)
            rr["method"] = "rodas4 (ref)"
            rr["N"], rr["states"] = n, block["states"]
            rows.append(rr)
        # (a) at tighter tolerances (work-precision: the accuracy scipy reaches at the common tolerance)
        if n <= args.ref_max_n:
            for f in args.rodas_extra:
                x = run_rodas(case, args, bus, args.rtol * f, args.atol * f)
                rx = summarize(x, obs, ref, names)
                rx["method"] = f"rodas4 x{f:g} tol"
                rx["N"], rx["states"] = n, block["states"]
                rows.append(rx)
                print(f"  rodas4 at rtol {args.rtol * f:g}: {x['total']:.3g} s e2e, {x['integrate']:.3g} s "
                      f"integration, {x['steps']} steps, max|dz| {fmt(rx['max_diff'])}")
                del x
        # (b), (c)
        for m in args.scipy:
            est, how = estimate(hist[m], block["states"])
            if est is not None and est > args.scipy_budget:
                rows.append({"N": n, "states": block["states"], "method": m, "status": "skipped",
                             "estimate_s": est, "estimate_how": how})
                print(f"  {m:<8} skipped (estimated {est:.3g} s > budget {args.scipy_budget:g} s: {how})")
                continue
            r = drive(case, args, bus, m, args.rtol, args.atol, budget_s=args.scipy_budget)
            hist[m].append((block["states"], r["total"], r["status"] == "complete"))
            rs = summarize(r, obs, ref, names)
            rs["N"], rs["states"] = n, block["states"]
            rows.append(rs)
            where = f" at t = {r['t_reached']:.4g} s" if r["status"] != "complete" else ""
            print(f"  {m:<8} {r['total']:.3g} s e2e, {r['integrate']:.3g} s integration, {r['steps']} steps, "
                  f"{r['lu']} LU ({r['status']}{where})")
            sys.stdout.flush()
            del r
        del a, ref
        if not args.no_profile:
            block["kernels"] = kernel_profile(case, args, bus)
            ra["breakdown"] = rodas_breakdown(ra, block["kernels"])
        block["other_cores_busy"] = mon.other_cores()
        blocks.append(block)
        del case

    for r in rows:  # ratios against the better scipy method at the same N
        sc = [x for x in rows
              if x["N"] == r["N"] and x["method"] in SCIPY_METHODS and x["status"] == "complete"]
        if sc and r["status"] == "complete":
            best_i = min(sc, key=lambda x: x["integrate"])
            best_t = min(sc, key=lambda x: x["total"])
            r["ratio_integrate"] = best_i["integrate"] / r["integrate"]
            r["ratio_total"] = best_t["total"] / r["total"]
            r["ratio_vs"] = best_i["method"]
    result = {"machine": info,
              "args": bc.args_dict(args),
              "warmup_s": warm, "blocks": blocks, "rows": rows, "notes_run": notes_run,
              "other_cores_busy_overall": mon_all.other_cores(), "loadavg_end": list(os.getloadavg())}
    result["targets"] = targets(result)
    text = report(result)
    print()
    print(text)
    bc.write_results(args.out, "bench_stiff", result, markdown(result, text))
    return 0


if __name__ == "__main__":
    sys.exit(main())
