"""Sparse LU with a fixed ordering and a reusable symbolic structure (compiled).

Network events (load changes, faults, converter trips, branch trips) change
the values of Y_BB but not, or only by removal, its nonzero pattern.  The
ordering (SuperLU's minimum degree on A + A^T) and the symbolic factor are
therefore computed once per case; every refactorization is a numeric
left-looking LU without pivoting on the symmetrically permuted matrix
A_q = A[q][:, q] = L U (T. Davis, Direct Methods for Sparse Linear Systems,
SIAM 2006: elimination tree, row subtrees ``ereach``, left-looking LU).

No pivoting is safe for admittance matrices whose Hermitian part is
positive definite (lossy networks with shunts) and in practice for the
inductive networks handled here; the factorization checks every pivot and
the caller falls back to SuperLU with partial pivoting when one is small.

Factors use the layout of :mod:`.algebraic`: L unit lower (strictly lower
part, column-wise), U strictly upper (column-wise) plus its diagonal, and
SuperLU's permutation convention with perm_r = perm_c = p, q = argsort(p).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np
import scipy.sparse as sp


@nb.njit(cache=True)
def _etree(n, Ap, Ai):
    parent = -np.ones(n, np.int64)
    ancestor = -np.ones(n, np.int64)
    for k in range(n):
        for p in range(Ap[k], Ap[k + 1]):
            i = Ai[p]
            while i != -1 and i < k:
                inext = ancestor[i]
                ancestor[i] = k
                if inext == -1:
                    parent[i] = k
                i = inext
    return parent


@nb.njit(cache=True)
def _row_patterns(n, Ap, Ai, parent):
    """Row patterns of L (strictly lower): rows k with their columns j < k (sorted)."""
    mark = -np.ones(n, np.int64)
    counts = np.zeros(n, np.int64)
    for k in range(n):
        mark[k] = k
        for p in range(Ap[k], Ap[k + 1]):
            i = Ai[p]
            while i < k and mark[i] != k:
                mark[i] = k
                counts[k] += 1
                i = parent[i]
    rp = np.zeros(n + 1, np.int64)
    for k in range(n):
        rp[k + 1] = rp[k] + counts[k]
    ri = np.empty(rp[n], np.int64)
    mark[:] = -1
    for k in range(n):
        mark[k] = k
        pos = rp[k]
        for p in range(Ap[k], Ap[k + 1]):
            i = Ai[p]
            while i < k and mark[i] != k:
                mark[i] = k
                ri[pos] = i
                pos += 1
                i = parent[i]
        _heapsort(ri, rp[k], rp[k + 1])
    return rp, ri


@nb.njit(cache=True, inline="always")
def _sift(a, lo, root, end):
    """Sift a[lo + root] down the max-heap a[lo:lo + end] (0-based heap positions)."""
    while True:
        child = 2 * root + 1
        if child >= end:
            return
        if child + 1 < end and a[lo + child + 1] > a[lo + child]:
            child += 1
        if a[lo + root] >= a[lo + child]:
            return
        a[lo + root], a[lo + child] = a[lo + child], a[lo + root]
        root = child


@nb.njit(cache=True, inline="always")
def _heapsort(a, lo, hi):
    """Sort a[lo:hi] in place (heapsort: O(m log m) for any input; a few loops to compile where
    np.sort would compile numba's generic quicksort, about 2 s on a first run)."""
    m = hi - lo
    for root in range(m // 2 - 1, -1, -1):
        _sift(a, lo, root, m)
    for end in range(m - 1, 0, -1):
        a[lo], a[lo + end] = a[lo + end], a[lo]
        _sift(a, lo, 0, end)


@nb.njit(cache=True)
def _numeric(n, Ap, Ai, Ax, Lp, Li, Up, Ui, Lx, Ux, Ud, x, tiny):
    """Left-looking LU of the permuted matrix; returns the first column with a small pivot or -1."""
    for j in range(n):
        for p in range(Ap[j], Ap[j + 1]):
            x[Ai[p]] = Ax[p]
        for pp in range(Up[j], Up[j + 1]):
            k = Ui[pp]
            xk = x[k]
            Ux[pp] = xk
            x[k] = 0
            if xk != 0:
                for q in range(Lp[k], Lp[k + 1]):
                    x[Li[q]] -= Lx[q] * xk
        d = x[j]
        x[j] = 0
        Ud[j] = d
        if abs(d) <= tiny:
            for q in range(Lp[j], Lp[j + 1]):
                x[Li[q]] = 0
            return j
        for q in range(Lp[j], Lp[j + 1]):
            i = Li[q]
            Lx[q] = x[i] / d
            x[i] = 0
    return -1


@dataclass
class Symbolic:
    """Ordering and factor structure of one nonzero pattern."""

    n: int
    q: np.ndarray  # new position -> old index
    p: np.ndarray  # old index -> new position (perm_r = perm_c)
    Lp: np.ndarray
    Li: np.ndarray
    Up: np.ndarray
    Ui: np.ndarray
    pattern: sp.csc_matrix  # the permuted pattern the structure was computed for

    @classmethod
    def of(cls, A: sp.csc_matrix) -> Symbolic:
        """Minimum-degree ordering (SuperLU, on A + A^T) and the symbolic factor."""
        import scipy.sparse.linalg as spla

        n = A.shape[0]
        # the structural pattern, explicit zeros included (an open branch keeps its entries, so
        # its reclosing needs no new structure)
        A = A.tocsc()
        P = sp.csc_matrix((np.ones(len(A.indices)), A.indices, A.indptr), shape=A.shape)
        S = (P + P.T).tocsc()
        S.setdiag(0.0)
        S.eliminate_zeros()
        # same pattern, strictly diagonally dominant: nonsingular, so SuperLU returns its ordering
        S = (S + sp.diags(np.asarray(S.sum(axis=1)).ravel() + 1.0)).tocsc()
        p = spla.splu(S.astype(float), permc_spec="MMD_AT_PLUS_A",
                      diag_pivot_thresh=0.0, options=dict(SymmetricMode=True)).perm_c.astype(np.int64)
        q = np.argsort(p)
        Sq = S[q][:, q].tocsc()
        Sq.sort_indices()
        parent = _etree(n, Sq.indptr.astype(np.int64), Sq.indices.astype(np.int64))
        rp, ri = _row_patterns(n, Sq.indptr.astype(np.int64), Sq.indices.astype(np.int64), parent)
        # U (strictly upper) column j = row pattern j of L; L column j = transpose
        Up, Ui = rp, ri
        rows = np.repeat(np.arange(n), np.diff(rp))
        Lt = sp.csc_matrix((np.ones(len(ri)), (rows, ri)), shape=(n, n))
        Lt.sort_indices()
        pat = Sq.copy()
        pat.data[:] = 1.0
        return cls(n=n, q=q, p=p, Lp=Lt.indptr.astype(np.int64), Li=Lt.indices.astype(np.int64),
                   Up=Up, Ui=Ui, pattern=pat)

    def covers(self, A: sp.csc_matrix) -> bool:
        """Whether the permuted structural nonzeros of A (explicit zeros included) lie inside the
        structure's pattern."""
        if A.shape[0] != self.n:
            return False
        Aq = A[self.q][:, self.q].tocsc()
        Aq.data = np.ones(len(Aq.data))
        extra = Aq - Aq.multiply(self.pattern)
        return extra.count_nonzero() == 0


def factorize(sym: Symbolic, A: sp.csc_matrix, rel_pivot: float = 1e-12):
    """Numeric factors (Lx, Ux, Ud) of A with the structure ``sym``; None if a pivot is small."""
    Aq = A[sym.q][:, sym.q].tocsc()
    Aq.sort_indices()
    Lx = np.zeros(len(sym.Li), complex)
    Ux = np.zeros(len(sym.Ui), complex)
    Ud = np.zeros(sym.n, complex)
    x = np.zeros(sym.n, complex)
    scale = np.max(np.abs(Aq.data)) if Aq.nnz else 1.0
    bad = _numeric(sym.n, Aq.indptr.astype(np.int64), Aq.indices.astype(np.int64),
                   Aq.data.astype(complex), sym.Lp, sym.Li, sym.Up, sym.Ui, Lx, Ux, Ud, x,
                   rel_pivot * scale)
    if bad >= 0:
        return None
    return Lx, Ux, Ud


def permuted(sym: Symbolic, A: sp.csc_matrix):
    """(indptr, indices, data, where) of A_q = A[q][:, q] in CSC with sorted indices, and
    ``where[k]`` the position in A_q's data of A's k-th stored entry (A in CSC order)."""
    A = A.tocsc()
    tag = sp.csc_matrix((np.arange(1, len(A.data) + 1, dtype=float), A.indices, A.indptr),
                        shape=A.shape)
    Tq = tag[sym.q][:, sym.q].tocsc()
    Tq.sort_indices()
    where = np.empty(len(A.data), np.int64)
    where[Tq.data.astype(np.int64) - 1] = np.arange(len(Tq.data))
    data = np.zeros(len(Tq.data), complex)
    data[where] = A.data
    return Tq.indptr.astype(np.int64), Tq.indices.astype(np.int64), data, where


def refactor_diagonal(sym: Symbolic, Ap: np.ndarray, Ai: np.ndarray, Aq0: np.ndarray,
                      q_of: np.ndarray, y_new: np.ndarray, y_add: np.ndarray, y_old: np.ndarray,
                      rel_pivot: float = 1e-12):
    """Factors of the permuted matrix ``Aq0`` with diagonal changes dy = (y_new + y_add) - y_old
    (one per element k, at position ``q_of[k]`` of the permuted data), in one compiled call:
    (Lx, Ux, Ud, dy), or None when a changed element has no position (q_of < 0) or a pivot is
    small.  Bit-identical to ``Aq = Aq0.copy(); Aq[q_of[k]] += dy[k]`` and :func:`factorize` of
    Aq (the same elimination, the bound rel_pivot * max |Aq_ij|)."""
    code, Lx, Ux, Ud, dy = _diag_refactor(sym.n, Ap, Ai, Aq0, q_of, y_new, y_add, y_old, sym.Lp,
                                          sym.Li, sym.Up, sym.Ui, rel_pivot)
    return None if code != -1 else (Lx, Ux, Ud, dy)


@nb.njit(cache=True)
def _diag_refactor(n, Ap, Ai, Aq0, q_of, y_new, y_add, y_old, Lp, Li, Up, Ui, rel_pivot):
    """:func:`refactor_diagonal`: (code: -1 factored, -2 no position, else the small pivot's
    column; Lx, Ux, Ud, dy)."""
    m = len(y_new)
    dy = np.empty(m, np.complex128)
    Aq = Aq0.copy()
    for k in range(m):
        d = (y_new[k] + y_add[k]) - y_old[k]
        dy[k] = d
        if d != 0:
            if q_of[k] < 0:
                e = np.zeros(0, np.complex128)
                return -2, e, e, e, dy
            Aq[q_of[k]] += d
    bad, Lx, Ux, Ud = _numeric_fresh(n, Ap, Ai, Aq, Lp, Li, Up, Ui, rel_pivot)
    return bad, Lx, Ux, Ud, dy


@nb.njit(cache=True)
def _numeric_fresh(n, Ap, Ai, Ax, Lp, Li, Up, Ui, rel_pivot):
    """:func:`_numeric` of a complex matrix into new factor arrays, the small-pivot bound
    relative to max |A_ij|: (first small pivot or -1, Lx, Ux, Ud)."""
    scale = 1.0
    if len(Ax):
        scale = 0.0
        for v in Ax:
            scale = max(scale, abs(v))
    Lx = np.zeros(len(Li), np.complex128)
    Ux = np.zeros(len(Ui), np.complex128)
    Ud = np.zeros(n, np.complex128)
    x = np.zeros(n, np.complex128)
    bad = _numeric(n, Ap, Ai, Ax, Lp, Li, Up, Ui, Lx, Ux, Ud, x, rel_pivot * scale)
    return bad, Lx, Ux, Ud

