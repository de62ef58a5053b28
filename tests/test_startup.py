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


# --- compile options: LLVM's loop vectorizer off for the package's own functions -------------

_CHAIN = '''
import numba as nb, numpy as np
from gridforming.solvers.dopri5 import Dopri5
from gridforming.solvers.base import Problem
@nb.njit(nogil=True)
def chain(t, x, dx, args):
    a = args[0]
    for i in range(len(x)):
        up = x[i - 1] if i > 0 else np.sin(t)
        dx[i] = a[i] * (up - x[i]) - 0.1 * x[i] ** 3
def run():
    n = 64
    args = (np.linspace(1.0, 20.0, n),)
    s = Dopri5(1e-8, 1e-10)
    seg = s.integrate(Problem(rhs=None, n=n, kernel=(chain, args)), 0.0, 2.0, np.zeros(n),
                      np.linspace(0.01, 2.0, 200))
    return seg.x_out
'''


def _chain_run():
    ns: dict = {}
    exec(compile(_CHAIN, "<chain>", "exec"), ns)
    return ns["run"]()


def test_loop_vectorizer_off_only_while_the_package_compiles():
    from numba.core import config, event

    from gridforming import _compile_options as co

    assert co.LISTENER in event._registered["numba:compile"]
    seen = []

    class Spy(event.Listener):
        def on_start(self, ev):
            seen.append(("start", ev.data["dispatcher"].py_func.__module__, config.LOOP_VECTORIZE))

        def on_end(self, ev):
            pass

    spy = Spy()
    before = config.LOOP_VECTORIZE
    event.register("numba:compile", spy)
    try:
        user = nb.njit(lambda x: x + 1.0)  # a user's function: numba's default kept
        user(1.0)
        _chain_run()  # the generic DOPRI5 entry (a package function) compiled for a new kernel
    finally:
        event.unregister("numba:compile", spy)
    assert config.LOOP_VECTORIZE == before  # restored after every compile
    mods = {m: v for _, m, v in seen}
    assert mods["gridforming.solvers.dopri5"] is False  # off while the package's entry compiles
    assert seen[0][2] == before  # the user's function: untouched (spy registered after the switch)


def test_runs_compiled_with_and_without_the_vectorizer_are_bit_identical(tmp_path):
    """The same integration compiled here (vectorizer off) and in a fresh process with
    GRIDFORMING_LOOP_VECTORIZE=1 (numba's default, on): identical numbers, bit for bit."""
    import os
    import subprocess
    import sys

    import numpy as np

    here = _chain_run()
    out = tmp_path / "x.npy"
    code = (f"import numpy as np\nexec(compile({_CHAIN!r}, '<chain>', 'exec'))\n"
            f"np.save({str(out)!r}, run())\n")
    env = {**os.environ, "GRIDFORMING_LOOP_VECTORIZE": "1", "NUMBA_CACHE_DIR": str(tmp_path / "nb")}
    subprocess.run([sys.executable, "-c", code], check=True, env=env, timeout=600)
    there = np.load(out)
    assert here.shape == (200, 64) and np.all(np.isfinite(here)) and np.ptp(here) > 0.1
    assert np.array_equal(here, there)
