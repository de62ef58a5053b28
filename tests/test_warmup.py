"""The comparison's parallel warm-up: a child compiles the later forms' solver loop into numba's
cache while the first form runs; its failure is reported and costs nothing else."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np

import gridforming as gf
from gridforming.compare import warmup


def test_a_fresh_cache_is_cold(tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    code = "from gridforming.compare import warmup; print(warmup.cache_is_cold())"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "True"


def test_the_child_s_share_fills_the_cache_the_check_reads():
    """After one short lc integration the Rosenbrock entry is in numba's cache: the cold check
    reads the index numba writes (it would say cold forever if numba's layout changed).  The
    entry may have been compiled earlier in this process and its files removed since (another
    process's cache check), so it is saved again as numba saves a fresh compile; an entry loaded
    from the cache has no object code to save, and its files were just read."""
    from gridforming import dae

    case = gf.load_case("paper-smib")
    assert warmup.integrate_once(case, ["dvoc"], [("lc", "algebraic")]) == 1
    assert dae._rodas4_dae.overloads
    for sig, cres in dae._rodas4_dae.overloads.items():
        try:
            dae._rodas4_dae._cache.save_overload(sig, cres)
        except RuntimeError:  # loaded from the cache (no object code to save): its files exist
            pass
    assert not warmup.cache_is_cold()


def test_child_runs_and_its_failure_is_reported():
    logs: list[str] = []
    ok = warmup.start("paper-smib", {}, ["dvoc"], [("lc", "algebraic")], logs.append, force=True)
    assert ok is not None and ok.wait() is True and "compiled in parallel" in logs[-1]
    logs.clear()
    bad = warmup.start("no-such-case", {}, ["dvoc"], [("lc", "algebraic")], logs.append, force=True)
    ran: list[int] = []
    assert bad.wait(lambda: ran.append(1)) is False  # this process's share still runs
    assert ran == [1] and "the warm-up failed" in logs[-1] and "compiling here instead" in logs[-1]
    assert bad.wait() is True  # once: a second wait does nothing


def test_no_child_when_the_cache_is_warm_or_nothing_to_warm(monkeypatch):
    monkeypatch.setattr(warmup, "cache_is_cold", lambda: False)
    assert warmup.start("paper-smib", {}, ["dvoc"], [("lc", "algebraic")], print) is None
    monkeypatch.setattr(warmup, "cache_is_cold", lambda: True)
    assert warmup.start("paper-smib", {}, ["dvoc"], [], print) is None


def test_compile_rest_leaves_the_runs_unchanged():
    """This process's share (signals, Jacobian kernels) builds its own models: a later run of
    the same design gives the same numbers as one without it."""
    from gridforming.compare import designs as dz
    from gridforming.compare.runner import model_for

    case = gf.load_case("paper-smib")
    d = dz.design("dvoc")
    before = model_for(case, d, d.params(), "lc", "algebraic").run(0.05, progress=False)
    warmup.compile_rest(case, ["dvoc", "droop"], [("lc", "algebraic")])
    after = model_for(case, d, d.params(), "lc", "algebraic").run(0.05, progress=False)
    assert np.array_equal(before.x, after.x) and np.array_equal(before.signals, after.signals,
                                                                 equal_nan=True)
