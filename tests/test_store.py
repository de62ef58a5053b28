"""Tests of the HDF5 run store (gridforming.store): round trips, layout, errors, crash safety
of the commit, JSON values (the recovery and check-before-run tests: test_store_recovery.py)."""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
import textwrap
from dataclasses import replace

import h5py
import numpy as np
import pytest
from store_helpers import (
    _REAL_GIT_COMMIT,
    COMMIT,
    assert_run_equal,
    assert_same,
    file_bytes,
    make_run,
    no_git,
    save_two_runs,
)

from gridforming import __version__, store
from gridforming.errors import StoreError
from gridforming.store import writing


@pytest.fixture(autouse=True)
def _no_git(monkeypatch):
    no_git(monkeypatch)


@pytest.fixture
def two_runs(tmp_path):
    return save_two_runs(tmp_path)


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
        mp.setattr(writing, "_commit", _boom)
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
        mp.setattr(writing, where, _boom)
        with pytest.raises(RuntimeError, match="simulated crash"):
            store.write_run(path, make_run("run-c", 3))
    assert not store.list_runs(path)[2:]  # the partial group was removed
    _check_survivors(path, r1, r2, "run-c")
    with pytest.MonkeyPatch.context() as mp:  # failed overwrite keeps the old run
        mp.setattr(writing, where, _boom)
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
        mp.setattr(writing, "_commit", _boom)
        mp.setattr(writing, "_discard", lambda runs, name: None)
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
    from gridforming.store import writing
    path, run_file, limit, where = sys.argv[1:]
    writing._git_commit = lambda: "killed"
    store.COPY_REPLACE_MAX_BYTES = int(limit)
    def die(*args, **kwargs):
        os._exit(17)
    setattr(writing, where, die)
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
        monkeypatch.setattr(writing.subprocess, "run", fake)
        assert git_commit() == "unknown"
    monkeypatch.setattr(writing.subprocess, "run",
                        lambda *a, **k: subprocess.CompletedProcess(a[0], 0, "abc123\n", ""))
    assert git_commit() == "abc123"


def test_replace_keeps_other_fields():
    """Sanity check of the fixture helpers themselves."""
    run = make_run("r", 1)
    with pytest.raises(AssertionError):
        assert_run_equal(run, replace(run, message="other"))
