"""Before and after a write: :func:`check_writable` (can this run be written here?) and
:func:`save_or_recover` (write it, else put it into a recovery file next to the target)."""

from __future__ import annotations

import os
import tempfile
import uuid
from pathlib import Path

from ..errors import StoreError
from ..results import Run
from .files import _check_free, _check_run_id, _in_place, _open_store
from .writing import _check_run, write_run


def check_writable(path: str | os.PathLike, run_id: str | None = None, overwrite: bool = False) -> None:
    """Raise :class:`StoreError` now if a run ``run_id`` could not be written to ``path`` later.

    Checked: the directory exists and accepts new files (the store is written by
    copy-then-replace), ``path`` is not a directory, an existing file is a readable gridforming
    store not locked by another process (and writable, for a store written in place), the run id
    is storable and, unless ``overwrite``, not taken.  ``run_id=None`` (an id chosen later) skips
    the id checks.  Nothing is written.  Call it before a long simulation with ``out=path``.
    """
    shown = os.fspath(path)
    target = os.path.realpath(shown)
    if run_id is not None:
        _check_run_id(run_id)
    directory = os.path.dirname(target) or "."
    if not os.path.isdir(directory):
        what = "is not a directory" if os.path.exists(directory) else "does not exist"
        raise StoreError(f"cannot write the run store {shown}: its directory {directory} {what}")
    if os.path.isdir(target):
        raise StoreError(f"cannot write the run store {shown}: it is a directory")
    in_place = False
    if os.path.exists(target):
        with _open_store(target, "r", shown) as f:
            if run_id is not None:
                _check_free(f, run_id, shown, overwrite)
        in_place = _in_place(target)
        if in_place:
            try:
                with _open_store(target, "r+", shown):
                    pass
            except StoreError as exc:
                raise StoreError(f"cannot write the run store {shown}: {exc}") from None
    if not in_place:
        probe = os.path.join(directory, f".{os.path.basename(target)}.probe-{uuid.uuid4().hex}")
        try:
            fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        except OSError as exc:
            raise StoreError(f"cannot write the run store {shown}: its directory {directory} does not "
                             f"accept new files ({exc.strerror or exc})") from None
        os.close(fd)
        try:
            os.remove(probe)
        except OSError:
            pass


def recovery_path(path: str | os.PathLike, run_id: str) -> str:
    """Where :func:`save_or_recover` puts a run it could not write to ``path``.

    ``<dir>/<stem>.recovered-<run_id>.h5`` next to the target, else in the current directory,
    else in the temporary directory (the first whose directory accepts files); a unique suffix
    is added when that file exists.
    """
    shown = os.fspath(path)
    stem = Path(shown).stem or "runs"
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in str(run_id)) or "run"
    name = f"{stem}.recovered-{safe}"
    for directory in (os.path.dirname(os.path.realpath(shown)), os.getcwd(), tempfile.gettempdir()):
        if not os.path.isdir(directory) or not os.access(directory, os.W_OK):
            continue
        cand = os.path.join(directory, f"{name}.h5")
        if os.path.exists(cand):
            cand = os.path.join(directory, f"{name}-{uuid.uuid4().hex[:8]}.h5")
        return cand
    return os.path.join(tempfile.gettempdir(), f"{name}-{uuid.uuid4().hex[:8]}.h5")


def save_or_recover(path: str | os.PathLike, run: Run, overwrite: bool = False) -> str:
    """Write ``run`` to ``path`` (:func:`write_run`) and return its run id.

    If that fails with a :class:`StoreError` (missing directory, locked or foreign file, duplicate
    id, disk full, ...), the run is written to :func:`recovery_path` instead and the StoreError
    raised names that file (attribute ``recovered`` = its path); a run that cannot be stored at
    all (invalid id or values) raises without a recovery file.  Ctrl-C during the write raises
    KeyboardInterrupt saying whether the run was saved.
    """
    shown = os.fspath(path)
    run_id = _check_run(run)
    try:
        return write_run(path, run, overwrite=overwrite)
    except KeyboardInterrupt as exc:
        if str(exc).startswith("interrupted while saving"):
            raise
        raise KeyboardInterrupt(f'interrupted while saving: run "{run_id}" was not saved to {shown} '
                                "(the store is unchanged)") from None
    except StoreError as exc:
        rec = recovery_path(shown, run_id)
        try:
            write_run(rec, run)
        except StoreError as exc2:
            raise StoreError(f"{exc}; the run could not be saved to a recovery file either "
                             f"({rec}: {exc2})") from exc
        err = StoreError(f"{exc}; the run was saved to the recovery file {rec} instead")
        err.recovered = rec  # type: ignore[attr-defined]
        raise err from exc
