"""Small-signal analysis at an operating point: state matrix, modes, participation factors.

Linearizing x' = f(t, x) at a point x* (normally the dispatch equilibrium
:attr:`System.x0`) gives the state matrix A = df/dx (x*), in the units of
the states (pu) per second.  Two ways to obtain it, which must agree:

* ``"ode"``: :meth:`System.jac_ode`, the dense Jacobian of the
  network-eliminated ODE (Kron-reduced map T = d i / d v);
* ``"dae"``: :meth:`System.jac_dae`, the sparse Jacobian of the index-1 DAE
  M z' = F(z), z = [x, y], y = Re/Im V_B, M = diag(I, 0), from which the
  algebraic block is eliminated by a sparse factorization of J_yy:

      A = J_xx - J_xy J_yy^-1 J_yx.

Modal analysis follows Kundur, *Power System Stability and Control*
(McGraw-Hill, 1994), ch. 12: for every eigenvalue lambda_i = sigma_i + j w_i
the right eigenvector phi_i (A phi_i = lambda_i phi_i) and the left
eigenvector psi_i (psi_i A = lambda_i psi_i) are normalized so that
psi_i phi_i = 1 (Psi = Phi^-1); the damping ratio is
zeta_i = -sigma_i / |lambda_i| (1 for a real negative eigenvalue), the
natural frequency |lambda_i| / (2 pi) and the damped frequency
|w_i| / (2 pi) in Hz.  The participation factor of state k in mode i
(Kundur, ch. 12) is

    p_ki = phi_ki psi_ik,

dimensionless, independent of the state units, with sum_k p_ki = 1 and
p_ki = d lambda_i / d a_kk (the sensitivity of the eigenvalue to the
diagonal entry of A).  For complex modes p_ki is complex; the usual report,
and :attr:`SmallSignal.participation`, is |phi_ki psi_ik| normalized to sum
to one per mode; the complex values are in
:attr:`SmallSignal.participation_complex`.

Zero modes.  A network of grid-forming converters without any fixed-voltage
source (an island) is invariant under a common rotation of every converter
voltage, v_k -> e^{j theta} v_k: the equilibria form a circle and A has the
eigenvalue 0 with eigenvector d/dtheta (e^{j theta} x*) = (J v_1, ..., J v_n),
J = multiplication by j.  This is not an instability (the absolute phase
angle of an island is not a physical quantity) and is reported as
``kind == "rotational"``; :attr:`SmallSignal.stable` disregards it.  A zero
eigenvalue whose eigenvector lies in the span of the per-converter phase
directions (e.g. several islands) is rotational too; any other near-zero
eigenvalue is reported as ``"zero"`` (marginal).

The phase directions are built from the state names: every pair of states
``<name>_d`` / ``<name>_q`` of a converter is a complex quantity in the
common rotating frame and rotates with it.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .errors import InputError

#: ``form="auto"`` uses the dense ODE Jacobian up to this many states, the sparse DAE form above
AUTO_ODE_MAX_STATES = 1000
#: a rotational/zero mode has |lambda| <= ZERO_TOL_REL * max(1, ||A||_2)
ZERO_TOL_REL = 1e-9
#: the eigenvector of a rotational mode lies in the phase-rotation subspace to this relative residual
ROTATION_TOL = 1e-4
#: damping ratios drawn as rays by :func:`plot_eigenvalues`
DAMPING_LINES = (0.05, 0.1, 0.2, 0.3, 0.5, 0.7)


# ---------------------------------------------------------------------------
# linearization
# ---------------------------------------------------------------------------


@dataclass
class Linearization:
    """The state matrix of a :class:`~gridforming.system.System` at (t, x).

    ``A`` (nx, nx) dense, in 1/s for pu states; ``state_names`` /
    ``state_units`` in state order; ``form`` the Jacobian actually used
    ("ode" or "dae"); ``residual`` = max |f(t, x)| (0 at an equilibrium);
    ``phase_dirs`` (nx, n_conv): column k is the derivative of the state
    under a rotation of converter k's complex (``_d``/``_q``) states,
    used to recognize the rotational mode.
    """

    A: np.ndarray
    state_names: list[str]
    state_units: list[str]
    x: np.ndarray
    t: float
    form: str
    residual: float
    phase_dirs: np.ndarray
    converters: list[str] = field(default_factory=list)
    controllers: list[str] = field(default_factory=list)

    @property
    def n(self) -> int:
        return self.A.shape[0]

    @property
    def rotation(self) -> np.ndarray:
        """The common-rotation direction d/dtheta (e^{j theta} x): sum of the phase directions."""
        return self.phase_dirs.sum(axis=1)


def _phase_dirs(state_names: list[str], converters: list[str], x: np.ndarray,
                network: bool = False) -> np.ndarray:
    """(nx, nc): rotation of every ``<conv>.<q>_d``/``<conv>.<q>_q`` pair of converter k; with
    ``network`` one more column rotating every other ``_d``/``_q`` pair (the dynamic network's
    currents and voltages, which rotate with the common frame too)."""
    G = np.zeros((len(x), len(converters) + int(network)))
    index = {n: i for i, n in enumerate(state_names)}
    pres = [f"{c}." for c in converters]
    for i, name in enumerate(state_names):
        if not name.endswith("_d"):
            continue
        j = index.get(name[:-2] + "_q")
        if j is None:
            continue
        k = next((k for k, p in enumerate(pres) if name.startswith(p)), None)
        if k is None:
            if not network:
                continue
            k = len(converters)
        # d/dtheta of e^{j theta} (x_d + j x_q) at 0 = j (x_d + j x_q) = -x_q + j x_d
        G[i, k] = -x[j]
        G[j, k] = x[i]
    return G


def eliminate_algebraic(J: sp.spmatrix, nx: int) -> np.ndarray:
    """Dense A = J_xx - J_xy J_yy^-1 J_yx of a sparse DAE Jacobian with x = z[:nx] (sparse LU)."""
    J = sp.csr_matrix(J)
    n = J.shape[0]
    Jxx = J[:nx, :nx].toarray()
    if n == nx:
        return Jxx
    Jxy = J[:nx, nx:].tocsc()
    Jyx = J[nx:, :nx].tocsc()
    Jyy = J[nx:, nx:].tocsc()
    # only the algebraic variables the differential rows read, and the states the network rows read
    rows_used = np.unique(Jxy.nonzero()[1])
    cols_used = np.unique(Jyx.nonzero()[1])
    if len(rows_used) == 0 or len(cols_used) == 0:
        return Jxx
    lu = spla.splu(Jyy)
    Z = lu.solve(Jyx[:, cols_used].toarray())  # (ny, |cols_used|)
    if not np.all(np.isfinite(Z)):
        raise InputError("the algebraic block J_yy of the DAE Jacobian is singular")
    Jxx[:, cols_used] -= Jxy[:, rows_used] @ Z[rows_used, :]
    return Jxx


def linearize(system, x: np.ndarray | None = None, t: float = 0.0, form: str = "auto",
              fault_buses=(), line_dynamics="all") -> Linearization:
    """State matrix A = df/dx of ``system`` at (t, x) (default: the dispatch :attr:`System.x0`).

    ``form``: ``"ode"`` (dense :meth:`System.jac_ode`), ``"dae"`` (sparse
    :meth:`System.jac_dae` with the algebraic block eliminated by a sparse
    LU, A = J_xx - J_xy J_yy^-1 J_yx) or ``"auto"`` (ode up to
    :data:`AUTO_ODE_MAX_STATES` states and always for the PH-LVOC
    ``network`` gradient mode, whose DAE Jacobian is not available; dae
    above).  Both forms give the same A.  A point that is not an
    equilibrium is linearized all the same, with a warning
    (:attr:`Linearization.residual`).  ``form="dynamic"``: the dynamic network
    (:class:`~gridforming.dynamic.DynamicForm`); ``fault_buses`` as there (a state of a
    dynamic run with BusFault events carries the fault elements: pass the faulted buses) and
    ``line_dynamics`` (the branches kept dynamic, as in :func:`gridforming.prepare`).
    """
    if form not in ("auto", "ode", "dae", "dynamic"):
        raise InputError(f'form must be "auto", "ode", "dae" or "dynamic", got {form!r}')
    if form == "dynamic":
        return _linearize_dynamic(system, x, float(t), fault_buses, line_dynamics)
    x = system.x0.copy() if x is None else np.asarray(x, float).copy()
    if x.shape != (system.nx,):
        raise InputError(f"x must have {system.nx} entries, got shape {x.shape}")
    t = float(t)
    if form == "auto":
        form = "ode" if (system.nx <= AUTO_ODE_MAX_STATES or system.sa.adj) else "dae"
    if form == "ode":
        A = np.array(system.jac_ode(t, x), dtype=float)
    else:
        A = eliminate_algebraic(system.jac_dae(t, x), system.nx)
    residual = _equilibrium_residual(system.rhs(t, x), A, x, "f(t, x)", stacklevel=3)
    convs = list(system.case.converters.names)
    return Linearization(A=A, state_names=list(system.state_names),
                         state_units=list(system.state_units), x=x, t=t, form=form,
                         residual=residual, phase_dirs=_phase_dirs(system.state_names, convs, x),
                         converters=convs, controllers=list(system.controller_names))


def _equilibrium_residual(f, A, x, what: str, stacklevel: int) -> float:
    """max |f|, with a warning when it is not small against |A| |x| (not an equilibrium)."""
    residual = float(np.max(np.abs(f))) if len(f) else 0.0
    scale = max(1.0, float(np.max(np.abs(A))) if A.size else 1.0) * max(1.0, float(np.max(np.abs(x))))
    if residual > 1e-8 * scale:
        warnings.warn(f"linearizing at a point that is not an equilibrium: max |{what}| = "
                      f"{residual:.3g}", RuntimeWarning, stacklevel=stacklevel)
    return residual


def _linearize_dynamic(system, z, t: float, fault_buses=(), line_dynamics="all") -> Linearization:
    """A of the dynamic-network DAE (:class:`~gridforming.dynamic.DynamicForm`): the mass-1
    components (controller states, inductor currents, charged node voltages) are the states,
    the mass-0 ones (resistive elements, uncharged nodes) are eliminated."""
    from .dynamic import DynamicForm

    dyn = DynamicForm(system, fault_buses=fault_buses, line_dynamics=line_dynamics,
                      full_blocks=True)  # at any state: no probed pattern
    if z is None:
        z = dyn.initial_state(system.x0, t)
    z = np.asarray(z, float).copy()
    if z.shape == (system.nx,):
        z = dyn.initial_state(z, t)
    if z.shape != (dyn.n,):
        hint = ("; a dynamic run with BusFault events has 2 fault-element states per faulted bus: "
                "pass fault_buses" if z.ndim == 1 and z.shape[0] > dyn.n and not fault_buses else "")
        raise InputError(f"x must have {system.nx} (controller) or {dyn.n} (controller + network) "
                         f"entries, got shape {z.shape}{hint}")
    d = np.flatnonzero(dyn.mass_diag != 0.0)
    a = np.flatnonzero(dyn.mass_diag == 0.0)
    perm = np.concatenate([d, a])
    J = dyn.jacobian(t, z).tocsr()[perm][:, perm]
    A = eliminate_algebraic(J, len(d))
    residual = _equilibrium_residual(dyn.residual(t, z), A, z, "F(t, z)", stacklevel=4)
    names = [dyn.names[i] for i in d]
    units = (list(system.state_units) + ["pu"] * (dyn.n - system.nx))
    convs = list(system.case.converters.names)
    return Linearization(A=A, state_names=names, state_units=[units[i] for i in d], x=z[d], t=t,
                         form="dynamic", residual=residual,
                         phase_dirs=_phase_dirs(names, convs, z[d], network=True),
                         converters=convs, controllers=list(system.controller_names))


# ---------------------------------------------------------------------------
# modes
# ---------------------------------------------------------------------------


@dataclass
class SmallSignal:
    """Eigen-analysis of a :class:`Linearization` (Kundur 1994, ch. 12).

    Arrays are in mode order, sorted by real part, rightmost (least stable)
    first, conjugate pairs adjacent (positive imaginary part first):

    * ``eigenvalues`` (n,) complex, 1/s;
    * ``right`` (n, n): column i is phi_i, unit 2-norm, largest entry real positive;
    * ``left`` (n, n): row i is psi_i, psi_i A = lambda_i psi_i, psi_i phi_j = delta_ij;
    * ``participation`` (n states, n modes): |p_ki| normalized per mode
      (columns sum to 1); ``participation_complex``: p_ki = phi_ki psi_ik
      (Kundur 1994, ch. 12; columns sum to 1 exactly, p_ki = d lambda_i / d a_kk);
    * ``damping`` zeta = -Re / |lambda| (1 for real negative, NaN for 0);
    * ``f_natural`` |lambda| / 2 pi and ``f_damped`` |Im lambda| / 2 pi in Hz;
    * ``kind``: "rotational" (zero mode of the phase-rotation invariance of
      an island), "zero" (another |lambda| <= zero_tol), "oscillatory",
      "real".
    """

    lin: Linearization
    eigenvalues: np.ndarray
    right: np.ndarray
    left: np.ndarray
    participation: np.ndarray
    participation_complex: np.ndarray
    kind: list[str]
    zero_tol: float
    rotation_symmetric: bool

    # derived quantities ---------------------------------------------------
    @property
    def state_names(self) -> list[str]:
        return self.lin.state_names

    @property
    def n(self) -> int:
        return len(self.eigenvalues)

    @property
    def real(self) -> np.ndarray:
        return self.eigenvalues.real

    @property
    def imag(self) -> np.ndarray:
        return self.eigenvalues.imag

    @property
    def damping(self) -> np.ndarray:
        lam = self.eigenvalues
        mag = np.abs(lam)
        with np.errstate(invalid="ignore", divide="ignore"):
            z = np.where(mag > self.zero_tol, -lam.real / np.where(mag > 0, mag, 1.0), np.nan)
        return z

    @property
    def f_natural(self) -> np.ndarray:
        """Undamped natural frequency |lambda| / (2 pi), Hz."""
        return np.abs(self.eigenvalues) / (2 * np.pi)

    @property
    def f_damped(self) -> np.ndarray:
        """Frequency of oscillation |Im lambda| / (2 pi), Hz (0 for real modes)."""
        return np.abs(self.eigenvalues.imag) / (2 * np.pi)

    @property
    def time_constant(self) -> np.ndarray:
        """-1 / Re lambda in s (inf for zero modes, negative for unstable ones)."""
        re = self.real
        out = np.full(len(re), np.inf)
        nz = np.abs(re) > self.zero_tol
        out[nz] = -1.0 / re[nz]
        return out

    @property
    def rotational(self) -> np.ndarray:
        """Indices of the rotational (phase-invariance) zero modes."""
        return np.array([i for i, k in enumerate(self.kind) if k == "rotational"], dtype=int)

    @property
    def stable(self) -> bool:
        """All modes but the rotational ones have Re lambda < -zero_tol."""
        return bool(all(self.real[i] < -self.zero_tol for i in range(self.n) if self.kind[i] != "rotational"))

    def slowest(self) -> int:
        """Index of the rightmost mode that is not rotational (the dominant / least stable one)."""
        cand = [i for i in range(self.n) if self.kind[i] != "rotational"]
        if not cand:
            raise InputError("the system has no mode other than the rotational one")
        return cand[int(np.argmax(self.real[cand]))]

    def participations(self, mode: int) -> dict[str, float]:
        """{state name: normalized participation} of ``mode``."""
        return dict(zip(self.state_names, self.participation[:, mode].tolist()))

    def dominant_states(self, mode: int, n: int = 3, min_share: float = 0.1) -> list[tuple[str, float]]:
        """Up to ``n`` states of largest participation in ``mode``, those >= ``min_share`` of the largest."""
        p = self.participation[:, mode]
        order = np.argsort(-p)
        top = p[order[0]] if len(order) else 0.0
        return [(self.state_names[k], float(p[k])) for k in order[:n] if p[k] >= min_share * top]

    def mode_shape(self, mode: int) -> dict[str, complex]:
        """{state name: phi_ki} of ``mode`` (unit norm, largest entry real positive)."""
        return dict(zip(self.state_names, self.right[:, mode].tolist()))

    # reports --------------------------------------------------------------
    def rows(self, pairs: bool = False) -> list[dict]:
        """One dict per mode (``pairs``: only the Im >= 0 member of each conjugate pair)."""
        out = []
        z = self.damping
        tc = self.time_constant
        for i in range(self.n):
            if pairs and self.imag[i] < -self.zero_tol:
                continue
            dom = self.dominant_states(i)
            out.append({
                "mode": i,
                "real_1/s": float(self.real[i]),
                "imag_rad/s": float(self.imag[i]),
                "f_natural_Hz": float(self.f_natural[i]),
                "f_damped_Hz": float(self.f_damped[i]),
                "zeta": float(z[i]),
                "tau_s": float(tc[i]),
                "kind": self.kind[i],
                "dominant": ", ".join(f"{s} {p:.2f}" for s, p in dom),
            })
        return out

    def to_pandas(self, pairs: bool = False):
        """The mode table (sorted by real part, rightmost first) as a pandas DataFrame."""
        import pandas as pd

        return pd.DataFrame(self.rows(pairs)).set_index("mode")

    def participation_frame(self):
        """Normalized participation factors as a DataFrame (rows: states, columns: modes)."""
        import pandas as pd

        return pd.DataFrame(self.participation, index=self.state_names, columns=range(self.n))

    def table(self, pairs: bool = True) -> str:
        """Plain-text mode table."""
        head = (f"{'mode':>4} {'Re [1/s]':>12} {'Im [rad/s]':>12} {'f_n [Hz]':>9} {'zeta':>7} "
                f"{'kind':<11} dominant states (participation)")
        lines = [head]
        for r in self.rows(pairs):
            zeta = "   -   " if not np.isfinite(r["zeta"]) else f"{r['zeta']:7.3f}"
            lines.append(f"{r['mode']:>4} {r['real_1/s']:12.5g} {r['imag_rad/s']:12.5g} "
                         f"{r['f_natural_Hz']:9.4g} {zeta} {r['kind']:<11} {r['dominant']}")
        return "\n".join(lines)

    def summary(self) -> str:
        rot = len(self.rotational)
        s = "stable" if self.stable else "NOT asymptotically stable"
        extra = f", {rot} rotational zero mode(s) (island phase invariance)" if rot else ""
        i = self.slowest() if self.n > rot else None
        slow = "" if i is None else (f"; slowest mode {self.eigenvalues[i]:.5g} 1/s "
                                     f"({', '.join(n for n, _ in self.dominant_states(i))})")
        return f"{self.n} states, form {self.lin.form}: {s}{extra}{slow}"

    def __repr__(self) -> str:
        return f"SmallSignal({self.summary()})"


def _sort_key(lam: np.ndarray) -> np.ndarray:
    scale = max(1.0, float(np.max(np.abs(lam)))) if len(lam) else 1.0
    re = np.round(lam.real / scale, 10)
    im = lam.imag
    return np.lexsort((-im, -re))


def _normalize_right(Phi: np.ndarray) -> np.ndarray:
    Phi = Phi / np.linalg.norm(Phi, axis=0, keepdims=True)
    k = np.argmax(np.abs(Phi), axis=0)
    ph = Phi[k, np.arange(Phi.shape[1])]
    return Phi * (np.abs(ph) / ph)[None, :]


def eigen(lin: Linearization, zero_tol: float | None = None) -> SmallSignal:
    """Modes of ``lin``: eigenvalues, right/left eigenvectors, participation factors, zero modes.

    Left eigenvectors are Psi = Phi^-1 (Kundur 1994, ch. 12), so that
    psi_i phi_j = delta_ij holds for repeated eigenvalues too; when Phi is
    numerically singular (a nearly defective A) the left eigenvectors of
    the eigen-solver, scaled to psi_i phi_i = 1, are used instead.
    Participation factors p_ki = phi_ki psi_ik (Kundur 1994, ch. 12).
    ``zero_tol`` (1/s): eigenvalues with |lambda| <= zero_tol are zero
    modes (default ``ZERO_TOL_REL * max(1, ||A||_2)``).
    """
    A = np.asarray(lin.A, float)
    n = A.shape[0]
    if n == 0:
        raise InputError("the system has no states")
    normA = float(np.linalg.norm(A, 2))
    tol = ZERO_TOL_REL * max(1.0, normA) if zero_tol is None else float(zero_tol)
    lam, vl, vr = sla.eig(A, left=True, right=True)
    order = _sort_key(lam)
    lam = lam[order]
    Phi = _normalize_right(vr[:, order])
    # exactly real eigenvectors for real eigenvalues
    real_mode = np.abs(lam.imag) <= tol
    lam = np.where(real_mode, lam.real + 0j, lam)
    Phi[:, real_mode] = Phi[:, real_mode].real
    Psi = None
    if np.linalg.cond(Phi) < 1e10:
        Psi = np.linalg.solve(Phi, np.eye(n))
    else:
        W = vl[:, order].conj().T  # rows: psi_i A = lambda_i psi_i
        d = np.einsum("ij,ji->i", W, Phi)
        Psi = W / d[:, None]
    Pc = Phi * Psi.T  # p_ki = phi_ki psi_ik
    Pa = np.abs(Pc)
    Pn = Pa / Pa.sum(axis=0, keepdims=True)
    # rotational symmetry: A (d/dtheta x) = 0 for the common rotation of every converter
    G = lin.phase_dirs
    g = G.sum(axis=1)
    symmetric = False
    if np.linalg.norm(g) > 0:
        symmetric = bool(np.linalg.norm(A @ g) <= 1e3 * tol * np.linalg.norm(g))
    kind = []
    for i in range(n):
        if abs(lam[i]) <= tol:
            kind.append("rotational" if symmetric and _in_span(Phi[:, i], G) else "zero")
        elif abs(lam[i].imag) > tol:
            kind.append("oscillatory")
        else:
            kind.append("real")
    return SmallSignal(lin=lin, eigenvalues=lam, right=Phi, left=Psi, participation=Pn,
                       participation_complex=Pc, kind=kind, zero_tol=tol, rotation_symmetric=symmetric)


def _in_span(r: np.ndarray, G: np.ndarray) -> bool:
    """Whether the (complex) vector r lies in the column span of the phase directions G."""
    cols = G[:, np.linalg.norm(G, axis=0) > 0]
    if cols.shape[1] == 0:
        return False
    coef, *_ = np.linalg.lstsq(cols.astype(complex), r, rcond=None)
    res = np.linalg.norm(r - cols @ coef)
    return bool(res <= ROTATION_TOL * np.linalg.norm(r))


def small_signal(system, x: np.ndarray | None = None, t: float = 0.0, form: str = "auto",
                 zero_tol: float | None = None, fault_buses=(), line_dynamics="all") -> SmallSignal:
    """``eigen(linearize(system, x, t, form, fault_buses, line_dynamics), zero_tol)``."""
    return eigen(linearize(system, x, t, form, fault_buses, line_dynamics), zero_tol)


# ---------------------------------------------------------------------------
# figure
# ---------------------------------------------------------------------------


def plot_eigenvalues(ss: SmallSignal, path=None, *, ax=None, damping_lines=DAMPING_LINES,
                     title: str | None = None):
    """Eigenvalues in the complex plane with constant-damping rays; returns the figure.

    x axis: Re lambda in 1/s, y axis: Im lambda in rad/s.  Rays
    sigma = -zeta |lambda| for ``damping_lines``; the rotational zero mode
    of an island is drawn as an open marker and named in the legend.
    Saved to ``path`` (PNG/PDF by suffix) when given.
    """
    if ax is None:  # a Figure of its own, no pyplot state (the user's backend is untouched)
        from matplotlib.figure import Figure

        fig = Figure(figsize=(7, 5), layout="constrained")
        ax = fig.subplots()
    else:
        fig = ax.figure
    lam = ss.eigenvalues
    kinds = np.array(ss.kind)
    styles = {"real": dict(marker="x", color="C0", label="real"),
              "oscillatory": dict(marker="x", color="C1", label="oscillatory"),
              "zero": dict(marker="s", color="C3", label="zero (marginal)"),
              "rotational": dict(marker="o", facecolors="none", edgecolors="k",
                                 label="rotational (island phase invariance)")}
    for k, st in styles.items():
        sel = kinds == k
        if np.any(sel):
            ax.scatter(lam.real[sel], lam.imag[sel], s=40, zorder=3, **st)
    unstable = (lam.real > ss.zero_tol) & (kinds != "rotational")
    if np.any(unstable):
        ax.scatter(lam.real[unstable], lam.imag[unstable], s=120, facecolors="none", edgecolors="r",
                   zorder=4, label="unstable")
    re_min = min(float(np.min(lam.real)), -1e-3)
    im_max = max(float(np.max(np.abs(lam.imag))), 0.6 * abs(re_min))
    xl = (1.1 * re_min, max(0.1 * abs(re_min), 1.1 * float(np.max(lam.real))))
    yl = (-1.15 * im_max, 1.15 * im_max)
    placed: list[tuple[float, float]] = []
    for z in sorted(damping_lines, reverse=True):
        # the ray Re = -zeta r, |Im| = sqrt(1 - zeta^2) r, clipped to the box
        c, s_ = -z, np.sqrt(1.0 - z * z)
        r = min(abs(xl[0]) / max(z, 1e-12), yl[1] / max(s_, 1e-12))
        ax.plot([0.0, c * r], [0.0, s_ * r], ls=":", lw=0.8, color="0.5")
        ax.plot([0.0, c * r], [0.0, -s_ * r], ls=":", lw=0.8, color="0.5")
        px, py = 0.93 * c * r, 0.93 * s_ * r
        # skip labels that would overlap one already drawn (in axes fractions)
        fx, fy = (px - xl[0]) / (xl[1] - xl[0]), (py - yl[0]) / (yl[1] - yl[0])
        if all(abs(fx - a) > 0.06 or abs(fy - b) > 0.04 for a, b in placed):
            ax.annotate(f"ζ={z:g}", (px, py), fontsize=7, color="0.4", ha="right", va="top")
            placed.append((fx, fy))
    ax.axhline(0, color="k", lw=0.6)
    ax.axvline(0, color="k", lw=0.6)
    ax.set_xlim(*xl)
    ax.set_ylim(*yl)
    ax.set_xlabel("Re λ [1/s]")
    ax.set_ylabel("Im λ [rad/s]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ctl = ", ".join(sorted(set(ss.lin.controllers)))
    ax.set_title(title if title is not None else f"eigenvalues ({ctl}, {ss.n} states, form {ss.lin.form})",
                 fontsize=10)
    if path is not None:
        fig.savefig(path, dpi=120)
    return fig
