"""The cold start: the compile notice of a watched run (any long numba compile, in any thread)
and the shared compiled kernels (one solver entry for ideal systems with and without the
network adjoint)."""

from __future__ import annotations

import time

import numba as nb

import gridforming as gf
from gridforming import system
from gridforming.routine import progress
from gridforming.system import System


def _watch(monkeypatch, after: float, bar: bool = False) -> progress.Watch:
    monkeypatch.setattr(progress, "COMPILE_NOTICE_AFTER_S", after)
    return progress.Watch(1.0, "dvoc/ideal", solver=None, bar=bar)


def test_long_compile_shows_the_notice_once(monkeypatch, capsys):
    w = _watch(monkeypatch, 0.05)
    try:
        for _ in range(2):  # two long compiles (e.g. solver kernels, then signal kernels)
            w.compiles.start()
            time.sleep(0.3)
            w.compiles.end()
    finally:
        w.close()
    err = capsys.readouterr().err
    assert err.count("compiling kernels for dvoc/ideal (first run on this machine") == 1
    assert w.noticed


def test_short_compile_is_silent(monkeypatch, capsys):
    w = _watch(monkeypatch, 5.0)
    try:
        w.compiles.start()
        w.compiles.end()
    finally:
        w.close()
    assert "compiling" not in capsys.readouterr().err and not w.noticed


def test_bar_clock_restarts_after_a_long_compile(monkeypatch):
    w = _watch(monkeypatch, 0.05, bar=True)
    try:
        start = w.bar.start_t
        w.compiles.start()
        time.sleep(0.3)
        assert "compiling" in w.bar.desc
        w.compiles.end()
        assert w.bar.desc == "dvoc/ideal" and w.bar.start_t > start  # the compile is off the clock
    finally:
        w.close()


def test_real_compile_events_reach_the_watch(monkeypatch):
    w = _watch(monkeypatch, 60.0)
    seen = []
    orig = w.compiles.start
    monkeypatch.setattr(w.compiles, "start", lambda: (seen.append(1), orig()))
    try:
        f = nb.njit(lambda a: a + 1.5)  # a fresh function: compiled now
        assert f(1.0) == 2.5
    finally:
        w.close()
    assert seen and w.compiles.depth == 0 and w.compiles.timer is None


def test_ideal_kernel_serves_both_gradient_modes():
    """One compiled ideal right-hand side and solver entry, with or without the network adjoint."""
    from gridforming.solvers.dopri5 import _ENTRIES

    case = gf.load_case("paper-smib")
    for grad in ("local", "network"):
        s = System(case, "ph-lvoc", {"gradient": grad})
        assert s.kernel[0] is system.rhs_kernel and bool(s.sa.adj) == (grad == "network")
    assert _ENTRIES[system.rhs_kernel] is system._dopri5_system
