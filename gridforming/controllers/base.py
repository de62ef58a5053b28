"""Controller contract (outer loops).

A controller is one module of this package plus one entry in the registry tuple ``_MODULES`` of
:mod:`gridforming.controllers`; nothing else in the platform names it.  The module defines:

Declarations

* ``NAME``: the registry key (e.g. ``"ph-lvoc"``), and a docstring citing the equations it
  implements (docs/model.md 3);
* ``PARAMS``: a tuple of :class:`Param` (name, unit, default, meaning, validation);
* ``STATES`` / ``STATE_UNITS``: the outer loop's states.  The first two are always its voltage
  (``v_d``, ``v_q``, pu): the port voltage at the ``ideal`` fidelity, the reference the inner
  loops track at ``lc``.  Further states (filters, relays) follow;
* ``NCOL`` and named columns ``C_*`` of its float parameter row (``NCOL <= inner.ICOL0``; the
  inner layer's columns follow).  Kernels read the row through these names, never by number;
* ``DRIVES`` (optional, default ``"voltage"``): what the outer law hands the inner layer at
  ``lc``: ``"voltage"`` (its voltage states are the reference of the cascaded voltage and
  current loops) or ``"dvdt"`` (its right-hand side is the desired capacitor dv/dt, realized by
  an auxiliary current loop; the capacitor voltage is then its own state, as in [15]).

Python hooks

* ``setup(case, idx, values, s_pu, v) -> rows`` (len(idx), NCOL): the rows of the converters
  ``idx`` sharing the user ``values`` (validated with :func:`validated`), given their dispatch
  powers ``s_pu`` (pu on the rating) and voltages ``v``;
* ``setpoint(row, *, P, Q, V, u) -> row``: the row after a set-point change (docs/model.md 5),
  ``u`` the voltage measured behind :func:`model_impedance`; :func:`reference_setpoint` makes the
  one that only writes the P, Q and V reference columns;
* optional ``needs_adjoint(row) -> bool`` (default False): the right-hand side needs the network
  gradient ``w`` (then ``cotangent`` is required);
* optional ``model_impedance(row, z_c) -> complex`` (default ``z_c``): the impedance behind
  which the controller measures ``u``;
* optional ``initial_states(rows, v, i) -> (n, len(STATES))``: the outer states at an
  equilibrium with outer voltage ``v`` and port current ``i`` (converter pu, arrays); default
  (:func:`default_initial_states`): the voltage, further states 0;
* optional ``filter_setup(rows, b_f) -> rows``: the rows once the ``lc`` filter susceptance
  ``b_f`` (pu) is known, for a law that uses the filter capacitance.

Compiled group kernels (``numba.njit(cache=True, nogil=True, error_model="numpy")``; the
compiled callers reach them by address through a system's kernel tables,
:mod:`.tables`, whose C calling convention cannot pass an exception on: hence numpy's
division semantics, inf/NaN instead of ZeroDivisionError) over the converters ``idx``
with state offsets ``off``, parameter rows
``P`` (one row per converter, all converters), port voltages ``v`` and currents ``i``:

* ``rhs(x, dx, idx, off, v, i, w, P)``: write dx of the controller's states;
* ``jac(x, idx, off, v, i, w, P, Fv, Fi, Fw, Gv, Gi)``: the 2x2 blocks of the voltage rows:
  dF/dv at fixed i, dF/di, and for adjoint controllers dF/dw, dg/dv, dg/di;
* ``energy(idx, v, i, P, out)``: the controller's storage function per converter (NaN if none);
* optional ``jac_extra(x, idx, off, v, i, P, Jxx, Jxi)``: with states beyond (v_d, v_q), the
  rows and columns of those states in the full blocks Jxx[k] (own states, at fixed port
  current; the 2x2 voltage block is already filled from ``jac``) and Jxi[k] (port current);
* optional ``cotangent(x, idx, off, v, i, P, g)``: for adjoint controllers, g_k = the gradient
  of its scalar function with respect to its own port current.

The port seen by the assembler is (v, i): v the converter voltage (a complex number from the
states at ``off``) and i the current leaving it, in pu on the converter's rating.  A controller
that needs the adjoint receives w = T^T g with T = d i / d v the Kron-reduced network map: the
gradient through the network of sum_k of its scalar function.  This is how the centralized
`network` gradient mode of PH Logistic-VOC is built without the assembler knowing about
Hamiltonians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from ..errors import InputError


@dataclass(frozen=True)
class Param:
    """A declared controller parameter."""

    name: str
    unit: str
    default: float | str | None
    doc: str
    check: str = "finite"  # "finite", ">0", ">=0", or "a|b|c" choices

    def validate(self, conv_name: str, value):
        if "|" in self.check:
            choices = self.check.split("|")
            if value not in choices:
                raise InputError(
                    f'converter "{conv_name}": {self.name} must be one of {choices}, got {value!r}'
                )
            return value
        try:
            x = float(value)
        except (TypeError, ValueError):
            raise InputError(
                f'converter "{conv_name}": {self.name} must be a number, got {value!r}'
            ) from None
        if not math.isfinite(x):
            raise InputError(f'converter "{conv_name}": {self.name} must be finite, got {x}')
        if self.check == ">0" and not x > 0:
            raise InputError(f'converter "{conv_name}": {self.name} must be > 0, got {x}')
        if self.check == ">=0" and not x >= 0:
            raise InputError(f'converter "{conv_name}": {self.name} must be >= 0, got {x}')
        return x


def validated(params: tuple[Param, ...], values: dict, conv_name: str) -> dict:
    """User values merged with the defaults, each checked by its :class:`Param`."""
    out = {}
    for p in params:
        val = values.get(p.name, p.default)
        out[p.name] = None if val is None else p.validate(conv_name, val)
    return out


def param_table(params: tuple[Param, ...]) -> str:
    """A text table of declared parameters (for --help and docs)."""
    rows = [f"  {p.name:<12} [{p.unit}] default {p.default!s:<10} {p.doc}" for p in params]
    return "\n".join(rows)


def reference_setpoint(c_p: int, c_q: int, c_v: int, doc: str):
    """A controller's ``setpoint`` that writes the given P, Q and V into the columns ``c_p``,
    ``c_q``, ``c_v`` of a copy of the row and leaves every other column (the gains) as it is
    (docs/model.md 5: a set-point change moves the references only).  ``u`` (the measured voltage
    behind the coupling impedance) is accepted for the common signature and not used.  ``doc``
    becomes its docstring."""

    def setpoint(row: np.ndarray, *, P=None, Q=None, V=None, u: complex = 0j) -> np.ndarray:
        r = row.copy()
        for col, val in ((c_p, P), (c_q, Q), (c_v, V)):
            if val is not None:
                r[col] = val
        return r

    setpoint.__doc__ = doc
    return setpoint


def default_initial_states(rows: np.ndarray, v: np.ndarray, i: np.ndarray, n_states: int) -> np.ndarray:
    """Outer states at an equilibrium: the voltage in columns 0, 1 and every further state 0."""
    x = np.zeros((len(rows), n_states))
    x[:, 0] = np.real(v)
    x[:, 1] = np.imag(v)
    return x


# default kernels for the optional parts of the contract
@nb.njit(cache=True, nogil=True, error_model="numpy")
def no_cotangent(x, idx, off, v, i, P, g):
    for n in range(len(idx)):
        g[idx[n]] = 0j


@nb.njit(cache=True, nogil=True, error_model="numpy")
def no_jac_extra(x, idx, off, v, i, P, Jxx, Jxi):
    pass


@nb.njit(cache=True, nogil=True, error_model="numpy")
def jac_unset(x, idx, off, v, i, w, P, Fv, Fi, Fw, Gv, Gi):
    """The Jacobian slot of a system whose Jacobians were not enabled (``System.enable_jacobians``):
    NaN blocks, so that a caller that forgot fails loudly instead of using stale values."""
    for n in range(len(idx)):
        kk = idx[n]
        Fv[kk] = np.nan
        Fi[kk] = np.nan


#: the kernels of the contract's optional parts, for a controller that does not define them
OPTIONAL_DEFAULTS = {"cotangent": no_cotangent, "jac_extra": no_jac_extra}
