"""One HDF5 file per fleet, written by a single writer on the client, safe against kill -9.

Layout (root attributes ``format = "gridforming-fleet"``, ``format_version``, ``spec_json``,
``designs_json``, ``converters_json``, ``verdicts_json``, ``kinds_json``):

* ``scenarios/<field>`` (n,): every drawn field of :data:`.draw.SCENARIO_FIELDS` (strings as
  fixed-width UTF-8), ``scenarios/spread_<param>`` (n, n_conv): the per-converter multipliers;
* ``metrics/<name>`` (n, n_designs): :data:`.work.METRICS`;
* ``done`` (n,) uint8: 1 once scenario i's rows are written (all designs);
* ``traces/data`` (K, samples, n_signals, n_conv) float32, ``traces/index`` (K, 2) int64
  (scenario, design; -1 = free slot), ``traces/t`` (samples,): the kept traces, K =
  designs x (traces.first + traces.failures) slots.

Crash safety: every dataset is created at its full size, contiguous, with its space allocated
at creation, and the file is flushed before the first scenario.  From then on the writer only
overwrites raw data inside allocated space, so no HDF5 metadata changes; a batch is written,
flushed, and only then marked ``done`` and flushed again.  A kill at any moment leaves the
file readable, every scenario either done (complete rows) or not, and ``resume`` runs exactly
the ones not done.  Bytes per scenario are fixed by the layout (:meth:`FleetStore.bytes_per_scenario`).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import h5py
import numpy as np

from ..errors import StoreError
from .draw import SCENARIO_FIELDS
from .spec import FleetSpec, load_spec
from .work import METRICS, TRACE_SIGNALS

FORMAT = "gridforming-fleet"
FORMAT_VERSION = 1
_STR = h5py.string_dtype("utf-8", 64)
_STRINGS = ("kind", "location")


def _create(g: h5py.Group, name: str, shape: tuple, dtype, fill) -> h5py.Dataset:
    """A contiguous dataset with its storage allocated (and filled) now: later writes touch raw
    data only, never the file's metadata."""
    dt = dtype if dtype is _STR else np.dtype(dtype)
    dcpl = h5py.h5p.create(h5py.h5p.DATASET_CREATE)
    dcpl.set_layout(h5py.h5d.CONTIGUOUS)
    dcpl.set_alloc_time(h5py.h5d.ALLOC_TIME_EARLY)
    dcpl.set_fill_time(h5py.h5d.FILL_TIME_ALLOC)
    if fill is not None:
        dcpl.set_fill_value(np.array(fill, dtype=dt))
    dsid = h5py.h5d.create(g.id, name.encode(), h5py.h5t.py_create(dt, logical=True),
                           h5py.h5s.create_simple(shape), dcpl=dcpl)
    return h5py.Dataset(dsid)


class FleetStore:
    """The fleet file: :meth:`create` / :meth:`open` for writing, :meth:`write` a batch."""

    def __init__(self, path: Path, f: h5py.File):
        self.path = path
        self.f = f
        self.spec = load_spec(json.loads(f.attrs["spec_json"]))
        self.designs = json.loads(f.attrs["designs_json"])
        self.n = int(f["done"].shape[0])
        self.done = np.asarray(f["done"][...], bool)
        idx = f["traces/index"][...]
        self.free = [k for k in range(idx.shape[0]) if idx[k, 0] < 0]
        self.failure_slots = int(f.attrs["failure_slots"])
        self.failures_kept = int(np.sum(idx[:, 0] >= self.spec.traces["first"]))
        # the datasets a batch writes, looked up once (h5py's path lookup costs ~0.3 ms a call)
        self._sc = {k: f["scenarios"][k] for k in f["scenarios"]}
        self._mt = {k: f["metrics"][k] for k in f["metrics"]}
        self._done = f["done"]

    @classmethod
    def create(cls, path, spec: FleetSpec, converters: list[str]) -> FleetStore:
        path = Path(path)
        if path.exists():
            raise StoreError(f"fleet store {path} exists: resume it (resume=True) or remove it")
        if not path.parent.is_dir():
            raise StoreError(f"fleet store {path}: folder {path.parent} does not exist")
        tmp = path.with_name(f".{path.name}.creating")
        n, nd, nc = spec.scenarios, len(spec.designs), len(converters)
        tr = spec.traces
        slots = nd * (tr["first"] + tr["failures"])
        with h5py.File(tmp, "w") as f:
            f.attrs.update(format=FORMAT, format_version=FORMAT_VERSION, spec_json=spec.to_json(),
                           designs_json=json.dumps(list(spec.designs)),
                           converters_json=json.dumps(list(converters)),
                           verdicts_json=json.dumps(list(_verdicts())),
                           failure_slots=nd * tr["failures"])
            sc = f.create_group("scenarios")
            for name in SCENARIO_FIELDS:
                if name in _STRINGS:
                    _create(sc, name, (n,), _STR, None)
                else:
                    _create(sc, name, (n,), np.float64, np.nan)
            for p in sorted(spec.spread):
                _create(sc, f"spread_{p}", (n, nc), np.float64, np.nan)
            m = f.create_group("metrics")
            for name in METRICS:
                _create(m, name, (n, nd), np.float64, np.nan)
            _create(f, "done", (n,), np.uint8, 0)
            t = f.create_group("traces")
            _create(t, "data", (max(slots, 1), tr["samples"], len(TRACE_SIGNALS), nc), np.float32, np.nan)
            _create(t, "index", (max(slots, 1), 2), np.int64, -1)
            _create(t, "t", (tr["samples"],), np.float64, np.nan)
            t["t"][...] = np.linspace(0.0, spec.t_end, tr["samples"])
            t.attrs["signals_json"] = json.dumps(list(TRACE_SIGNALS))
            f.flush()
        os.replace(tmp, path)
        return cls.open(path, spec)

    @classmethod
    def open(cls, path, spec: FleetSpec | None = None) -> FleetStore:
        path = Path(path)
        try:
            f = h5py.File(path, "r+")
        except FileNotFoundError:
            raise StoreError(f"fleet store {path} does not exist") from None
        except OSError as exc:
            raise StoreError(f"fleet store {path} cannot be opened for writing ({exc}); is it in use by "
                             "another process?") from None
        if f.attrs.get("format") != FORMAT:
            f.close()
            raise StoreError(f"{path} is not a gridforming fleet store")
        if spec is not None and json.loads(f.attrs["spec_json"]) != json.loads(spec.to_json()):
            f.close()
            raise StoreError(f"fleet store {path} was written for another spec; resume needs the same "
                             "spec (and seed)")
        return cls(path, f)

    def bytes_per_scenario(self) -> float:
        return os.path.getsize(self.path) / max(self.n, 1)

    def write(self, results: list[dict]) -> int:
        """Write a batch of :func:`.work.run_scenario` results (rows, then flush, then ``done``,
        flush); returns the number of traces kept.  Scenarios already done are skipped."""
        f = self.f
        fresh = sorted((r for r in results if not self.done[r["i"]]), key=lambda r: r["i"])
        kept = 0
        if fresh:  # one write per field for the batch (h5py costs ~0.2 ms per call)
            idx = np.array([r["i"] for r in fresh])
            sel = slice(int(idx[0]), int(idx[-1]) + 1) if np.all(np.diff(idx) == 1) else idx
            sc, mt = self._sc, self._mt
            for name in SCENARIO_FIELDS:
                vals = [r["scenario"][name] for r in fresh]
                _put(sc[name], sel, np.array([str(v).encode() for v in vals], _STR) if name in _STRINGS
                     else np.array(vals, float))
            for p in fresh[0]["scenario"]["spread"]:
                _put(sc[f"spread_{p}"], sel, np.array([r["scenario"]["spread"][p] for r in fresh], float))
            for name in METRICS:
                _put(mt[name], sel, np.array([[row[name] for row in r["rows"]] for r in fresh], float))
        for r in fresh:
            i = r["i"]
            for j, data in sorted(r["traces"].items()):
                first = i < self.spec.traces["first"]
                if not self.free or (not first and self.failures_kept >= self.failure_slots):
                    continue
                slot = self.free.pop(0)
                f["traces/data"][slot] = data
                f["traces/index"][slot] = (i, j)
                kept += 1
                if not first:
                    self.failures_kept += 1
        f.flush()
        if fresh:
            _put(self._done, sel, np.ones(len(idx), np.uint8))
            self.done[idx] = True
        f.flush()
        return kept

    def close(self) -> None:
        self.f.close()


def _put(ds: h5py.Dataset, sel, arr: np.ndarray) -> None:
    """``ds[sel] = arr`` for rows ``sel`` (a slice: one raw write of the block through h5py's
    low-level API, without the high-level selection machinery; an index array: h5py's setitem)."""
    if not isinstance(sel, slice):
        ds[sel] = arr
        return
    arr = np.ascontiguousarray(arr, dtype=ds.dtype)
    fspace = ds.id.get_space()
    start = (sel.start,) + (0,) * (len(ds.shape) - 1)
    fspace.select_hyperslab(start, arr.shape)
    ds.id.write(h5py.h5s.create_simple(arr.shape), fspace, arr)


def _verdicts():
    from ..metrics import VERDICTS

    return VERDICTS
