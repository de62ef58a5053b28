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
