"""The verdict's wide-system paths (many converters): each against the narrow path it replaces.

The references are the scalar code paths of the same module (the zigzag of one column, the
stacked members, the transposed reductions), so a vectorized path that differs in any flag or any
bit fails."""

from __future__ import annotations

import importlib
import re

import numpy as np
import pytest

from gridforming import metrics as m

vd = importlib.import_module("gridforming.metrics.verdict")  # the module (the package exports the function)
sg = importlib.import_module("gridforming.metrics.signals")


def _signals(rng, nt, m_cols, t):
    """Columns of damped, growing and constant ringing with noise, plateaus and exact ties."""
    f = rng.uniform(0.5, 6.0, m_cols)
    rate = rng.uniform(-1.5, 0.8, m_cols)  # decaying and growing envelopes
    amp = rng.choice([0.0, 1e-4, 1e-2, 0.3], m_cols)
    Y = amp * np.exp(rate * t[:, None]) * np.sin(2 * np.pi * f * t[:, None] + rng.uniform(0, 6, m_cols))
    Y += rng.normal(0, 1e-4, Y.shape) * rng.integers(0, 2, m_cols)
    Y[rng.integers(0, nt, nt // 10)] = Y[0]  # plateaus and repeated values
    Y[:, ::7] = np.round(Y[:, ::7], 2)  # many exact ties
    return Y


@pytest.mark.parametrize("seed", range(4))
def test_the_oscillation_screen_flags_exactly_the_columns_the_scalar_test_flags(seed):
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 3.0 + 1e-9, 0.01) if seed % 2 else np.sort(rng.uniform(0, 3, 400))
    Y = _signals(rng, len(t), 300, t)
    t0, W = 0.5, 0.4
    flags = vd._oscillation_screen(t, t0, W, Y, vd.OSC_FLOOR_PU)
    ref = np.array([vd._oscillating(t, t0, W, "y", Y[:, c], vd.OSC_FLOOR_PU, "pu") is not None
                    for c in range(Y.shape[1])])
    assert ref.any() and not ref.all()  # the signals cover both answers
    assert np.array_equal(flags, ref)


def test_the_zigzag_of_many_columns_equals_the_zigzag_of_each():
    rng = np.random.default_rng(7)
    t = np.linspace(0, 2, 500)
    Y = _signals(rng, len(t), 50, t)
    h = 0.1 * np.ptp(Y, axis=0)
    cnt, last, prev = vd._zigzag_turns(t, Y, h)
    for c in range(Y.shape[1]):
        tp = vd._turning_points(t, Y[:, c], h[c])
        assert cnt[c] == len(tp)
        if len(tp) >= 2:
            assert (last[c], prev[c]) == (tp[-1], tp[-2])


def test_the_verdict_of_many_converters_equals_the_column_by_column_verdict(monkeypatch):
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 4.0 + 1e-9, 0.01)
    nc = 200
    f = 50.0 + 1e-4 * rng.standard_normal((len(t), nc))
    P = 0.5 + _signals(rng, len(t), nc, t)
    P[:, :150] = 0.5 + 0.01 * np.exp(-3 * t[:, None]) * np.sin(2 * np.pi * 2 * t[:, None])  # decaying
    names = [f"c{k}" for k in range(nc)]
    wide = m.verdict(t, f, np.ones_like(f), P=P, t_event=0.5, names=names)
    monkeypatch.setattr(vd, "SCREEN_MIN_COLUMNS", 10**9)
    narrow = m.verdict(t, f, np.ones_like(f), P=P, t_event=0.5, names=names)
    assert wide == narrow
    assert wide[0] == "oscillating"
    assert int(re.search(r"P of c(\d+) ", wide[1]).group(1)) >= 150  # after the decaying columns


@pytest.mark.parametrize("nc", [5, 300])
def test_member_spreads_by_blocks_equal_the_spreads_of_the_stacked_members(nc):
    rng = np.random.default_rng(nc)
    nt = 80
    t = np.linspace(0, 1, nt)
    f = 50 + 0.1 * rng.standard_normal((nt, nc))
    ang = np.cumsum(rng.uniform(-0.5, 0.5, (nt, nc)), axis=0) * 3  # wraps and steps of more than pi
    act = rng.random((nt, nc)) > 0.1
    act[:, 3] = True
    f_ref, a_ref = 50 + 0.1 * rng.standard_normal((nt, 2)), rng.uniform(-np.pi, np.pi, (nt, 2))
    f[5, 1] = np.nan  # a non-finite member value propagates the same way
    got = m.member_spreads(t, f, ang, act, f_ref, a_ref)
    stacked = vd._members(t, f, ang, act, f_ref, a_ref)
    ref = (m.frequency_spread(stacked[0], stacked[2]), m.angle_spread(stacked[1], stacked[2]), nc + 2)
    assert got[2] == ref[2]
    for g, r in zip(got[:2], ref[:2]):
        assert np.array_equal(g, r, equal_nan=True)
    act[:, :] = False  # the reference members are then the only ones, and the angle reference
    got = m.member_spreads(t, f, ang, act, f_ref, a_ref)
    assert np.allclose(got[0], np.ptp(f_ref, axis=1))


def test_row_extremes_of_wide_and_narrow_arrays_agree_with_a_plain_loop():
    rng = np.random.default_rng(1)
    for nc in (3, 100):
        f = rng.standard_normal((20, nc))
        act = rng.random((20, nc)) > 0.3
        act[4] = False
        for a in (act, np.ones_like(act)):
            hi, lo, on = sg.row_extremes(f, a)
            for k in range(20):
                sel = f[k][a[k]]
                assert on[k] == bool(len(sel))
                assert (hi[k], lo[k]) == ((sel.max(), sel.min()) if len(sel) else (-np.inf, np.inf))


@pytest.mark.parametrize("shape", [(50, 3), (30, 1000), (7, 20000)])
def test_coi_frequency_of_all_active_converters_equals_the_masked_weighted_mean(shape):
    """The all-active shortcut gives the bits of the general masked formula sum S f / sum S."""
    rng = np.random.default_rng(shape[1])
    f = 50 + rng.standard_normal(shape)
    s = rng.uniform(0.1, 10, shape[1])
    w = np.where(np.ones(shape, bool), s[None, :], 0.0)
    ref = np.where(w > 0, w * f, 0.0).sum(axis=1) / w.sum(axis=1)
    assert np.array_equal(m.coi_frequency(f, s), ref)
    assert np.allclose(ref, (f * s).sum(axis=1) / s.sum(), rtol=1e-14)
    act = np.ones(shape, bool)
    act[1, 0] = False  # the masked path: converter 0 left out of row 1
    got = m.coi_frequency(f, s, act)
    assert got[1] == pytest.approx((f[1, 1:] * s[1:]).sum() / s[1:].sum(), rel=1e-13)
    assert np.array_equal(got[2:], ref[2:])
