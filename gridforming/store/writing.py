"""Writing a run: the run group, the crash-safe commit (group move, ``complete`` flag last,
copy-then-replace of the file) and Ctrl-C deferred during the commit (see :mod:`gridforming.store`)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import threading
import uuid
from datetime import UTC, datetime
from functools import lru_cache
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from .. import __version__
from ..errors import StoreError
from ..results import Run
from .codec import _write_array, _write_value, json_dumps
from .files import (
    _INCOMPLETE,
    _JSON_FIELDS,
    _SUPERSEDED,
    _check_free,
    _check_run_id,
    _in_place,
    _init_store,
    _open_store,
)


@lru_cache(maxsize=1)
def _git_commit() -> str:
    """HEAD of the repository holding the package, or "unknown" (never raises)."""
    try:
        pkg_dir = Path(__file__).resolve().parent
        out = subprocess.run(["git", "-C", str(pkg_dir), "rev-parse", "HEAD"],
                             capture_output=True, text=True, timeout=10, check=True)
        commit = out.stdout.strip()
        return commit or "unknown"
    except Exception:  # noqa: BLE001 - git trouble must never fail a write
        return "unknown"


def _check_run(run: Run) -> str:
    run_id = _check_run_id(run.run_id)
    t = np.asarray(run.t)
    if t.ndim != 1:
        raise StoreError(f'run "{run_id}": t must be 1-D, got shape {t.shape}')
    for name in ("x", "signals"):
        a = np.asarray(getattr(run, name))
        if a.ndim < 1 or a.shape[0] != t.shape[0]:
            raise StoreError(f'run "{run_id}": {name} must have {t.shape[0]} rows (one per '
                             f"time sample), got shape {a.shape}")
    return run_id


def _write_run_group(g: h5py.Group, run: Run) -> None:
    """Write every field of ``run`` into the (fresh) group ``g``; no ``complete`` flag."""
    rid = run.run_id
    g.attrs["run_id"] = rid
    g.attrs["status"] = str(run.status)
    g.attrs["message"] = str(run.message)
    g.attrs["wall_time_s"] = float(run.wall_time_s)
    g.attrs["created"] = datetime.now(UTC).isoformat(timespec="microseconds")
    g.attrs["gridforming_version"] = __version__
    g.attrs["git_commit"] = _git_commit()
    g.attrs["case_name"] = str(run.case.name)
    for name in ("t", "x", "signals"):
        ds = _write_array(g, name, np.asarray(getattr(run, name)), f'run "{rid}".{name}',
                          time_chunked=True)
        if name == "t":
            ds.attrs["unit"] = "s"
    for name in ("state_names", "state_units", "signal_names", "signal_units", "params"):
        _write_value(g, name, getattr(run, name), f'run "{rid}".{name}')
    _write_value(g, "case", run.case.to_dict(), f'run "{rid}".case')
    fields = {name: getattr(run, name) for name in _JSON_FIELDS}
    fields["case_meta"] = run.case.meta
    for name, val in fields.items():
        try:
            g.attrs[f"{name}_json"] = json_dumps(val)
        except (TypeError, ValueError) as exc:
            raise StoreError(f'run "{rid}".{name}: {exc}') from None


def _mark_complete(g: h5py.Group) -> None:
    g.attrs["complete"] = True


def _commit(runs: h5py.Group, tmp_name: str, run_id: str) -> None:
    """Move the written group to its final name and flag it complete (the last step)."""
    old = None
    if run_id in runs:  # overwrite: keep the old run aside until the new one is complete
        old = f"{_SUPERSEDED}{run_id}-{uuid.uuid4().hex}"
        runs.move(run_id, old)
    try:
        runs.move(tmp_name, run_id)
        _mark_complete(runs[run_id])
    except BaseException:
        _undo_commit(runs, tmp_name, run_id, old)
        raise
    if old is not None:
        del runs[old]


def _undo_commit(runs: h5py.Group, tmp_name: str, run_id: str, old: str | None) -> None:
    try:
        if run_id in runs and tmp_name not in runs:
            runs.move(run_id, tmp_name)
        if old is not None:
            runs.move(old, run_id)
    except Exception:  # noqa: BLE001 - best effort, the original error is re-raised
        pass


def _discard(runs: h5py.Group, name: str) -> None:
    """Delete a partially written group (best effort)."""
    try:
        if name in runs:
            del runs[name]
    except Exception:  # noqa: BLE001 - best effort, the original error is re-raised
        pass


class _SigintDeferred:
    """Context manager: SIGINT received inside is held back and raised as KeyboardInterrupt on exit.

    Only in the main thread (elsewhere it does nothing: signal handlers can only be set there,
    and SIGINT is delivered to the main thread anyway).  ``saved`` / ``failed`` are the messages
    of the KeyboardInterrupt raised after a normal exit / an exit by an exception.  A custom
    handler installed before is called instead (once); an ignored SIGINT stays ignored.
    """

    def __init__(self, saved: str, failed: str):
        self.saved, self.failed = saved, failed
        self.old: Any = None
        self.hits: list[int] = []
        self.active = False

    def __enter__(self) -> _SigintDeferred:
        if threading.current_thread() is not threading.main_thread():
            return self
        old = signal.getsignal(signal.SIGINT)
        if old is None or old is signal.SIG_IGN:  # set from C (cannot restore it) / ignored
            return self
        try:
            signal.signal(signal.SIGINT, lambda signum, frame: self.hits.append(signum))
        except ValueError:  # not the main interpreter's main thread
            return self
        self.old, self.active = old, True
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if not self.active:
            return
        signal.signal(signal.SIGINT, self.old)
        self.active = False
        if not self.hits:
            return
        if callable(self.old) and self.old is not signal.default_int_handler:
            self.old(signal.SIGINT, None)  # the caller's own handler decides
            return
        raise KeyboardInterrupt(self.saved if exc_type is None else self.failed)


def _deferred(run_id: str, shown: str) -> _SigintDeferred:
    return _SigintDeferred(f'interrupted while saving: run "{run_id}" was saved completely to {shown}',
                           f'interrupted while saving: run "{run_id}" was not saved to {shown}')


def _append(f: h5py.File, run: Run, shown: str, overwrite: bool, defer: bool = True) -> None:
    """Write ``run`` into the open store ``f`` (commit with SIGINT deferred if ``defer``)."""
    run_id = run.run_id
    _check_free(f, run_id, shown, overwrite)
    runs = f.require_group("runs")
    tmp_name = f"{_INCOMPLETE}{run_id}-{uuid.uuid4().hex}"
    g = runs.create_group(tmp_name, track_order=True)
    try:
        _write_run_group(g, run)  # the long part: Ctrl-C stops it at once
        f.flush()
        if defer:
            with _deferred(run_id, shown):
                _commit(runs, tmp_name, run_id)
                f.flush()
        else:
            _commit(runs, tmp_name, run_id)
            f.flush()
    except BaseException:
        _discard(runs, tmp_name)
        raise


def _fsync(path: str, directory: bool = False) -> None:
    try:
        fd = os.open(path, os.O_RDONLY | (getattr(os, "O_DIRECTORY", 0) if directory else 0))
    except OSError:
        if directory:  # e.g. Windows cannot open directories
            return
        raise
    try:
        os.fsync(fd)
    except OSError:
        if not directory:
            raise
    finally:
        os.close(fd)


def write_run(path: str | os.PathLike, run: Run, overwrite: bool = False) -> str:
    """Append ``run`` to the store at ``path`` (created if missing); return its run id.

    The run goes to ``/runs/<run_id>``.  An existing id raises
    :class:`StoreError` unless ``overwrite``.  See the module docstring for
    the crash-safety guarantee.
    """
    shown = os.fspath(path)
    target = os.path.realpath(shown)  # replace the file a symlink points to, not the link
    run_id = _check_run(run)
    exists = os.path.exists(target)
    if exists:
        with _open_store(target, "r", shown) as f:
            _check_free(f, run_id, shown, overwrite)
        if _in_place(target):
            try:
                with _open_store(target, "r+", shown) as f:
                    _append(f, run, shown, overwrite)
            except OSError as exc:
                raise StoreError(f'writing run "{run_id}" to {shown} failed: {exc}') from exc
            return run_id
    directory, base = os.path.split(target)
    tmp = os.path.join(directory, f".{base}.tmp-{uuid.uuid4().hex}")
    try:
        if exists:
            shutil.copyfile(target, tmp)
            shutil.copymode(target, tmp)
            with h5py.File(tmp, "r+") as f:
                _append(f, run, shown, overwrite, defer=False)
        else:
            with h5py.File(tmp, "w", track_order=True) as f:
                _init_store(f)
                _append(f, run, shown, overwrite, defer=False)
        with _deferred(run_id, shown):  # the commit: fsync and atomic rename
            _fsync(tmp)
            os.replace(tmp, target)
            _fsync(directory or ".", directory=True)
    except BaseException as exc:
        try:
            os.remove(tmp)
        except OSError:
            pass
        if isinstance(exc, OSError):
            raise StoreError(f'writing run "{run_id}" to {shown} failed: {exc}') from exc
        raise
    return run_id
