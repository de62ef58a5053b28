"""Controller registry.

Adding a controller: write its module (contract in :mod:`.base`) and add it to ``_MODULES``
below; no other file changes.  A module's code is its position in ``_MODULES``.  The compiled
callers reach a controller's kernels by address, through tables indexed by code
(:func:`kernel_table`, :mod:`.tables`) that each system builds from the codes it uses.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from . import droop, dvoc, ph15, ph_lvoc, tables
from .base import OPTIONAL_DEFAULTS, Param, default_initial_states, param_table

_MODULES = (ph_lvoc, dvoc, ph15, droop)  # the registry: code = position
CONTROLLERS = {m.NAME: m for m in _MODULES}
CODES = {m.NAME: c for c, m in enumerate(_MODULES)}


def get(name: str):
    """The controller module registered as ``name``."""
    try:
        return CONTROLLERS[name]
    except KeyError:
        raise InputError(
            f'unknown controller "{name}" (known: {", ".join(sorted(CONTROLLERS))})'
        ) from None


# --- hooks with the contract's defaults ---------------------------------------------------------

def drives(m) -> str:
    """What the outer law hands the inner layer at ``lc``: "voltage" or "dvdt" (:mod:`.base`)."""
    return getattr(m, "DRIVES", "voltage")


def needs_adjoint(m, row: np.ndarray) -> bool:
    f = getattr(m, "needs_adjoint", None)
    return bool(f(row)) if f is not None else False


def model_impedance(m, row: np.ndarray, z_c: complex) -> complex:
    f = getattr(m, "model_impedance", None)
    return complex(f(row, z_c)) if f is not None else complex(z_c)


def initial_states(m, rows: np.ndarray, v: np.ndarray, i: np.ndarray) -> np.ndarray:
    """(n, len(m.STATES)) outer states at the equilibria (v, i) of the converters with ``rows``."""
    f = getattr(m, "initial_states", None)
    if f is None:
        return default_initial_states(rows, v, i, len(m.STATES))
    return np.asarray(f(rows, v, i), float).reshape(len(rows), len(m.STATES))


def filter_setup(m, rows: np.ndarray, b_f: np.ndarray) -> np.ndarray:
    f = getattr(m, "filter_setup", None)
    return rows if f is None else f(rows, b_f)


# --- kernel tables (tables.py): the registry's kernels as addresses for the compiled callers ---

def _kernel_of(kind: str, code: int):
    """The ``kind`` kernel of the controller with ``code`` (the contract's default if optional)."""
    m = _MODULES[code]
    k = getattr(m, kind, OPTIONAL_DEFAULTS.get(kind))
    if k is None:
        raise TypeError(f"controller module {m.__name__} has no kernel {kind!r}")
    return k


tables.bind(_kernel_of, len(_MODULES))
kernel_table = tables.kernel_table


__all__ = ["CONTROLLERS", "CODES", "get", "Param", "param_table", "drives", "needs_adjoint",
           "model_impedance", "initial_states", "filter_setup", "kernel_table"]
