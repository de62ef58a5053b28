"""Stationary-point census of the shaped Hamiltonian on D = R^2 \\ {0}.

Why it cannot miss a point
--------------------------
Write v = rho (cos th, sin th), c = cos th, s = sin th, rho > 0.  H is a
polynomial in (rho, c, s), smooth on [0, inf) x S^1, so the stationary
points of H on D are exactly the zeros with rho > 0 of

    dH/drho                     = rho - rho_ref + a P~ s Vg/X + a Q~ (2 rho - c Vg)/X,
    (X / (a rho Vg)) dH/dth     = P~ c + Q~ s = rho^2 s / X - (P_ref c + Q_ref s).

(The polar form removes the singularity at the origin: nothing is lost
near rho = 0.)  For s != 0 the second equation fixes rho^2 = W(th) =
X (P_ref c + Q_ref s) / s, and substituting it the first becomes
rho B + A = 0 with

    s B = s (1 + a Vg^2/X^2) + (2 a P_ref / X) c,
    s A = -rho_ref s - (a Vg P_ref / X) s^2 - (a Vg / X)(3 P_ref c^2 + 2 Q_ref c s).

Squaring gives the polynomial X (P_ref c + Q_ref s)(sB)^2 - s (sA)^2 = 0 of
degree 5 in (c, s); with t = tan(th/2) it is a polynomial of degree <= 10 in
t whose roots are all found at once (companion-matrix eigenvalues).  Every
stationary point with s != 0 is therefore among at most 10 candidate
angles; each candidate is kept only if W > 0 and rho B + A = 0 with the
positive root (squaring added the other sign), then polished by Newton's
method in Cartesian coordinates.  The lines s = 0 hold stationary points
only if P_ref = 0, when dH/drho = 0 is a cubic in rho on each.  No search
region, seed or grid is involved, so points close to the origin, in the
far field or near a bifurcation (a double root: a complex pair with a tiny
imaginary part, which is accepted and polished) cannot be missed.

Independent confirmation: :func:`winding_check` compares the sum of the
Poincare-Hopf indices of the points found (+1 minimum/maximum, -1 saddle)
with the winding number of grad H around an annulus eps < rho < R, with R
from the far-field bound of Section III-E (:func:`far_field_radius`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.polynomial import Polynomial as Poly

from .energy import SMIBEnergy


@dataclass
class StationaryPoint:
    v: np.ndarray
    kind: str  # "minimum", "saddle", "maximum", "degenerate"
    eigenvalues: np.ndarray
    H: float
    residual: float

    @property
    def index(self) -> int:
        return {"minimum": 1, "maximum": 1, "saddle": -1}.get(self.kind, 0)

    def to_dict(self, scale_v: float = 1.0) -> dict:
        """Plain values; ``scale_v`` converts v (H scales with its square, the Hessian not at all)."""
        return {"v": [float(self.v[0] * scale_v), float(self.v[1] * scale_v)], "kind": self.kind,
                "eigenvalues": [float(x) for x in self.eigenvalues], "H": float(self.H * scale_v**2)}


def census_polynomial(m: SMIBEnergy) -> Poly:
    """The degree <= 10 polynomial in t = tan(theta/2) of the module docstring."""
    X, Vg, Pr, Qr, rr, a = m.X, m.Vg, m.P_ref, m.Q_ref, m.rho_ref, m.alpha
    c = Poly([1.0, 0.0, -1.0])  # (1 - t^2), over D = 1 + t^2
    s = Poly([0.0, 2.0])  # 2t, over D
    D = Poly([1.0, 0.0, 1.0])
    B1 = (1 + a * Vg**2 / X**2) * s + (2 * a * Pr / X) * c  # over D
    A1 = -rr * s * D - (a * Vg * Pr / X) * s * s - (a * Vg / X) * (3 * Pr * c * c + 2 * Qr * c * s)
    # over D^2;  X (Pr c + Qr s) B1^2 - s A1^2, times D^5
    return X * (Pr * c + Qr * s) * B1 * B1 * D * D - s * A1 * A1


def _polish(m: SMIBEnergy, v: np.ndarray, iters: int = 60) -> tuple[np.ndarray, float]:
    for _ in range(iters):
        g = m.grad(v)
        try:
            step = np.linalg.solve(m.hessian(v), g)
        except np.linalg.LinAlgError:
            break
        v = v - step
        if np.linalg.norm(step) < 1e-15 * max(1.0, np.linalg.norm(v)):
            break
    return v, float(np.linalg.norm(m.grad(v)))


def _classify(m: SMIBEnergy, v: np.ndarray, res: float) -> StationaryPoint:
    ev = np.linalg.eigvalsh(m.hessian(v))
    tol = 1e-9 * max(1.0, np.max(np.abs(ev)))
    if ev[0] > tol:
        kind = "minimum"
    elif ev[1] < -tol:
        kind = "maximum"
    elif ev[0] < -tol and ev[1] > tol:
        kind = "saddle"
    else:
        kind = "degenerate"
    return StationaryPoint(v=v, kind=kind, eigenvalues=ev, H=float(m.H(v)), residual=res)


def stationary_points(m: SMIBEnergy, *, imag_tol: float = 1e-3) -> list[StationaryPoint]:
    """Every stationary point of H on D, classified (see the module docstring)."""
    scale_v = max(m.rho_ref, m.Vg, np.sqrt(abs(m.X * complex(m.P_ref, m.Q_ref))))
    gscale = max(m.rho_ref, 1e-300)
    cands = []
    poly = census_polynomial(m).trim(tol=0.0)
    roots = poly.roots() if poly.degree() > 0 else np.zeros(0)
    for t in roots:
        if abs(t.imag) > imag_tol * (1 + abs(t)):
            continue
        th = 2 * np.arctan(t.real)
        c, s = np.cos(th), np.sin(th)
        if abs(s) < 1e-14:
            continue
        W = m.X * (m.P_ref * c + m.Q_ref * s) / s
        if W <= 0:
            continue
        rho = np.sqrt(W)
        cands.append(rho * np.array([c, s]))
    if m.P_ref == 0.0:
        for th in (0.0, np.pi):
            c, s = np.cos(th), np.sin(th)
            a, X, Vg = m.alpha, m.X, m.Vg
            # dH/drho on s = 0: rho - rr + a (rho^2 - rho c Vg - Qr X)(2 rho - c Vg) / X^2
            poly3 = Poly([-m.rho_ref, 1.0]) + (a / X**2) * Poly(
                [-m.Q_ref * X, -c * Vg, 1.0]) * Poly([-c * Vg, 2.0])
            for r in poly3.roots():
                if abs(r.imag) < 1e-9 * (1 + abs(r)) and r.real > 0:
                    cands.append(r.real * np.array([c, s]))
    pts: list[StationaryPoint] = []
    for v0 in cands:
        v, res = _polish(m, np.asarray(v0, float))
        if not np.all(np.isfinite(v)) or np.hypot(*v) <= 1e-12 * scale_v:
            continue
        if res > 1e-9 * gscale * max(1.0, m.alpha):
            continue
        if any(np.linalg.norm(v - p.v) < 1e-7 * scale_v for p in pts):
            continue
        pts.append(_classify(m, v, res))
    pts.sort(key=lambda p: -np.hypot(*p.v))
    return pts


def far_field_radius(m: SMIBEnergy) -> float:
    """R such that v^T grad H > 0 for |v| >= R (Section III-E's far-field argument).

    v^T grad H = rho rho~ + a P~ P + a Q~ (rho^2/X + Q) (eq. 19) >= L(rho) with
    a P~ P >= -a P_ref^2 / 4 and Q >= Q_min = (rho^2 - rho Vg)/X, valid once
    Q_min >= (Q_ref - rho^2/X)/2 (where f(Q) = (Q - Q_ref)(Q + rho^2/X) is increasing).
    """
    X, Vg, Pr, Qr, rr, a = m.X, m.Vg, m.P_ref, m.Q_ref, m.rho_ref, m.alpha
    qmin = Poly([0.0, -Vg / X, 1.0 / X])
    L = Poly([0.0, -rr, 1.0]) - a * Pr**2 / 4 + a * (qmin - Qr) * (qmin + Poly([0, 0, 1.0 / X]))
    cond = qmin - 0.5 * (Qr - Poly([0, 0, 1.0 / X]))
    r = 0.0
    for p in (L, cond):
        rts = [z.real for z in p.roots() if abs(z.imag) < 1e-9 * (1 + abs(z))]
        r = max([r, *rts])
    return 1.05 * r + 1e-9


def winding_number(m: SMIBEnergy, radius: float, n: int = 4096) -> int:
    """Winding number of grad H along the circle |v| = radius (adaptive refinement)."""
    th = np.linspace(0.0, 2 * np.pi, n + 1)
    for _ in range(8):
        pts = radius * np.column_stack([np.cos(th), np.sin(th)])
        g = m.grad(pts)
        ang = np.unwrap(np.arctan2(g[:, 1], g[:, 0]))
        jumps = np.abs(np.diff(ang))
        if np.max(jumps) < np.pi / 8:
            return int(round((ang[-1] - ang[0]) / (2 * np.pi)))
        bad = np.flatnonzero(jumps >= np.pi / 8)
        extra = 0.5 * (th[bad] + th[bad + 1])
        th = np.sort(np.concatenate([th, extra, np.linspace(0, 2 * np.pi, 2 * len(th))]))
    raise RuntimeError(f"grad H nearly vanishes on the circle |v| = {radius}")


def winding_check(m: SMIBEnergy, points: list[StationaryPoint] | None = None) -> dict:
    """Sum of indices of the census points vs the winding number around eps < |v| < R."""
    pts = stationary_points(m) if points is None else points
    R = far_field_radius(m)
    rmin = min([np.hypot(*p.v) for p in pts], default=m.rho_ref)
    eps = min(1e-3 * m.rho_ref, 0.5 * rmin)
    w_out = winding_number(m, R)
    w_in = winding_number(m, eps)
    total = sum(p.index for p in pts)
    return {"R": R, "eps": eps, "winding_outer": w_out, "winding_inner": w_in,
            "index_sum": total, "consistent": (w_out - w_in) == total}
