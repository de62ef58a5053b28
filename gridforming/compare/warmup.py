"""Compile the later forms of a comparison in a second process while the first form runs.

A comparison runs every design at the ``ideal`` fidelity first, then at ``lc`` (and on the
dynamic network).  On a machine whose numba cache is cold, the ``lc`` kernels (the Rosenbrock
loop with the DAE residual and Jacobian, the composite signals, the controllers' Jacobians) take
most of the first run's time, and numba compiles on one core.  :func:`start` launches a child
process that integrates one design of each such form briefly, on the comparison's own case with
its own settings: that compiles the solver loop with its kernels (the largest part) into numba's
on-disk cache.  :meth:`Warmup.wait`, called before the first such run, first compiles the rest
here (the signal kernels of those forms, every design's Jacobian kernels), then waits for the
child.  The runs themselves then load the cached code.

Numbers are unchanged: the cache holds the same machine code either process would compile, and
the comparison's runs are computed in the comparison's process.  A child that fails only costs
the compile it would have saved (the comparison compiles for itself); its output is kept in the
message.  With a warm cache nothing is started.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

WARM_T = 1e-4  # s: the child's integration (a few steps compile the whole loop)
# the design the child integrates when the plan has it: dVOC's kernels are the smallest, so the
# child's share (on the critical path) carries the least controller code and this process compiles
# the larger Jacobian kernels in its own share
WARM_FIRST = "dvoc"


def cache_is_cold() -> bool:
    """Whether numba's cache has no entry yet for the ``lc`` Rosenbrock entry (the largest
    compile).  Unknown (numba's private cache layout changed): treated as cold."""
    from .. import dae

    try:
        return not os.path.exists(dae._rodas4_dae._cache._cache_file._index_path)
    except AttributeError:
        return True


class Warmup:
    """A running warm-up child (see the module docstring)."""

    def __init__(self, proc: subprocess.Popen, forms: list, log):
        self.proc = proc
        self.forms = forms
        self.log = log
        self.t0 = time.perf_counter()

    def wait(self, local=None) -> bool:
        """Run ``local()`` (this process's share of the compiling), then wait for the child
        (once); True if the child compiled its share."""
        if self.proc is None:
            return True
        if local is not None:
            local()
        t = time.perf_counter()
        out, _ = self.proc.communicate()
        ok = self.proc.returncode == 0
        self.log(f"kernels for {', '.join('/'.join(f) for f in self.forms)} compiled in parallel "
                 f"({time.perf_counter() - self.t0:.1f} s; waited {time.perf_counter() - t:.1f} s)"
                 + ("" if ok else f"; the warm-up failed (exit {self.proc.returncode}), compiling "
                    f"here instead: {out.strip().splitlines()[-1:] if out else ''}"))
        self.proc = None
        return ok


def start(case_name: str, options: dict, designs: list[str], forms: list[tuple[str, str]],
          log=print, force: bool = False) -> Warmup | None:
    """Start a warm-up child for ``forms`` ((fidelity, network) pairs) of ``designs`` on the
    built-in case ``case_name`` (with ``options``) if numba's cache is cold (or ``force``);
    else None."""
    if not forms or not designs or not (force or cache_is_cold()):
        return None
    cmd = [sys.executable, "-m", "gridforming.compare.warmup", case_name, json.dumps(options),
           ",".join(designs), ",".join(f"{f}/{n}" for f, n in forms)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            stdin=subprocess.DEVNULL)
    log(f"compiling the kernels for {', '.join('/'.join(f) for f in forms)} in a second process "
        "(first run on this machine; cached afterwards)")
    return Warmup(proc, forms, log)


def _models(case, designs: list[str], forms: list[tuple[str, str]], every: bool):
    """(form, model) per form: its first design that supports it, or every one (``every``)."""
    from . import designs as dz
    from .runner import model_for

    for fid, net in forms:
        for key in designs:
            d = dz.design(key)
            if d.supports(fid, net):
                yield (fid, net), model_for(case, d, d.params(), fid, net)
                if not every:
                    break


def integrate_once(case, designs: list[str], forms: list[tuple[str, str]]) -> int:
    """The child's share: one short integration per form (the solver loop and its kernels)."""
    import numpy as np

    from ..routine.forms import make_form

    n = 0
    designs = sorted(designs, key=lambda k: k != WARM_FIRST)  # stable: the rest in plan order
    for (_, net), model in _models(case, designs, forms, every=False):
        form = make_form(model.system, model.solver, net)
        x = form.initial(None)
        form.integrate(0.0, WARM_T, x, np.array([WARM_T]), 0.0)
        n += 1
    return n


def compile_rest(case, designs: list[str], forms: list[tuple[str, str]]) -> None:
    """This process's share: the signal kernels of each form and every design's Jacobian
    kernels (compiled when a system's Jacobians are enabled)."""
    import numpy as np

    from ..routine.forms import make_form

    for (_, net), model in _models(case, designs, forms, every=True):
        model.system.enable_jacobians()
        form = make_form(model.system, model.solver, net)
        x = form.initial(None)
        form.signals(np.array([0.0]), x[None, :])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m gridforming.compare.warmup",
                                 description="compile a comparison's kernels (internal)")
    ap.add_argument("case")
    ap.add_argument("options", help="the case's build options as JSON")
    ap.add_argument("designs", help="design keys, comma-separated")
    ap.add_argument("forms", help="fidelity/network pairs, comma-separated")
    a = ap.parse_args(argv)
    from .matrix import CaseSpec

    forms = [tuple(f.split("/")) for f in a.forms.split(",") if f]
    case = CaseSpec(a.case, a.case, json.loads(a.options)).build()
    n = integrate_once(case, [d for d in a.designs.split(",") if d], forms)
    print(f"warm-up: {n} integrations")
    return 0


if __name__ == "__main__":
    sys.exit(main())
