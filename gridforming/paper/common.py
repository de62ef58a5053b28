"""Helpers shared by the paper-smib studies (``studies/paper_smib.py``, ``studies/ph15_smib.py``).

Running ``gf.simulate`` with one retry on numba cache errors, the largest increase of H between
events, and the summary/report helpers: JSON conversion, optional numbers, Markdown table cells
and the ``Figures`` / ``Timing`` sections of REPORT.md.
"""

from __future__ import annotations

import numpy as np

import gridforming as gf


def simulate_retrying(errors: list[str], case, controller: str, params: dict, **kw) -> gf.Run:
    """``gf.simulate(case, controller, params, **kw)``, once more after a ReferenceError (noted in
    ``errors`` with ``kw["run_id"]``).

    numba's on-disk cache of dopri5_integrate (a dispatcher argument, pickled by value in the cache
    key) can fail to re-save its index after compiling; the compiled overload is already registered,
    so one retry runs it (see the studies' REPORT.md, engine notes)."""
    try:
        return gf.simulate(case, controller, params, **kw)
    except ReferenceError as exc:
        errors.append(f"{kw['run_id']}: {exc}")
        return gf.simulate(case, controller, params, **kw)


def h_increase(run, interior: bool = False) -> tuple[float, float]:
    """(largest increase of H between consecutive samples inside event-free pieces, the same / max H).

    A piece is [t_event, t_next_event): its first sample is the state right after the event (the
    states are continuous; H jumps only where an event changes v_ref, which is at a piece's end).
    With ``interior`` a piece is the open interval (t_event, t_next_event) less 1e-9 s at both ends."""
    H = run.signal("H", run.converters[0])
    t = run.t
    cuts = [0.0] + sorted({float(e["t"]) for e in run.events}) + [float(t[-1]) + (0.0 if interior else 1.0)]
    worst = -np.inf
    for a, b in zip(cuts[:-1], cuts[1:]):
        sel = ((t > a + 1e-9) & (t < b - 1e-9)) if interior else ((t >= a - 1e-12) & (t < b - 1e-12))
        if np.count_nonzero(sel) > 1:
            worst = max(worst, float(np.max(np.diff(H[sel]))))
    return worst, worst / max(float(np.max(H)), 1e-300)


def jsonable(obj):
    """``obj`` with numpy types as Python types (non-finite floats as None), for summary.json."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, np.bool_ | bool):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating | float):
        return float(obj) if np.isfinite(obj) else None
    return obj


def opt_fmt(x, fmt="{:.4f}") -> str:
    """``fmt.format(x)``, or "—" when ``x`` is None (not measured)."""
    return "—" if x is None else fmt.format(x)


def cell(x: str) -> str:
    """A markdown table cell (pipes escaped)."""
    return x.replace("|", "\\|")


def table_row(cells) -> str:
    """A markdown table row of the text ``cells``."""
    return "| " + " | ".join(cell(x) for x in cells) + " |"


def figures_and_timing(s: dict) -> list[str]:
    """The ``Figures`` (``s["figures"]``: name -> file) and ``Timing`` (``s["timing"]``: key -> s)
    sections of a REPORT.md, as lines to join with newlines."""
    L = ["## Figures\n"]
    L += [f"![{name}]({fn})\n" for name, fn in s["figures"].items()]
    L += ["## Timing\n", ", ".join(f"{k} {v:.1f} s" for k, v in s["timing"].items()) + "\n"]
    return L
