"""Critical weight and alpha sweep (the paper, Section III-F, eqs. 28-29).

* :func:`bifurcation_points` solves the stationarity plus Hessian-singularity
  system  grad H(v; a) = 0, det grad^2 H(v; a) = 0  for (v, a) by Newton's
  method (saddle-node bifurcations), seeded from census points on both sides
  of every change of the stationary set.
* :func:`critical_alpha` returns alpha_cr of eq. (29): the smallest a > 0 at
  which a stationary point other than v_h appears by a fold away from the
  origin, together with the census check on both sides.
* :func:`alpha_sweep` runs the census over a range of a, finds where the
  set of stationary points changes (bisection on the census), and reports
  the a-intervals on which v_h is the unique stationary point on D.  The set
  is computed, not assumed to be (0, alpha_cr): for the paper's case an
  extra saddle exists for every a < a_0 = rho_ref X / (V_g |S_ref|) (where
  the amplitude term -rho_ref vhat outweighs the constant part of grad H
  at the origin); it moves into the origin as a rises to a_0 and vanishes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .census import StationaryPoint, stationary_points
from .energy import SMIBEnergy


def _signature(pts: list[StationaryPoint]) -> tuple:
    return tuple(sorted(p.kind for p in pts))


def _is_unique_target(m: SMIBEnergy, pts: list[StationaryPoint]) -> bool:
    vh, _ = m.solutions()
    return len(pts) == 1 and np.linalg.norm(pts[0].v - vh) < 1e-6 * max(1.0, np.linalg.norm(vh))


def _bif_residual(m: SMIBEnergy, z: np.ndarray) -> np.ndarray:
    mm = m.with_alpha(z[2])
    g = mm.grad(z[:2])
    return np.array([g[0], g[1], np.linalg.det(mm.hessian(z[:2]))])


def solve_bifurcation(m: SMIBEnergy, v0, a0: float, iters: int = 80) -> tuple[np.ndarray, float, float]:
    """Newton on (v, a) for grad H = 0, det grad^2 H = 0 (finite-difference Jacobian)."""
    z = np.array([v0[0], v0[1], a0], float)
    for _ in range(iters):
        F = _bif_residual(m, z)
        Jm = np.zeros((3, 3))
        for j in range(3):
            h = 1e-7 * max(1.0, abs(z[j]))
            e = np.zeros(3)
            e[j] = h
            Jm[:, j] = (_bif_residual(m, z + e) - _bif_residual(m, z - e)) / (2 * h)
        try:
            dz = np.linalg.lstsq(Jm, F, rcond=None)[0]
        except np.linalg.LinAlgError:
            break
        z = z - dz
        if np.linalg.norm(dz) < 1e-14 * max(1.0, np.linalg.norm(z)):
            break
    F = _bif_residual(m, z)
    return z[:2], float(z[2]), float(np.linalg.norm(F))


@dataclass
class Transition:
    """A change of the stationary set between a_lo and a_hi (bracket width <= tol)."""

    a_lo: float
    a_hi: float
    below: tuple
    above: tuple
    kind: str  # "fold" (saddle-node away from the origin) or "origin" (a point leaves v = 0)
    alpha_bif: float | None = None
    v_bif: np.ndarray | None = None


def _refine(m: SMIBEnergy, a_lo: float, a_hi: float, tol: float) -> tuple[float, float]:
    s_lo = _signature(stationary_points(m.with_alpha(a_lo)))
    while a_hi - a_lo > tol:
        mid = 0.5 * (a_lo + a_hi)
        if _signature(stationary_points(m.with_alpha(mid))) == s_lo:
            a_lo = mid
        else:
            a_hi = mid
    return a_lo, a_hi


def alpha_sweep(m: SMIBEnergy, alphas, *, tol: float = 1e-7) -> dict:
    """Census at every a in ``alphas`` and the intervals where v_h is the unique point.

    Returns {"alphas", "census" (list of point lists), "transitions", "unique_intervals"}.
    Interval ends are the refined transition brackets (open at the grid ends).
    """
    alphas = np.asarray(sorted(alphas), float)
    census = [stationary_points(m.with_alpha(a)) for a in alphas]
    sigs = [_signature(c) for c in census]
    unique = [_is_unique_target(m.with_alpha(a), c) for a, c in zip(alphas, census)]
    transitions = []
    for j in range(len(alphas) - 1):
        if sigs[j] != sigs[j + 1] or unique[j] != unique[j + 1]:
            lo, hi = _refine(m, alphas[j], alphas[j + 1], tol)
            pl = stationary_points(m.with_alpha(lo))
            ph = stationary_points(m.with_alpha(hi))
            tr = Transition(lo, hi, _signature(pl), _signature(ph), "origin")
            # a fold: two new points appear close together, away from the origin
            more, fewer = (ph, pl) if len(ph) > len(pl) else (pl, ph)
            new = [p for p in more if all(np.linalg.norm(p.v - q.v) > 1e-6 for q in fewer)]
            if len(new) >= 2:
                v0 = 0.5 * (new[0].v + new[1].v)
                vb, ab, res = solve_bifurcation(m, v0, 0.5 * (lo + hi))
                if res < 1e-8 and lo - 1e-6 <= ab <= hi + 1e-6:
                    tr.kind, tr.alpha_bif, tr.v_bif = "fold", ab, vb
            transitions.append(tr)
    intervals = []
    start = alphas[0] if unique[0] else None
    k = 0
    for j in range(len(alphas) - 1):
        if unique[j] != unique[j + 1]:
            tr = transitions[k] if k < len(transitions) else None
            edge = tr.alpha_bif if (tr and tr.alpha_bif) else (0.5 * (tr.a_lo + tr.a_hi) if tr else
                                                                  alphas[j + 1])
            if unique[j]:
                intervals.append([float(start), float(edge)])
                start = None
            else:
                start = edge
        if sigs[j] != sigs[j + 1] or unique[j] != unique[j + 1]:
            k += 1
    if start is not None:
        intervals.append([float(start), float(alphas[-1])])
    return {"alphas": alphas, "census": census, "transitions": transitions,
            "unique_intervals": intervals}


def origin_alpha(m: SMIBEnergy) -> float:
    """a_0 = rho_ref X / (V_g |S_ref|).

    Near v = 0, grad H -> c - rho_ref vhat with |c| = a V_g |S_ref| / X; for
    a < a_0 the field winds once around the origin (|c| < rho_ref), and by
    the index count a saddle exists besides v_h; it reaches the origin at a_0.
    """
    return m.rho_ref * m.X / (m.Vg * np.hypot(m.P_ref, m.Q_ref))


def critical_alpha(m: SMIBEnergy, a_max: float | None = None, n: int = 400) -> dict:
    """alpha_cr (eq. 29) from the bifurcation system, confirmed by the census on both sides."""
    a0 = origin_alpha(m)
    hi = a_max or 20 * a0
    grid = np.linspace(a0 * 1.0001, hi, n)
    sw = alpha_sweep(m, grid)
    folds = [t for t in sw["transitions"] if t.kind == "fold" and t.alpha_bif is not None]
    if not folds:
        raise RuntimeError("no saddle-node bifurcation found in the sweep range")
    tr = min(folds, key=lambda t: t.alpha_bif)
    a_cr = tr.alpha_bif
    d = 1e-5 * a_cr
    below = stationary_points(m.with_alpha(a_cr - d))
    above = stationary_points(m.with_alpha(a_cr + d))
    return {"alpha_cr": a_cr, "v_bif": tr.v_bif, "census_below": below, "census_above": above,
            "bracket": (tr.a_lo, tr.a_hi), "alpha_origin": a0}
