"""Targets and report of the engine benchmark (``bench_engine.py``): the targets with PASS/MISS,
the text table, the notes and the Markdown report, all from the result dict.
"""

from __future__ import annotations

import _bench_common as bc
from _bench_common import fmt, pf

TARGET_SPEEDUP_N10 = 25.0  # platform at least 25x faster than (b) at N = 10
TARGET_S_PER_S_N10000 = 0.5  # s wall per simulated second at N = 10000
TARGET_RHS_NS = 50.0  # ns per converter for one RHS at N = 10000


def targets(rows, rhs, t_end):
    out = []
    for r in rows:
        if r["N"] == 10 and r.get("b"):
            for part in ("total", "integrate"):
                ratio = r["b"][part] / r["a"][part]
                out.append({"target": f"N=10 {r['controller']}: (b)/(a) {part} >= {TARGET_SPEEDUP_N10:g}x",
                            "value": ratio, "unit": "x", "ok": bool(ratio >= TARGET_SPEEDUP_N10)})
        if r["N"] == 10000:
            for part in ("total", "integrate"):
                val = r["a"][part] / t_end
                out.append({"target": f"N=10000 {r['controller']}: (a) {part} <= "
                                      f"{TARGET_S_PER_S_N10000:g} s per simulated s",
                            "value": val, "unit": "s/s", "ok": bool(val <= TARGET_S_PER_S_N10000)})
    for ctrl, d in rhs.items():
        if d["N"] == 10000:
            ok = bool(d["ns_per_conv"] <= TARGET_RHS_NS)
            out.append({"target": f"N=10000 {ctrl}: one RHS <= {TARGET_RHS_NS:g} ns per converter",
                        "value": d["ns_per_conv"], "unit": "ns", "ok": ok})
    return out


def _table(result):
    t_end = result["args"]["t_end"]
    head = ["N", "ctrl", "(a) s/s", "(a) integ", "(a) factor", "(a) signals", "(a) rhs",
            "(b) s/s", "(b) integ", "(b) rhs", "(b)/(a)", "(b)/(a) integ", "(c) s/s", "(c)/(a)",
            "(c)/(a) integ", "(d) s/s", "(d) integ", "(d) steps", "max|a-b|", "max|a-c|", "max|a-d|",
            "|f_a-f_b|"]
    body = []
    for r in result["rows"]:
        a, b, c, d = r["a"], r.get("b"), r.get("c"), r.get("d")
        body.append([
            str(r["N"]), r["controller"], fmt(a["total"] / t_end), fmt(a["integrate"] / t_end),
            fmt(a["factor"]), fmt(a["signals"]), str(a["stats"]["rhs"]),
            fmt(b["total"] / t_end) if b else "skip", fmt(b["integrate"] / t_end) if b else "-",
            str(b["nfev"]) if b else "-",
            fmt(b["total"] / a["total"]) if b else "-", fmt(b["integrate"] / a["integrate"]) if b else "-",
            fmt(c["total"] / t_end) if c else "skip", fmt(c["total"] / a["total"]) if c else "-",
            fmt(c["integrate"] / a["integrate"]) if c else "-",
            fmt(d["total"] / t_end) if d else "skip", fmt(d["integrate"] / t_end) if d else "-",
            str(d["stats"]["steps"]) if d else "-",
            fmt(r.get("diff_ab")), fmt(r.get("diff_ac")), fmt(r.get("diff_ad")),
            fmt(r.get("rhs_check_maxabs")),
        ])
    return head, body


def report(result) -> str:
    return "\n".join(bc.text_table(*_table(result)) + _notes(result))


def _notes(result) -> list[str]:
    t_end = result["args"]["t_end"]
    L = ["",
         f"s/s = wall seconds per simulated second (t_end = {t_end:g} s). (a) platform "
         "gf.simulate(solver='dopri5'): whole call; 'integ' = the solver's integrate calls only; "
         "'factor' = the network "
         "factorizations (System construction + load step, s); 'signals' = signal evaluation (s). "
         "(b) numpy+scipy RK45 baseline of the same equations (whole = both network builds/"
         "factorizations + integration). (c) platform solver='bdf' (scipy BDF, dense analytic "
         "Jacobian). 'rhs' = RHS evaluations. max|a-b|, max|a-c|: largest state difference (pu) on "
         "the common output grid; |f_a-f_b|: largest difference of the two RHS at a perturbed state."]
    for r in result["rows"]:
        if r.get("c_skipped") and r["controller"] == result["rows"][0]["controller"]:
            L.append(f"(c) skipped at N = {r['N']}: {r['c_skipped']}.")
        if r.get("b_skipped"):
            L.append(f"(b) skipped at N = {r['N']} ({r['controller']}): {r['b_skipped']}.")
    rep = [r for r in result["rows"] if r["a"]["repeats"] > 1]
    if rep:
        sp = max(r["a"]["spread"] for r in rep)
        nrep = sorted({r["a"]["repeats"] for r in rep})
        L.append(f"repeats: runs < {result['args']['repeat_below']} s are best of >= "
                 f"{result['args']['repeats']} (more until {result['args']['min_repeat_time']} s spent; "
                 f"platform runs: {nrep[0]}-{nrep[-1]} repeats); largest spread (max/min - 1) of the "
                 f"platform repeats {sp * 100:.0f} %.")
    builds = {r["N"]: r["case_build_s"] for r in result["rows"]}
    L.append("case build (gf.load_case('mesh', n=N, seed): network + power flow), s: "
             + ", ".join(f"N={n}: {fmt(t)}" for n, t in builds.items()))
    L.append("")
    L.append("one RHS evaluation (gridforming.system.system_rhs, best of 7 batches):")
    for ctrl, d in result["rhs"].items():
        L.append(f"  {ctrl:<8} N = {d['N']}: {d['ns_per_conv']:.1f} ns per converter "
                 f"(network solve part {d['network_part_ns_per_conv']:.1f} ns, of which the two triangular "
                 f"solves alone {d.get('triangular_solves_ns_per_conv', float('nan')):.1f} ns; "
                 f"LU nnz {d['lu_nnz']}); "
                 f"numpy baseline RHS {d['numpy_baseline_ns_per_conv']:.0f} ns per converter")
    comp = result.get("compile")
    if comp:
        L.append("")
        L.append(f"numba compilation (subprocess, mesh(10), ph-lvoc + dvoc, t_end 0.01; includes the "
                 f"runs): cold {fmt(comp.get('cold'))} s, cached {fmt(comp.get('cached'))} s "
                 f"(fresh NUMBA_CACHE_DIR, then the same dir again; process walls "
                 f"{fmt(comp.get('cold_process_wall'))} / {fmt(comp.get('cached_process_wall'))} s incl. "
                 f"import). Cache entries (.nbc) after cold/cached: "
                 f"{len(comp.get('cold_cache_entries', []))}/{len(comp.get('cached_cache_entries', []))}"
                 + (f"; compiled again in the cached run (cache miss): "
                    f"{', '.join(comp['recompiled_in_cached_run'])}"
                    if comp.get("recompiled_in_cached_run") else "; nothing compiled again"))
    blas = result.get("blas_check")
    if blas:
        one, dft = blas.get("one_thread", {}), blas.get("default_threads", {})
        L.append(f"network factorization (gridforming AlgebraicNetwork, N = {blas['n']}, 3 runs, "
                 f"subprocess): 1 BLAS thread {fmt(one.get('min_s'))}-{fmt(one.get('max_s'))} s, "
                 f"OpenBLAS default threads {fmt(dft.get('min_s'))}-{fmt(dft.get('max_s'))} s "
                 "(the default-threads slowdown appears only while another process keeps a core busy)")
    L.append("")
    L.append("targets:")
    for t in result["targets"]:
        L.append(f"  {pf(t['ok'])}  {t['target']}: measured {fmt(t['value'])} {t['unit']}")
    other = result.get("other_cores_busy_overall")
    busy = [r["other_cores_busy"] for r in result["rows"] if r.get("other_cores_busy") is not None]
    L.append("")
    if other is not None:
        msg = (f"machine load: other processes kept on average {other:.2f} cores busy during the "
               f"benchmark (max {max(busy) if busy else 0:.2f} during one N/controller block; "
               f"load average at end {[round(x, 2) for x in result['loadavg_end']]}).")
        if other > 0.25 or (busy and max(busy) > 0.25):
            msg += (" Another process was using CPU: timings may be noisy (this benchmark is "
                    "single-threaded; with 2 cores it still had one to itself, but memory bandwidth and "
                    "BLAS threads are shared).")
        L.append(msg)
    return L


def markdown(result, text) -> str:
    m = result["machine"]
    return bc.markdown_report(
        "Engine benchmark (studies/bench_engine.py)",
        f"{bc.machine_line(m)}; BLAS threads {m['blas_threads']}.", *_table(result), _notes(result), text)

