"""Tests of the run store before and after a run: check_writable before simulating, locked
stores, recovery files, Ctrl-C during a save, saving from a worker thread, list_runs."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import h5py
import pytest
from store_helpers import (
    assert_run_equal,
    file_bytes,
    make_run,
    no_git,
    save_two_runs,
)

from gridforming import store
from gridforming.errors import StoreError
from gridforming.store import recovery, writing


@pytest.fixture(autouse=True)
def _no_git(monkeypatch):
    no_git(monkeypatch)


@pytest.fixture
def two_runs(tmp_path):
    return save_two_runs(tmp_path)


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
