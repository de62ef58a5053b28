"""Signals evaluated on several threads are the single-thread signals, bit for bit."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

import gridforming as gf
from gridforming import signals as sg
from gridforming.fleet.executor import THREAD_ENV
from gridforming.network.algebraic import initial_network_state


def _states(system, n, seed):
    rng = np.random.default_rng(seed)
    return np.linspace(0.0, 1.0, n), system.x0[None] * (1 + 1e-2 * rng.standard_normal((n, system.nx)))


@pytest.mark.parametrize("fidelity,controller", [("ideal", "dvoc"), ("ideal", "ph-lvoc"), ("lc", "droop")])
def test_any_thread_count_gives_the_same_bits(fidelity, controller):
    case = gf.load_case("cigre-mv-der-island")
    system = gf.System(case, controller, fidelity=fidelity)
    st = initial_network_state(case)
    st.conv_on[2] = False  # a tripped converter: its rows are the zero branch of the kernels
    system.set_network(st)
    ts, X = _states(system, 23, 1)
    ref = system.signals(ts, X, threads=1)
    assert np.isfinite(ref[:, 0]).all() and np.ptp(ref[:, 2]) > 0  # the signals do vary
    for k in (2, 3, 23):
        assert np.array_equal(system.signals(ts, X, threads=k), ref, equal_nan=True)


def test_a_large_evaluation_is_split_over_the_threads(monkeypatch):
    """From PARALLEL_MIN samples x converters on, the default call goes through the threads (its
    entry sees blocks of samples) and still gives the single-thread bits."""
    case = gf.load_case("mesh", n=300, seed=0)
    system = gf.System(case, "dvoc")
    ts, X = _states(system, 40, 2)
    ref = system.signals(ts, X, threads=1)
    calls = []
    real = sg.ThreadPoolExecutor

    class Counting(real):
        def submit(self, fn, *a, **k):
            calls.append(len(a[0]))
            return super().submit(fn, *a, **k)

    monkeypatch.setattr(sg, "ThreadPoolExecutor", Counting)
    monkeypatch.setattr(sg, "SIGNAL_THREADS", 2)
    monkeypatch.setattr(sg, "PARALLEL_MIN", 40 * 300)
    assert np.array_equal(system.signals(ts, X), ref, equal_nan=True)
    assert calls == [20, 20]
    calls.clear()
    monkeypatch.setattr(sg, "PARALLEL_MIN", 40 * 300 + 1)  # below the threshold: one call
    assert np.array_equal(system.signals(ts, X), ref, equal_nan=True)
    assert calls == []


def test_bad_thread_counts_are_rejected():
    case = gf.load_case("cigre-mv-der-island")
    system = gf.System(case, "dvoc")
    ts, X = _states(system, 3, 0)
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="threads must be a whole number >= 1"):
            system.signals(ts, X, threads=bad)
    env = {**os.environ, "GRIDFORMING_SIGNAL_THREADS": "two"}
    res = subprocess.run([sys.executable, "-c", "import gridforming.signals"], env=env,
                         capture_output=True, text=True)
    assert res.returncode != 0 and "GRIDFORMING_SIGNAL_THREADS must be a whole number" in res.stderr


def test_fleet_workers_evaluate_signals_on_one_thread():
    assert THREAD_ENV["GRIDFORMING_SIGNAL_THREADS"] == "1"
    env = {**os.environ, **THREAD_ENV}
    res = subprocess.run([sys.executable, "-c", "import gridforming.signals as s; print(s.SIGNAL_THREADS)"],
                         env=env, capture_output=True, text=True)
    assert res.stdout.strip() == "1"


def test_the_dynamic_network_signals_on_threads_are_the_single_thread_signals():
    from gridforming.dynamic import DynamicForm

    case = gf.load_case("mesh", n=10, seed=0, c_nf_per_km=273.0)
    system = gf.System(case, "dvoc", fidelity="lc")
    form = DynamicForm(system)
    z0 = form.initial_state(system.x0)
    rng = np.random.default_rng(4)
    Z = z0[None] * (1 + 1e-2 * rng.standard_normal((17, form.n)))
    ts = np.linspace(0, 0.1, 17)
    ref = form.signals(ts, Z, threads=1)
    assert np.ptp(ref[:, 2]) > 0
    for k in (2, 5):
        assert np.array_equal(form.signals(ts, Z, threads=k), ref, equal_nan=True)
