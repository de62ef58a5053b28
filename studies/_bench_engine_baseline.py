"""(b) of the engine benchmark (``bench_engine.py``): a plain numpy + scipy implementation of the
platform's equations (algebraic network, PH-LVOC local gradient mode and dVOC), integrated by
scipy RK45.  Imported by ``bench_engine.py`` after it has set the BLAS thread variables.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse.linalg as spla
from scipy.integrate import solve_ivp

from gridforming.network.ybus import build_augmented, load_admittance


class NumpyBaseline:
    """Algebraic network + controller ODE, vectorized numpy, integrated by scipy RK45.

    Network (docs/model.md 2.1): augmented nodes in ``build_augmented`` order (buses,
    one internal node per converter, one per source with z != 0).  Converter
    nodes C and fixed source nodes S stay, every other node B is eliminated:
    Y_BB V_B = -Y_BC v - Y_BS v_S, i_k = y_c,k (v_k - V_pcc(k)) (system pu),
    times S_base / S_rated,k for converter pu.  Loads are constant impedances
    at the dispatch voltage; the load step scales them (and re-factorizes).

    Controllers, with v the converter voltage (complex), i its current (conv pu):

    * PH-LVOC local: u = v - z_m i; P + jQ = v conj((v - u)/z_m) = conj(y_m)(|v|^2 - v conj(u));
      grad P = g (2v - u) - b j u, grad Q = -b (2v - u) - g j u (u fixed, y_m = g + jb, eq. 16
      for a lossy z_m); grad H = (|v| - rho_ref) v/|v| + alpha (P~ grad P + Q~ grad Q);
      dv/dt = -eta grad H - (k / (rho_ref |v|)) v (v . grad H)  (eq. 24).
    * dVOC: dv/dt = eta e^{j kappa} ((p* - j q*) v / v*^2 - i) + alpha_d (v*^2 - |v|^2)/v*^2 v.
    """

    def __init__(self, case, controller: str, P: np.ndarray):
        self.case = case
        nb, nc = len(case.buses), case.n_conv
        src = case.sources
        self.C = nb + np.arange(nc)
        s_nodes, nxt = [], nb + nc
        for s in range(len(src)):
            if src.z[s] == 0:
                s_nodes.append(int(src.bus[s]))
            else:
                s_nodes.append(nxt)
                nxt += 1
        self.S = np.array(s_nodes, dtype=np.int64)
        keep = np.zeros(nxt, bool)
        keep[self.C] = True
        keep[self.S] = True
        self.B = np.flatnonzero(~keep)
        posB = -np.ones(nxt, dtype=np.int64)
        posB[self.B] = np.arange(len(self.B))
        self.pcc = posB[case.converters.bus]
        if np.any(self.pcc < 0):
            raise ValueError("baseline: a converter PCC is a fixed-voltage bus (not supported here)")
        scale = case.s_base_mva / case.converters.s_mva
        yc = 1.0 / (case.converters.z * scale)  # z_c on the rating -> system pu
        self.yc_conv = yc * scale  # i_conv = yc_conv (v - V_pcc)
        self.vS = np.asarray(src.v, complex)  # magnitude 1, phase 0: the dispatch
        self.y_load = load_admittance(case, case.dispatch.v_bus)
        self.x0 = np.empty(2 * nc)
        self.x0[0::2] = case.dispatch.v_conv.real
        self.x0[1::2] = case.dispatch.v_conv.imag
        self.ctrl = self._controller(controller, np.asarray(P, float))

    @staticmethod
    def _controller(name: str, P: np.ndarray):
        if name == "ph-lvoc":
            eta, kr, al, Pr, Qr, rr, zr, zx, mode = (P[:, j].copy() for j in range(9))
            if np.any(mode != 0.0):
                raise ValueError("baseline implements the local gradient mode only")
            zm = zr + 1j * zx
            ym = 1.0 / zm
            g, b = ym.real, ym.imag
            cr = kr / rr

            def f(v, i):
                u = v - zm * i
                s = v * np.conj(ym * (v - u))
                d = 2.0 * v - u
                ju = 1j * u
                gP = g * d - b * ju
                gQ = -b * d - g * ju
                rho = np.abs(v)
                gH = (rho - rr) / rho * v + al * ((s.real - Pr) * gP + (s.imag - Qr) * gQ)
                proj = v.real * gH.real + v.imag * gH.imag
                return -eta * gH - (cr * proj / rho) * v

            return f
        if name == "dvoc":
            eta, ad, pr, qr, vs, kappa, phi = (P[:, j].copy() for j in range(7))
            if np.any(phi != 0.0):
                raise ValueError("baseline implements the quadratic Phi only")
            e = eta * np.exp(1j * kappa)
            c = e * (pr - 1j * qr) / vs**2
            vs2 = vs**2

            def f(v, i):
                r2 = v.real**2 + v.imag**2
                return c * v - e * i + (ad * (vs2 - r2) / vs2) * v

            return f
        raise ValueError(f"baseline: no implementation of controller {name!r}")

    def factorize(self, load_scale: float):
        """(splu of Y_BB, Y_BC, -Y_BS v_S) for the loads scaled by ``load_scale``."""
        Y = build_augmented(self.case, bus_shunt=self.y_load * load_scale).tocsr()
        YB = Y[self.B]
        lu = spla.splu(YB[:, self.B].tocsc())
        Ybc = YB[:, self.C].tocsr()
        b0 = -(YB[:, self.S] @ self.vS) if len(self.S) else np.zeros(len(self.B), complex)
        return lu, Ybc, b0

    def rhs(self, net):
        lu, Ybc, b0 = net
        pcc, yci, ctrl = self.pcc, self.yc_conv, self.ctrl

        def f(t, x):
            v = np.ascontiguousarray(x).view(np.complex128)
            VB = lu.solve(b0 - Ybc @ v)
            i = yci * (v - VB[pcc])
            return ctrl(v, i).view(np.float64)

        return f

    def run(self, grid: np.ndarray, t_end: float, t_event: float, load_scale: float, rtol, atol):
        t0 = time.perf_counter()
        tf = 0.0
        X = np.empty((len(grid), len(self.x0)))
        X[0] = self.x0
        x, t, filled, nfev = self.x0.copy(), 0.0, 1, 0
        for t1, scale in ((t_event, 1.0), (t_end, load_scale)):
            ta = time.perf_counter()
            net = self.factorize(scale)
            tf += time.perf_counter() - ta
            sel = grid[(grid > t + 1e-12) & (grid <= t1 + 1e-12)]
            t_eval = np.minimum(sel, t1)
            if not len(t_eval) or t_eval[-1] < t1:
                t_eval = np.append(t_eval, t1)
            sol = solve_ivp(self.rhs(net), (t, t1), x, method="RK45", t_eval=t_eval, rtol=rtol,
                            atol=atol)
            if sol.status != 0:
                raise RuntimeError(f"baseline RK45 failed: {sol.message}")
            nfev += sol.nfev
            X[filled:filled + len(sel)] = sol.y.T[:len(sel)]
            filled += len(sel)
            x, t = sol.y[:, -1].copy(), t1
        total = time.perf_counter() - t0
        return {"total": total, "factor": tf, "integrate": total - tf, "nfev": int(nfev),
                "x": X[:filled]}
