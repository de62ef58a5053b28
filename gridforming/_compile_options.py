"""Compile options for this package's own compiled functions: LLVM's loop vectorizer off.

The loop vectorizer is most of LLVM's work on the package's kernels and buys nothing
measurable at run time: their loops are short, go through index arrays, or are reductions it
may not reorder.  Measured on the 2-core machine, each in a fresh cache (``studies/bench_startup.py``
for the compile figures):

* the first ``ph-lvoc``/``ideal`` run spends 40 s compiling instead of 65 s, the first ``lc``
  run 93 s instead of 128 s (the Rodas4 core alone, on a trivial problem, 11.5 s instead of 28 s);
* run time unchanged within noise: an ideal fleet scenario 6.5 ms (6.7 ms vectorized), an ``lc``
  bus-fault run 69 ms (68 ms);
* results bit-identical: without fast-math flags the vectorizer never reassociates
  floating-point operations (``tests/test_startup.py`` compares runs compiled both ways).

Other code in the same process keeps numba's defaults: the option is switched only while a
function of this package compiles (numba's ``numba:compile`` event; the functions it compiles
along the way, e.g. numba's own array helpers, are compiled with it) and restored afterwards.
``GRIDFORMING_LOOP_VECTORIZE=1`` keeps the vectorizer on for this package too.
"""

from __future__ import annotations

import os

from numba.core import config, event

_PACKAGES = ("gridforming", "gridforming_networks", "gridforming_studies")


class _PackageCompileOptions(event.Listener):
    """Sets ``config.LOOP_VECTORIZE = False`` for the outermost compile of a package function.

    numba compiles under one global lock, so compile events never interleave across threads;
    a stack pairs every end with its start (nested compiles of other functions pass through)."""

    def __init__(self):
        self.stack: list[bool] = []
        self.saved = None

    def on_start(self, ev):
        switch = not any(self.stack) and _ours(ev)
        if switch:
            self.saved = config.LOOP_VECTORIZE
            config.LOOP_VECTORIZE = False
        self.stack.append(switch)

    def on_end(self, ev):
        if self.stack and self.stack.pop():
            config.LOOP_VECTORIZE = self.saved


def _ours(ev) -> bool:
    disp = (ev.data or {}).get("dispatcher")
    mod = getattr(getattr(disp, "py_func", None), "__module__", None) or ""
    return mod.split(".")[0] in _PACKAGES


LISTENER = _PackageCompileOptions()


def install() -> None:
    """Register the listener once per process (unless GRIDFORMING_LOOP_VECTORIZE=1)."""
    if os.environ.get("GRIDFORMING_LOOP_VECTORIZE", "0") == "1":
        return
    if LISTENER not in event._registered.get("numba:compile", []):
        event.register("numba:compile", LISTENER)
