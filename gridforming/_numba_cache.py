"""Keep numba's on-disk cache consistent with the package sources.

numba invalidates a cached function only when its own source file changes,
not when a function it calls (inlined or not) changes in another file: after
an edit of a controller or of the registry, the cached system kernels would
silently keep the old code.  At import, a hash of every source file of the
package that uses numba is compared with the one stored next to the cache; on a mismatch
the package's cache files are deleted (numba recompiles on first use).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

PKG = Path(__file__).resolve().parent


def _source_hash() -> str:
    """Hash of the sources that hold compiled code (files that use numba)."""
    h = hashlib.sha256()
    for path in sorted(PKG.rglob("*.py")):
        data = path.read_bytes()
        if b"numba" not in data:
            continue
        h.update(str(path.relative_to(PKG)).encode())
        h.update(data)
    return h.hexdigest()


def _cache_dirs() -> list[Path]:
    dirs = [p for p in PKG.rglob("__pycache__") if p.is_dir()]
    env = os.environ.get("NUMBA_CACHE_DIR")
    if env:
        dirs.append(Path(env))
    return dirs


def ensure_consistent() -> bool:
    """Delete stale numba cache files of this package; return True if any were deleted."""
    try:
        digest = _source_hash()
        stamp_dir = Path(os.environ.get("NUMBA_CACHE_DIR") or PKG / "__pycache__")
        stamp = stamp_dir / "gridforming-numba-sources.sha256"
        if stamp.exists() and stamp.read_text().strip() == digest:
            return False
        removed = False
        for d in _cache_dirs():
            for f in list(d.rglob("*.nbi")) + list(d.rglob("*.nbc")):
                try:
                    f.unlink()
                    removed = True
                except OSError:
                    pass
        stamp_dir.mkdir(parents=True, exist_ok=True)
        stamp.write_text(digest)
        return removed
    except OSError:  # read-only installs: numba then compiles in memory
        return False
