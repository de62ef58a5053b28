"""Kernel tables: the controllers' compiled kernels reached by address from compiled callers.

The callers (solver entries, the assembler's loops in :mod:`..converter` and :mod:`..system`)
are compiled and cached once for every controller.  A system hands them, with its arrays, one
table per kernel kind: an int64 array indexed by controller code holding the address of each
kernel's C wrapper (numba compiles one for every function), and a caller calls a group's kernel
with :func:`call_rhs` and friends.  So no controller's code is compiled into the callers, a run
compiles the kernels of the controllers it uses only (each once; numba's cache keeps them), and a
new controller compiles nothing but its own kernels.

Why addresses and intrinsics: numba cannot cache a function that receives another compiled
function; its first-class function values can be cached but cost about 5 us per value and call
to unbox (a Python call and a pickle load each).  An address is an int64 array element.

The C wrapper cannot pass an exception on: the kernels use numpy's error model (a division by
zero gives inf or NaN, which the solvers report as a non-finite state).  Addresses belong to the
process that compiled them: a table is built by the process that uses it, never pickled.
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from .base import jac_unset, no_cotangent, no_jac_extra

_F1, _F2, _F3 = (types.Array(types.float64, d, "A") for d in (1, 2, 3))
_I1 = types.Array(types.int64, 1, "A")
_C1 = types.Array(types.complex128, 1, "A")
#: the contract's kernel signatures (:mod:`.base`); C-contiguous arrays convert to them at a call
SIGNATURES = {
    "rhs": types.void(_F1, _F1, _I1, _I1, _C1, _C1, _C1, _F2),
    "cotangent": types.void(_F1, _I1, _I1, _C1, _C1, _F2, _C1),
    "jac": types.void(_F1, _I1, _I1, _C1, _C1, _C1, _F2, _F3, _F3, _F3, _F3, _F3),
    "jac_extra": types.void(_F1, _I1, _I1, _C1, _C1, _F2, _F3, _F3),
    "energy": types.void(_I1, _C1, _C1, _F2, _F1),
}
#: a kind's kernel for every slot of a system that does not use that kind (yet)
UNSET = {"cotangent": no_cotangent, "jac": jac_unset, "jac_extra": no_jac_extra}

_REG: dict = {}  # kernel_of(kind, code) and the registry size, bound by the registry
_ADDRESS: dict = {}  # (kind, dispatcher) -> address
_KERNEL_AT: dict = {}  # address -> dispatcher


def bind(kernel_of, n_codes: int) -> None:
    """Called once by the registry: how to find a controller's kernel, and how many codes."""
    _REG["of"] = kernel_of
    _REG["n"] = n_codes


def address(kind: str, dispatcher) -> int:
    """The address of ``dispatcher``'s C wrapper for the ``kind`` signature (compiled, or loaded
    from numba's cache, on first use)."""
    key = (kind, dispatcher)
    addr = _ADDRESS.get(key)
    if addr is None:
        cres = dispatcher.get_compile_result(SIGNATURES[kind])
        addr = int(cres.library.get_pointer_to_function(cres.fndesc.llvm_cfunc_wrapper_name))
        _ADDRESS[key] = addr
        _KERNEL_AT[addr] = dispatcher
    return addr


def kernel_table(kind: str, codes, unset: bool = False) -> np.ndarray:
    """The ``kind`` kernels' addresses indexed by controller code (one slot per registered
    controller): the controllers in ``codes`` at their own slots, every other slot holding one of
    those (never called: a system calls the codes it has only), so nothing else is compiled.
    ``unset``: every slot the kind's :data:`UNSET` kernel instead (the NaN-writing
    :func:`.base.jac_unset` until a Jacobian is needed)."""
    if kind not in SIGNATURES:
        raise ValueError(f"unknown kernel kind {kind!r} (known: {', '.join(SIGNATURES)})")
    n = _REG["n"]
    if unset:
        return np.full(n, address(kind, UNSET[kind]), np.int64)
    used = sorted({int(c) for c in codes}) or [0]
    own = {c: address(kind, _REG["of"](kind, c)) for c in used}
    return np.array([own.get(c, own[used[0]]) for c in range(n)], np.int64)


def kernels_in(table: np.ndarray) -> set:
    """The compiled kernels (dispatchers) a table points to."""
    return {_KERNEL_AT[int(a)] for a in table}


def _caller(kind: str):
    """An intrinsic ``call(addr, *args)``: call the ``kind`` kernel at ``addr`` with ``args``
    (converted to the kind's signature; its arity is checked at compile time)."""
    sig = SIGNATURES[kind]

    @intrinsic
    def call(typingctx, addr, *args):
        if not isinstance(addr, types.Integer) or len(args) != len(sig.args):
            return None
        star = types.StarArgTuple.from_types(args)

        def codegen(context, builder, signature, llargs):
            fnty = ir.FunctionType(context.get_value_type(sig.return_type),
                                   [context.get_value_type(t) for t in sig.args])
            fn = builder.inttoptr(llargs[0], fnty.as_pointer())
            vals = cgutils.unpack_tuple(builder, llargs[1], len(args))
            builder.call(fn, [context.cast(builder, v, a, t) for v, a, t in zip(vals, args, sig.args)])
            return context.get_dummy_value()

        return types.void(addr, star), codegen

    call.__name__ = f"call_{kind}"
    return call


call_rhs = _caller("rhs")
call_cotangent = _caller("cotangent")
call_jac = _caller("jac")
call_jac_extra = _caller("jac_extra")
call_energy = _caller("energy")
