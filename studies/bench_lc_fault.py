#!/usr/bin/env python
"""Benchmark and diagnosis: a bolted fault on ``cigre-mv-der`` at the ``lc`` fidelity, by limiter.

The issue's fleet scenario (issue 12, item 5): ``cigre-mv-der``, every converter ``lc`` dVOC
(``--controller``), ``rodas4`` at rtol 1e-5 / atol 1e-7, 1 s with a 150 ms bolted fault
(x = 1e-4 pu) at bus 8.  For each limiter (``--limiters``) the script measures, in one process:

* the wall time of a prepared run (best of ``--repeats``), its Rosenbrock steps and rejections,
  and the steps taken inside the fault (a run to the clearing less a run to the fault);
* the accuracy: the largest state error against a reference run at rtol 1e-9 / atol 1e-11, in
  units of each state's scale (max |x| over the reference run, at least 1);
* the modes inside the fault: the system with the fault applied is linearized at the state
  2/3 of the way through the fault (``gridforming.small_signal``, DAE form; that state is not
  an equilibrium, the linearization is the local one), with the fastest mode, the least damped
  mode above ``--fast-hz`` and the states that participate most in it; and at the state
  ``--onset`` after the fault's onset, with the mode of largest real part (a positive one is a
  local instability: growth the solver must follow, not a numerical failure).

Why: a run's step count is set by what the solver must resolve.  The report's verdict compares
each limiter's fault steps with those of saturation alone and names the least damped fast mode
the limiter leaves in the fault, so the cost of a limiter is traced to its dynamics (or not).

    python studies/bench_lc_fault.py [--limiters saturation,saturation+virtual-impedance]
        [--controller dvoc] [--repeats 3] [--out DIR]
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import _bench_common as bc
import numpy as np

import gridforming as gf
from gridforming import inner

REPO = Path(__file__).resolve().parents[1]
OUT_DIR = REPO / "data" / "results" / "bench_lc_fault"
LIMITERS = ("saturation", "saturation+virtual-impedance", "virtual-impedance", "none")


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--case", default="cigre-mv-der")
    p.add_argument("--controller", default="dvoc")
    p.add_argument("--limiters", default=",".join(LIMITERS),
                   help="comma separated, of: " + ", ".join(inner.LIMITERS))
    p.add_argument("--fault-bus", default="8")
    p.add_argument("--fault-x", type=float, default=1e-4, help="fault reactance, pu (system base)")
    p.add_argument("--t-fault", type=float, default=0.2)
    p.add_argument("--duration", type=float, default=0.15)
    p.add_argument("--t-end", type=float, default=1.0)
    p.add_argument("--rtol", type=float, default=1e-5)
    p.add_argument("--atol", type=float, default=1e-7)
    p.add_argument("--dt-out", type=float, default=1e-3, help="output grid step, s")
    p.add_argument("--fast-hz", type=float, default=1000.0,
                   help="modes above this frequency count as fast (Hz)")
    p.add_argument("--onset", type=float, default=5e-5,
                   help="also linearize this long after the fault's onset, s")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--out", type=Path, default=OUT_DIR)
    a = p.parse_args(argv)
    a.limiters = [s.strip() for s in a.limiters.split(",") if s.strip()]
    for s in a.limiters:
        if s not in inner.LIMITERS:
            p.error(f"--limiters: unknown limiter {s!r} (known: {', '.join(inner.LIMITERS)})")
    if not 0 < a.t_fault < a.t_fault + a.duration < a.t_end:
        p.error("need 0 < t_fault < t_fault + duration < t_end")
    return a


def fault_modes(case, args, params: dict, fault, x: np.ndarray, t: float) -> dict:
    """Fastest and least damped fast mode of the faulted system linearized at (t, x)."""
    system = gf.System(case, args.controller, params, fidelity="lc")
    bc.apply_onset(system, fault, x, t)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # not an equilibrium: the local linearization is wanted
        ss = gf.small_signal(system, x, t, form="dae")
    lam = ss.eigenvalues
    f = np.abs(lam.imag) / (2 * np.pi)
    zeta = -lam.real / np.maximum(np.abs(lam), 1e-300)
    fast = np.flatnonzero(f > args.fast_hz)
    k = int(np.argmax(lam.real))
    out = {"max_abs_lambda": float(np.abs(lam).max()), "max_real": float(lam.real[k]),
           "max_real_f_hz": float(f[k]),
           "max_real_states": [ss.state_names[j] for j in np.argsort(-ss.participation[:, k])[:4]]}
    if len(fast):
        i = fast[np.argmin(zeta[fast])]
        top = np.argsort(-ss.participation[:, i])[:4]
        out.update(least_damped_fast={"f_hz": float(f[i]), "zeta": float(zeta[i]),
                                      "real": float(lam[i].real),
                                      "states": [ss.state_names[k] for k in top]})
    return out


def bench_limiter(case, args, limiter: str, fault) -> dict:
    params = {"limiter": limiter}
    model = gf.prepare(case, args.controller, params, fidelity="lc", solver="rodas4",
                       rtol=args.rtol, atol=args.atol)
    run = lambda t_end: model.run(t_end, [fault], dt_out=args.dt_out, progress=False,  # noqa: E731
                                  raise_on_failure=False, verdict=False)
    r = run(args.t_end)  # warm-up (compilation or cache load)
    times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        r = run(args.t_end)
        times.append(time.perf_counter() - t0)
    t_clear = args.t_fault + args.duration
    before, through = run(args.t_fault), run(t_clear)
    row = {"limiter": limiter, "status": r.status, "message": r.message, "wall_s": min(times),
           "steps": int(r.stats.get("steps", 0)), "rejected": int(r.stats.get("rejected", 0)),
           "fault_steps": int(through.stats.get("steps", 0) - before.stats.get("steps", 0)),
           "peak_i_ratio": float(np.max(r.signal("i_ratio"))) if len(r.t) else float("nan")}
    ref_model = gf.prepare(case, args.controller, params, fidelity="lc", solver="rodas4",
                           rtol=1e-9, atol=1e-11)
    ref = ref_model.run(args.t_end, [fault], dt_out=args.dt_out, progress=False, raise_on_failure=False,
                        verdict=False)
    if r.status == "complete" and ref.status == "complete":
        ia, ib = bc.common_samples(r.t, ref.t)
        scale = np.maximum(np.max(np.abs(ref.x), axis=0), 1.0)
        row["error"] = float(np.max(np.abs(r.x[ia] - ref.x[ib]) / scale))
    t_in = args.t_fault + 2.0 * args.duration / 3.0
    inside = run(t_in)
    if inside.status == "complete":
        row["modes"] = fault_modes(case, args, params, fault, inside.x[-1], t_in)
    t_on = args.t_fault + args.onset
    onset = run(t_on)
    if onset.status == "complete":
        row["onset_modes"] = fault_modes(case, args, params, fault, onset.x[-1], t_on)
    return row


def verdict(rows: list[dict], duration: float) -> list[str]:
    """What the measurements say, computed from them.  A mode at the fault's onset counts as
    unstable when it would grow by more than e within the fault (Re lambda * duration > 1): the
    near-zero modes of the common rotation are not."""
    base = next((r for r in rows if r["limiter"] == "saturation" and r["status"] == "complete"), None)
    lines = []
    for r in rows:
        m = r.get("modes", {}).get("least_damped_fast")
        mode = (f"least damped fast mode in the fault {m['f_hz']:.0f} Hz, zeta {m['zeta']:.3f} "
                f"({', '.join(m['states'])})") if m else "no mode above the fast threshold"
        on = r.get("onset_modes")
        if on and on["max_real"] * duration > 1.0:
            lines.append(f"{r['limiter']}: linearly unstable at the fault's onset: a mode at "
                         f"{on['max_real_f_hz']:.0f} Hz grows at Re lambda = {on['max_real']:.3g} 1/s "
                         f"({', '.join(on['max_real_states'])})")
        if r["status"] != "complete":
            lines.append(f"{r['limiter']}: {r['status']} ({r['message']}); {mode}")
            continue
        ratio = (f"{r['fault_steps'] / base['fault_steps']:.1f}x the fault steps of saturation alone"
                 if base and base["fault_steps"] else "no saturation run to compare")
        lines.append(f"{r['limiter']}: {r['fault_steps']} steps in the fault, {ratio}; {mode}")
        rest = r["steps"] - r["fault_steps"]
        if rest > 0:
            ms = r["wall_s"] * 1e3
            lines.append(f"  with no step at all inside the fault and the same cost per step, this run "
                         f"would be {r['steps'] / rest:.1f}x faster ({ms * rest / r['steps']:.0f} ms "
                         f"against {ms:.0f})")
    return lines


def main(argv=None) -> int:
    args = parse_args(argv)
    case = gf.load_case(args.case)
    fault = gf.BusFault(args.t_fault, bus=args.fault_bus, x=args.fault_x, duration=args.duration)
    info = bc.machine_info(())
    print(bc.machine_line(info))
    print(f"scenario: {args.case}, {args.controller} at lc, rodas4 rtol {args.rtol:g} atol {args.atol:g}, "
          f"{args.t_end:g} s, BusFault(t={args.t_fault:g}, bus={args.fault_bus}, x={args.fault_x:g}, "
          f"duration={args.duration:g})")
    rows = []
    for lim in args.limiters:
        rows.append(bench_limiter(case, args, lim, fault))
        print(f"  {lim}: {rows[-1]['status']}, {rows[-1]['wall_s'] * 1e3:.1f} ms", flush=True)
    head = ["limiter", "status", "wall ms", "steps", "rejected", "fault steps", "error",
            "peak i/i_max (samples)", "fault: max |lambda|", "fault: least damped fast mode"]
    body = []
    for r in rows:
        m = r.get("modes", {})
        fm = m.get("least_damped_fast")
        body.append([r["limiter"], r["status"], bc.fmt(r["wall_s"] * 1e3), str(r["steps"]),
                     str(r["rejected"]), str(r["fault_steps"]), bc.fmt(r.get("error")),
                     bc.fmt(r["peak_i_ratio"]), bc.fmt(m.get("max_abs_lambda")),
                     f"{fm['f_hz']:.0f} Hz, zeta {fm['zeta']:.3f}" if fm else "-"])
    notes = verdict(rows, args.duration)
    text = "\n".join([*bc.text_table(head, body), "", *notes])
    print("\n" + text)
    md = bc.markdown_report("lc fault by limiter", bc.machine_line(info), head, body, notes, text)
    bc.write_results(args.out, "bench_lc_fault",
                     {"args": bc.args_dict(args), "machine": info, "rows": rows, "verdict": notes}, md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
