#!/usr/bin/env python
"""Engine benchmark: wall time per simulated second on mesh(N), platform vs. plain numpy/scipy.

For each N (``--sizes``) and controller (``--controllers``, default parameters)
mesh(N) (``gridforming.load_case("mesh", n=N, seed=0)``) is simulated for
``--t-end`` s with all loads stepped by +20 % at t = 0.2 s
(``gridforming.LoadChange(0.2, scale=1.2)``), rtol 1e-6, atol 1e-8, output
every 0.01 s, by

(a) the platform: ``gridforming.simulate(..., solver="dopri5")`` (compiled
    Dormand-Prince over the compiled right-hand side).  Reported: the whole
    call, and its parts (solver integration, network factorizations,
    signal evaluation, the rest = validation, parameter setup, events),
    measured by wrapping the solver's ``integrate`` and ``System.set_network``
    / ``System.signals`` from this script (the library is not changed);
(b) a plain numpy + scipy implementation of the same equations written in
    ``_bench_engine_baseline.py`` (class ``NumpyBaseline``): the network from the case
    tables (``build_augmented`` + ``load_admittance`` for the matrices; the
    elimination of the non-converter nodes by ``scipy.sparse.linalg.splu`` of
    Y_BB here), vectorized right-hand sides of PH-LVOC (local gradient mode,
    docs/model.md 3.1) and dVOC (docs/model.md 3.2, quadratic Phi) with the parameters
    read from the platform's parameter matrix ``gridforming.System(case,
    ctrl).P``, and ``scipy.integrate.solve_ivp(method="RK45")`` on the two
    pieces [0, 0.2] and [0.2, t_end] with a re-factorization at the load step;
(c) scipy BDF through the platform (``solver="bdf"``, with the analytic dense
    Jacobian of the network-eliminated ODE), only up to ``--bdf-max-n``;
(d) the platform's compiled Rodas4 (``solver="rodas4"``) on the sparse DAE
    form (states + node voltages, sparse analytic Jacobian, mass diag(I, 0)).

Reported: seconds per simulated second, the ratios (b)/(a) and (c)/(a), the
largest state difference between (a) and (b), (a) and (c) on the common output
grid, numba compilation (cold and cached, in subprocesses), one right-hand side
evaluation in ns per converter, the targets with PASS/MISS, and machine info.
The table is written as JSON and Markdown to ``data/results/bench_engine/``.

Times exclude one-time numba compilation (a warm-up run comes first); runs
shorter than ``--repeat-below`` s are repeated (best of ``--repeats``).
OpenBLAS is limited to ``--blas-threads`` threads (default 1, set before numpy
is imported): with OpenBLAS' default two threads while another process kept
the second core busy, SuperLU's factorization of Y_BB at N = 10000 was
measured at 1.2 to 92 s instead of 0.15 s; ``--blas-check`` measures both
settings in subprocesses (the slowdown only shows while the other core is busy).

Run: ``python studies/bench_engine.py`` (about 2 minutes on 2 cores).
"""

from __future__ import annotations

import argparse
import os
import sys

_PRE = argparse.ArgumentParser(add_help=False)
_PRE.add_argument("--blas-threads", default="1")
_PRE.add_argument("--numba-cache-dir", default="platform")
_BLAS_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
_PRE_NS = _PRE.parse_known_args()[0]
if _PRE_NS.blas_threads != "default":
    for _var in _BLAS_VARS:
        os.environ[_var] = str(_PRE_NS.blas_threads)
_FRESH_CACHE = None
if _PRE_NS.numba_cache_dir == "fresh":
    import tempfile as _tempfile

    _FRESH_CACHE = _tempfile.mkdtemp(prefix="gf-bench-numba-")
    os.environ["NUMBA_CACHE_DIR"] = _FRESH_CACHE
elif _PRE_NS.numba_cache_dir != "platform":
    os.environ["NUMBA_CACHE_DIR"] = _PRE_NS.numba_cache_dir

import contextlib  # noqa: E402
import importlib  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

import gridforming as gf  # noqa: E402
from gridforming.network.algebraic import lu_tri  # noqa: E402
from gridforming.system import _ports, system_rhs  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))  # studies/, also when this file is loaded by path
import _bench_common as bc  # noqa: E402
from _bench_engine_baseline import NumpyBaseline  # noqa: E402
from _bench_engine_report import markdown, report, targets  # noqa: E402

# the module (the package attribute ``gridforming.simulate`` is the function)
gf_simulate = importlib.import_module("gridforming.routine.model")

REPO = Path(__file__).resolve().parents[1]
OUT_DIR = REPO / "data" / "results" / "bench_engine"

COMPILE_CMD = ("import gridforming as gf, time; t=time.time(); c=gf.load_case('mesh', n=10, seed=0); "
               "gf.simulate(c,'ph-lvoc',t_end=0.01); gf.simulate(c,'dvoc',t_end=0.01); "
               "print(time.time()-t)")

BLAS_CHECK_CODE = """
import time, gridforming as gf
from gridforming.network.algebraic import AlgebraicNetwork, initial_network_state
c = gf.load_case('mesh', n={n}, seed=0)
st = initial_network_state(c)
ts = []
for _ in range(3):
    t = time.perf_counter(); AlgebraicNetwork(c, st); ts.append(time.perf_counter() - t)
print(min(ts), max(ts))
"""


# ---------------------------------------------------------------------------
# (a), (c): the platform, with a timing breakdown
# ---------------------------------------------------------------------------


class Probe:
    def __init__(self):
        self.integrate = 0.0
        self.factor = 0.0
        self.signals = 0.0
        self.n_factor = 0


@contextlib.contextmanager
def instrumented(probe: Probe):
    """Time the solver's ``integrate`` and System.set_network / .signals inside ``gf.simulate``."""
    orig_make, orig_system = gf_simulate.make_solver, gf_simulate.System

    def make_solver(*args, **kwargs):
        slv = orig_make(*args, **kwargs)
        inner = slv.integrate

        def integrate(*a, **k):
            t0 = time.perf_counter()
            try:
                return inner(*a, **k)
            finally:
                probe.integrate += time.perf_counter() - t0

        slv.integrate = integrate
        return slv

    class TimedSystem(orig_system):
        def set_network(self, state):
            t0 = time.perf_counter()
            try:
                return super().set_network(state)
            finally:
                probe.factor += time.perf_counter() - t0
                probe.n_factor += 1

        def signals(self, ts, X, out=None):
            t0 = time.perf_counter()
            try:
                return super().signals(ts, X, out)
            finally:
                probe.signals += time.perf_counter() - t0

    gf_simulate.make_solver, gf_simulate.System = make_solver, TimedSystem
    try:
        yield probe
    finally:
        gf_simulate.make_solver, gf_simulate.System = orig_make, orig_system


def run_platform(case, ctrl, solver, args):
    probe = Probe()
    with instrumented(probe):
        t0 = time.perf_counter()
        run = gf.simulate(case, ctrl, t_end=args.t_end, events=[gf.LoadChange(args.t_event,
                                                                                scale=args.load_scale)],
                          solver=solver, rtol=args.rtol, atol=args.atol, dt_out=args.dt_out,
                          progress=False)
        total = time.perf_counter() - t0
    return {"total": total, "integrate": probe.integrate, "factor": probe.factor,
            "n_factor": probe.n_factor, "signals": probe.signals,
            "other": total - probe.integrate - probe.factor - probe.signals,
            "wall_time_s": run.wall_time_s, "stats": dict(run.stats), "run": run}


# ---------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------


def max_diff(ta, Xa, tb, Xb) -> float:
    """max |Xa - Xb| over the common output times."""
    ia, ib = bc.common_samples(ta, tb)
    if not len(ia):
        return float("nan")
    return float(np.max(np.abs(Xa[ia] - Xb[ib])))


def rhs_timing(case, ctrl: str) -> dict:
    """One platform RHS evaluation (system_rhs), its network part (_ports), and the numpy RHS."""
    n = case.n_conv
    s = gf.System(case, ctrl)
    x = s.x0.copy()
    dx = np.zeros_like(x)
    arr, sa, buf = s.net.arrays, s.sa, s.buf
    t_rhs, ncalls = bc.time_calls(lambda: system_rhs(0.0, x, dx, arr, sa, buf))
    t_net, _ = bc.time_calls(lambda: _ports(0.0, x, arr, sa, buf))
    # the network's two triangular solves alone, on their own (the RHS's floor on one core); the
    # right-hand side is reset before every solve (repeated in place, y -> Y_BB^-1 y shrinks
    # towards denormals and zeros, which the forward pass skips) and the reset's time subtracted
    y0 = np.full(arr.nB, 1e-3 + 0j)
    y = y0.copy()

    def tri():
        y[:] = y0
        lu_tri(arr.nB, arr.Lp, arr.Li, arr.Lx, arr.Up, arr.Ui, arr.Ux, arr.Ud, arr.sym, y)

    def reset():
        y[:] = y0

    t_tri = max(bc.time_calls(tri)[0] - bc.time_calls(reset)[0], 0.0)
    base = NumpyBaseline(case, ctrl, s.P)
    fb = base.rhs(base.factorize(1.0))
    t_np, _ = bc.time_calls(lambda: fb(0.0, x))
    return {"N": n, "ns_per_conv": t_rhs / n * 1e9, "calls_per_batch": ncalls,
            "network_part_ns_per_conv": t_net / n * 1e9,
            "triangular_solves_ns_per_conv": t_tri / n * 1e9,
            "numpy_baseline_ns_per_conv": t_np / n * 1e9, "lu_nnz": int(s.net.nnz_lu)}


def compile_times(timeout=600) -> dict:
    """Cold and cached numba compilation in subprocesses with a fresh NUMBA_CACHE_DIR."""
    tmp = tempfile.mkdtemp(prefix="gf-numba-cache-")
    env = dict(os.environ, NUMBA_CACHE_DIR=tmp)
    out = {"cache_dir": tmp}

    def entries():
        return sorted(str(p.relative_to(tmp)) for p in Path(tmp).rglob("*.nbc"))

    try:
        for key in ("cold", "cached"):
            t0 = time.perf_counter()
            r = subprocess.run([sys.executable, "-c", COMPILE_CMD], env=env, capture_output=True,
                               text=True, timeout=timeout, cwd=REPO)
            wall = time.perf_counter() - t0
            try:
                out[key] = float(r.stdout.strip().splitlines()[-1])
            except (ValueError, IndexError):
                out[key] = float("nan")
                out[key + "_error"] = (r.stderr or r.stdout)[-500:]
            out[key + "_process_wall"] = wall
            out[key + "_cache_entries"] = entries()
        new = sorted(set(out["cached_cache_entries"]) - set(out["cold_cache_entries"]))
        out["recompiled_in_cached_run"] = [e.split("/")[-1].split(".py")[0] for e in new]
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out


def blas_check(n: int, timeout=600) -> dict:
    """Platform network factorization at N with 1 BLAS thread and with OpenBLAS' default."""
    out = {"n": n}
    for key in ("one_thread", "default_threads"):
        env = {k: v for k, v in os.environ.items() if k not in _BLAS_VARS}
        if key == "one_thread":
            env.update({v: "1" for v in _BLAS_VARS})
        r = subprocess.run([sys.executable, "-c", BLAS_CHECK_CODE.format(n=n)], env=env,
                           capture_output=True, text=True, timeout=timeout, cwd=REPO)
        try:
            lo, hi = (float(s) for s in r.stdout.split()[-2:])
            out[key] = {"min_s": lo, "max_s": hi}
        except ValueError:
            out[key] = {"error": (r.stderr or r.stdout)[-300:]}
    return out


# ---------------------------------------------------------------------------
# main
# ---------------------------------------------------------------------------


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="Results: data/results/bench_engine/bench_engine.{json,md}")
    p.add_argument("--sizes", default="10,100,1000,10000", help="mesh sizes N (comma separated)")
    p.add_argument("--controllers", default="ph-lvoc,dvoc", help="controllers (default parameters)")
    p.add_argument("--seed", type=int, default=0, help="mesh seed")
    p.add_argument("--t-end", type=float, default=1.0, help="simulated time (s)")
    p.add_argument("--t-event", type=float, default=0.2, help="load step time (s)")
    p.add_argument("--load-scale", type=float, default=1.2, help="load step: all loads times this")
    p.add_argument("--rtol", type=float, default=1e-6)
    p.add_argument("--atol", type=float, default=1e-8)
    p.add_argument("--dt-out", type=float, default=0.01, help="output grid step (s)")
    p.add_argument("--repeats", type=int, default=3, help="best of this many for fast runs")
    p.add_argument("--repeat-below", type=float, default=5.0,
                   help="repeat a run only if it took less than this (s)")
    p.add_argument("--min-repeat-time", type=float, default=0.3,
                   help="for runs shorter than --repeat-below, keep repeating (max 30) until this many s")
    p.add_argument("--skip-baseline-above", type=int, default=0,
                   help="skip the numpy/RK45 baseline (b) for N above this (0: never skip)")
    p.add_argument("--no-rodas", action="store_true",
                   help="skip (d): the platform's compiled Rodas4 on the sparse DAE form")
    p.add_argument("--bdf-max-n", type=int, default=1000,
                   help="largest N for scipy BDF (c); its dense 2N x 2N Jacobian is O(N^2) memory, "
                        "O(N^3) per LU")
    p.add_argument("--rhs-n", type=int, default=None, help="N of the RHS timing (default: largest size)")
    p.add_argument("--blas-threads", default="1",
                   help="OpenBLAS/OMP/MKL threads, set before numpy is imported ('default': leave)")
    p.add_argument("--numba-cache-dir", default="platform",
                   help="numba cache of this process: 'platform' (the sources' __pycache__ or an inherited "
                        "NUMBA_CACHE_DIR), 'fresh' (a private temporary dir, removed at the end), or a path")
    p.add_argument("--no-compile", action="store_true", help="skip the compilation-time subprocesses")
    p.add_argument("--blas-check", action=argparse.BooleanOptionalAction, default=True,
                   help="time the platform's network factorization at the largest N with 1 and with "
                        "the default number of BLAS threads (subprocesses)")
    p.add_argument("--out", type=Path, default=OUT_DIR, help="output folder")
    a = p.parse_args(argv)
    a.sizes = [int(s) for s in a.sizes.split(",") if s.strip()]
    a.controllers = [s.strip() for s in a.controllers.split(",") if s.strip()]
    if not 0 < a.t_event < a.t_end:
        p.error("need 0 < --t-event < --t-end")
    return a


def main(argv=None) -> int:
    args = parse_args(argv)
    mon_all = bc.CpuMonitor()
    info = bc.machine_info(_BLAS_VARS, REPO)
    print("== gridforming engine benchmark ==")
    print(f"machine: {info['cpu_count']} CPUs ({info['cpus_usable']} usable), {info['cpu_model']}; "
          f"python {info['python']}, numpy {info['numpy']}, scipy {info['scipy']}, "
          f"numba {info['numba']}, gridforming {info['gridforming']}")
    print(f"BLAS threads: {info['blas_threads']}; load average at start {info['loadavg_start']}")
    print(f"scenario: mesh(N, seed={args.seed}), load step x{args.load_scale} at t = {args.t_event} s, "
          f"t_end = {args.t_end} s, rtol {args.rtol:g}, atol {args.atol:g}, dt_out {args.dt_out} s")
    sys.stdout.flush()

    # ---- warm-up (JIT compile / cache load), timed on its own
    warm = {}
    c10 = gf.load_case("mesh", n=10, seed=args.seed)
    for ctrl in args.controllers:
        t0 = time.perf_counter()
        run_platform(c10, ctrl, "dopri5", args)
        warm[ctrl] = time.perf_counter() - t0
        if any(n <= args.bdf_max_n for n in args.sizes):
            run_platform(c10, ctrl, "bdf", args)
        if not args.no_rodas:
            run_platform(c10, ctrl, "rodas4", args)
        NumpyBaseline(c10, ctrl, gf.System(c10, ctrl).P).run(
            np.arange(3) * 0.01, 0.02, 0.01, args.load_scale, args.rtol, args.atol)
    print("in-process first simulate call per controller, in order (JIT compile or cache load + run, "
          "mesh(10)): "
          + ", ".join(f"{k} {v:.2f} s" for k, v in warm.items()))
    sys.stdout.flush()

    rows = []
    cases = {}
    for n in args.sizes:
        t0 = time.perf_counter()
        case = gf.load_case("mesh", n=n, seed=args.seed)
        t_case = time.perf_counter() - t0
        cases[n] = case
        for ctrl in args.controllers:
            mon = bc.CpuMonitor()
            row = {"N": n, "controller": ctrl, "case_build_s": t_case}
            a = bc.best_of(lambda case=case, ctrl=ctrl: run_platform(case, ctrl, "dopri5", args),
                           args.repeats, args.repeat_below, args.min_repeat_time)
            run_a = a.pop("run")
            if run_a.status != "complete":
                raise RuntimeError(f"platform run failed: {run_a.message}")
            row["a"] = {k: v for k, v in a.items()}
            # (b)
            if args.skip_baseline_above and n > args.skip_baseline_above:
                row["b"] = None
                row["b_skipped"] = f"N > --skip-baseline-above {args.skip_baseline_above}"
            else:
                sysP = gf.System(case, ctrl)
                base = NumpyBaseline(case, ctrl, sysP.P)
                # same equations: compare the right-hand sides at a perturbed state
                rng = np.random.default_rng(1)
                xp = sysP.x0 + 1e-3 * rng.standard_normal(sysP.nx)
                fa = sysP.rhs(0.0, xp)
                fb = base.rhs(base.factorize(1.0))(0.0, xp)
                row["rhs_check_maxabs"] = float(np.max(np.abs(fa - fb)))
                row["rhs_scale"] = float(np.max(np.abs(fa)))
                b = bc.best_of(lambda base=base, run_a=run_a: base.run(run_a.t, args.t_end, args.t_event,
                                                                         args.load_scale, args.rtol,
                                                                         args.atol),
                               args.repeats, args.repeat_below, args.min_repeat_time)
                Xb = b.pop("x")
                row["b"] = b
                row["diff_ab"] = max_diff(run_a.t, run_a.x, run_a.t[:len(Xb)], Xb)
            # (c)
            if n <= args.bdf_max_n:
                c = bc.best_of(lambda case=case, ctrl=ctrl: run_platform(case, ctrl, "bdf", args),
                               args.repeats, args.repeat_below, args.min_repeat_time)
                run_c = c.pop("run")
                row["c"] = c
                row["diff_ac"] = max_diff(run_a.t, run_a.x, run_c.t, run_c.x)
            else:
                row["c"] = None
                row["c_skipped"] = (f"N > {args.bdf_max_n}: the dense 2N x 2N Jacobian "
                                    f"({(2 * n) ** 2 * 8 / 1e9:.1f} GB per copy, O(N^3) LU each "
                                    "step; the platform refuses the dense Kron map above 4000 converters)")
            # (d) the platform's compiled stiff solver on the sparse DAE form
            if not args.no_rodas:
                d = bc.best_of(lambda case=case, ctrl=ctrl: run_platform(case, ctrl, "rodas4", args),
                               args.repeats, args.repeat_below, args.min_repeat_time)
                run_d = d.pop("run")
                row["d"] = d
                row["diff_ad"] = max_diff(run_a.t, run_a.x, run_d.t, run_d.x)
            row["other_cores_busy"] = mon.other_cores()
            rows.append(row)
            _print_row_progress(row, args)

    # ---- one RHS evaluation at N = rhs_n
    rhs_n = args.rhs_n or max(args.sizes)
    case = cases.get(rhs_n) or gf.load_case("mesh", n=rhs_n, seed=args.seed)
    rhs = {ctrl: rhs_timing(case, ctrl) for ctrl in args.controllers}

    comp = None if args.no_compile else compile_times()
    blas = blas_check(max(args.sizes)) if args.blas_check else None
    other = mon_all.other_cores()
    result = {"machine": info, "args": bc.args_dict(args),
              "rows": rows, "rhs": rhs, "compile": comp, "blas_check": blas,
              "other_cores_busy_overall": other, "loadavg_end": list(os.getloadavg())}
    result["targets"] = targets(rows, rhs, args.t_end)
    text = report(result)
    print()
    print(text)
    bc.write_results(args.out, "bench_engine", result, markdown(result, text))
    return 0


def _print_row_progress(row, args):
    a, b, c = row["a"], row.get("b"), row.get("c")
    msg = (f"  N={row['N']:>6} {row['controller']:<8} (a) {a['total'] / args.t_end:.4g} s/s "
           f"[integrate {a['integrate']:.3g} s, {a['stats']['rhs']} rhs]")
    if b:
        msg += f"  (b) {b['total'] / args.t_end:.4g} s/s [{b['nfev']} rhs]"
    if c:
        msg += f"  (c) {c['total'] / args.t_end:.4g} s/s"
    print(msg)
    sys.stdout.flush()


if __name__ == "__main__":
    try:
        rc = main()
    finally:
        if _FRESH_CACHE:
            shutil.rmtree(_FRESH_CACHE, ignore_errors=True)
    sys.exit(rc)
