"""The prepared model (gridforming.prepare / Model.run): bit-identical to simulate, independent
runs, per-run parameter overrides, watched runs, failed runs returned, Ctrl-C.

The reference of every comparison is an independent computation through another path: a fresh
``simulate`` call (a new System, network and solver), not the object under test.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import gridforming as gf
from gridforming.errors import InputError, SimulationError


def same(a: gf.Run, b: gf.Run) -> bool:
    return (np.array_equal(a.t, b.t) and np.array_equal(a.x, b.x)
            and np.array_equal(a.signals, b.signals, equal_nan=True) and a.stats == b.stats
            and a.status == b.status and a.events == b.events and np.array_equal(a.params, b.params))


@pytest.fixture(scope="module")
def island():
    return gf.load_case("cigre-mv-der-island")


CONFIGS = {
    "ideal-ph-lvoc": ("cigre-mv-der-island", "ph-lvoc", {}, {},
                      lambda c: [gf.LoadChange(0.3, scale=1.3), gf.SetPoint(0.4, c.converters.names[0],
                                                                            P=0.5)]),
    "ideal-droop-trip": ("cigre-mv-der-island", "droop", {}, {},
                         lambda c: [gf.ConverterTrip(0.3, c.converters.names[2])]),
    "lc-dvoc-fault": ("cigre-mv-der", "dvoc", {"limiter": "saturation"},
                      {"fidelity": "lc", "solver": "rodas4", "rtol": 1e-5, "atol": 1e-7},
                      lambda c: [gf.BusFault(0.1, "5", x=1e-3, duration=0.1)]),
    "dynamic-dvoc": ("paper-smib", "dvoc", {}, {"network": "dynamic", "solver": "rodas4"},
                     lambda c: [gf.SetPoint(0.05, "vsc", P=0.4)]),
}


@pytest.mark.parametrize("name", list(CONFIGS))
def test_prepared_runs_equal_simulate_bitwise(name):
    case_name, ctrl, prm, kw, events = CONFIGS[name]
    case = gf.load_case(case_name)
    t_end = 0.3 if kw.get("network") == "dynamic" else 0.5
    ref = gf.simulate(case, ctrl, prm, t_end=t_end, events=events(case), run_id="r", progress=False,
                      **kw)
    model = gf.prepare(case, ctrl, prm, **kw)
    first = model.run(t_end, events(case), run_id="r", progress=False)
    second = model.run(t_end, events(case), run_id="r", progress=False)  # the state was restored
    assert same(ref, first) and same(ref, second)
    assert ref.stats["steps"] > 10  # a real integration, not a trivial one


def test_runs_of_one_model_are_independent(island):
    model = gf.prepare(island, "dvoc")
    a = model.run(0.4, [gf.LoadChange(0.1, scale=1.5)], run_id="a", progress=False)
    quiet = model.run(0.4, [], run_id="q", progress=False)
    b = model.run(0.4, [gf.LoadChange(0.1, scale=1.5)], run_id="a", progress=False)
    assert same(a, b)
    # the run without events starts from the prepared (unstepped) network: it stays at rest
    assert np.max(np.abs(quiet.x - quiet.x[0])) < 1e-9
    assert np.max(np.abs(a.x[-1] - a.x[0])) > 1e-3


def test_source_and_topology_events_do_not_leak_into_later_runs(island):
    """A permanent grid phase jump (a source change without refactorization) and a converter trip
    (a full rebuild, kept in the system's build cache) leave the prepared model as it was: every
    run equals a fresh simulation of the same scenario, in any order."""
    smib = gf.load_case("paper-smib")
    model = gf.prepare(smib, "dvoc")
    jump = [gf.GridPhaseJump(0.2, 20.0)]
    quiet0 = model.run(0.6, [], run_id="q", progress=False)
    j1 = model.run(0.6, jump, run_id="j", progress=False)
    quiet1 = model.run(0.6, [], run_id="q", progress=False)
    assert same(quiet0, quiet1)  # the source phase of the jump did not stay on the network
    assert same(j1, gf.simulate(smib, "dvoc", t_end=0.6, events=jump, run_id="j", progress=False))
    names = island.converters.names
    trip = {k: [gf.ConverterTrip(0.1, names[k])] for k in (2, 4)}
    fresh = {k: gf.simulate(island, "droop", t_end=0.3, events=e, run_id="t", progress=False)
             for k, e in trip.items()}
    m = gf.prepare(island, "droop")
    for k in (2, 4, 2, 4):  # the second visit of each trip reuses the cached network
        assert same(m.run(0.3, trip[k], run_id="t", progress=False), fresh[k])
    assert len(m.system._net_cache) == 3  # the prepared network and the two tripped ones


def test_parameter_overrides_equal_a_fresh_simulation(island):
    cname = island.converters.names[1]
    prm = {"eta": 2.0}
    cp = {cname: {"alpha_d": 9.0}}
    ev = [gf.LoadChange(0.1, scale=1.3)]
    ref = gf.simulate(island, "dvoc", prm, converter_params=cp, t_end=0.5, events=ev, run_id="o",
                      progress=False)
    model = gf.prepare(island, "dvoc")
    got = model.run(0.5, ev, params=prm, converter_params=cp, run_id="o", progress=False)
    assert same(ref, got)
    base = model.run(0.5, ev, run_id="o", progress=False)  # overrides last one run only
    assert same(base, gf.simulate(island, "dvoc", t_end=0.5, events=ev, run_id="o", progress=False))
    assert not np.array_equal(base.x, got.x)


def test_overrides_must_keep_the_layout(island):
    model = gf.prepare(island, "dvoc", fidelity="lc", solver="rodas4")
    with pytest.raises(InputError, match="state layout"):
        model.run(0.1, params={"limiter": "saturation+virtual-impedance", "tau_vi": 0.01})


def test_progress_bar_does_not_change_results(island):
    ev = [gf.LoadChange(0.05, scale=1.4)]
    kw = {"fidelity": "lc", "solver": "rodas4", "rtol": 1e-5, "atol": 1e-7}
    a = gf.simulate(island, "droop", t_end=0.3, events=ev, run_id="p", progress=False, **kw)
    b = gf.simulate(island, "droop", t_end=0.3, events=ev, run_id="p", progress=True, **kw)
    assert same(a, b)


def test_failed_run_returned_or_raised(island):
    model = gf.prepare(island, "dvoc", solver_options={"max_steps": 5})
    run = model.run(1.0, [gf.LoadChange(0.1, scale=2.0)], raise_on_failure=False, progress=False)
    assert run.status == "failed" and "maximum number of steps" in run.message
    assert len(run.t) >= 1 and run.t[-1] < 1.0
    with pytest.raises(SimulationError) as err:
        model.run(1.0, [gf.LoadChange(0.1, scale=2.0)], progress=False)
    assert err.value.run is not None and err.value.run.status == "failed"


def test_a_failed_signal_evaluation_keeps_the_states(island, monkeypatch):
    """Signals that cannot be evaluated after the load step fail the run; the states of every
    sample and the signals before the step are kept, the failed rows' signals are zeros."""
    from gridforming.routine import forms

    model = gf.prepare(island, "dvoc")
    ref = model.run(0.3, [gf.LoadChange(0.1, scale=1.3)], run_id="r", progress=False)
    calls = []
    orig = forms.Form.signals

    def flaky(self, ts, X, out=None):
        calls.append(len(ts))
        if len(calls) > 1:
            raise gf.InputError("no signals after the event")
        return orig(self, ts, X, out)

    monkeypatch.setattr(forms.Form, "signals", flaky)
    run = model.run(0.3, [gf.LoadChange(0.1, scale=1.3)], run_id="r", progress=False,
                    raise_on_failure=False)
    assert run.status == "failed" and "no signals after the event" in run.message
    assert np.array_equal(run.t, ref.t) and np.array_equal(run.x, ref.x)
    k = calls[0]  # the rows before the event
    assert 0 < k < len(ref.t)
    assert np.array_equal(run.signals[:k], ref.signals[:k], equal_nan=True)
    assert not np.any(run.signals[k:]) and np.any(np.nan_to_num(ref.signals[k:]))


def test_single_event_and_t_end_types(island):
    model = gf.prepare(island, "dvoc")
    one = model.run(np.float32(0.25), gf.LoadChange(0.1, scale=1.1), run_id="e", progress=False)
    lst = model.run(0.25, [gf.LoadChange(0.1, scale=1.1)], run_id="e", progress=False)
    assert same(one, lst)
    for bad in (True, "1", float("nan"), -1.0, 0.0):
        with pytest.raises(InputError, match="t_end"):
            model.run(bad)
    name = island.converters.names[0]
    with pytest.raises(InputError, match="two set-point events"):
        model.run(0.5, [gf.SetPoint(0.1, name, P=0.1), gf.SetPoint(0.1, name, Q=0.0)])


def test_ctrl_c_stops_a_cli_run_and_keeps_it(tmp_path):
    """SIGINT to `gridforming run` during integration: exit 130, the partial run stored as
    interrupted (an explicit solver on the stiff lc filter takes tiny steps for a long time)."""
    # the same kernels compiled (cached) first, so that the subprocess integrates within seconds
    gf.simulate(gf.load_case("paper-smib"), "ph-lvoc", fidelity="lc", t_end=1e-3, progress=False)
    out = tmp_path / "runs.h5"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "gridforming", "run", "paper-smib", "--fidelity",
                             "lc", "--solver", "dopri5", "--t-end", "1e4", "--out", str(out),
                             "--run-id", "long", "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            # a terminal's SIGINT even when this process ignores it (started in the
                            # background by a non-interactive shell: children inherit SIG_IGN)
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    time.sleep(8.0)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, (stdout, stderr)
    assert "Traceback" not in stderr and "interrupted" in stderr
    run = gf.open_run(out, "long")
    assert run.status == "interrupted" and len(run.t) > 1 and 0 < run.t[-1] < 1e4
