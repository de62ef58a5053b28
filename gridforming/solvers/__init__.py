"""Solvers: small objects with the contract of :mod:`.base`."""

from __future__ import annotations

from ..errors import InputError
from .base import Problem, SegmentResult, Solver
from .dopri5 import Dopri5
from .rosenbrock import Rodas4, Ros34pw2
from .scipy_ivp import ScipySolver

SOLVERS = ("dopri5", "rodas4", "ros34pw2", "bdf", "radau", "rk45", "lsoda")


def make_solver(name: str, rtol: float, atol: float, **options) -> Solver:
    """Solver by name: dopri5, rodas4 (compiled; rodas4 integrates the DAE form with the sparse
    Jacobian) or scipy's bdf, radau, rk45, lsoda."""
    key = name.lower()
    if key == "dopri5":
        return Dopri5(rtol, atol, **options)
    if key == "rodas4":
        return Rodas4(rtol, atol, **options)
    if key == "ros34pw2":
        return Ros34pw2(rtol, atol, **options)
    if key in ("bdf", "radau", "rk45", "lsoda"):
        return ScipySolver({"bdf": "BDF", "radau": "Radau", "rk45": "RK45", "lsoda": "LSODA"}[key],
                           rtol, atol, **options)
    raise InputError(f'unknown solver "{name}" (known: {", ".join(SOLVERS)})')


__all__ = ["Problem", "SegmentResult", "Solver", "Dopri5", "Rodas4", "Ros34pw2", "ScipySolver", "make_solver",
           "SOLVERS"]
