"""Where the time goes in one Rodas4 step of the stiff benchmark (``bench_stiff.py``): the compiled
kernels timed one by one from Python on the fault-on form (less the call overhead of a compiled
no-op), the step's n-vector loops replicated here (:func:`_step_vector_ops`), and the run's counts
times these per-call times.
"""

from __future__ import annotations

import time

import _bench_common as bc
import numba
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from _bench_stiff_scenario import dynamic_form, make_system, scenario_events

from gridforming.dynamic import dyn_jac_kernel_py, dyn_kernel_py
from gridforming.network.sparse_lu import _numeric
from gridforming.solvers._lu import PIVOT_TOL, Structure, _build_w, _lu_solve
from gridforming.solvers.rosenbrock_tableaux import GAMMA, TABLEAU


@numba.njit
def _noop(*a):
    return 0


@numba.njit
def _step_vector_ops(x, f0, K, fu, ft, mass, u, r, xn, err, tab, h, rtol, atol, n_out, X_out):
    """The n-vector loops of one Rodas4 step as in ``rodas4_core`` (stage arguments and right-hand
    sides of the 6 stages, new solution and error, error norm, ``n_out`` dense outputs, f_t and
    1/diag(U)), without its kernel calls: their cost inside the step loop."""
    A = tab[0:6]
    C = tab[6:12]
    D = tab[13]
    B = tab[14]
    E = tab[15]
    H = tab[16:18]
    n = len(x)
    for i in range(n):
        ft[i] = (fu[i] - f0[i]) / 1e-8
    for i in range(n):
        r[i] = 1.0 / (1.0 + abs(r[i]))
    for s in range(6):
        if s == 0:
            for i in range(n):
                fu[i] = f0[i]
        else:
            for i in range(n):
                acc = 0.0
                for j in range(s):
                    acc += A[s, j] * K[j, i]
                u[i] = x[i] + acc
        hd = h * D[s]
        for i in range(n):
            acc = 0.0
            for j in range(s):
                acc += C[s, j] * K[j, i]
            r[i] = fu[i] + hd * ft[i] + mass[i] * (acc / h)
    for i in range(n):
        acc = 0.0
        ea = 0.0
        for j in range(6):
            acc += B[j] * K[j, i]
            ea += E[j] * K[j, i]
        xn[i] = x[i] + acc
        err[i] = ea
    s2 = 0.0
    for i in range(n):
        sc = atol + rtol * max(abs(x[i]), abs(xn[i]))
        q = err[i] / sc
        s2 += q * q
    for m in range(n_out):
        th = 0.5
        th1 = 0.5
        for i in range(n):
            h1 = 0.0
            h2 = 0.0
            for j in range(5):
                h1 += H[0, j] * K[j, i]
                h2 += H[1, j] * K[j, i]
            X_out[m, i] = th1 * x[i] + th * (xn[i] + th1 * (h1 + th * h2))
    return np.sqrt(s2 / n)


def kernel_profile(case, args, bus) -> dict:
    """Per-call times of Rodas4's parts on the fault-on form at a perturbed fault-on state."""
    system = make_system(case, args)
    form = dynamic_form(system, args, [bus])
    z = form.initial_state(system.x0)
    bc.apply_onset(system, scenario_events(args, bus)[0], z[: system.nx], args.t_fault)
    form = dynamic_form(system, args, [bus])
    z = z + 1e-3 * np.random.default_rng(3).standard_normal(form.n)
    indptr, indices, n = form.pattern
    t0 = time.perf_counter()
    st = Structure(indptr, indices, n)
    t_struct = time.perf_counter() - t0
    q, jmap, dpos, Wp, Wi, Lp, Li, Up, Ui = st.arrays
    dz = np.zeros(n)
    vals = np.zeros(len(indices))
    args_ = form.args
    # each kernel called from Python with its arguments, less the cost of the same call of a no-op
    # (argument unboxing, ~7 us for the form's argument tuple: inside the compiled loop there is none)

    def best(f):  # best time of one call over 5 batches of ~0.2 s
        return bc.time_calls(f, target_s=0.2, repeats=5, min_n=1)[0]

    def timed(fn, *a):
        return max(best(lambda: fn(*a)) - best(lambda: _noop(*a)), 0.0), best(lambda: _noop(*a))

    t_rhs, ovh = timed(dyn_kernel_py, 0.3, z, dz, args_)
    t_jac, _ = timed(dyn_jac_kernel_py, 0.3, z, vals, args_)
    mass_q = np.ascontiguousarray(form.mass_diag[q])
    Wx = np.zeros(len(Wi))
    rs = np.ones(n)
    h = 1e-4
    t_w, _ = timed(_build_w, n, h, GAMMA, vals, jmap, dpos, mass_q, Wp, Wi, Wx, rs)
    Lx, Ux, Ud, work = np.zeros(len(Li)), np.zeros(len(Ui)), np.zeros(n), np.zeros(n)
    bad = _numeric(n, Wp, Wi, Wx, Lp, Li, Up, Ui, Lx, Ux, Ud, work, PIVOT_TOL)
    t_lu, _ = timed(_numeric, n, Wp, Wi, Wx, Lp, Li, Up, Ui, Lx, Ux, Ud, work, PIVOT_TOL)
    Udi = 1.0 / Ud
    b = np.random.default_rng(4).standard_normal(n)
    y, o = np.zeros(n), np.zeros(n)
    t_sol, _ = timed(_lu_solve, n, q, rs, Lp, Li, Lx, Up, Ui, Ux, Udi, b, y, o)
    rng = np.random.default_rng(5)
    K = rng.standard_normal((6, n)) * 1e-3
    f0, fu, ft, u, r, xn, err = (rng.standard_normal(n) for _ in range(7))
    Xo = np.zeros((1, n))
    t_vec, _ = timed(_step_vector_ops, z, f0, K, fu, ft, np.ones(n), u, r, xn, err, TABLEAU, 1e-4, 1e-4,
                     1e-6, 0, Xo)
    t_vec1, _ = timed(_step_vector_ops, z, f0, K, fu, ft, np.ones(n), u, r, xn, err, TABLEAU, 1e-4, 1e-4,
                      1e-6, 1, Xo)
    lnnz = np.diff(Lp)
    flops = int(sum(int(lnnz[Ui[Up[j]:Up[j + 1]]].sum()) for j in range(n))) if n <= 400_000 else -1
    W = sp.csc_matrix((Wx.copy(), Wi, Wp), shape=(n, n))
    t0 = time.perf_counter()
    slu = spla.splu(W)
    t_superlu = time.perf_counter() - t0
    return {"n": n, "nnz_J": int(len(indices)), "nnz_W": int(len(Wi)), "nnz_LU": int(len(Li) + len(Ui) + n),
            "lu_flops": flops, "pivot_ok": bool(bad < 0), "structure_s": t_struct, "rhs_s": t_rhs,
            "jac_s": t_jac, "build_w_s": t_w, "call_overhead_s": ovh, "vector_ops_s": t_vec,
            "dense_output_s": max(t_vec1 - t_vec, 0.0), "lu_s": t_lu, "solve_s": t_sol,
            "superlu_colamd_s": t_superlu, "superlu_nnz": int(slu.L.nnz + slu.U.nnz)}


def rodas_breakdown(r: dict, kp: dict) -> dict:
    """The run's counts times the per-call kernel times, against its measured integration time."""
    parts = {"rhs": r["rhs"] * kp["rhs_s"], "jac": r["jac"] * kp["jac_s"],
             "build_W": r["lu"] * kp["build_w_s"], "LU": r["lu"] * kp["lu_s"],
             "solves": 6 * r["steps"] * kp["solve_s"],
             "vector ops": r["steps"] * kp["vector_ops_s"] + r["n_out"] * kp["dense_output_s"]}
    parts["unaccounted"] = r["integrate"] - sum(parts.values())
    return parts
