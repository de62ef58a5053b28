"""Targets and report of the stiff benchmark (``bench_stiff.py``): the targets with PASS/MISS, the
text table, the notes (where the time goes, machine load) and the Markdown report, from the result
dict.
"""

from __future__ import annotations

import _bench_common as bc
from _bench_common import fmt, pf
from _bench_stiff_scenario import COMPILED
from _bench_stiff_scipy import SCIPY_METHODS

TARGET_SPEEDUP_N1000 = 10.0  # (a) at least 10x faster than the better scipy method at N = 1000
TARGET_S_PER_S_N10000 = 20.0  # (a) with partial line dynamics: at most 20 s per simulated s at 1e4


def targets(result) -> list:
    t_end = result["args"]["t_end"]
    out = []
    best = {}  # per N: the fastest complete compiled variant (integration time)
    for r in result["rows"]:
        if r["method"] in COMPILED and r["status"] == "complete":
            if r["N"] not in best or r["integrate"] < best[r["N"]]["integrate"]:
                best[r["N"]] = r
    partial = result["args"].get("line_dynamics", "all") != "all"
    for r in best.values():
        m = r["method"]
        if r["N"] == 1000 and not partial:  # fully dynamic: the speed-up over scipy
            for part in ("integrate", "total"):
                key = f"ratio_{part}"
                val = r.get(key)
                skipped = [x for x in result["rows"] if x["N"] == 1000 and x["status"] == "skipped"]
                if val is None and skipped:
                    est = min(x["estimate_s"] for x in skipped)
                    val = est / r[part]
                    txt = f"(every scipy method skipped: estimate {est:.3g} s)"
                else:
                    txt = ""
                what = "integration" if part == "integrate" else "end to end"
                out.append({"target": f"N=1000: {m} >= {TARGET_SPEEDUP_N1000:g}x faster than the better "
                                      f"scipy method ({what})",
                            "value": val, "unit": "x",
                            "ok": bool(val is not None and val >= TARGET_SPEEDUP_N1000), "note": txt})
        if r["N"] == 10000 and partial:  # partial line dynamics: the time per simulated second
            for part in ("integrate", "total"):
                val = r[part] / t_end if r["status"] == "complete" else None
                what = "integration" if part == "integrate" else "end to end"
                out.append({"target": f"N=10000, line dynamics {result['args']['line_dynamics']}: {m} "
                                      f"<= {TARGET_S_PER_S_N10000:g} s per simulated s ({what})",
                            "value": val, "unit": "s/s",
                            "ok": bool(val is not None and val <= TARGET_S_PER_S_N10000), "note": ""})
    return out


def _table(result):
    t_end = result["args"]["t_end"]
    head = ["N", "states", "method", "integ s/s", "e2e s/s", "x vs scipy", "steps", "rhs", "jac", "LU",
            "max|dz|", "peak iL/imax", "recov", "status"]
    body = []
    for r in result["rows"]:
        if r["status"] == "skipped":
            body.append([str(r["N"]), str(r["states"]), r["method"],
                         f"skipped (estimated {r['estimate_s']:.3g} s)",
                         "-", "-", "-", "-", "-", "-", "-", "-", "-", "skipped"])
            continue
        ratio = "-"
        if r.get("ratio_integrate") is not None:
            ratio = f"{fmt(r['ratio_integrate'])} / {fmt(r['ratio_total'])}"
        st = r["status"] if r["status"] == "complete" else f"{r['status']} at t={r['t_reached']:.4g}"
        steps = str(r["steps"]) + (f" ({r['rejected']} rej)" if r.get("rejected", -1) >= 0 else "")
        body.append([str(r["N"]), str(r["states"]), r["method"], fmt(r["integrate"] / t_end),
                     fmt(r["total"] / t_end), ratio, steps, str(r["rhs"]), str(r["jac"]), str(r["lu"]),
                     fmt(r.get("max_diff")), fmt(r.get("peak_ratio")), "yes" if r.get("recovered") else "no",
                     st[:60]])
    return head, body


def report(result) -> str:
    return "\n".join(bc.text_table(*_table(result)) + _notes(result))


def _notes(result) -> list[str]:
    a = result["args"]
    t_end = a["t_end"]
    L = ["",
         f"integ s/s, e2e s/s: wall s per simulated s (t_end {t_end:g} s); integ = inside the solver "
         "(rodas4: integrate calls less the one-off ordering/symbolic LU; scipy: the OdeSolver objects), "
         "e2e = rodas4: the whole gf.simulate call; scipy: this script's driver (System, forms, "
         "integration). "
         "'x vs scipy' = (time of the better scipy method) / (time of this method), integration / e2e. "
         f"All methods rtol {a['rtol']:g}, atol {a['atol']:g}. steps: rodas4 counts attempted steps "
         "(rejected in parentheses), scipy accepted steps (its step() retries internally). "
         f"max|dz|: largest difference of any state (pu) against 'rodas4 (ref)' (rtol {a['ref_rtol']:g}, "
         f"atol {a['ref_atol']:g}) at the {a['dt_out']:g} s output grid (and the event instants). "
         "peak iL/imax: largest bridge current / i_max over the output samples. recov: at t_end no "
         "converter saturated and every |v| within 0.05 pu of its pre-fault value."]
    for b in result["blocks"]:
        msg = (f"N = {b['N']}: {b['states']} states, mass_diag "
               + ("all ones (min node capacitance " + fmt(b["c_min"]) + " pu)" if b["mass_all_ones"]
                  else f"with {b['mass_zeros']} zeros") + f", fault bus {b['fault_bus']}, case build "
               f"{fmt(b['case_build_s'])} s")
        if b.get("other_cores_busy") is not None:
            msg += f", other processes kept {b['other_cores_busy']:.2f} cores busy"
        L.append(msg)
        if b.get("ref_check"):
            c = b["ref_check"]
            L.append(f"  reference check: rtol {c['rtol']:g} / atol {c['atol']:g} vs the reference: max|dz| "
                     f"{fmt(c['max_diff'])} ({c['state']}), {c['steps']} steps")
        if b.get("driver_check"):
            c = b["driver_check"]
            L.append(f"  driver check: the scipy runs' segment driver with Rodas4 vs gf.simulate: max|dz| "
                     f"{fmt(c['max_diff'])}, steps {c['steps_driver']} vs {c['steps_simulate']}")
    for r in result["rows"]:
        if r["status"] == "skipped":
            L.append(f"N = {r['N']} {r['method']} skipped: estimated {r['estimate_s']:.3g} s > budget "
                     f"{a['scipy_budget']:g} s ({r['estimate_how']})")
        elif r["status"] not in ("complete", "skipped"):
            L.append(f"N = {r['N']} {r['method']}: {r['status']} at t = {r['t_reached']:.5g} s after "
                     f"{r['total']:.3g} s {r.get('message', '')}")
        if r.get("max_diff_state") and r["method"] != "rodas4 (ref)":
            L.append(f"N = {r['N']} {r['method']}: max|dz| {fmt(r['max_diff'])} in state "
                     f"{r['max_diff_state']}")
    L.extend(result.get("notes_run", []))
    L += ["", "where the time goes (rodas4 kernels timed one by one from Python on the fault-on form, less "
          "the call overhead of a compiled no-op with the same arguments; 'vector ops' = the n-vector loops "
          "of one step replicated in this script (_step_vector_ops) plus the dense outputs; 'unaccounted' = "
          "measured minus the sum: cache misses inside the step loop, where each kernel finds its data "
          "evicted by the others, and memory traffic of other processes):"]
    for r in result["rows"]:
        if r["method"] == "rodas4":
            L.append(f"  N = {r['N']} rodas4 e2e {fmt(r['total'])} s = integration {fmt(r['integrate'])} + "
                     f"ordering/symbolic LU {fmt(r['structure'])} + System {fmt(r['system'])} + "
                     f"{r['n_forms']} DynamicForm builds {fmt(r['form_build'])} + initial/consistent "
                     f"{fmt(r['net_init'])} + signals {fmt(r['signals'])} + rest {fmt(r['other'])} s; "
                     f"of these, algebraic-network factorizations (System.set_network, unused by the "
                     f"dynamic form) {fmt(r.get('set_network'))} s"
                     + (f" (best of {r['repeats']}, spread {100 * r['spread']:.0f} %)"
                        if r.get("repeats", 1) > 1 else ""))
            b = next(x for x in result["blocks"] if x["N"] == r["N"])
            k = b.get("kernels")
            if k and r.get("breakdown"):
                per = r["integrate"] / max(r["steps"], 1)
                L.append(f"    per step {fmt(per * 1e3)} ms; kernels per call: RHS {fmt(k['rhs_s'] * 1e3)} "
                         f"ms, Jacobian {fmt(k['jac_s'] * 1e3)} ms, build W {fmt(k['build_w_s'] * 1e3)} ms, "
                         f"numeric LU {fmt(k['lu_s'] * 1e3)} ms (nnz L+U {k['nnz_LU']}, {k['lu_flops']} "
                         "mult-adds; SuperLU COLAMD on the same W "
                         f"{fmt(k['superlu_colamd_s'] * 1e3)} ms, nnz {k['superlu_nnz']}), LU solve "
                         f"{fmt(k['solve_s'] * 1e3)} ms; nnz J {k['nnz_J']}")
                tot = r["integrate"]
                L.append("    integration (run counts x per-call times) = " + " + ".join(
                    f"{name} {fmt(v)} s ({100 * v / tot:.0f} %)" for name, v in r["breakdown"].items()))
            segs = r.get("segments") or []
            if segs:
                L.append("    segments: " + "; ".join(
                    f"[{s['t0']:g}, {s['t1']:g}] {s['counters'].get('steps', '?')} steps {fmt(s['wall'])} s"
                    for s in segs))
        elif r["method"] in SCIPY_METHODS and r["status"] != "skipped" and "fun_s" in r:
            tot = r["integrate"]
            L.append(f"  N = {r['N']} {r['method']} integration {fmt(tot)} s = fun {fmt(r['fun_s'])} + jac "
                     f"{fmt(r['jac_s'])} + splu {fmt(r['lu_s'])} ({r['lu']}) + LU solves {fmt(r['solve_s'])} "
                     f"({r['n_solve']}) + scipy's Python {fmt(r['scipy_rest_s'])} s "
                     f"({100 * r['scipy_rest_s'] / max(tot, 1e-12):.0f} %)")
    L += ["", "targets:"]
    for t in result["targets"]:
        L.append(f"  {pf(t['ok'])}  {t['target']}: measured {fmt(t['value'])} {t['unit']} "
                 f"{t['note']}".rstrip())
    other = result.get("other_cores_busy_overall")
    if other is not None:
        L.append("")
        L.append(f"machine load: other processes kept on average {other:.2f} cores busy during the run "
                 f"(load average at end {[round(x, 2) for x in result['loadavg_end']]})"
                 + ("; timings may be noisy (shared memory bandwidth)" if other > 0.25 else ""))
    return L


def markdown(result, text) -> str:
    return bc.markdown_report("Stiff benchmark (studies/bench_stiff.py)",
                              f"{bc.machine_line(result['machine'])}.", *_table(result), _notes(result), text)
