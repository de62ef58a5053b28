"""Section IV of the paper (Table II) on ``paper-smib``: the constants of the reproduction, the
analysis-side computations (census rows, the field's convergence grid, the inflow curve into the
origin, the power part's stationary points) and the engine runs with their measurements.

Used by ``studies/paper_smib.py``; the claims and the report are in :mod:`.smib_report`.  Units:
voltages in kV (line-to-line RMS), powers in MW/Mvar, H in kV^2, alpha in kV^2/MW^2 unless a name
says pu; engine states are per unit of 0.69 kV on the 6 MVA rating.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

import gridforming as gf

from ..analysis import SMIBEnergy, stationary_points
from .common import h_increase, simulate_retrying

S_B, V_B, F0 = 6.0, 0.69, 50.0  # MVA, kV, Hz (Table II)
GAINS = {"eta": 1.4, "k": 1.17}  # Table II, 1/s
ALPHA_DESIGN, ALPHA_SUPER = 0.04, 0.06  # kV^2/MW^2 (Section IV-A)
LAMBDA_D, OMEGA_MAX = 1.0, 100.0  # our choice for eq. (30): 1/s, rad/s
RTOL, ATOL = 1e-8, 1e-10
FIG4_STARTS_KV = {"start A": (0.1, 0.9), "start B": (0.5, 0.9)}

# the paper's printed values (Section IV, Table II; docs/model.md 6)
PAPER = {"v_h": (0.687, 0.182), "v_l": (0.002, 0.182), "rho_h": 0.711, "alpha_cr": 0.0537,
         "scr": 1.26, "peak_df_Hz": 0.15}
PEAK_DF_TOL_HZ = 0.03  # 20 % of the paper's 'approximately 0.15 Hz'
# Fig. 5: the steps of the study's run, the (P MW, Q Mvar) set-points in force at the sampled instants
# (the dispatch, then the steps) and the tolerances the claim's verdict is judged with
FIG5_STEPS = ((1.0, 2.5, 0.0), (2.5, 2.0, 0.5))  # (t s, P MW, Q Mvar)
FIG5_TARGETS = {"0.999": (2.0, 0.5), "2.499": (2.5, 0.0), "3.999": (2.0, 0.5)}
FIG5_TOL_MW = 0.01  # on P (MW) and Q (Mvar) at the sampled instants, and on the overshoot of P
FIG5_TOL_V_KV = 1e-3  # |v| against the high-voltage root
INFLOW_REACH = 0.01  # a probe "reaches v = 0" when its min |v| is below this fraction of rho_h*


@dataclass(frozen=True)
class Resolution:
    """Resolution of the computations (full vs --quick)."""

    n_sweep: int  # alpha grid points on [0.005, 0.2]
    n_grid: int  # initial points per axis for the convergence check
    n_land: int  # landscape mesh per axis
    n_cont: int  # contour mesh per axis
    n_r: int  # certified-region polar grid
    n_phi: int
    n_decay: int  # analysis decay-check starts
    n_engine_decay: int  # engine decay-check starts (per gain set)
    extended_sweep: int  # log-spaced alphas on [1e-3, 100] (0: skip)


FULL = Resolution(79, 41, 241, 301, 60, 144, 8, 4, 60)
QUICK = Resolution(14, 9, 71, 121, 30, 72, 3, 2, 0)


# --------------------------------------------------------------------------- helpers
def alpha_key(a: float) -> str:
    """The key of an alpha in the summary's dicts."""
    return f"{float(a):.6g}"


def census_points(model: SMIBEnergy, pts) -> list[dict]:
    """Census points of a kV model as JSON rows."""
    return [{"v_kV": [float(p.v[0]), float(p.v[1])], "kind": p.kind,
             "eigenvalues": [float(e) for e in p.eigenvalues], "H_kV2": float(p.H)} for p in pts]


def cfmt(v, nd: int = 4) -> str:
    """'a + jb' / 'a - jb' for a 2-vector."""
    return f"{v[0]:.{nd}f} {'-' if v[1] < 0 else '+'} j{abs(v[1]):.{nd}f}"


def ratio_after(t, H, eta: float, m: float, H0: float, t_min: float = 0.01) -> float:
    """max over t >= t_min of H(t) / (exp(-2 eta m t) H0) (where H is above the round-off floor)."""
    sel = (t >= t_min) & (H > 1e-12 * H0)
    return float(np.max(H[sel] / (np.exp(-2 * eta * m * t[sel]) * H0))) if np.any(sel) else 0.0


def census_kinds(pts) -> list[str]:
    """The sorted kinds of census points."""
    return sorted(p.kind for p in pts)


def h_monotone(run) -> float:
    """Largest increase of H between consecutive samples inside event-free pieces (open intervals
    between the events), / max H."""
    return h_increase(run, interior=True)[1]


def value_at(run, t: float, sig: str, unit: str = "phys") -> float:
    """Signal ``sig`` of the run's converter at the first sample at or after ``t``."""
    j = int(np.searchsorted(run.t, t))
    return float(run.signal(sig, run.converters[0], unit=unit)[min(j, len(run.t) - 1)])


def current_frequency(run, u: complex = 1.0 + 0j) -> np.ndarray:
    """f0 + d arg(i)/dt / 2 pi for i = (v - u)/(j X): the frequency of the converter current."""
    X = run.case.converters.z[0].imag
    v = run.x[:, 0] + 1j * run.x[:, 1]
    i = (v - u) / (1j * X)
    f = np.gradient(np.unwrap(np.angle(i)), run.t) / (2 * np.pi)
    near = np.zeros(len(run.t), bool)
    for e in run.events:
        near |= np.abs(run.t - float(e["t"])) < 1.5e-3  # one-sided differences across events
    f[near] = np.nan
    return F0 + f


def origin_inflow(model: SMIBEnergy, r_max: float = 1.2) -> np.ndarray | None:
    """The curve of initial points whose trajectories reach v = 0 in finite time (alpha > alpha_0).

    Near 0, grad H -> c - rho_ref vhat with c = alpha Vg/X (Q_ref, -P_ref), so for
    |c| > rho_ref the field points inwards along vhat = c/|c|; integrating the field
    backwards from a point very close to 0 on that ray traces the curve.
    """
    c = model.alpha * model.Vg / model.X * np.array([model.Q_ref, -model.P_ref])
    if np.linalg.norm(c) <= model.rho_ref:
        return None

    def out(t, v):
        return np.hypot(v[0], v[1]) - r_max

    out.terminal = True
    sol = solve_ivp(lambda t, v: -model.field(v), (0.0, 20.0), 1e-7 * c / np.linalg.norm(c),
                    rtol=1e-11, atol=1e-15, events=out, max_step=0.01)
    return sol.y.T


def grid_convergence(model: SMIBEnergy, n: int, half: float = 1.2, t_end: float = 30.0) -> dict:
    """Integrate eq. (24) (analysis field, all starts at once) from an n x n grid on [-half, half]^2 kV."""
    xs = np.linspace(-half, half, n)
    v0 = np.array([[x, y] for x in xs for y in xs if np.hypot(x, y) > 1e-3 * half])
    sol = solve_ivp(lambda t, z: model.field(z.reshape(-1, 2)).ravel(), (0.0, t_end), v0.ravel(),
                    rtol=1e-9, atol=1e-12, method="DOP853")
    end = sol.y[:, -1].reshape(-1, 2)
    pts = stationary_points(model)
    minima = [p.v for p in pts if p.kind == "minimum"]
    vh, _ = model.solutions()
    dist = np.array([[np.linalg.norm(e - m) for m in minima] for e in end])
    which = np.argmin(dist, axis=1)
    to_vh = np.array([np.linalg.norm(minima[w] - vh) < 1e-9 for w in which]) & (dist.min(axis=1) < 1e-6)
    return {"n_starts": len(v0), "n_per_axis": n, "box_kV": [-half, half], "t_end_s": t_end,
            "status": int(sol.status),
            "n_to_v_h": int(np.count_nonzero(to_vh)),
            "n_to_other_minimum": int(np.count_nonzero(~to_vh & (dist.min(axis=1) < 1e-6))),
            "n_not_converged": int(np.count_nonzero(dist.min(axis=1) >= 1e-6)),
            "max_final_distance_to_a_minimum_kV": float(np.max(dist.min(axis=1)))}


def power_part_stationary(model: SMIBEnergy) -> list[dict]:
    """Stationary points of alpha/2 (P~^2 + Q~^2) alone (Fig. 2), in closed form.

    grad = alpha (P~ grad P + Q~ grad Q) with grad P = (0, Vg/X), grad Q = (2v - vg)/X:
    zero where P~ = Q~ = 0 (v_h, v_l) or on v_x = Vg/2 (grad Q || grad P) with
    P~ Vg + 2 Q~ v_y = 0, a cubic in v_y.
    """
    X, Vg, Pr, Qr, a = model.X, model.Vg, model.P_ref, model.Q_ref, model.alpha
    out = []
    for v in model.solutions():
        out.append(v)
    # (vy Vg/X - Pr) Vg + 2 ((vy^2 - Vg^2/4)/X - Qr) vy = 0
    cubic = np.polynomial.Polynomial([-Pr * Vg, Vg**2 / X - 2 * Qr - Vg**2 / (2 * X), 0.0, 2.0 / X])
    for r in cubic.roots():
        if abs(r.imag) < 1e-12:
            out.append(np.array([Vg / 2, r.real]))
    rows = []
    for v in out:
        P, Q = model.PQ(v)
        gP = np.array([0.0, Vg / X])
        gQ = (2 * v - model.vg) / X
        hess = a * (np.outer(gP, gP) + np.outer(gQ, gQ) + 2 * (Q - Qr) / X * np.eye(2))
        ev = np.linalg.eigvalsh(hess)
        if ev[0] > 1e-12:
            kind = "minimum"
        elif ev[0] < -1e-12 and ev[1] > 1e-12:
            kind = "saddle"
        else:
            kind = "other"
        rows.append({"v_kV": [float(v[0]), float(v[1])], "kind": kind, "eigenvalues": ev.tolist(),
                     "power_part_kV2": float(0.5 * a * ((P - Pr) ** 2 + (Q - Qr) ** 2))})
    return rows


class Engine:
    """gf.simulate on paper-smib with every run appended to one HDF5 file."""

    def __init__(self, h5: Path):
        self.case = gf.load_case("paper-smib")
        self.h5 = h5
        self.runs: dict[str, gf.Run] = {}
        self.cache_errors: list[str] = []

    def run(self, run_id: str, alpha_kVMW: float | None, t_end: float, events=(), x0=None,
            **params) -> gf.Run:
        p = {**GAINS, **params}
        if alpha_kVMW is not None:
            p["alpha_kVMW"] = alpha_kVMW
        kw = {"t_end": t_end, "events": list(events), "x0": x0, "rtol": RTOL, "atol": ATOL,
              "out": str(self.h5), "run_id": run_id, "progress": False}
        r = simulate_retrying(self.cache_errors, self.case, "ph-lvoc", p, **kw)
        self.runs[run_id] = r
        return r


def recovery(r, t_ev: float, rho_pu: float) -> dict:
    """Recovery of a run after a grid event at ``t_ev`` (Figs. 6 and 7): extremes of |v| (pu), peak
    |f - f0|, the end values, ``recovered`` (|v| within 1e-3 pu of ``rho_pu`` and P, Q within
    0.02 of 2 MW / 0.5 Mvar at the end), the time after ``t_ev`` until |v| stays within 1 % of
    ``rho_pu``, the peak-to-peak of P, Q and f over the last 0.5 s and the largest increase of H."""
    t = r.t
    v = r.signal("v", "vsc")
    P = r.signal("P", "vsc", unit="phys")
    Q = r.signal("Q", "vsc", unit="phys")
    f = r.signal("f", "vsc") - F0
    tail = t >= t[-1] - 0.5
    dev = np.abs(v - rho_pu) > 0.01 * rho_pu
    settle = float(t[np.flatnonzero(dev)[-1]] - t_ev) if np.any(dev & (t > t_ev)) else 0.0
    ok = abs(v[-1] - rho_pu) < 1e-3 and abs(P[-1] - 2.0) < 0.02 and abs(Q[-1] - 0.5) < 0.02
    return {"min_v_pu": float(np.min(v)), "max_v_pu": float(np.max(v)),
            "peak_df_Hz": float(np.max(np.abs(f))),
            "end": {"v_pu": float(v[-1]), "P_MW": float(P[-1]), "Q_Mvar": float(Q[-1])},
            "recovered": bool(ok),
            "v_within_1pct_after_s": settle,
            "tail_0.5s_ptp": {"P_MW": float(np.ptp(P[tail])), "Q_Mvar": float(np.ptp(Q[tail])),
                              "df_Hz": float(np.ptp(f[tail]))},
            "H_monotone_max_rel_increase": h_monotone(r)}
