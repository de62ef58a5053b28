"""Scheduling a run: the end time, the events as primitives in time order, the output grid."""

from __future__ import annotations

import bisect
import numbers

import numpy as np

from ..case import Case
from ..errors import InputError
from ..events import Event, FaultShunt

MAX_OUTPUT_VALUES = 2.0e7  # samples x states kept in memory by default
MAX_OUTPUT_SAMPLES = 5_000_000  # output samples of one run at most


def check_t_end(t_end) -> float:
    """``t_end`` as a float: a finite real number > 0 (numpy scalars accepted, bool not)."""
    if type(t_end) is not float and (isinstance(t_end, bool | np.bool_)
                                     or not isinstance(t_end, numbers.Real)):
        raise InputError(f"t_end must be a finite number > 0 (seconds), got {t_end!r}")
    t = float(t_end)
    if not (np.isfinite(t) and t > 0):
        raise InputError(f"t_end must be a finite number > 0 (seconds), got {t_end!r}")
    return t


def primitives(case: Case, events, t_end: float) -> list[Event]:
    """The events checked against the case and expanded into primitive events, in time order.

    A primitive beyond ``t_end`` (e.g. the clearing of a fault that outlasts the run) is kept;
    the run lists it as pending."""
    if isinstance(events, Event):
        events = [events]
    elif events is None:
        events = []
    elif isinstance(events, str | bytes) or not hasattr(events, "__iter__"):
        raise InputError(f"events must be a list of gridforming.events records, got {events!r}")
    prim: list[Event] = []
    for ev in events:
        if not isinstance(ev, Event):
            raise InputError(f"events must be gridforming.events records, got {ev!r}")
        if not (np.isfinite(ev.t) and 0 <= ev.t <= t_end):
            raise InputError(f"event {ev.describe()}: time {ev.t} s is outside [0, t_end = {t_end}]")
        ev.check(case)
        for p in ev.expand():
            if p is not ev:
                p.check(case)
            prim.append(p)
    prim.sort(key=lambda e: e.t)
    _check_conflicts(case, prim)
    return prim


def _check_conflicts(case: Case, prim: list[Event]) -> None:
    """Two set-points for one converter at one instant: which one wins would be an accident."""
    seen: dict = {}
    for e in prim:
        if e.kind != "setpoint":
            continue
        targets = case.converters.names if e.converter is None else [e.converter]
        for c in targets:
            key = (float(e.t), c)
            if key in seen:
                raise InputError(f'two set-point events for converter "{c}" at t = {e.t:g} s '
                                 f"({seen[key]} and {e.describe()}); merge them into one")
            seen[key] = e.describe()


def event_times(prim: list[Event], t_end: float) -> list[float]:
    return sorted({e.t for e in prim if e.t <= t_end})


def fault_buses(case: Case, prim: list[Event]) -> tuple[int, ...]:
    """Buses that carry a fault element at some time of the run (a fixed dynamic-network layout)."""
    return tuple(sorted({case.bus_index(e.bus) for e in prim if isinstance(e, FaultShunt)}))


def output_grid(t_end: float, dt_out: float | None, nx: int, times) -> np.ndarray:
    """Uniform samples every ``dt_out`` (default 1 ms, coarser for very large systems so that at
    most :data:`MAX_OUTPUT_VALUES` state values are kept) plus the event instants.  An event
    instant replaces a uniform sample within 1e-9 dt_out of it (k dt_out and t_event may differ
    in the last bit: two samples 1e-16 s apart would show both sides); t_end is always a sample."""
    uniform, dt_out, ulist = _uniform(t_end, dt_out, nx if dt_out is None else 0)
    times = list(times)
    tol = 1e-9 * dt_out
    if ulist is not None and len(times) <= 16:
        return _merged_short(ulist, t_end, tol, times)
    ev = np.unique(np.asarray(times, float))
    g = np.delete(uniform, _near(uniform, ev, tol)) if len(ev) else uniform
    if not len(g) or g[-1] < t_end - 1e-12:
        g = np.append(g, t_end)
        ev = ev[ev != t_end]
    # a kept sample differs from every instant (|g - e| > tol), so the union is an insertion
    if len(ev):
        g = np.insert(g, np.searchsorted(g, ev), ev)
    if g[0] < 0 or g[-1] > t_end:  # sorted: only the ends can lie outside [0, t_end]
        g = g[(g >= 0) & (g <= t_end)]
    return g.copy() if g is uniform else g


def _near(grid: np.ndarray, ev: np.ndarray, tol: float) -> np.ndarray:
    """Indices of the samples of the sorted ``grid`` within ``tol`` of an instant of ``ev``: the
    exact test |g - e| <= tol on the samples in [e - 2 tol, e + 2 tol] (a few per instant)."""
    lo = np.searchsorted(grid, ev - 2 * tol, "left")
    cnt = np.searchsorted(grid, ev + 2 * tol, "right") - lo
    k = np.repeat(np.arange(len(ev)), cnt)
    j = np.repeat(lo - (np.cumsum(cnt) - cnt), cnt) + np.arange(int(cnt.sum()))
    return j[np.abs(grid[j] - ev[k]) <= tol]


_UNIFORM: dict = {}  # (t_end, dt_out, nx) -> the uniform grid, for a sweep's repeated runs
UNIFORM_KEEP = 100_000  # samples: a grid up to this size is kept
SHORT_GRID = 400  # samples: a grid up to this size is merged with the event instants in lists


def _uniform(t_end: float, dt_out, nx: int) -> tuple[np.ndarray, float, list | None]:
    """The uniform part of :func:`output_grid` (read-only; kept up to UNIFORM_KEEP samples), the
    sampling step and, for a grid of at most SHORT_GRID samples, the samples as a list."""
    key = (t_end, type(dt_out), dt_out, nx)
    try:
        hit = _UNIFORM.get(key)
    except TypeError:  # an unhashable dt_out: rejected below
        key = hit = None
    if hit is not None:
        return hit
    if dt_out is None:
        n = int(min(np.ceil(t_end / 1e-3), max(50, MAX_OUTPUT_VALUES // max(nx, 1))))
        dt_out = t_end / max(n, 1)
    if isinstance(dt_out, bool) or not isinstance(dt_out, numbers.Real) or not (
            np.isfinite(dt_out) and dt_out > 0):
        raise InputError(f"dt_out must be a number > 0 (seconds), got {dt_out!r}")
    n = int(np.floor(t_end / dt_out + 1e-9))
    if n + 1 > MAX_OUTPUT_SAMPLES:
        raise InputError(f"the output grid would hold {n + 1} samples (t_end = {t_end:g} s, dt_out = "
                         f"{dt_out:g} s; at most {MAX_OUTPUT_SAMPLES}); give a larger dt_out")
    grid = np.arange(n + 1) * dt_out
    if grid[-1] > t_end:  # n dt_out beyond t_end by round-off: t_end itself is appended instead
        grid = grid[:-1]
    grid.setflags(write=False)
    if len(grid) > UNIFORM_KEEP:
        return grid, dt_out, None
    out = (grid, dt_out, grid.tolist() if len(grid) <= SHORT_GRID else None)
    if key is not None:
        if len(_UNIFORM) >= 32:
            _UNIFORM.pop(next(iter(_UNIFORM)))
        _UNIFORM[key] = out
    return out


def _merged_short(ulist: list, t_end: float, tol: float, times: list) -> np.ndarray:
    """:func:`output_grid` of a short grid and a few event instants, in Python lists (fewer numpy
    calls per run in a sweep): the same values."""
    ev = sorted(set(float(e) for e in times))
    drop = set()
    for e in ev:  # the samples within tol of e lie in [e - 2 tol, e + 2 tol]
        j = bisect.bisect_left(ulist, e - 2 * tol)
        while j < len(ulist) and ulist[j] <= e + 2 * tol:
            if abs(ulist[j] - e) <= tol:
                drop.add(j)
            j += 1
    out, start = [], 0
    for k in sorted(drop):
        out += ulist[start:k]
        start = k + 1
    out += ulist[start:]
    if not out or out[-1] < t_end - 1e-12:
        out.append(t_end)
        ev = [e for e in ev if e != t_end]
    out += ev  # a kept sample differs from every instant: the union is a merge
    out.sort()
    while out and out[-1] > t_end:
        out.pop()
    lo = bisect.bisect_left(out, 0.0)
    return np.array(out[lo:], dtype=float)
