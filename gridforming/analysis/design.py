"""Gain design of eq. (30) on a certified region (the paper, Sections III-E and III-F).

Certified region (defined here, the paper leaves it open)::

    Omega_c = { v : |v - v*| <= r_d and H(v) <= c* },
    r_d = largest radius with lambda_min(grad^2 H) >= m_floor on the disk B(v*, r_d),
    c*  = min of H on the circle |v - v*| = r_d.

H is strongly convex on the convex disk, so Omega_c is convex, lies inside
the disk, contains v* (H(v*) = 0) and is forward invariant for eq. (24)
(H never increases and cannot reach the level c* on the circle).  On it
||grad H||^2 >= 2 m H with m = min lambda_min over Omega_c, which gives the
local exponential bound H(t) <= exp(-2 eta m t) H(0).  The eigenvalue
bounds m, M and rho_max = max |v| over Omega_c are evaluated on a polar grid
(n_r x n_phi samples, no Lipschitz margin added).

Gains, eq. (30):  eta >= lambda_d / m,   0 < k < (rho*/rho_max) (omega_max / M - eta).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

from .energy import SMIBEnergy


@dataclass
class CertifiedRegion:
    v_star: np.ndarray
    r_disk: float
    level: float
    m: float
    M: float
    rho_max: float
    boundary: np.ndarray = field(repr=False)  # (n_phi, 2) points of the boundary of Omega_c

    def contains(self, m: SMIBEnergy, v) -> np.ndarray:
        v = np.asarray(v, float)
        d = np.linalg.norm(v - self.v_star, axis=-1)
        return (d <= self.r_disk) & (m.H(v) <= self.level)


def _lmin_lmax(m: SMIBEnergy, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lo = np.empty(len(pts))
    hi = np.empty(len(pts))
    for j, p in enumerate(pts):
        ev = np.linalg.eigvalsh(m.hessian(p))
        lo[j], hi[j] = ev[0], ev[-1]
    return lo, hi


def certified_region(m: SMIBEnergy, *, m_floor_frac: float = 0.05, n_r: int = 60,
                     n_phi: int = 144) -> CertifiedRegion:
    """Omega_c around the target v* = v_h (see the module docstring)."""
    vs, _ = m.solutions()
    lam0 = np.linalg.eigvalsh(m.hessian(vs))
    if lam0[0] <= 0:
        raise ValueError("the Hessian at v* is not positive definite: no certified region")
    m_floor = m_floor_frac * lam0[0]
    phi = np.linspace(0, 2 * np.pi, n_phi, endpoint=False)
    u = np.column_stack([np.cos(phi), np.sin(phi)])
    r_hi = 0.999 * np.linalg.norm(vs)  # never reach the origin
    # largest disk radius with lambda_min >= m_floor: march outwards on rings
    radii = np.linspace(0, r_hi, 400)[1:]
    r_d = radii[-1]
    for r in radii:
        lo, _ = _lmin_lmax(m, vs + r * u)
        if np.min(lo) < m_floor:
            r_d = r - (radii[1] - radii[0])
            break
    if r_d <= 0:
        raise ValueError("no disk of strong convexity around v*")
    level = float(np.min(m.H(vs + r_d * u)))
    # sample Omega_c on a polar grid
    rs = np.linspace(0, r_d, n_r)
    grid = (vs[None, None, :] + rs[None, :, None] * u[:, None, :]).reshape(-1, 2)
    inside = m.H(grid) <= level
    pts = grid[inside]
    lo, hi = _lmin_lmax(m, pts)
    # boundary: along each ray, the last r with H <= level
    bnd = []
    for uu in u:
        hv = m.H(vs + rs[:, None] * uu)
        j = int(np.max(np.flatnonzero(hv <= level)))
        if j + 1 < len(rs):  # bisection between rs[j] and rs[j+1]
            a, b = rs[j], rs[j + 1]
            for _ in range(50):
                c = 0.5 * (a + b)
                a, b = (c, b) if m.H(vs + c * uu) <= level else (a, c)
            bnd.append(vs + a * uu)
        else:
            bnd.append(vs + rs[j] * uu)
    bnd = np.array(bnd)
    return CertifiedRegion(v_star=vs, r_disk=float(r_d), level=level, m=float(np.min(lo)),
                           M=float(np.max(hi)), rho_max=float(np.max(np.linalg.norm(pts, axis=1))),
                           boundary=bnd)


def design_gains(m: SMIBEnergy, lambda_d: float, omega_max: float,
                 region: CertifiedRegion | None = None) -> dict:
    """Admissible (eta, k) of eq. (30) for decay rate ``lambda_d`` and bandwidth ``omega_max``."""
    reg = region or certified_region(m)
    eta_min = lambda_d / reg.m
    k_max = (m.rho_ref / reg.rho_max) * (omega_max / reg.M - eta_min)
    return {"lambda_d": lambda_d, "omega_max": omega_max, "m": reg.m, "M": reg.M,
            "rho_max": reg.rho_max, "eta_min": eta_min, "k_max_at_eta_min": k_max,
            "feasible": bool(k_max > 0), "level": reg.level, "r_disk": reg.r_disk,
            "k_max": lambda eta: (m.rho_ref / reg.rho_max) * (omega_max / reg.M - eta)}


def decay_check(m: SMIBEnergy, region: CertifiedRegion, t_end: float = 2.0, n_start: int = 8,
                rtol: float = 1e-10, t_min: float = 0.01) -> dict:
    """Integrate eq. (24) from points on the boundary of Omega_c; check H(t) <= exp(-2 eta m t) H(0).

    Returns the worst ratio H(t) / (exp(-2 eta m t) H(0)) over all starts and
    times t >= t_min (the ratio is 1 at t = 0 by definition); <= 1 passes.
    """
    idx = np.linspace(0, len(region.boundary) - 1, n_start).round().astype(int)
    worst = 0.0
    traj = []
    t_eval = np.linspace(0, t_end, 400)
    for j in idx:
        v0 = region.boundary[j] * (1 - 1e-9) + region.v_star * 1e-9
        sol = solve_ivp(lambda t, v: m.field(v), (0, t_end), v0, t_eval=t_eval, rtol=rtol,
                        atol=1e-14, method="DOP853")
        H = m.H(sol.y.T)
        bound = np.exp(-2 * m.eta * region.m * sol.t) * H[0]
        sel = (H > 1e-14 * H[0]) & (sol.t >= t_min)
        worst = max(worst, float(np.max(H[sel] / bound[sel])))
        traj.append((sol.t, sol.y.T, H))
    return {"worst_ratio": worst, "passes": worst <= 1.0 + 1e-6, "trajectories": traj}
