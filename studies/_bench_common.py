"""Helpers shared by the benchmark scripts ``bench_engine.py`` and ``bench_stiff.py``.

The machine and its load (:class:`CpuMonitor`, :func:`machine_info`), repeated timing
(:func:`best_of`, :func:`time_calls`), the common samples of two output grids, number and table
formatting (:func:`fmt`, :func:`pf`, :func:`text_table`, :func:`markdown_report`) and writing the results
(:func:`jsonable`, :func:`args_dict`, :func:`write_results`).

Import it after the BLAS thread variables are set: it imports numpy.
"""

from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path

import numba
import numpy as np
import scipy

import gridforming as gf

# ---------------------------------------------------------------------------
# machine and load
# ---------------------------------------------------------------------------


class CpuMonitor:
    """Average number of cores kept busy by *other* processes over an interval (Linux /proc/stat)."""

    def __init__(self):
        self.clk = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
        self.start()

    @staticmethod
    def _busy_jiffies():
        try:
            with open("/proc/stat") as fh:
                f = [int(v) for v in fh.readline().split()[1:]]
        except (OSError, ValueError):
            return None
        # user nice system idle iowait irq softirq steal ...
        return f[0] + f[1] + f[2] + f[5] + f[6] + (f[7] if len(f) > 7 else 0)

    @staticmethod
    def _own_cpu():
        t = os.times()
        return t.user + t.system + t.children_user + t.children_system

    def start(self):
        self.w0 = time.perf_counter()
        self.b0 = self._busy_jiffies()
        self.o0 = self._own_cpu()

    def other_cores(self) -> float | None:
        b1 = self._busy_jiffies()
        wall = time.perf_counter() - self.w0
        if b1 is None or self.b0 is None or wall < 0.05:
            return None
        busy = (b1 - self.b0) / self.clk
        own = self._own_cpu() - self.o0
        return max(0.0, (busy - own) / wall)


def _cpu_model() -> str:
    model = platform.processor() or ""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return model


def machine_info(blas_vars, repo: Path | None = None) -> dict:
    """CPUs, library versions, load average and the BLAS thread variables ``blas_vars``.

    With ``repo`` also the usable CPUs, the numba cache dir and the modification times of the
    platform's sources below ``repo``."""
    info = {"cpu_count": os.cpu_count()}
    if repo is not None:
        try:
            info["cpus_usable"] = len(os.sched_getaffinity(0))
        except AttributeError:
            info["cpus_usable"] = os.cpu_count()
    info.update({"cpu_model": _cpu_model(), "python": platform.python_version(), "numpy": np.__version__,
                 "scipy": scipy.__version__, "numba": numba.__version__, "gridforming": gf.__version__,
                 "platform": platform.platform(), "loadavg_start": list(os.getloadavg()),
                 "blas_threads": {v: os.environ.get(v, "(unset)") for v in blas_vars}})
    if repo is not None:
        info["numba_cache_dir"] = os.environ.get("NUMBA_CACHE_DIR", "(unset: next to the sources)")
        info["platform_files_mtime"] = {str(f.relative_to(repo)): time.strftime(
            "%Y-%m-%d %H:%M:%S", time.localtime(f.stat().st_mtime))
            for f in sorted((repo / "gridforming").rglob("*.py"))}
    return info


def machine_line(m: dict) -> str:
    """'Machine: ...' (CPUs and versions) of the Markdown reports, without the final period."""
    return (f"Machine: {m['cpu_count']} CPUs ({m['cpu_model']}), python {m['python']}, numpy {m['numpy']}, "
            f"scipy {m['scipy']}, numba {m['numba']}, gridforming {m['gridforming']}")


def apply_onset(system, event, x: np.ndarray, t: float) -> None:
    """Put ``system`` in the state right after ``event``'s first primitive (a fault's onset):
    its parameter rows and network, as the routine would at time ``t`` from state ``x``."""
    from gridforming.events import EventContext

    ctx = EventContext(system, x, t)
    event.expand()[0].apply(ctx)
    system.set_params(ctx.P)
    system.set_network(ctx.net_state)


# ---------------------------------------------------------------------------
# timing
# ---------------------------------------------------------------------------


def best_of(fn, repeats: int, below: float, min_time: float = 0.0, max_runs: int = 30):
    """Best total of ``fn`` runs: one run if it took >= ``below`` s, else ``repeats`` runs, and more
    (up to ``max_runs``) until ``min_time`` s were spent (very short runs are the noisiest)."""
    t0 = time.perf_counter()
    outs = [fn()]
    if outs[0]["total"] < below:
        while len(outs) < repeats or (time.perf_counter() - t0 < min_time and len(outs) < max_runs):
            outs.append(fn())
    best = min(outs, key=lambda o: o["total"])
    tot = [o["total"] for o in outs]
    best["repeats"] = len(outs)
    best["spread"] = (max(tot) / min(tot) - 1.0) if len(tot) > 1 else 0.0
    return best


def time_calls(fn, target_s=0.15, repeats=7, min_n=5):
    """(best time of one call of ``fn`` (s) over ``repeats`` batches of ~target_s, calls per batch);
    a batch has at least ``min_n`` calls."""
    fn()
    t0 = time.perf_counter()
    fn()
    one = max(time.perf_counter() - t0, 1e-7)
    n = max(min_n, int(target_s / one))
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t0) / n)
    return best, n


def common_samples(ta, tb):
    """Indices (ia, ib) of the output times the grids ``ta`` and ``tb`` share (rounded to 1e-10 s)."""
    _, ia, ib = np.intersect1d(np.round(ta, 10), np.round(tb, 10), return_indices=True)
    return ia, ib


# ---------------------------------------------------------------------------
# formatting and output
# ---------------------------------------------------------------------------


def fmt(x, nd=3):
    if x is None or (isinstance(x, float) and not np.isfinite(x)):
        return "-"
    if isinstance(x, str):
        return x
    ax = abs(x)
    if ax != 0 and (ax < 1e-3 or ax >= 1e5):
        return f"{x:.2e}"
    return f"{x:.{nd}g}" if ax < 1 else f"{x:.{nd + 1}g}"


def pf(ok: bool) -> str:
    return "PASS" if ok else "MISS"


def text_table(head: list[str], body: list[list[str]]) -> list[str]:
    """The lines of a right-aligned text table: header, dashes, rows."""
    w = [max(len(h), *(len(row[j]) for row in body)) for j, h in enumerate(head)]
    lines = ["  ".join(h.rjust(w[j]) for j, h in enumerate(head)), "  ".join("-" * x for x in w)]
    lines += ["  ".join(c.rjust(w[j]) for j, c in enumerate(row)) for row in body]
    return lines


def markdown_report(title: str, machine: str, head, body, notes: list[str], text: str) -> str:
    """The Markdown report: title, machine line, the table, the notes and the console output."""
    md = [f"# {title}", "", machine, "",
          "| " + " | ".join(h.replace("|", "\\|") for h in head) + " |",
          "|" + "|".join("---:" for _ in head) + "|"]
    md += ["| " + " | ".join(c.replace("|", "\\|") for c in row) + " |" for row in body]
    md += ["", "```", *notes, "```", "", "Full console output:", "", "```", text, "```", ""]
    return "\n".join(md)


def jsonable(o):
    """``json.dumps`` default: numpy scalars and arrays as Python numbers and lists, else str."""
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def args_dict(args) -> dict:
    """The command-line arguments for the JSON result (paths as strings)."""
    return {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()}


def write_results(out: Path, stem: str, result: dict, md: str) -> None:
    """``out/stem.json`` and ``out/stem.md``, and where they went."""
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{stem}.json").write_text(json.dumps(result, indent=2, default=jsonable))
    (out / f"{stem}.md").write_text(md)
    print(f"\nwritten: {out / f'{stem}.json'}, {out / f'{stem}.md'}")
