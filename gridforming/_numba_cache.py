"""Keep numba's on-disk cache consistent with the package sources.

numba invalidates a cached function only when its own source file changes,
not when a function it calls (inlined or not) changes in another file: after
an edit of a controller or of the registry, the cached system kernels would
silently keep the old code.  At import, a hash of every source file of the
package that uses numba is compared with the one stored next to the cache; on a mismatch
the package's cache files are deleted (numba recompiles on first use).

Only this package's own cache files are touched.  numba names them
``<module file stem>.<qualified name>-<line>.py<XY>.nbi`` / ``....nbc`` and puts them, for a
source directory D, in ``<root>/<basename(D)>_<sha1(D)>`` under ``NUMBA_CACHE_DIR`` when it is
set (and nowhere else), else in ``D/__pycache__`` (in-tree) or the user-wide numba cache
directory; other packages' files in those roots are left alone, and so are the files of the
other configuration (a process with its own ``NUMBA_CACHE_DIR`` leaves the in-tree cache, which
has its own stamp, alone).  When a file cannot be deleted or the stamp cannot be written, a
:class:`NumbaCacheWarning` says so (and the check runs again at the next import).
"""

from __future__ import annotations

import hashlib
import os
import warnings
from pathlib import Path

PKG = Path(__file__).resolve().parent
STAMP = "gridforming-numba-sources.sha256"
_SELF = Path(__file__).name  # this file mentions numba but holds no compiled code


class NumbaCacheWarning(UserWarning):
    """The package's numba cache could not be cleaned or its stamp not written."""


def _source_hash(pkg: Path) -> str:
    """Hash of the sources that hold compiled code (files that use numba)."""
    h = hashlib.sha256()
    for path in sorted(pkg.rglob("*.py")):
        if path.parent == pkg and path.name == _SELF:
            continue
        data = path.read_bytes()
        if b"numba" not in data:
            continue
        h.update(str(path.relative_to(pkg)).encode())
        h.update(data)
    return h.hexdigest()


def _subdir(directory: Path) -> str:
    """numba's folder for the sources of ``directory`` inside a cache root
    (``_CacheLocator.get_suitable_cache_subpath``): ``<basename>_<sha1 of the absolute path>``."""
    p = os.path.abspath(directory)
    return f"{os.path.basename(p)}_{hashlib.sha1(p.encode()).hexdigest()}"


def _user_wide_root() -> Path | None:
    """numba's user-wide cache root (used when the package's __pycache__ is not writable)."""
    try:
        from numba.misc.appdirs import AppDirs
    except ImportError:  # pragma: no cover - numba is a dependency
        return None
    return Path(AppDirs(appname="numba", appauthor=False).user_cache_dir)


def _cache_files(pkg: Path, cache_dir: str | None) -> list[Path]:
    """This package's numba cache files where numba looks with this ``cache_dir``: per source
    directory, files named after its modules."""
    if cache_dir:  # numba's user-provided locator comes first and is then the only one used
        roots, in_tree = [Path(cache_dir)], False
    else:
        user = _user_wide_root()
        roots, in_tree = ([user] if user is not None else []), True
    found: list[Path] = []
    by_dir: dict[Path, set[str]] = {}
    for src in pkg.rglob("*.py"):
        if "__pycache__" not in src.parts:
            by_dir.setdefault(src.parent, set()).add(src.stem)
    for d, stems in by_dir.items():
        # numba takes the path it was given (abspath); the package may also be reached resolved
        variants = {Path(os.path.abspath(d)), d.resolve()}
        places = ([d / "__pycache__"] if in_tree else []) + [r / _subdir(v) for r in roots
                                                              for v in variants]
        for place in places:
            if not place.is_dir():
                continue
            for f in place.iterdir():
                if f.suffix in (".nbi", ".nbc") and f.name.split(".", 1)[0] in stems:
                    found.append(f)
    return sorted(set(found))


def _stamp_path(pkg: Path, cache_dir: str | None) -> Path:
    if cache_dir:
        return Path(cache_dir) / _subdir(pkg) / STAMP
    in_tree = pkg / "__pycache__"
    if os.access(in_tree if in_tree.is_dir() else pkg, os.W_OK):
        return in_tree / STAMP
    user = _user_wide_root()
    return (user / _subdir(pkg) / STAMP) if user is not None else in_tree / STAMP


def ensure_consistent() -> bool:
    """Delete stale numba cache files of this package; return True if any were deleted.

    Warns (:class:`NumbaCacheWarning`) when a file cannot be deleted (compiled code of older
    sources could then be loaded) or the stamp cannot be written.
    """
    pkg = PKG
    cache_dir = os.environ.get("NUMBA_CACHE_DIR") or None
    try:
        digest = _source_hash(pkg)
    except OSError as exc:
        warnings.warn(f"gridforming: cannot read the package sources to check the numba cache "
                      f"({exc}); the cache is not checked", NumbaCacheWarning, stacklevel=2)
        return False
    stamp = _stamp_path(pkg, cache_dir)
    try:
        if stamp.is_file() and stamp.read_text().strip() == digest:
            return False
    except OSError:
        pass  # unreadable stamp: treat as stale
    removed, failed = False, []
    for f in _cache_files(pkg, cache_dir):
        try:
            f.unlink()
            removed = True
        except FileNotFoundError:  # another process deleted it first
            pass
        except OSError as exc:
            failed.append((f, exc))
    if failed:
        f, exc = failed[0]
        warnings.warn(f"gridforming: could not delete {len(failed)} stale numba cache file(s) of this "
                      f"package (e.g. {f}: {exc}); compiled code of older sources may be used. Delete "
                      "them by hand, or set NUMBA_CACHE_DIR to a writable directory",
                      NumbaCacheWarning, stacklevel=2)
        return removed  # no stamp: checked again at the next import
    try:
        stamp.parent.mkdir(parents=True, exist_ok=True)
        stamp.write_text(digest)
    except OSError as exc:
        warnings.warn(f"gridforming: cannot write the numba cache stamp {stamp} ({exc}); the cache "
                      "will be checked (and cleaned) again at the next import", NumbaCacheWarning,
                      stacklevel=2)
    return removed
