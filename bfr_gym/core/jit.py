"""Compilation helpers: the one numba decorator of the package and owner-less array views."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol, TypeVar, cast

import numba
import numpy as np
from numba.core import types
from numba.extending import intrinsic
from numpy.typing import NDArray

_Function = TypeVar("_Function", bound=Callable[..., Any])
_Array = TypeVar("_Array", bound=NDArray[Any])


def jit(function: _Function) -> _Function:
    """Compile with numba (cached on disk next to the module); keeps the signature for type checkers."""
    return cast(_Function, numba.njit(cache=True, error_model="numpy")(function))


def jit_nogil(function: _Function) -> _Function:
    """:func:`jit` releasing Python's lock while it runs, so that Python threads can run it side by side: for entry
    points whose work (their own and the C functions they call) touches no Python object."""
    return cast(_Function, numba.njit(cache=True, error_model="numpy", nogil=True)(function))


def jit_parallel(function: _Function) -> _Function:
    """:func:`jit` with numba's parallel loops (``numba.prange`` runs on numba's threads): for kernels over many
    independent items, such as the envs of a vector env."""
    return cast(_Function, numba.njit(cache=True, error_model="numpy", parallel=True)(function))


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


def _layout(value: Any) -> Any:
    """What decides an argument's numba type, cheaply: dtype, dimensions and layout of arrays, recursively."""
    if isinstance(value, np.ndarray):
        return value.dtype.char, value.ndim, value.flags.c_contiguous, value.flags.writeable
    if isinstance(value, tuple):
        return type(value), tuple(_layout(item) for item in value)
    return type(value)


class Specialised:
    """A compiled function called without numba's type dispatch, which for nested named tuples of arrays costs
    more than a short kernel (about 15 us for the control loop's inputs, against 2 to 8 us for the call itself).

    The overload is resolved from the arguments' numba types on the first call, and again when the argument at
    ``key`` (the named inputs) is another object whose arrays differ in dtype, dimensions or layout; the other
    arguments must keep their types from call to call.
    """

    def __init__(self, dispatcher: Any, key: int) -> None:
        self._dispatcher, self._key = dispatcher, key
        self._entry: Callable[..., Any] | None = None
        self._keyed: object = None
        self._layout: Any = None

    def __reduce__(self) -> tuple[Any, ...]:
        return Specialised, (self._dispatcher, self._key)  # the resolved entry point does not pickle

    def __call__(self, *args: Any) -> Any:
        keyed = args[self._key]
        if keyed is not self._keyed:
            layout = _layout(keyed)
            if self._entry is None or layout != self._layout:
                types_ = tuple(numba.typeof(a) for a in args)  # type: ignore[no-untyped-call]
                self._entry, self._layout = self._dispatcher.compile(types_), layout
            self._keyed = keyed
        assert self._entry is not None
        return self._entry(*args)
