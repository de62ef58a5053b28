"""Opening and checking run stores: the root format, HDF5 file locks, run groups and their state."""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import h5py

from .. import __version__
from ..errors import StoreError

FORMAT = "gridforming-runs"
FORMAT_VERSION = 1

_INCOMPLETE = ".incomplete-"
_SUPERSEDED = ".superseded-"
_JSON_FIELDS = ("controllers", "param_names", "events", "solver", "stats", "meta")


@contextmanager
def _open_store(path: str, mode: str = "r", shown: str | None = None) -> Iterator[h5py.File]:
    """Open an existing store, raising :class:`StoreError` for anything else."""
    shown = shown or path
    if not os.path.exists(path):
        raise StoreError(f"run store {shown} does not exist")
    if os.path.isdir(path):
        raise StoreError(f"{shown} is not readable HDF5: it is a directory")
    try:
        f = h5py.File(path, mode)
    except OSError as exc:
        if _is_lock_error(exc):
            raise StoreError(_in_use_message(shown, exc)) from None
        raise StoreError(f"{shown} is not readable HDF5: {exc}") from None
    try:
        fmt = f.attrs.get("format")
        if isinstance(fmt, bytes):
            fmt = fmt.decode()
        if fmt != FORMAT:
            raise StoreError(f"{shown} is not a gridforming run store "
                             f'(no root attribute format = "{FORMAT}")')
        version = int(f.attrs.get("format_version", 0))
        if version > FORMAT_VERSION:
            raise StoreError(f"{shown} has store format version {version}; this gridforming "
                             f"({__version__}) reads up to version {FORMAT_VERSION}")
        yield f
    finally:
        f.close()


def _is_lock_error(exc: OSError) -> bool:
    """True if h5py could not open a file because another process holds its HDF5 lock."""
    return isinstance(exc, BlockingIOError) or "unable to lock file" in str(exc).lower()


def _in_use_message(shown: str, exc: OSError) -> str:
    return (f"{shown} is in use by another process (its HDF5 file lock is held: {exc}); "
            "close the file there or wait for that process to finish, then retry")


def _init_store(f: h5py.File) -> None:
    f.attrs["format"] = FORMAT
    f.attrs["format_version"] = FORMAT_VERSION
    f.attrs["created_by"] = f"gridforming {__version__}"
    f.create_group("runs", track_order=True)


def _run_groups(f: h5py.File) -> Iterator[tuple[str, h5py.Group]]:
    """(name, group) of every run group, complete or not (superseded ones skipped)."""
    runs = f.get("runs")
    if not isinstance(runs, h5py.Group):
        return
    for name in runs:
        g = runs.get(name)
        if isinstance(g, h5py.Group) and not name.startswith(_SUPERSEDED):
            yield name, g


def _is_complete(name: str, g: h5py.Group) -> bool:
    return not name.startswith(".") and bool(g.attrs.get("complete", False))


def _group_run_id(name: str, g: h5py.Group) -> str:
    rid = g.attrs.get("run_id", name)
    return rid.decode() if isinstance(rid, bytes) else str(rid)


def _complete_ids(f: h5py.File) -> list[str]:
    return [name for name, g in _run_groups(f) if _is_complete(name, g)]


def _check_free(f: h5py.File, run_id: str, shown: str, overwrite: bool) -> None:
    runs = f.get("runs")
    if overwrite or not isinstance(runs, h5py.Group) or run_id not in runs:
        return
    state = "" if _is_complete(run_id, runs[run_id]) else " (incomplete)"
    raise StoreError(f'run "{run_id}"{state} already exists in {shown}; '
                     "pass overwrite=True (gridforming run: --overwrite) to replace it")


def _check_run_id(run_id: Any) -> str:
    if not isinstance(run_id, str) or not run_id or "/" in run_id or run_id.startswith("."):
        raise StoreError(f"run id {run_id!r} is not storable: it must be a non-empty string "
                         "without '/' that does not start with '.'")
    return run_id


def _in_place(path: str) -> bool:
    """True if the existing store ``path`` is appended to in place, False if by copy-then-replace
    (its size against :data:`gridforming.store.COPY_REPLACE_MAX_BYTES`, read at each call)."""
    from . import COPY_REPLACE_MAX_BYTES

    return os.path.getsize(path) > COPY_REPLACE_MAX_BYTES
