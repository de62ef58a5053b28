"""Running a fleet: the scenarios not yet done, in batches, on Dask workers, written as they come.

Without ``scheduler`` a :class:`dask.distributed.LocalCluster` is started with ``workers``
processes (default: one per core), one thread each, and numba / BLAS threads set to 1 so the
cores are not oversubscribed; with ``scheduler="tcp://host:port"`` the fleet joins an existing
cluster and nothing else changes (its workers need gridforming installed).  ``workers=0`` runs
the batches in this process without Dask (for debugging and small fleets).  The client is the
only writer of the fleet file (:mod:`.store`); results arrive in any order and every scenario is
the same whichever worker ran it.

The local cluster's workers keep glibc's own malloc tuning: Dask's nannies set
``MALLOC_TRIM_THRESHOLD_=65536`` in every worker by default, which also switches off glibc's
dynamic mmap threshold, so each of a scenario's many mid-size numpy arrays is mapped and unmapped
afresh; measured on the 2-core machine, an ideal cigre-mv-der scenario took 11.9 ms instead of
7.9 ms with it (``studies/bench_fleet.py``).  Workers of a cluster given by ``scheduler`` are
started by whoever runs that cluster: start them with ``MALLOC_TRIM_THRESHOLD_`` unset (Dask
config ``distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_: null``) for the same speed.
"""

from __future__ import annotations

import contextlib
import os
import time
from pathlib import Path

import numpy as np

from ..errors import InputError
from . import work
from .draw import Catalog, check
from .spec import load_spec
from .store import FleetStore

THREAD_ENV = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
              "MKL_NUM_THREADS": "1", "GRIDFORMING_SIGNAL_THREADS": "1"}
# Dask config for the local cluster: no malloc trimming forced on the workers (module docstring)
LOCAL_CLUSTER_CONFIG = {"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}
# not inherited by the local cluster's workers, even when set in this process: Dask's nannies
# write their pre-spawn environment into the process that runs them (for a LocalCluster, this
# one), so an earlier cluster in the same process would otherwise pass it on
UNSET_ENV = ("MALLOC_TRIM_THRESHOLD_",)


class _Inline:
    def map(self, fn, spec_raw, batches):
        for b in batches:
            yield fn(spec_raw, b)


class _Dask:
    def __init__(self, scheduler: str | None, workers: int | None):
        import dask
        from dask.distributed import Client, LocalCluster

        self.cluster = None
        if scheduler is None:
            n = workers or os.cpu_count() or 1
            old = {k: os.environ.get(k) for k in (*THREAD_ENV, *UNSET_ENV)}
            os.environ.update(THREAD_ENV)  # the worker processes inherit it
            for k in UNSET_ENV:  # e.g. left in this process by an earlier Dask cluster's nannies
                os.environ.pop(k, None)
            try:
                with dask.config.set(LOCAL_CLUSTER_CONFIG):
                    self.cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                                dashboard_address=None, env=dict(THREAD_ENV))
            finally:
                for k, v in old.items():
                    if v is None:
                        os.environ.pop(k, None)
                    else:
                        os.environ[k] = v
            self.client = Client(self.cluster)
        else:
            self.client = Client(scheduler)

    def map(self, fn, spec_raw, batches):
        from dask.distributed import as_completed

        futures = [self.client.submit(fn, spec_raw, b, pure=False) for b in batches]
        for fut in as_completed(futures):
            res = fut.result()
            fut.release()
            yield res

    def close(self):
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


@contextlib.contextmanager
def executor(scheduler: str | None, workers: int | None):
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 0):
        raise InputError(f"workers must be an integer >= 0 (0: no Dask, in this process), got {workers!r}")
    if workers == 0 and scheduler is None:
        yield _Inline()
        return
    ex = _Dask(scheduler, workers)
    try:
        yield ex
    finally:
        ex.close()


def run(spec, out, scheduler: str | None = None, workers: int | None = None, resume: bool = False,
        progress: bool | None = None) -> dict:
    """Run (or with ``resume`` continue) the fleet ``spec`` (a TOML path or dict) into the HDF5 file
    ``out``; returns {"scenarios", "ran", "failed" (per design), "wall_s", "scenarios_per_minute",
    "bytes_per_scenario", "path"}."""

    spec = load_spec(spec)
    out = Path(out)
    case = work.base_case(spec)
    check(spec, Catalog.of(case))
    if resume and out.exists():
        store = FleetStore.open(out, spec)
    else:
        store = FleetStore.create(out, spec, list(case.converters.names))
    todo = [i for i in range(spec.scenarios) if not store.done[i]]
    batches = [todo[k:k + spec.batch] for k in range(0, len(todo), spec.batch)]
    failed = dict.fromkeys(spec.designs, 0)
    settled = work.VERDICT_CODES["settled"]
    bar = _bar(progress, len(todo), spec.name)
    t0 = time.perf_counter()
    try:
        with executor(scheduler, workers) as ex:
            for results in ex.map(work.run_batch, spec.raw, batches):
                store.write(results)
                for r in results:
                    for d, row in zip(spec.designs, r["rows"]):
                        failed[d] += int(row["verdict"] != settled)
                if bar is not None:
                    bar.update(len(results))
                    bar.set_postfix_str("not settled: " + ", ".join(f"{d} {n}" for d, n in failed.items()))
    finally:
        if bar is not None:
            bar.close()
        done = int(np.sum(store.done))
        store.close()
    wall = time.perf_counter() - t0
    return {"scenarios": spec.scenarios, "done": done, "ran": len(todo), "failed": failed,
            "wall_s": wall, "scenarios_per_minute": 60.0 * len(todo) / wall if wall > 0 else np.nan,
            "bytes_per_scenario": out.stat().st_size / spec.scenarios, "path": str(out)}


def _bar(progress: bool | None, total: int, name: str):
    import sys

    if progress is None:
        progress = sys.stderr.isatty()
    if not progress or total == 0:
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:  # pragma: no cover
        return None
    return tqdm(total=total, unit="scenario", desc=name, smoothing=0.05)
