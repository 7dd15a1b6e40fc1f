"""Compilation helpers: the one numba decorator of the package and owner-less array views."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol, TypeVar, cast

import numba
from numba.core import types
from numba.extending import intrinsic
from numpy.typing import NDArray

_Function = TypeVar("_Function", bound=Callable[..., Any])
_Array = TypeVar("_Array", bound=NDArray[Any])


def jit(function: _Function) -> _Function:
    """Compile with numba (cached on disk next to the module); keeps the signature for type checkers."""
    return cast(_Function, numba.njit(cache=True, error_model="numpy")(function))


class _Borrow(Protocol):
    def __call__(self, array: _Array) -> _Array: ...


def _borrowed_typing(typingctx: Any, array: Any) -> Any:
    """``borrowed(array)``: ``array`` without its memory owner, for use while the caller holds the original.

    Each view numba makes of an owned array (a slice, a row, a reshape) increments and later decrements the
    owner's reference count with atomic instructions; the control step makes about a hundred views of its
    scratch array, and those atomics took a third of its time (perf, on this machine). Views of a borrowed
    array carry no owner, so they count nothing.

    Rules: a kernel borrows its inputs once, into new names, and passes the borrowed arrays down; only
    inputs and scratch are borrowed, never an output the caller reads back (a slice assignment into a
    borrowed output argument was lost in testing); none is ever returned to Python.
    """
    if not isinstance(array, types.Array):
        return None

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        result = context.make_array(array)(context, builder, value=args[0])  # a copy of the array's struct
        result.meminfo = result.meminfo.type(None)  # an LLVM type called with None is its null constant
        result.parent = result.parent.type(None)
        return result._getvalue()

    return array(array), codegen


#: Compiled code only (numba intrinsic); see :func:`_borrowed_typing`.
borrowed = cast(_Borrow, intrinsic(_borrowed_typing))
