"""The probed pattern of the converter Jacobian blocks (System.block_pattern) and the guard
behind it: every entry that is nonzero at other states lies inside it, the sparse forms agree
with the full ones, and a pattern that misses entries is caught and the segment redone."""

from __future__ import annotations

import numpy as np
import pytest

import gridforming as gf
import gridforming.system as system_module
from gridforming.dae import DaeForm
from gridforming.routine import forms
from gridforming.system import System

LC = [("dvoc", {"limiter": lim}) for lim in ("none", "saturation", "saturation+virtual-impedance")]
LC += [("ph-lvoc", {"limiter": "saturation"}), ("droop", {"limiter": "saturation"}),
       ("ph15", {"limiter": "saturation"}),
       ("dvoc", {"limiter": "saturation+virtual-impedance", "tau_vi": 0.01}),
       ("ph-lvoc", {"limiter": "virtual-impedance"})]


@pytest.mark.parametrize("ctrl,prm", LC + [("ph15", {}), ("ph-lvoc", {})],
                         ids=lambda v: v if isinstance(v, str) else "-".join(map(str, v.values())))
def test_probed_blocks_cover_the_blocks_at_other_states(ctrl, prm):
    case = gf.load_case("cigre-mv-der")
    fid = "lc" if "limiter" in prm else "ideal"
    sysm = System(case, ctrl, prm, fidelity=fid)
    mA, mI = sysm.block_pattern()
    assert mA.any() and (fid == "ideal" or not mA.all())  # at lc a real pattern, not every entry
    rng = np.random.default_rng(99)  # other states than the probe's
    x0 = sysm.x0
    for scale in (0.0, 0.003, 0.05, 0.5, 2.0) * 4:
        x = x0 + scale * (np.abs(x0) + 1.0) * rng.standard_normal(len(x0))
        Jxx, Jxi, _, _ = sysm.state_blocks(0.0, x)
        assert not np.any((Jxx != 0) & ~mA), (scale, np.argwhere((Jxx != 0) & ~mA)[:3])
        assert not np.any((Jxi != 0) & ~mI)


def test_sparse_dae_jacobian_equals_the_independent_assembly():
    """The DAE form's Jacobian in the probed pattern equals System.jac_dae (assembled entry by
    entry in Python) at off-equilibrium states, and the form's pattern is smaller than full."""
    case = gf.load_case("cigre-mv-der")
    sysm = System(case, "dvoc", {"limiter": "saturation"}, fidelity="lc")
    sparse, full = DaeForm(sysm, full_blocks=False), DaeForm(sysm, full_blocks=True)
    assert len(sparse.pattern[1]) < len(full.pattern[1])
    # 9 converters: full blocks by default (the probe's compile would not pay on a small case)
    assert DaeForm(sysm).full_blocks and sysm.full_blocks_by_default()
    rng = np.random.default_rng(5)
    for scale in (0.0, 0.05, 0.5):
        x = sysm.x0 + scale * rng.standard_normal(sysm.nx)
        z = sysm.dae_state(0.1, x)
        ref = sysm.jac_dae(0.1, x).toarray()
        assert np.allclose(sparse.jacobian(0.1, z).toarray(), ref, rtol=0, atol=1e-12)
        assert np.allclose(full.jacobian(0.1, z).toarray(), ref, rtol=0, atol=1e-12)


def _diagonal_only(self):
    nc, NS = int(self.sa.nc), int(self.sa.Jxx.shape[1])
    return np.broadcast_to(np.eye(NS, dtype=bool), (nc, NS, NS)).copy(), np.zeros((nc, NS, 2), bool)


def test_a_pattern_that_misses_entries_is_caught(monkeypatch):
    case = gf.load_case("cigre-mv-der")
    sysm = System(case, "dvoc", {"limiter": "saturation"}, fidelity="lc")
    monkeypatch.setattr(System, "block_pattern", _diagonal_only)
    form = DaeForm(sysm, full_blocks=False)
    with pytest.raises(gf.InputError, match="outside the probed pattern"):
        form.jacobian(0.0, sysm.dae_state(0.0, sysm.x0))
    assert form.dropped() > 0
    form.clear_dropped()
    assert form.dropped() == 0


@pytest.mark.parametrize("network", ["algebraic", "dynamic"])
def test_a_segment_outside_the_pattern_is_redone_with_full_blocks(monkeypatch, network):
    """With a pattern that misses entries every segment is redone with full blocks: the run
    equals the one with the probed pattern (to the tolerance; the factor order differs)."""
    case = (gf.load_case("cigre-mv-der") if network == "algebraic"
            else gf.load_case("mesh", n=10, seed=0, c_nf_per_km=273.0))
    bus = case.buses.names[5]
    kw = dict(fidelity="lc", network=network, t_end=0.3, solver="rodas4", rtol=1e-6, atol=1e-8,
              events=[gf.BusFault(0.1, bus, x=1e-3, duration=0.05)], progress=False, run_id="r")
    monkeypatch.setattr(system_module, "SPARSE_BLOCKS_MIN_CONVERTERS", 0)  # probed blocks here
    ref = gf.simulate(case, "dvoc", {"limiter": "saturation"}, **kw)
    calls = []
    orig = forms._guarded

    def counting(*a, **k):
        seg = orig(*a, **k)
        calls.append(seg is None)
        return seg

    monkeypatch.setattr(forms, "_guarded", counting)
    monkeypatch.setattr(System, "block_pattern", _diagonal_only)
    run = gf.simulate(case, "dvoc", {"limiter": "saturation"}, **kw)
    assert run.status == "complete" and np.array_equal(run.t, ref.t)
    assert calls.count(True) == 3 and calls.count(False) == 3  # each segment: caught, redone
    scale = np.maximum(np.abs(ref.x).max(axis=0), 1.0)
    assert np.max(np.abs(run.x - ref.x) / scale) < 1e-4
