"""Tests of the HDF5 run store (gridforming.store)."""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
import textwrap
from dataclasses import fields, replace

import h5py
import numpy as np
import pytest

from gridforming import __version__, store
from gridforming.case import CaseBuilder, Dispatch
from gridforming.errors import StoreError
from gridforming.results import SIGNALS, Run

COMMIT = "0123456789abcdef0123456789abcdef01234567"
_REAL_GIT_COMMIT = store._git_commit


@pytest.fixture(autouse=True)
def _no_git(monkeypatch):
    """Tests never call git; the fallback is tested separately."""
    monkeypatch.setattr(store, "_git_commit", lambda: COMMIT)


def make_case(name: str = "two-bus Zürich"):
    case = (
        CaseBuilder(name, s_base_mva=100.0, f0_hz=50.0, description="test case")
        .bus("b1", 20.0)
        .bus("b2", 20.0)
        .line("l12", "b1", "b2", r=0.01, x=0.05, b=0.002)
        .load("ld2", "b2", p=0.8, q=0.3)
        .source("grid", "b1", v=1.02 + 0.01j, z=0.001 + 0.02j)
        .converter("c1", "b1", s_mva=50.0, z=0.01 + 0.1j, p=0.3, q=0.05)
        .converter("c2", "b2", s_mva=80.0, z=0.02 + 0.15j, vm=1.01, mode="pv")
        .build()
    )
    case.dispatch = Dispatch(
        v_bus=np.array([1.02 + 0.01j, 0.98 - 0.04j]),
        v_conv=np.array([1.03 + 0.02j, 1.01 - 0.03j]),
        s_conv=np.array([0.3 + 0.05j, 0.4 + 0.1j]),
        s_src=np.array([0.1 + 0.2j]),
        iterations=4,
        method="newton",
    )
    case.meta = {"origin": "unit test", "year": 2024}
    return case


def make_run(run_id: str, seed: int, nt: int = 400, **kw) -> Run:
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0.0, 2.0, nt))
    x = rng.standard_normal((nt, 6))
    signals = rng.standard_normal((nt, len(SIGNALS), 2))
    signals[:, SIGNALS.index("H"), 1] = np.nan  # controller without storage function
    args = dict(
        run_id=run_id,
        case=make_case(),
        controllers=["ph_lvoc", "dvoc"],
        params=rng.standard_normal((2, 5)),
        param_names={"ph_lvoc": ["eta", "mu", "k_v"], "dvoc": ["eta", "alpha"]},
        t=t,
        x=x,
        state_names=[f"c{k}.{s}" for k in (1, 2) for s in ("v_alpha", "v_beta", "θ")],
        state_units=["pu", "pu", "rad"] * 2,
        signals=signals,
        events=[
            {"kind": "trip", "t": 0.5, "branch": "l12", "reclose": None},
            {"kind": "setpoint", "t": np.float64(1.0), "converter": "c1", "P": np.float32(0.4),
             "z": 0.1 + 0.2j, "window": (0.1, 0.2), "profile": np.array([1 + 2j, 3 - 4j])},
        ],
        solver={"name": "dopri5", "rtol": 1e-6, "atol": 1e-9, "max_step": np.float64(1e-3)},
        stats={"steps": np.int64(1234), "rejected": 5, "network_factorizations": 3},
        wall_time_s=1.25,
        meta={"version": __version__, "t_end": 2.0, "flags": [True, False],
              "controller_columns": {"ph_lvoc": ["C_RHO", "C_THETA"]}, "note": None},
    )
    args.update(kw)
    return Run(**args)


def assert_same(a, b, where="run"):
    """Equality of values including their types; arrays bit-identical."""
    if isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray), where
        assert a.dtype == b.dtype and a.shape == b.shape, where
        assert a.tobytes() == b.tobytes(), where
    elif isinstance(a, dict):
        assert isinstance(b, dict) and list(a) == list(b), where
        for k in a:
            assert_same(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list | tuple):
        assert type(a) is type(b) and len(a) == len(b), where
        for i, (u, v) in enumerate(zip(a, b)):
            assert_same(u, v, f"{where}[{i}]")
    else:
        assert type(a) is type(b), f"{where}: {type(a)} != {type(b)}"
        assert a == b or (a != a and b != b), f"{where}: {a!r} != {b!r}"


def assert_run_equal(a: Run, b: Run) -> None:
    for f in fields(Run):
        if f.name == "case":
            assert_same(a.case.to_dict(), b.case.to_dict(), "case")
            assert_same(a.case.meta, b.case.meta, "case.meta")
        else:
            assert_same(getattr(a, f.name), getattr(b, f.name), f.name)


def file_bytes(path) -> bytes:
    with open(path, "rb") as fh:
        return fh.read()


@pytest.fixture
def two_runs(tmp_path):
    path = tmp_path / "runs.h5"
    r1, r2 = make_run("run-a", 1), make_run("run-b", 2, nt=37)
    assert store.write_run(path, r1) == "run-a"
    assert r2.save(path) == "run-b"
    return path, r1, r2


# ----------------------------------------------------------------------------
def test_two_runs_round_trip(two_runs):
    path, r1, r2 = two_runs
    for run in (r1, r2):
        assert_run_equal(run, store.open_run(path, run.run_id))
    rows = store.list_runs(path)
    assert [r["run_id"] for r in rows] == ["run-a", "run-b"]
    assert rows[0]["case"] == "two-bus Zürich"
    assert rows[1]["n_samples"] == 37 and rows[1]["t_end"] == r2.t[-1]
    assert all(r["complete"] and r["status"] == "complete" for r in rows)
    assert all(r["version"] == __version__ and r["git_commit"] == COMMIT for r in rows)
    assert rows[0]["created"] <= rows[1]["created"] and "T" in rows[0]["created"]


def test_file_layout(two_runs):
    path, r1, _ = two_runs
    with h5py.File(path, "r") as f:
        assert f.attrs["format"] == "gridforming-runs" and f.attrs["format_version"] == 1
        g = f["runs/run-a"]
        assert g.attrs["complete"] and g.attrs["gridforming_version"] == __version__
        for name in ("t", "x", "signals"):
            ds = g[name]
            assert ds.compression == "gzip" and ds.chunks[1:] == ds.shape[1:]
        assert g["case/dispatch/v_bus"].dtype == np.complex128
        assert list(g["state_names"].asstr()[()]) == r1.state_names
        assert not [n for n in f["runs"] if n.startswith(".")]


def test_open_without_id(tmp_path, two_runs):
    path, *_ = two_runs
    with pytest.raises(StoreError, match="2 complete runs.*run-a, run-b"):
        store.open_run(path)
    single = tmp_path / "single.h5"
    run = make_run("only", 3)
    store.write_run(single, run)
    assert_run_equal(run, store.open_run(single))


def test_failed_run_round_trip(tmp_path):
    path = tmp_path / "failed.h5"
    run = make_run("bad", 4, nt=1, status="failed",
                   message="integration failed at t = 0.0123 s with solver dopri5: step < h_min")
    store.write_run(path, run)
    back = store.open_run(path, "bad")
    assert_run_equal(run, back)
    assert back.status == "failed" and back.message.startswith("integration failed")
    assert store.list_runs(path)[0]["status"] == "failed"


def test_empty_run_round_trip(tmp_path):
    path = tmp_path / "empty.h5"
    run = make_run("empty", 5, nt=0, status="failed", message="stopped at t = 0")
    store.write_run(path, run)
    assert_run_equal(run, store.open_run(path))
    row = store.list_runs(path)[0]
    assert row["n_samples"] == 0 and np.isnan(row["t_end"])


def test_duplicate_id_and_overwrite(two_runs):
    path, r1, _ = two_runs
    before = file_bytes(path)
    with pytest.raises(StoreError, match=f'"run-a".*already exists in {path}'):
        store.write_run(path, make_run("run-a", 9))
    assert file_bytes(path) == before
    new = make_run("run-a", 9, nt=11)
    store.write_run(path, new, overwrite=True)
    assert_run_equal(new, store.open_run(path, "run-a"))
    assert [r["run_id"] for r in store.list_runs(path)] == ["run-b", "run-a"]


def test_unknown_id_lists_available(two_runs):
    path, *_ = two_runs
    with pytest.raises(StoreError, match=r'no run "nope" in .*\(available: run-a, run-b\)'):
        store.open_run(path, "nope")


def test_foreign_hdf5_file(tmp_path):
    path = tmp_path / "foreign.h5"
    with h5py.File(path, "w") as f:
        f["data"] = np.arange(3)
    before = file_bytes(path)
    for call in (lambda: store.open_run(path), lambda: store.list_runs(path),
                 lambda: store.write_run(path, make_run("x", 1))):
        with pytest.raises(StoreError, match=f"{path} is not a gridforming run store"):
            call()
    assert file_bytes(path) == before


def test_text_file(tmp_path):
    path = tmp_path / "notes.h5"
    path.write_text("this is not HDF5\n")
    for call in (lambda: store.open_run(path), lambda: store.list_runs(path),
                 lambda: store.write_run(path, make_run("x", 1))):
        with pytest.raises(StoreError, match=f"{path} is not readable HDF5: "):
            call()
    assert path.read_text() == "this is not HDF5\n"


def test_missing_file(tmp_path):
    path = tmp_path / "nothing.h5"
    for call in (lambda: store.open_run(path), lambda: store.list_runs(path)):
        with pytest.raises(StoreError, match=f"{path} does not exist"):
            call()


def test_unstorable_values_leave_no_file(tmp_path):
    path = tmp_path / "runs.h5"
    with pytest.raises(StoreError, match="meta.*object"):
        store.write_run(path, make_run("x", 1, meta={"bad": object()}))
    with pytest.raises(StoreError, match="run id"):
        store.write_run(path, make_run("a/b", 1))
    with pytest.raises(StoreError, match="x must have 400 rows"):
        store.write_run(path, make_run("x", 1, x=np.zeros((3, 6))))
    assert not path.exists() and not list(tmp_path.iterdir())


# ----------------------------------------------------------------------------
# crash safety
# ----------------------------------------------------------------------------
def _boom(*args, **kwargs):
    raise RuntimeError("simulated crash")


def _check_survivors(path, r1, r2, failed_id):
    assert_run_equal(r1, store.open_run(path, r1.run_id))
    assert_run_equal(r2, store.open_run(path, r2.run_id))
    rows = {r["run_id"]: r for r in store.list_runs(path) if r["complete"]}
    assert sorted(rows) == sorted([r1.run_id, r2.run_id])
    with pytest.raises(StoreError, match=failed_id):
        store.open_run(path, failed_id)


def test_exception_before_move_copy_replace(two_runs):
    path, r1, r2 = two_runs
    before = file_bytes(path)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(store, "_commit", _boom)
        with pytest.raises(RuntimeError, match="simulated crash"):
            store.write_run(path, make_run("run-c", 3))
    assert file_bytes(path) == before  # the original file was never touched
    assert sorted(os.listdir(path.parent)) == ["runs.h5"]  # no temporary left
    _check_survivors(path, r1, r2, "run-c")


@pytest.mark.parametrize("where", ["_commit", "_mark_complete"])
def test_exception_in_place(two_runs, monkeypatch, where):
    path, r1, r2 = two_runs
    monkeypatch.setattr(store, "COPY_REPLACE_MAX_BYTES", 0)  # force in-place appends
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(store, where, _boom)
        with pytest.raises(RuntimeError, match="simulated crash"):
            store.write_run(path, make_run("run-c", 3))
    assert not store.list_runs(path)[2:]  # the partial group was removed
    _check_survivors(path, r1, r2, "run-c")
    with pytest.MonkeyPatch.context() as mp:  # failed overwrite keeps the old run
        mp.setattr(store, where, _boom)
        with pytest.raises(RuntimeError):
            store.write_run(path, make_run("run-a", 7), overwrite=True)
    _check_survivors(path, r1, r2, "run-c")
    r3 = make_run("run-c", 3)
    store.write_run(path, r3)
    assert_run_equal(r3, store.open_run(path, "run-c"))


def test_left_over_incomplete_group(two_runs, monkeypatch):
    """An interrupted in-place write whose clean-up never ran reads as incomplete."""
    path, r1, r2 = two_runs
    monkeypatch.setattr(store, "COPY_REPLACE_MAX_BYTES", 0)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(store, "_commit", _boom)
        mp.setattr(store, "_discard", lambda runs, name: None)
        with pytest.raises(RuntimeError):
            store.write_run(path, make_run("run-c", 3))
    rows = store.list_runs(path)
    assert [(r["run_id"], r["complete"]) for r in rows] == [
        ("run-a", True), ("run-b", True), ("run-c", False)]
    with pytest.raises(StoreError, match='"run-c" .* is incomplete'):
        store.open_run(path, "run-c")
    _check_survivors(path, r1, r2, "run-c")
    with h5py.File(path, "r+") as f:  # as if killed between the move and the flag
        f["runs"].move([n for n in f["runs"] if n.startswith(".")][0], "run-c")
    assert [r["complete"] for r in store.list_runs(path)] == [True, True, False]
    with pytest.raises(StoreError, match="is incomplete"):
        store.open_run(path, "run-c")
    with pytest.raises(StoreError, match=r'"run-c" \(incomplete\) already exists'):
        store.write_run(path, make_run("run-c", 3))
    r3 = make_run("run-c", 3)
    store.write_run(path, r3, overwrite=True)
    assert_run_equal(r3, store.open_run(path, "run-c"))


_KILLER = textwrap.dedent("""
    import os, pickle, sys
    from gridforming import store
    path, run_file, limit, where = sys.argv[1:]
    store._git_commit = lambda: "killed"
    store.COPY_REPLACE_MAX_BYTES = int(limit)
    def die(*args, **kwargs):
        os._exit(17)
    setattr(store, where, die)
    with open(run_file, "rb") as fh:
        store.write_run(path, pickle.load(fh))
    sys.exit(0)
""")


@pytest.mark.parametrize("mode,where", [("copy", "_write_run_group"),
                                        ("in-place", "_commit"),
                                        ("in-place", "_mark_complete")])
def test_hard_kill_mid_write(two_runs, tmp_path, mode, where):
    """A process killed (os._exit) mid-write leaves a readable store with earlier runs intact."""
    path, r1, r2 = two_runs
    before = file_bytes(path)
    run_file = tmp_path / "run.pkl"
    run_file.write_bytes(pickle.dumps(make_run("run-c", 3)))
    limit = str(store.COPY_REPLACE_MAX_BYTES if mode == "copy" else 0)
    proc = subprocess.run([sys.executable, "-c", _KILLER, str(path), str(run_file), limit, where],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 17, proc.stderr
    if mode == "copy":
        assert file_bytes(path) == before
        assert not [r for r in store.list_runs(path) if r["run_id"] == "run-c"]
    else:
        assert [(r["run_id"], r["complete"]) for r in store.list_runs(path)][2:] == [
            ("run-c", False)]
        with pytest.raises(StoreError, match="incomplete"):
            store.open_run(path, "run-c")
    _check_survivors(path, r1, r2, "run-c")


# ----------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------
def test_json_round_trip():
    value = {
        "c": 1 - 2j, "a": np.arange(6, dtype=np.int32).reshape(2, 3),
        "z": np.array([[1 + 1j], [2 - 1j]]), "e": np.zeros((0, 3)), "b": np.array([True, False]),
        "s": np.float32(1.5), "i": np.int64(-3), "flag": np.bool_(True), "tuple": (1, "a"),
        "keys": {1: "one", (2, 3): "pair"}, "__complex__": "marker-like key", "raw": b"\x00\xff",
        "nested": [{"x": None, "y": [1.0, float("inf")]}], "u": np.array(["ab", "c"]),
    }
    back = store.json_loads(store.json_dumps(value))
    assert_same(value, back)
    with pytest.raises(TypeError):
        store.json_dumps({"bad": {1, 2}})


def test_git_commit_fallback(monkeypatch):
    git_commit = _REAL_GIT_COMMIT.__wrapped__  # the real function, without its cache

    def missing(*args, **kwargs):
        raise FileNotFoundError("git")

    def fails(*args, **kwargs):
        raise subprocess.CalledProcessError(128, args[0])

    for fake in (missing, fails):
        monkeypatch.setattr(store.subprocess, "run", fake)
        assert git_commit() == "unknown"
    monkeypatch.setattr(store.subprocess, "run",
                        lambda *a, **k: subprocess.CompletedProcess(a[0], 0, "abc123\n", ""))
    assert git_commit() == "abc123"


def test_replace_keeps_other_fields():
    """Sanity check of the fixture helpers themselves."""
    run = make_run("r", 1)
    with pytest.raises(AssertionError):
        assert_run_equal(run, replace(run, message="other"))
