"""numba options shared by the compiled modules.

``INTERNAL``: for functions called from compiled code only.  numba builds two wrappers for every
compiled function by default, one callable from Python (it unboxes every argument) and one with
the C calling convention; for a function of the system's argument tuples (tens of arrays and the
kernel tables) they cost about 2 s of compiling each, on every first run.  Functions with these
options cannot be called from Python: a Python caller uses a thin compiled twin.
"""

INTERNAL = dict(cache=True, nogil=True, no_cpython_wrapper=True, no_cfunc_wrapper=True)
