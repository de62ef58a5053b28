"""Fleets (gridforming.fleet): seeded scenario draws, spec errors, tables bit-identical with 1 and
2 Dask workers and through a cluster reached by its address, resume after SIGKILL with every
scenario exactly once, the reader and the statistics.

References: a fresh in-process run of the same spec (the tables must be equal bit for bit), the
scenario indices themselves, and the Wilson interval in closed form.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

import gridforming as gf
from gridforming.errors import InputError, StoreError
from gridforming.fleet import stats
from gridforming.fleet.draw import Catalog, draw
from gridforming.fleet.spec import load_spec

SPEC = {"name": "t", "seed": 11, "scenarios": 16, "case": "cigre-mv-der-island",
        "designs": ["dvoc", "droop"], "fidelity": "ideal", "t_end": 2.0, "dt_out": 0.01, "batch": 3,
        "disturbance": {"t": 0.5, "kinds": {"load": 2, "convtrip": 1, "fault": 1, "perturb": 1},
                        "load": {"scale": {"uniform": [0.7, 1.4]}}},
        "load": {"level": {"choice": [0.9, 1.0]}}, "spread": {"eta": 0.2},
        "traces": {"first": 2, "failures": 4, "samples": 50}}


def tables(path):
    fl = gf.open_fleet(path)
    return fl.scenarios, fl.metrics


def assert_same(a, b):
    sa, ma = tables(a)
    sb, mb = tables(b)
    assert list(sa.index) == list(sb.index) == list(range(SPEC["scenarios"]))
    for col in sa.columns:
        x, y = sa[col].tolist(), sb[col].tolist()
        assert all((np.array_equal(p, q, equal_nan=True) if isinstance(p, np.ndarray) else
                    (p == q or (p != p and q != q))) for p, q in zip(x, y)), col
    num = [c for c in ma.columns if c not in ("design", "verdict", "wall_s")]
    assert np.array_equal(ma[num].to_numpy(float), mb[num].to_numpy(float), equal_nan=True)
    assert ma["verdict"].tolist() == mb["verdict"].tolist()


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    path = tmp_path_factory.mktemp("fleet") / "ref.h5"
    s = gf.fleet.run(SPEC, path, workers=0, progress=False)
    assert s["done"] == SPEC["scenarios"] == s["ran"]
    return path


def test_scenario_i_is_a_pure_function_of_spec_seed_and_index():
    spec = load_spec(SPEC)
    cat = Catalog.of(gf.load_case("cigre-mv-der-island"))
    a = [draw(spec, cat, i) for i in range(12)]
    b = [draw(spec, cat, i) for i in reversed(range(12))][::-1]
    bigger = load_spec({**SPEC, "scenarios": 1000})
    c = [draw(bigger, cat, i) for i in range(12)]
    for x, y, z in zip(a, b, c):
        assert x["kind"] == y["kind"] == z["kind"] and x["location"] == y["location"] == z["location"]
        assert np.array_equal(x["spread"]["eta"], z["spread"]["eta"])
        assert x["depth"] == z["depth"] or (math.isnan(x["depth"]) and math.isnan(z["depth"]))
    assert len({(r["kind"], r["location"], r["depth"]) for r in a}) > 6  # they differ
    other = load_spec({**SPEC, "seed": 12})
    assert [draw(other, cat, i)["kind"] for i in range(12)] != [r["kind"] for r in a]


@pytest.mark.parametrize("patch,msg", [
    ({"designs": ["vsm"]}, 'designs: unknown design "vsm"'),
    ({"fidelity": "emt"}, "fidelity must be one of"),
    ({"disturbance": {"kinds": {"quake": 1}}}, 'disturbance.kinds: unknown kind "quake"'),
    ({"disturbance": {"kinds": {"load": 1}, "load": {"scale": {"gauss": [1, 2]}}}},
     'disturbance.load.scale: unknown distribution "gauss"'),
    ({"disturbance": {"kinds": {"fault": 1}, "fault": {"x": {"loguniform": [0, 1]}}}},
     "disturbance.fault.x.loguniform needs low > 0"),
    ({"load": {"level": {"uniform": [0.9, 1.1]}}}, "load.level must be a number or a choice"),
    ({"scenarios": 0}, "scenarios must be >= 1"),
    ({"seed": 1.5}, "seed must be an integer"),
    ({"t_end": 0.2}, "disturbance.t must be < t_end"),
    ({"colour": "red"}, "unknown field(s) colour"),
])
def test_bad_specs_name_the_field(patch, msg):
    with pytest.raises(InputError, match=msg.replace("(", r"\(").replace(")", r"\)").replace("[", r"\[")):
        load_spec({**SPEC, **patch})


def test_specs_the_case_cannot_serve(tmp_path):
    with pytest.raises(InputError, match="has no grid source"):
        gf.fleet.run({**SPEC, "disturbance": {"kinds": {"sag": 1}}}, tmp_path / "a.h5", workers=0)
    with pytest.raises(InputError, match="grid.scr: case .* is islanded"):
        gf.fleet.run({**SPEC, "grid": {"scr": 5}}, tmp_path / "b.h5", workers=0)
    with pytest.raises(InputError, match="no branch whose loss keeps the network connected"):
        gf.fleet.run({**SPEC, "disturbance": {"kinds": {"branchtrip": 1}}}, tmp_path / "c.h5", workers=0)


def test_one_dask_worker_gives_the_same_tables(reference, tmp_path):
    """The default executor's LocalCluster with one worker (two workers: the next test)."""
    s = gf.fleet.run(SPEC, tmp_path / "w1.h5", workers=1, progress=False)
    assert s["done"] == SPEC["scenarios"]
    assert_same(reference, tmp_path / "w1.h5")


def test_two_workers_of_a_cluster_reached_by_its_address(reference, tmp_path):
    """Two worker processes, the cluster reached by its address as a remote one would be: the
    same tables as the in-process reference (and so as one worker)."""
    from dask.distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        s = gf.fleet.run(SPEC, tmp_path / "addr.h5", scheduler=cl.scheduler_address, progress=False)
    assert s["done"] == SPEC["scenarios"]
    assert_same(reference, tmp_path / "addr.h5")


def test_stored_tables_equal_the_rows_the_workers_returned(reference):
    """The writer's block writes put every value in its scenario's row: the tables read back equal
    the rows and draws that run_batch returns, computed here again (not through the store)."""
    from gridforming.fleet import work
    from gridforming.fleet.work import METRICS

    fl = gf.open_fleet(reference)
    res = work.run_batch(SPEC, list(range(SPEC["scenarios"])))
    m = fl.metrics.set_index(["scenario", "design"])
    for r in res:
        for j, design in enumerate(SPEC["designs"]):
            got = m.loc[(r["i"], design)]
            for name in METRICS:
                if name in ("wall_s", "verdict", "status"):
                    continue
                assert np.array_equal(float(got[name]), float(r["rows"][j][name]), equal_nan=True), (
                    r["i"], design, name)
        sc = fl.scenarios.loc[r["i"]]
        assert sc["kind"] == r["scenario"]["kind"] and sc["t_event"] == r["scenario"]["t_event"]


def test_local_cluster_workers_run_without_forced_malloc_trimming():
    """Dask's nannies set MALLOC_TRIM_THRESHOLD_=65536 by default (scenarios 1.5x slower); the
    fleet's own cluster unsets it and pins numba/BLAS threads to 1."""
    from gridforming.fleet.executor import THREAD_ENV, executor

    before = os.environ.get("MALLOC_TRIM_THRESHOLD_")
    with executor(None, 1) as ex:
        env = ex.client.run(lambda: {k: os.environ.get(k) for k in ("MALLOC_TRIM_THRESHOLD_", *THREAD_ENV)})
    (worker_env,) = env.values()
    assert worker_env.pop("MALLOC_TRIM_THRESHOLD_") is None
    assert worker_env == THREAD_ENV
    assert os.environ.get("MALLOC_TRIM_THRESHOLD_") == before  # the client's environment as it was


def test_local_cluster_workers_do_not_inherit_malloc_trimming_from_this_process(monkeypatch):
    """Set in the client's environment (as an earlier Dask cluster's nannies leave it): the
    fleet's workers still start without it, and the client's value is restored afterwards."""
    from gridforming.fleet.executor import executor

    monkeypatch.setenv("MALLOC_TRIM_THRESHOLD_", "65536")
    with executor(None, 1) as ex:
        env = ex.client.run(lambda: os.environ.get("MALLOC_TRIM_THRESHOLD_"))
    assert list(env.values()) == [None]
    assert os.environ["MALLOC_TRIM_THRESHOLD_"] == "65536"


def test_sigkill_then_resume_runs_every_scenario_exactly_once(reference, tmp_path):
    out = tmp_path / "killed.h5"
    script = textwrap.dedent(f"""
        import sys, gridforming as gf
        from gridforming.fleet import store
        orig = store.FleetStore.write
        def write(self, results):
            n = orig(self, results)
            print("wrote", int(self.done.sum()), flush=True)
            return n
        store.FleetStore.write = write
        gf.fleet.run({SPEC!r}, {str(out)!r}, workers=0, progress=False)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    seen = 0
    t0 = time.time()
    for line in proc.stdout:
        seen = int(line.split()[1])
        if seen >= 6 or time.time() - t0 > 600:
            break
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert 0 < seen < SPEC["scenarios"]
    fl = gf.open_fleet(out)  # readable after the kill
    done_before = int(fl.done.sum())
    assert seen <= done_before < SPEC["scenarios"]
    s = gf.fleet.run(SPEC, out, workers=0, resume=True, progress=False)
    assert s["ran"] == SPEC["scenarios"] - done_before and s["done"] == SPEC["scenarios"]
    assert_same(reference, out)
    again = gf.fleet.run(SPEC, out, workers=0, resume=True, progress=False)
    assert again["ran"] == 0
    with pytest.raises(StoreError, match="another spec"):
        gf.fleet.run({**SPEC, "seed": 99}, out, workers=0, resume=True)


def test_reader_traces_and_statistics(reference):
    fl = gf.open_fleet(reference)
    m = fl.metrics
    assert len(m) == SPEC["scenarios"] * len(SPEC["designs"])
    assert set(m["verdict"]) <= set(gf.metrics.VERDICTS)
    kept = fl.traces()
    assert {(0, "dvoc"), (0, "droop"), (1, "dvoc"), (1, "droop")} <= set(kept)
    run = fl.trace(0, "droop")
    assert run.signal("f").shape == (SPEC["traces"]["samples"], 9)
    assert abs(run.signal("f")[0, 0] - 50.0) < 1e-6  # starts at the dispatch
    rows = stats.survival(fl)
    for design in SPEC["designs"]:
        per_kind = [r for r in rows if r["design"] == design and r["kind"] != "all"]
        total = next(r for r in rows if r["design"] == design and r["kind"] == "all")
        assert sum(r["n"] for r in per_kind) == total["n"] == SPEC["scenarios"]
        assert total["ci_low"] <= total["p"] <= total["ci_high"]
    assert stats.basin_stability(fl) and all(r["n"] >= 1 for r in stats.basin_stability(fl))


def test_wilson_interval_closed_form():
    p, lo, hi = stats.wilson(0, 10)
    assert p == 0 and lo == 0 and hi == pytest.approx(0.2775, abs=1e-4)  # z^2 / (n + z^2)
    p, lo, hi = stats.wilson(5, 10)
    assert (lo, hi) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert math.isnan(stats.wilson(0, 0)[0])
