"""Controller registry.

Adding a controller: write its module (contract in :mod:`.base`), then add
one line to ``_MODULES`` below and one branch to each ``dispatch_*``
function (``dispatch_jac_extra`` only for controllers with states beyond
v_d, v_q) (the compiled switch on the controller code; numba cannot call a
function chosen from a runtime table without recompiling per table).
"""

from __future__ import annotations

import numba as nb

from ..errors import InputError
from . import dvoc, ph15, ph_lvoc
from .base import Param, param_table

_MODULES = (ph_lvoc, dvoc, ph15)  # the registry: code = position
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


@nb.njit(cache=True, nogil=True, inline="always")
def dispatch_rhs(code, x, dx, idx, off, v, i, w, P):
    if code == 0:
        ph_lvoc.rhs(x, dx, idx, off, v, i, w, P)
    elif code == 1:
        dvoc.rhs(x, dx, idx, off, v, i, w, P)
    elif code == 2:
        ph15.rhs(x, dx, idx, off, v, i, w, P)


@nb.njit(cache=True, nogil=True)
def dispatch_cotangent(code, x, idx, off, v, i, P, g):
    if code == 0:
        ph_lvoc.cotangent(x, idx, off, v, i, P, g)
    elif code == 1:
        dvoc.cotangent(x, idx, off, v, i, P, g)
    elif code == 2:
        ph15.cotangent(x, idx, off, v, i, P, g)


@nb.njit(cache=True, nogil=True)
def dispatch_jac(code, x, idx, off, v, i, w, P, Fv, Fi, Fw, Gv, Gi):
    if code == 0:
        ph_lvoc.jac(x, idx, off, v, i, w, P, Fv, Fi, Fw, Gv, Gi)
    elif code == 1:
        dvoc.jac(x, idx, off, v, i, w, P, Fv, Fi, Fw, Gv, Gi)
    elif code == 2:
        ph15.jac(x, idx, off, v, i, w, P, Fv, Fi, Fw, Gv, Gi)


@nb.njit(cache=True, nogil=True)
def dispatch_jac_extra(code, x, idx, off, v, i, P, Jxx, Jxi):
    """Blocks of states beyond (v_d, v_q): Jxx[k] (own states), Jxi[k] (port current)."""
    if code == 2:
        ph15.jac_extra(x, idx, off, v, i, P, Jxx, Jxi)


@nb.njit(cache=True, nogil=True)
def dispatch_energy(code, idx, v, i, P, out):
    if code == 0:
        ph_lvoc.energy(idx, v, i, P, out)
    elif code == 1:
        dvoc.energy(idx, v, i, P, out)
    elif code == 2:
        ph15.energy(idx, v, i, P, out)


__all__ = ["CONTROLLERS", "CODES", "get", "Param", "param_table"]
