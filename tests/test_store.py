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
from gridforming.store import recovery, writing

COMMIT = "0123456789abcdef0123456789abcdef01234567"
_REAL_GIT_COMMIT = writing._git_commit


@pytest.fixture(autouse=True)
def _no_git(monkeypatch):
    """Tests never call git; the fallback is tested separately."""
    monkeypatch.setattr(writing, "_git_commit", lambda: COMMIT)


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


# ----------------------------------------------------------------------------
# checked before a simulation: check_writable
# ----------------------------------------------------------------------------
_HOLDER = textwrap.dedent("""
    import sys
    import h5py
    f = h5py.File(sys.argv[1], sys.argv[2])
    print("ready", flush=True)
    sys.stdin.read()
    f.close()
""")


@pytest.fixture
def held_open():
    """Open a file in another process (h5py mode "a": the writer's HDF5 lock) until the test ends."""
    if os.environ.get("HDF5_USE_FILE_LOCKING", "").upper() == "FALSE":
        pytest.skip("HDF5 file locking is disabled (HDF5_USE_FILE_LOCKING=FALSE)")
    procs = []

    def hold(path, mode="a"):
        proc = subprocess.Popen([sys.executable, "-c", _HOLDER, str(path), mode], stdin=subprocess.PIPE,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        procs.append(proc)
        line = proc.stdout.readline().strip()
        assert line == "ready", proc.stderr.read()
        return proc

    yield hold
    for proc in procs:
        proc.stdin.close()
        proc.wait(timeout=30)


def test_check_writable_accepts_a_new_or_free_store(two_runs, tmp_path):
    path, *_ = two_runs
    before = sorted(os.listdir(tmp_path))
    store.check_writable(tmp_path / "new.h5", "x")  # a new file in an existing directory
    store.check_writable(path, "run-c")  # a free id
    store.check_writable(path, "run-a", overwrite=True)  # a taken id, replaced
    store.check_writable(path, None)  # id chosen later
    assert sorted(os.listdir(tmp_path)) == before  # nothing written, no probe left


def test_check_writable_rejects_before_simulating(two_runs, tmp_path):
    path, *_ = two_runs
    before = file_bytes(path)
    with pytest.raises(StoreError, match=r"cannot write the run store .*nodir.*: its directory .*nodir "
                                         r"does not exist"):
        store.check_writable(tmp_path / "nodir" / "runs.h5", "x")
    (tmp_path / "afile").write_text("x")
    with pytest.raises(StoreError, match="its directory .*afile is not a directory"):
        store.check_writable(tmp_path / "afile" / "runs.h5", "x")
    with pytest.raises(StoreError, match="cannot write the run store .*: it is a directory"):
        store.check_writable(tmp_path, "x")
    with pytest.raises(StoreError, match=f'run "run-a" already exists in {path}; pass overwrite=True'):
        store.check_writable(path, "run-a")
    with pytest.raises(StoreError, match="run id 'a/b' is not storable"):
        store.check_writable(path, "a/b")
    with h5py.File(tmp_path / "foreign.h5", "w") as f:
        f["data"] = 1
    with pytest.raises(StoreError, match="foreign.h5 is not a gridforming run store"):
        store.check_writable(tmp_path / "foreign.h5", "x")
    assert file_bytes(path) == before


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0,
                    reason="root writes into read-only directories")
def test_check_writable_unwritable_directory(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        with pytest.raises(StoreError, match=r"its directory .*ro does not accept new files"):
            store.check_writable(ro / "runs.h5", "x")
    finally:
        ro.chmod(0o700)


def test_check_writable_probe_failure_is_reported(tmp_path, monkeypatch):
    """The directory is probed by creating a file (permissions alone do not tell, e.g. for root
    or on a read-only mount): a refused creation is reported with its reason."""
    real_open = os.open

    def refuse(path, flags, *args):
        if ".probe-" in str(path):
            raise PermissionError(13, "Permission denied", str(path))
        return real_open(path, flags, *args)

    monkeypatch.setattr(recovery.os, "open", refuse)
    with pytest.raises(StoreError, match=r"does not accept new files \(Permission denied\)"):
        store.check_writable(tmp_path / "runs.h5", "x")


def test_locked_store_is_in_use_not_unreadable(two_runs, held_open):
    """A store held open for writing by another process: every entry point says "in use by
    another process" (h5py raises on the HDF5 lock), not "not readable HDF5"."""
    path, r1, _ = two_runs
    held_open(path, "a")
    calls = {"list_runs": lambda: store.list_runs(path), "open_run": lambda: store.open_run(path, "run-a"),
             "check_writable": lambda: store.check_writable(path, "run-c"),
             "write_run": lambda: store.write_run(path, make_run("run-c", 3))}
    for name, call in calls.items():
        with pytest.raises(StoreError) as ei:
            call()
        msg = str(ei.value)
        assert f"{path} is in use by another process" in msg, (name, msg)
        assert "not readable HDF5" not in msg, name


def test_write_failure_goes_to_a_recovery_file(two_runs, tmp_path, held_open):
    """Run.save on a store that cannot be written (locked by another process) puts the run into
    <name>.recovered-<run_id>.h5 next to it and the error names that file."""
    path, *_ = two_runs
    held_open(path, "a")
    run = make_run("run-c", 3)
    with pytest.raises(StoreError, match=r"in use by another process.*the run was saved to the "
                                         r"recovery file .*runs\.recovered-run-c\.h5 instead") as ei:
        run.save(path)
    rec = tmp_path / "runs.recovered-run-c.h5"
    assert ei.value.recovered == str(rec)
    assert_run_equal(run, store.open_run(rec, "run-c"))


def test_recovery_when_the_directory_is_gone(tmp_path, monkeypatch):
    """No directory to write next to: the recovery file goes to the current directory; a second
    recovery of the same id does not overwrite the first."""
    work = tmp_path / "cwd"
    work.mkdir()
    monkeypatch.chdir(work)
    run = make_run("r 1", 4)
    with pytest.raises(StoreError, match="cannot write|failed") as ei:
        store.save_or_recover(tmp_path / "gone" / "runs.h5", run)
    rec = ei.value.recovered
    assert os.path.dirname(rec) == str(work) and os.path.basename(rec) == "runs.recovered-r_1.h5"
    assert_run_equal(run, store.open_run(rec))
    with pytest.raises(StoreError) as ei2:
        store.save_or_recover(tmp_path / "gone" / "runs.h5", run)
    assert ei2.value.recovered != rec and os.path.exists(rec)


def test_duplicate_id_on_save_is_recovered_not_lost(two_runs, tmp_path):
    path, r1, _ = two_runs
    before = file_bytes(path)
    run = make_run("run-a", 9)
    with pytest.raises(StoreError, match=r'"run-a" already exists.*recovery file .*runs\.recovered-run-a'):
        run.save(path)
    assert file_bytes(path) == before
    assert_run_equal(run, store.open_run(tmp_path / "runs.recovered-run-a.h5"))
    assert_run_equal(r1, store.open_run(path, "run-a"))


def test_unstorable_run_makes_no_recovery_file(tmp_path):
    with pytest.raises(StoreError, match="run id") as ei:
        make_run("a/b", 1).save(tmp_path / "runs.h5")
    assert not hasattr(ei.value, "recovered") and not list(tmp_path.iterdir())


# ----------------------------------------------------------------------------
# Ctrl-C while saving
# ----------------------------------------------------------------------------
def _sigint_then(fn):
    """fn preceded by a SIGINT to this process (as if Ctrl-C was pressed just then)."""
    import signal

    def wrapped(*args, **kwargs):
        signal.raise_signal(signal.SIGINT)
        return fn(*args, **kwargs)

    return wrapped


@pytest.fixture
def default_sigint():
    import signal

    if signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        pytest.skip("SIGINT is not handled by Python's default handler here")
    yield
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored


@pytest.mark.parametrize("mode,where", [("copy", "_fsync"), ("in-place", "_commit"),
                                        ("in-place", "_mark_complete")])
def test_ctrl_c_during_the_commit_is_raised_after_it(two_runs, monkeypatch, default_sigint, mode, where):
    """Ctrl-C in the commit step is deferred until the store is consistent: the run is saved
    completely, then KeyboardInterrupt says so (before: the commit was abandoned, run lost)."""
    path, r1, r2 = two_runs
    if mode == "in-place":
        monkeypatch.setattr(store, "COPY_REPLACE_MAX_BYTES", 0)
    monkeypatch.setattr(writing, where, _sigint_then(getattr(writing, where)))
    run = make_run("run-c", 3)
    with pytest.raises(KeyboardInterrupt, match=f'run "run-c" was saved completely to {path}'):
        store.write_run(path, run)
    monkeypatch.undo()
    assert_run_equal(run, store.open_run(path, "run-c"))
    assert_run_equal(r1, store.open_run(path, "run-a"))
    assert_run_equal(r2, store.open_run(path, "run-b"))
    assert [(r["run_id"], r["complete"]) for r in store.list_runs(path)] == [
        ("run-a", True), ("run-b", True), ("run-c", True)]
    assert sorted(os.listdir(path.parent)) == ["runs.h5"]


def test_ctrl_c_while_writing_the_data_stops_at_once(two_runs, monkeypatch, default_sigint):
    """During the (long) writing of the data Ctrl-C is not deferred: the write stops, the store
    is unchanged and Run.save says the run was not saved."""
    path, r1, r2 = two_runs
    before = file_bytes(path)
    reached = []

    def write_group(g, run):
        import signal

        signal.raise_signal(signal.SIGINT)
        for _ in range(1000):  # KeyboardInterrupt arrives at the next bytecode
            reached.append(1)

    monkeypatch.setattr(writing, "_write_run_group", write_group)
    with pytest.raises(KeyboardInterrupt, match=f'run "run-c" was not saved to {path}'):
        make_run("run-c", 3).save(path)
    assert len(reached) < 1000
    assert file_bytes(path) == before and sorted(os.listdir(path.parent)) == ["runs.h5"]


def test_save_from_a_worker_thread(tmp_path):
    """Signal handlers can only be set in the main thread: a save elsewhere just writes."""
    import threading

    path = tmp_path / "runs.h5"
    box = {}
    th = threading.Thread(target=lambda: box.setdefault("id", store.write_run(path, make_run("t", 1))))
    th.start()
    th.join(60)
    assert box["id"] == "t" and store.list_runs(path)[0]["complete"]


def test_list_runs_names_controllers_fidelity_and_verdict(tmp_path):
    path = tmp_path / "runs.h5"
    meta = {"fidelity": ["lc", "ideal"], "verdict": "lost synchronism", "verdict_reason": "spread 2 Hz"}
    store.write_run(path, make_run("a", 1, meta=meta))
    store.write_run(path, make_run("b", 2, meta={}))
    a, b = store.list_runs(path)
    assert a["controllers"] == ["ph_lvoc", "dvoc"] and a["fidelity"] == ["lc", "ideal"]
    assert a["verdict"] == "lost synchronism" and a["verdict_reason"] == "spread 2 Hz"
    assert b["fidelity"] == [] and b["verdict"] == ""
