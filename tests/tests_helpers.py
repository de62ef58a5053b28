"""Helpers shared by test modules (independent of the code under test where it matters)."""

from __future__ import annotations

import numpy as np

from gridforming.network.ybus import NodeMap, build_augmented


def kirchhoff_injections(case):
    """Complex power injected at every augmented node by the dispatch."""
    nm = NodeMap.of(case)
    d = case.dispatch
    v = np.zeros(nm.n, complex)
    v[: nm.nb] = d.v_bus
    v[nm.conv_node] = d.v_conv
    for s in range(len(case.sources)):
        if case.sources.z[s] != 0:
            v[nm.src_node[s]] = case.sources.v[s]
    return nm, v * np.conj(build_augmented(case, nodes=nm) @ v)


def fd_jac(f, x, eps=1e-6):
    """Central finite-difference Jacobian of f at x."""
    cols = []
    for j in range(len(x)):
        e = np.zeros_like(x)
        e[j] = eps
        cols.append((f(x + e) - f(x - e)) / (2 * eps))
    return np.column_stack(cols)


def rel_err(J, Jfd):
    """Largest entry error relative to the largest entry (at least 1)."""
    return np.max(np.abs(J - Jfd)) / max(np.max(np.abs(Jfd)), 1.0)
