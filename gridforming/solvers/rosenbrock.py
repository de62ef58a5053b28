"""Compiled Rosenbrock methods (Rodas4, ROS34PW2) for M x' = f(t, x); the step loop in numba.

What the solver sees (never the system):

* ``problem.kernel = (f, args)``: numba function ``f(t, x, dx, args)`` writing f(t, x) into ``dx``;
* ``problem.jac_kernel = (j, jargs)``: numba function ``j(t, x, vals, jargs)`` writing the nonzero
  values of df/dx into ``vals`` (length ``indptr[n]``), in the order of
* ``problem.jac_pattern = (indptr, indices, n)``: a FIXED CSC pattern of df/dx (column k holds the
  rows ``indices[indptr[k]:indptr[k + 1]]``; duplicates are summed; the pattern need not contain the
  diagonal).  The pattern must be the same at every call; values outside it are not seen;
* ``problem.mass_diag``: the diagonal of the constant mass matrix M (1 for differential, 0 for
  algebraic rows: semi-explicit index-1 DAEs 0 = g(t, x)), or ``problem.mass`` as a diagonal matrix,
  or neither (M = I);
* ``problem.autonomous``: True if f does not depend on t explicitly (df/dt = 0); otherwise df/dt is
  a forward difference ``(f(t + dt, x) - f(t, x)) / dt`` with ``dt = sqrt(eps max(1e-5, |t|))`` (as
  Hairer's RODAS), at every step start: one extra RHS evaluation per step.  For an
  algebraic row 0 = y - s(t) this term is what lets the stages follow s(t).

Method: Rodas4 of Hairer & Wanner (Solving Ordinary Differential Equations II, 2nd ed., Springer
1996, Sects. IV.7 and VI.4; their code ``rodas.f``, METH = 1), 6 stages, order 4 with an
embedded order-3 solution, L-stable, stiffly accurate (both solutions are stage values, so the
algebraic equations are met at the step ends) and of order 4 for index-1 DAEs.  In Hairer's
transformed variables, with W = M / (h gamma) - J, J = df/dx(t_n, x_n), f_t = df/dt(t_n, x_n):

    W k_i = f(t_n + c_i h, x_n + sum_{j<i} a_ij k_j) + h d_i f_t + M sum_{j<i} (c_ij / h) k_j,
    x_{n+1} = x_n + sum_{j<5} a_6j k_j + k_5 + k_6       (= stage-6 argument + k_6),
    error estimate: k_6 (the embedded solution is the stage-6 argument).

Coefficients and their sources: :mod:`.rosenbrock_tableaux`.  Dense output: Hairer's continuous
extension of order 3, x(t_n + theta h) = (1 - theta) x_n + theta (x_{n+1} + (1 - theta) (H_1 +
theta H_2)), H_r = sum_{j<5} h_rj k_j.

Step control: error norm RMS of err_i / (atol + rtol max(|x_i|, |x_new,i|)),
h_new = h min(5, max(0.2, 0.9 err^(-1/(q+1)))) with q the embedded order (3 for Rodas4), no growth
right after a rejection; a non-finite trial step is rejected with h / 5.

Linear algebra (:mod:`._lu`): W lives in the pattern of J union the diagonal; its ordering (minimum
degree) and symbolic LU are computed once per pattern and each step refactors numerically without
pivoting after equilibrating the rows (max |W_ij| = 1 per row).  J is evaluated once per step at
its start; a rejected step reuses J (and f, f_t) and only refactors with the new h; W is not
refactored when neither J nor h changed.  At the first factorization of each segment, algebraic
2x2 diagonal blocks with identical row patterns (the real and imaginary rows of a complex network
equation) swap their rows where the diagonal fails threshold pivoting (u = 0.1; a lossless bus,
G = 0 in [[G, -B], [B, G]]): same pattern, symbolic LU and per-step cost, and systems whose blocks
pass the threshold factor exactly as without it.  A small pivot (|u_jj| <= 1e-13 after row
scaling) rejects the step (counted in steps and rejected) with h / 4; after 8 such failures in a
row the segment ends with status 4 (a singular algebraic block: the DAE is not index 1).

Reuse policy (always on for ROS34PW2, option ``jac_reuse`` of Rodas4, default False): after an
accepted step whose proposed step factor is in [1, W_HOLD = 1.2] (and no rejection just before), h
is held, so J and the LU of W stay valid and the next step costs only its stage RHS calls and
triangular solves (Radau5's rule, Hairer & Wanner II, Sect. IV.8); at most W_MAX_AGE = 50 accepted
steps in a row.  Any change of h or a rejection takes a fresh J (ROS34PW2 refactors a clipped last
step with the kept J, which a W-method allows).  For ROS34PW2, a W-method, this
keeps the order (tested with a deliberately wrong J); Rodas4's order conditions assume the exact J,
so with ``jac_reuse`` only the step-size controller keeps the error in check.  Measured on the stiff
benchmark's mesh(1000) dynamic network (1 s, bus fault, rtol 1e-4): Rodas4 with reuse took 5 % more
steps and a third of the LU factorizations, with a trajectory error no larger than without.

Method ROS34PW2 (Rang & Angermann, BIT 45, 2005): order 3 with any approximation of J for ODEs
(for index-1 DAEs the algebraic rows' block of J must be exact; in gridforming's DAE and dynamic
forms those rows are linear with constant coefficients within a segment, so a kept J has it
exact), embedded order 2, 4 stages, L-stable, stiffly accurate; coefficients in standard form
transformed to the loop's variables by :func:`transformed_tableau`.  Dense output: cubic Hermite
on x and x' = f/m (linear on algebraic rows, which therefore meet their constraints only at the
step ends).  Its lower order costs about twice Rodas4's steps at rtol 1e-4 on the stiff
benchmark; it pays where the LU dominates a step.

Like :mod:`.dopri5`, the loop :func:`ros_core` is inlined into entries: :func:`rodas4_integrate`
(generic, compiled per process for each kernel pair) and cached entries bound to a kernel pair,
registered with :func:`register_entry` (numba cannot cache a function that takes another compiled
function as an argument).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from .._jit import INTERNAL
from ..network.sparse_lu import _numeric
from ._common import wrms_norm
from ._lu import (
    PIVOT_TOL,
    SWAP_U,
    Structure,
    _build_w,
    _lu_solve_rows,
    _mass_diag,
    choose_rows,
)
from .base import STATUS_TEXT, Problem, SegmentResult, Solver
from .rosenbrock_tableaux import (  # noqa: F401  (some only re-exported)
    _META,
    DENSE_H,
    DENSE_HERMITE,
    GAMMA,
    ROS34PW2_GAMMA,
    TABLEAU,
    TABLEAU_ROS34PW2,
    transformed_tableau,
)

MAX_PIVOT_FAILS = 8
W_HOLD = 1.2  # reuse: keep h (and so J and the LU of W) while 1 <= proposed factor <= this ...
W_MAX_AGE = 50  # ... for at most this many accepted steps
# counters layout
_STEPS, _ACC, _REJ, _RHS, _JAC, _LU, _TNS, _STOP = range(8)  # _TNS, _STOP: Solver.live


_norm = wrms_norm


# --- the step's array passes, compiled once and shared by every entry (smaller entries) --------

@nb.njit(**INTERNAL)
def _start_norms(x, f0, mass, rtol, atol):
    """RMS norms of x and of M f0 in the error weights (the initial-step heuristic)."""
    n = len(x)
    s0 = 0.0
    s1 = 0.0
    for i in range(n):
        sc = atol + rtol * abs(x[i])
        s0 += (x[i] / sc) ** 2
        s1 += (mass[i] * f0[i] / sc) ** 2
    return np.sqrt(s0 / max(n, 1)), np.sqrt(s1 / max(n, 1))


@nb.njit(**INTERNAL)
def _euler(u, x, h, mass, f0):
    for i in range(len(x)):
        u[i] = x[i] + h * mass[i] * f0[i]


@nb.njit(**INTERNAL)
def _probe_norm(x, fu, f0, rtol, atol, h):
    """RMS of (f(u) - f0) in the error weights, over h (the heuristic's second derivative)."""
    n = len(x)
    s2 = 0.0
    for i in range(n):
        sc = atol + rtol * abs(x[i])
        s2 += ((fu[i] - f0[i]) / sc) ** 2
    return np.sqrt(s2 / max(n, 1)) / h


@nb.njit(**INTERNAL)
def _stage_point(u, x, A, K, s):
    """u = x + sum_j<s A[s, j] K[j] (streaming passes over the rows of K)."""
    n = len(x)
    for i in range(n):
        u[i] = x[i]
    for j in range(s):
        a = A[s, j]
        Kj = K[j]
        for i in range(n):
            u[i] += a * Kj[i]


@nb.njit(**INTERNAL)
def _stage_rhs(r, work2, fu, ft, mass, K, C, D, s, h):
    """r = f(u) + h D[s] f_t + M sum_j<s (C[s, j] / h) K[j]: stage s's right-hand side."""
    n = len(r)
    hd = h * D[s]
    for i in range(n):
        work2[i] = 0.0
    for j in range(s):
        c = C[s, j] / h
        Kj = K[j]
        for i in range(n):
            work2[i] += c * Kj[i]
    for i in range(n):
        r[i] = fu[i] + hd * ft[i] + mass[i] * work2[i]


@nb.njit(**INTERNAL)
def _combine(xn, err, x, K, B, E, ns):
    """xn = x + sum_j B[j] K[j] and err = sum_j E[j] K[j]."""
    n = len(x)
    for i in range(n):
        xn[i] = x[i]
        err[i] = 0.0
    for j in range(ns):
        b = B[j]
        e = E[j]
        Kj = K[j]
        for i in range(n):
            xn[i] += b * Kj[i]
            err[i] += e * Kj[i]


@nb.njit(**INTERNAL)
def _all_finite(a):
    finite = True
    for i in range(len(a)):
        if not np.isfinite(a[i]):
            finite = False
    return finite


@nb.njit(**INTERNAL)
def _dense_coefficients(u, work2, K, H, ns):
    """H_1 = sum_j H[0, j] K[j] (into u), H_2 likewise (into work2): the continuous extension."""
    n = len(u)
    for i in range(n):
        u[i] = 0.0
        work2[i] = 0.0
    for j in range(ns - 1):
        a1 = H[0, j]
        a2 = H[1, j]
        Kj = K[j]
        for i in range(n):
            u[i] += a1 * Kj[i]
            work2[i] += a2 * Kj[i]


@nb.njit(**INTERNAL)
def _dense_fill(X_out, t_out, jout, tn, t, h, x, xn, u, work2, f0, fu, mass, dense_h):
    """Fill X_out at the requested times in (t, tn]; returns the next output index.  Dense
    output of the method (H_1, H_2 in u, work2) or cubic Hermite on (x, x' = f/m) at both ends
    on differential rows and linear on algebraic rows (f at tn in fu)."""
    n = len(x)
    nout = len(t_out)
    while jout < nout and t_out[jout] <= tn:
        th = (t_out[jout] - t) / h
        th1 = 1.0 - th
        Xo = X_out[jout]
        if dense_h:
            for i in range(n):
                Xo[i] = th1 * x[i] + th * (xn[i] + th1 * (u[i] + th * work2[i]))
        else:
            h01 = th * th * (3.0 - 2.0 * th)
            h10 = h * th * th1 * th1
            h11 = -h * th * th * th1
            for i in range(n):
                if mass[i] != 0.0:
                    Xo[i] = (x[i] + h01 * (xn[i] - x[i])
                             + (h10 * f0[i] + h11 * fu[i]) / mass[i])
                else:
                    Xo[i] = th1 * x[i] + th * xn[i]
        jout += 1
    return jout


@nb.njit(nogil=True, inline="always")
def ros_core(fun, args, jfun, jargs, t0, t1, x0, t_out, X_out, rtol, atol, h0, hmax, max_steps,
             autonomous, jac_reuse, mass, st, tab, counters):
    """Integrate M x' = f over [t0, t1] with the Rosenbrock method ``tab``; fill X_out at t_out
    (sorted, in (t0, t1]).

    Returns (status, t, x, h, n_filled, bad_column); counters: [steps, accepted, rejected, rhs,
    jac, lu].  ``st`` = :meth:`Structure.core_arrays`: q (new position -> old index), jmap (J value
    k -> position in W's permuted CSC data), dpos (permuted diagonal positions), W's pattern (Wp,
    Wi), the symbolic LU (Lp, Li, Up, Ui) and the row-pair candidates (pr, swp, swa, swb; chosen
    by :func:`~._lu.choose_rows` at the segment's first factorization).  ``tab`` = :data:`TABLEAU` (Rodas4) or
    :data:`TABLEAU_ROS34PW2`; its row 18 sets the stage count, the dense output, the W-method
    reuse of J and of the LU of W, and the error-estimate order.
    (At most 30 parameters: CPython passes longer calls as *args, which numba cannot inline.)
    """
    q, jmap, dpos, Wp, Wi, Lp, Li, Up, Ui, pr, swp, swa, swb = st
    A = tab[0:6]
    C = tab[6:12]
    CT = tab[12]
    D = tab[13]
    B = tab[14]
    E = tab[15]
    H = tab[16:18]
    gamma = tab[_META, 0]
    ns = int(tab[_META, 1])
    dense = int(tab[_META, 2])
    wtab = tab[_META, 3] != 0.0  # a W-method: any J keeps its order
    wm = wtab or jac_reuse  # reuse J and the LU of W while h is held
    expo = -1.0 / (tab[_META, 4] + 1.0)
    n = len(x0)
    x = x0.copy()
    mass_q = np.empty(n)
    for i in range(n):
        mass_q[i] = mass[q[i]]
    jm = jmap.copy()  # jmap and the row order qr with this segment's row pairing (_lu.choose_rows)
    qr = q.copy()
    rows_chosen = pr.shape[0] == 0
    Jv = np.zeros(len(jmap))
    Wx = np.zeros(len(Wi))
    Lx = np.zeros(len(Li))
    Ux = np.zeros(len(Ui))
    Ud = np.zeros(n)
    rs = np.ones(n)
    work = np.zeros(n)  # _numeric's scatter vector: all zeros between factorizations
    y = np.zeros(n)  # solve workspace
    K = np.zeros((ns, n))
    f0 = np.empty(n)
    ft = np.zeros(n)
    fu = np.empty(n)
    u = np.empty(n)
    r = np.empty(n)
    xn = np.empty(n)
    err = np.empty(n)
    work2 = np.empty(n)
    t = t0
    fun(t, x, f0, args)
    counters[_RHS] += 1
    span = t1 - t0
    start_ok = True
    if span <= 0.0:
        h = 0.0
    elif not (h0 > 0.0 and np.isfinite(h0)):
        # Hairer's initial step heuristic on the differential rows (explicit Euler probe)
        d0, d1 = _start_norms(x, f0, mass, rtol, atol)
        if not (np.isfinite(d0) and np.isfinite(d1)):  # f(x0) (or x0) overflows: no step size
            d0 = 0.0
            d1 = 0.0
            start_ok = False
        if d0 < 1e-5 or d1 < 1e-5:
            h = 1e-6
        else:
            h = 0.01 * d0 / d1
        h = min(h, span, hmax)
        _euler(u, x, h, mass, f0)
        fun(t + h, u, fu, args)
        counters[_RHS] += 1
        d2 = _probe_norm(x, fu, f0, rtol, atol, h)
        if not np.isfinite(d2):  # the probe overflowed: no step from this estimate (h1 = 0)
            d2 = np.inf
        if d1 <= 1e-15 and d2 <= 1e-15:
            h1 = max(1e-6, h * 1e-3)
        else:
            h1 = (0.01 / max(d1, d2)) ** (1.0 / (tab[_META, 4] + 2.0))  # 1 / (order + 1)
        h = min(100 * h, h1)
        if not (h > 0.0 and np.isfinite(h)):
            h = 1e-6 * span
    else:
        h = h0
    h = min(h, hmax, max(span, 0.0))
    jout = 0
    nout = len(t_out)
    while jout < nout and t_out[jout] <= t0:  # outside the contract: the initial state
        for i in range(n):
            X_out[jout, i] = x0[i]
        jout += 1
    have_jac = False  # J available (at the current point, or stale under the reuse policy)
    have_ft = False  # f_t at the current point
    stale = False  # J from an earlier point
    h_lu = -1.0  # h of the current factorization; < 0: none valid
    pivot_fails = 0
    jac_age = 0  # accepted steps since J was evaluated
    bad_col = -1
    just_rejected = False
    status = 0 if start_ok else 6
    hmin_rel = 1e-14
    eps = 2.220446049250313e-16
    while status == 0 and t < t1:
        if counters[_STEPS] >= max_steps:
            status = 1
            break
        if counters[_STOP] != 0:
            status = 5
            break
        if h < hmin_rel * max(abs(t), 1.0):
            status = 2
            break
        last = False
        if t + h >= t1 or t + 1.0000001 * h >= t1:
            h = t1 - t
            last = True
        if stale and not wtab and h != h_lu:
            have_jac = False  # Rodas4 (jac_reuse): a new h (e.g. the clipped last step) takes a fresh J
        if not have_jac:
            jfun(t, x, Jv, jargs)
            counters[_JAC] += 1
            have_jac = True
            stale = False
            jac_age = 0
            h_lu = -1.0
        if not have_ft:
            if not autonomous:
                dt = np.sqrt(eps * max(1e-5, abs(t)))
                dt = (t + dt) - t  # exactly representable
                fun(t + dt, x, fu, args)
                counters[_RHS] += 1
                for i in range(n):
                    ft[i] = (fu[i] - f0[i]) / dt
            have_ft = True
        if h != h_lu:
            _build_w(n, h, gamma, Jv, jm, dpos, mass_q, Wp, Wi, Wx, rs)
            if not rows_chosen:  # once per segment, from its first J (mass-0 rows: h-independent)
                rows_chosen = True
                if choose_rows(pr, swp, swa, swb, Wx, jmap, jm, qr, SWAP_U) > 0:
                    _build_w(n, h, gamma, Jv, jm, dpos, mass_q, Wp, Wi, Wx, rs)
            bad = _numeric(n, Wp, Wi, Wx, Lp, Li, Up, Ui, Lx, Ux, Ud, work, PIVOT_TOL)
            counters[_LU] += 1
            if bad >= 0:
                h_lu = -1.0
                bad_col = q[bad]
                pivot_fails += 1
                if pivot_fails > MAX_PIVOT_FAILS:
                    status = 4
                    break
                if stale:
                    have_jac = False
                counters[_STEPS] += 1
                counters[_REJ] += 1
                h *= 0.25
                just_rejected = True
                continue
            for i in range(n):
                Ud[i] = 1.0 / Ud[i]
            h_lu = h
            pivot_fails = 0
        # stages
        # (stage sums as streaming passes over the rows of K: contiguous, vectorizable)
        for s in range(ns):
            if s == 0:
                for i in range(n):
                    fu[i] = f0[i]
            else:
                _stage_point(u, x, A, K, s)
                fun(t + CT[s] * h, u, fu, args)
            _stage_rhs(r, work2, fu, ft, mass, K, C, D, s, h)
            _lu_solve_rows(n, qr, q, rs, Lp, Li, Lx, Up, Ui, Ux, Ud, r, y, K[s])
        counters[_RHS] += ns - 1
        counters[_STEPS] += 1
        _combine(xn, err, x, K, B, E, ns)
        en = _norm(err, x, xn, rtol, atol)
        if not np.isfinite(en):
            if h < 1e-10 * max(span, 1e-300) and not _all_finite(xn):
                status = 3
                break
            counters[_REJ] += 1
            just_rejected = True
            have_jac = have_jac and not stale  # a fresh J with the smaller step
            h *= 0.2
            continue
        if en <= 1.0:
            tn = t1 if last else t + h
            # dense output for requested times in (t, tn]
            have_fnew = False
            if jout < nout and t_out[jout] <= tn:
                if dense == DENSE_H:
                    _dense_coefficients(u, work2, K, H, ns)  # H_1, H_2, once per step
                else:  # cubic Hermite: needs f at the new point (reused by the next step)
                    fun(tn, xn, fu, args)
                    counters[_RHS] += 1
                    have_fnew = True
            jout = _dense_fill(X_out, t_out, jout, tn, t, h, x, xn, u, work2, f0, fu, mass,
                               dense == DENSE_H)
            t = tn
            for i in range(n):
                x[i] = xn[i]
            counters[_ACC] += 1
            counters[_TNS] = int(t * 1e9)
            if en == 0.0:
                fac = 5.0
            else:
                fac = min(5.0, 0.9 * en ** expo)
            if just_rejected:
                fac = min(fac, 1.0)
            # reuse policy: hold h in the band, keeping J and the LU of W valid
            hold = wm and not just_rejected and 1.0 <= fac <= W_HOLD and jac_age + 1 < W_MAX_AGE
            just_rejected = False
            h_next = h if hold else min(h * max(fac, 0.2), hmax)
            if t < t1:
                if have_fnew:
                    for i in range(n):
                        f0[i] = fu[i]
                else:
                    fun(t, x, f0, args)
                    counters[_RHS] += 1
                have_ft = False
                jac_age += 1
                if hold:  # J (and the LU of W) kept
                    stale = True
                else:
                    have_jac = False
            h = h_next
        else:
            counters[_REJ] += 1
            just_rejected = True
            have_jac = have_jac and not stale  # a fresh J with the smaller step
            h *= max(0.2, 0.9 * en ** expo)
    if status == 0:
        # requested times that round-off put a hair beyond t1
        while jout < nout and t_out[jout] <= t1 + 1e-12 * max(1.0, abs(t1)):
            for i in range(n):
                X_out[jout, i] = x[i]
            jout += 1
    return status, t, x, h, jout, bad_col


@nb.njit(nogil=True)
def rodas4_integrate(fun, args, jfun, jargs, t0, t1, x0, t_out, X_out, rtol, atol, h0, hmax,
                     max_steps, autonomous, jac_reuse, mass, st, tab, counters):
    """Generic entry for any kernel pair (compiled per process, not cached)."""
    return ros_core(fun, args, jfun, jargs, t0, t1, x0, t_out, X_out, rtol, atol, h0, hmax,
                    max_steps, autonomous, jac_reuse, mass, st, tab, counters)


_ENTRIES: dict = {}


def register_entry(fun, jfun, entry, shared_args: bool = False) -> None:
    """Register a cached ``entry(args, jargs, t0, ...)`` = :func:`ros_core` bound to (fun, jfun).

    ``shared_args``: the entry is ``entry(args, t0, ...)`` and passes ``args`` to both kernels,
    for problems whose two kernels take the same arguments (used when ``jargs is args``): one
    argument tuple to unbox, which halves the entry's Python-call wrapper (seconds of compiling
    for the big argument tuples of the network forms).

    Example (in the module that defines the kernels)::

        @nb.njit(cache=True, nogil=True)
        def _rodas4_mine(args, jargs, t0, t1, x0, t_out, X_out, rtol, atol, h0, hmax, max_steps,
                         autonomous, jac_reuse, mass, st, tab, counters):
            return ros_core(my_f, args, my_j, jargs, t0, t1, x0, t_out, X_out, rtol, atol, h0,
                               hmax, max_steps, autonomous, jac_reuse, mass, st, tab, counters)

        register_entry(my_f, my_j, _rodas4_mine)
    """
    _ENTRIES[(fun, jfun)] = (entry, bool(shared_args))


class _Rosenbrock(Solver):
    """Compiled adaptive Rosenbrock method (stiff ODEs and index-1 DAEs with diagonal M).

    Needs ``problem.kernel``, ``problem.jac_kernel`` and ``problem.jac_pattern`` (see the module
    docstring).  Options: ``max_step`` (s, default: no limit), ``max_steps`` (budget over all
    ``integrate`` calls since the last :meth:`reset`, default 10_000_000), ``first_step`` (s,
    default: the caller's ``h0``, else automatic).
    """

    name = "rosenbrock"
    TAB = TABLEAU
    sparse_dae = True  # integrates the sparse DAE forms (gridforming.dae, gridforming.dynamic)
    OPTIONS: tuple[str, ...] = ("max_step", "max_steps", "first_step")
    _used = 0
    _structure: Structure | None = None

    def reset(self) -> None:
        self._used = 0

    def structure(self, problem: Problem) -> Structure:
        indptr, indices, n = problem.jac_pattern
        if int(n) != problem.n:
            raise ValueError(f"jac_pattern is for n = {n}, the problem has n = {problem.n}")
        st = self._structure
        if st is None or not st.same(indptr, indices, n):
            st = Structure(indptr, indices, n)
            self._structure = st
        return st

    def integrate(self, problem: Problem, t0, t1, x0, t_out, h0: float = 0.0) -> SegmentResult:
        if problem.kernel is None or problem.jac_kernel is None or problem.jac_pattern is None:
            raise TypeError(f"{self.name} needs compiled kernels: problem.kernel, problem.jac_kernel "
                            "and problem.jac_pattern")
        fun, args = problem.kernel
        jfun, jargs = problem.jac_kernel
        st = self.structure(problem)
        mass = _mass_diag(problem)
        x0 = np.ascontiguousarray(x0, float)
        if x0.shape != (problem.n,):
            raise ValueError(f"x0 must have {problem.n} entries, got shape {x0.shape}")
        t_out = np.ascontiguousarray(t_out, float)
        X = np.zeros((len(t_out), problem.n))
        cnt = self._live(6)
        first = float(self.options.get("first_step", 0.0) or h0)
        rest = (float(t0), float(t1), x0, t_out, X, self.rtol, self.atol, first,
                float(self.options.get("max_step", np.inf)),
                int(self.options.get("max_steps", 10_000_000)) - self._used,
                bool(problem.autonomous), bool(self.options.get("jac_reuse", False)), mass,
                st.core_arrays(mass), self.TAB, cnt)
        entry, shared = _ENTRIES.get((fun, jfun), (None, False))
        if entry is not None and shared and jargs is args:
            status, t, x, h, nfill, bad = entry(args, *rest)
        elif entry is not None and not shared:
            status, t, x, h, nfill, bad = entry(args, jargs, *rest)
        else:
            status, t, x, h, nfill, bad = rodas4_integrate(fun, args, jfun, jargs, *rest)
        self.live = None
        self._used += int(cnt[_STEPS])
        counters = {"steps": int(cnt[_STEPS]), "accepted": int(cnt[_ACC]), "rejected": int(cnt[_REJ]),
                    "rhs": int(cnt[_RHS]), "jac": int(cnt[_JAC]), "lu": int(cnt[_LU])}
        status = int(status)
        if status == 0:
            msg = ""
        elif status == 4:
            msg = (f"{STATUS_TEXT[4]}: the iteration matrix M/(h gamma) - J is singular (small pivot "
                   f"for state {int(bad)} after {MAX_PIVOT_FAILS} step-size reductions); "
                   "the DAE may not be index 1 or its algebraic block is singular")
        else:
            msg = STATUS_TEXT.get(status, "failed")
        return SegmentResult(X[:nfill], int(nfill), float(t), x, status, float(h), counters, msg)


class Rodas4(_Rosenbrock):
    """Rodas4 (Hairer & Wanner): order 4(3), 6 stages, L-stable, stiffly accurate; a fresh Jacobian
    and LU every step.  Extra option ``jac_reuse`` (bool, default False; see the module docstring)."""

    name = "rodas4"
    OPTIONS = _Rosenbrock.OPTIONS + ("jac_reuse",)


class Ros34pw2(_Rosenbrock):
    """ROS34PW2 (Rang & Angermann 2005): a Rosenbrock-W method of order 3(2), 4 stages, L-stable,
    stiffly accurate.  Being a W-method it keeps its order with any matrix in place of J, so J and
    the LU of W are reused across accepted steps while the step size is held: h stays unchanged
    while the controller's proposed factor is in [1, W_HOLD] (as Radau5 does), for at most
    W_MAX_AGE accepted steps; any change of h or a rejection takes a fresh J and refactors.  Dense
    output: cubic Hermite on x and x' = f / m (linear on algebraic rows)."""

    name = "ros34pw2"
    TAB = TABLEAU_ROS34PW2
