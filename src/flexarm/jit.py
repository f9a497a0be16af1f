"""The one decorator of flexarm's compiled blocks.

Every block of the closed loop (plant, sensors, faults, motor loop, tip laws, payload
estimator, supervisor, measurement guard) is written once, as a function of explicit
arrays decorated with :data:`jit`: ``numba.njit`` with the compilation cached on disk
(``__pycache__`` beside each module) and numpy's floating-point error model (a division
by zero gives ``inf``/``NaN`` as in numpy, never an exception).

``NUMBA_DISABLE_JIT=1`` in the environment turns every block back into the plain
Python function it is written as (for debugging and coverage); results are the same to
rounding.

The on-disk cache is keyed by **all** of flexarm's sources. numba itself keys a cached
function by its own file only, but a kernel compiled into another (a block called or
inlined by a controller's step, a layout constant) is frozen into the caller's cache:
after an edit of ``guard.py`` the cached ``minimum_phase_step`` would still run the old
guard. :func:`_stamp` (a hash of every ``.py`` file of the package, computed once at
import) replaces numba's per-file stamp for flexarm's functions, so any edit recompiles
every kernel once.
"""

from __future__ import annotations

import functools
import hashlib
import os
import types

import numba
import numpy as np
from numba.core import caching
from numba.core import types as nbtypes
from numba.experimental.function_type import _get_wrapper_address

__all__ = ["jit", "inline", "interpreted", "first_class", "Layout", "pack", "part", "view",
           "Block"]

_PACKAGE = os.path.dirname(os.path.abspath(__file__))


def _stamp(package: str = _PACKAGE) -> str:
    """SHA-256 of the Python sources below ``package`` (paths and contents)."""
    digest = hashlib.sha256()
    for root, dirs, files in os.walk(package):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        for name in sorted(files):
            if name.endswith(".py"):
                path = os.path.join(root, name)
                digest.update(os.path.relpath(path, package).encode())
                with open(path, "rb") as source:
                    digest.update(source.read())
    return digest.hexdigest()


_STAMP = _stamp()


class _PackageStamp:
    """Locator mixin: flexarm's functions only, stamped with the whole package."""

    @classmethod
    def from_function(cls, py_func, py_file):
        if not os.path.abspath(py_file).startswith(_PACKAGE + os.sep):
            return None
        return super().from_function(py_func, py_file)

    def get_source_stamp(self):
        return _STAMP


def _stamped(locator: type) -> type:
    return type(f"Flexarm{locator.__name__}", (_PackageStamp, locator), {})


# numba tries the locators in order: the same three file-backed ones, stamped, first
caching.CacheImpl._locator_classes[:0] = [
    _stamped(caching.UserProvidedCacheLocator), _stamped(caching.InTreeCacheLocator),
    _stamped(caching.UserWideCacheLocator)]

_load_index = caching.IndexDataCacheFile._load_index


def _load_index_or_forget(self):
    """numba's index of a cached function, or ``{}`` (stale: recompile) when it cannot be
    unpickled. An index names the types of its signatures by module and attribute, and
    numba unpickles it before it compares the stamp: after a type moves (flexarm's
    ``Work`` from ``sim/plant.py`` to ``sim/plant_interval.py``) a checkout whose
    ``__pycache__`` predates the move raised ``AttributeError`` on every cached kernel
    that takes it, instead of recompiling."""
    try:
        return _load_index(self)
    except (AttributeError, ImportError):
        return {}


caching.IndexDataCacheFile._load_index = _load_index_or_forget

#: ``numba.njit(cache=True, error_model="numpy")``.
jit = numba.njit(cache=True, error_model="numpy")
#: The same, inlined into its callers (numba IR inlining): for the few-line helpers on
#: every sample's path, whose call would cost more than their work.
inline = numba.njit(cache=True, error_model="numpy", inline="always")


@functools.cache
def interpreted(block):
    """``block`` as the plain Python function it is written as, the blocks it calls too
    (one level: their Python functions replace the compiled ones in its namespace).

    For the few blocks only a Python method calls, once, outside every loop — the
    resets of :meth:`Block.reset`-style methods. Their first compiled call in a process
    loads numba's machine code (0.2 s, which a design that never steps, such as
    ``flexarm design``, would pay for nothing); interpreted, the same source gives the
    same values (tests/test_design_imports.py). Not for a block called on every
    sample: there the compiled code is the point."""
    function = getattr(block, "py_func", block)
    namespace = {name: getattr(value, "py_func", value)
                 for name, value in function.__globals__.items()}
    return types.FunctionType(function.__code__, namespace, function.__name__,
                              function.__defaults__, function.__closure__)


class _FirstClass(nbtypes.WrapperAddressProtocol):
    """A compiled function, compiled for one signature, as a value compiled code takes
    (numba's wrapper address protocol): typed ``FunctionType(signature)``, so a compiled
    function that takes it is compiled, and cached, once for every function of that
    signature; it calls it through its address."""

    def __init__(self, function, signature) -> None:
        self.function, self._signature = function, signature

    def __wrapper_address__(self) -> int:
        return _get_wrapper_address(self.function, self._signature)

    def signature(self):
        return self._signature

    def __call__(self, *args):
        return self.function(*args)


@functools.cache
def first_class(function, signature):
    """``function`` (a :data:`jit` block) as a first-class function of ``signature``
    (``numba.types`` of its arguments and result): a value a compiled function may take
    as an argument and call, whichever function it is — a dispatch open to blocks defined
    anywhere, with one compilation of the caller, kept in the on-disk cache.

    ``function`` is compiled for ``signature``'s arguments here; a :class:`TypeError` if
    its result is not of ``signature``'s type (called through its address, it must be).
    With ``NUMBA_DISABLE_JIT=1``, ``function`` itself."""
    if not isinstance(function, numba.core.registry.CPUDispatcher):
        return function
    function.compile(signature.args)
    result = function.overloads[tuple(signature.args)].signature.return_type
    if nbtypes.unliteral(result) != signature.return_type:  # a literal is its type's data
        raise TypeError(f"{function.__name__}: returns {result}, expected "
                        f"{signature.return_type} (signature {signature})")
    return _FirstClass(function, signature)


# ---------------------------------------------------------------------------------------
# the calling convention: a block's design and state are packed 1-D float arrays
# ---------------------------------------------------------------------------------------
def pack(*parts) -> tuple[np.ndarray, list[np.ndarray]]:
    """One float64 array holding ``parts`` (1-D arrays, copied), and views of each.

    The array starts with a header of ``(start, stop)`` pairs, so that a compiled block
    finds part ``i`` with :func:`part` (a view, no copy). A packed array may itself be a
    part of another (its header is relative to itself). Packing a controller's blocks
    into one design and one state array lets ``step()`` cross from Python into compiled
    code with three arrays, whatever the number of blocks.
    """
    arrays = [np.ascontiguousarray(p, dtype=float).ravel() for p in parts]
    header = 2 * len(arrays)
    out = np.empty(header + sum(a.size for a in arrays))
    views = []
    start = header
    for i, a in enumerate(arrays):
        stop = start + a.size
        out[2 * i], out[2 * i + 1] = start, stop
        out[start:stop] = a
        views.append(out[start:stop])
        start = stop
    return out, views


class Layout:
    """The named slots of one array, declared once: a block's scalars, or the parts of a
    packed array (:func:`pack`).

    ``Layout("A B C")`` names slots 0, 1, 2; ``after=prefix`` starts them where
    ``prefix`` stops (a controller's own parts after the prefix every controller shares);
    ``tail="H"`` names the start of a run of values whose length is known only when the
    array is made (``n`` coefficients, the channels). Iterating gives the indices — plain
    ints, to be unpacked into the module's constants, which numba freezes into the
    kernels: ``A, B, C = LAYOUT`` (tests/test_layouts.py checks every such unpacking
    against the names). :meth:`zeros` makes the array, :meth:`pack` packs the parts in
    their declared order.
    """

    def __init__(self, names: str, *, after: Layout | None = None, tail: str | None = None):
        if after is not None and after.tail is not None:
            raise ValueError(f"after: {after} ends in a tail of unknown length")
        self.names = tuple(names.split())
        self.tail = tail
        self.start = 0 if after is None else after.stop
        self.stop = self.start + len(self.names)

    def __iter__(self):
        yield from range(self.start, self.stop)
        if self.tail is not None:
            yield self.stop

    def __repr__(self) -> str:
        tail = "" if self.tail is None else f", tail {self.tail}"
        return f"Layout({' '.join(self.names)!r}, slots {self.start}-{self.stop - 1}{tail})"

    @property
    def fields(self) -> dict[str, int]:
        """Every name (the tail's too) and its index."""
        names = self.names if self.tail is None else (*self.names, self.tail)
        return dict(zip(names, self))

    def zeros(self, tail: int = 0) -> np.ndarray:
        """The array: zeros in every slot up to :attr:`stop`, then ``tail`` more."""
        return np.zeros(self.stop + tail)

    def pack(self, parts: dict) -> np.ndarray:
        """:func:`pack` of ``parts`` (``{index: 1-D array}``, every index from 0 to
        :attr:`stop`, the prefix's too) in the order of their indices; a
        :class:`ValueError` naming the missing or unknown slots otherwise."""
        return pack(*ordered_parts(parts, self.stop))[0]


def ordered_parts(parts: dict, count: int) -> list:
    """The values of ``parts`` (``{index: array}``) by index, which must be exactly
    ``0 … count − 1``."""
    if sorted(parts) != list(range(count)):
        missing = sorted(set(range(count)) - set(parts))
        unknown = sorted(set(parts) - set(range(count)))
        raise ValueError(f"parts: expected the slots 0-{count - 1}, missing {missing}, "
                         f"unknown {unknown}")
    return [parts[i] for i in range(count)]


@inline
def part(a, i):
    """Part ``i`` of an array made by :func:`pack` (a view)."""
    return a[int(a[2 * i]):int(a[2 * i + 1])]


class Block:
    """The Python face of a compiled block: its frozen design ``parameters`` and its
    mutable ``state``, two float arrays the block's kernels take."""

    parameters: np.ndarray
    state: np.ndarray

    def bind(self, parameters: np.ndarray, state: np.ndarray) -> None:
        """Hold the design and state in the given arrays (views of a controller's packed
        arrays, which already hold the values)."""
        self.parameters, self.state = parameters, state


def view(a: np.ndarray, i: int) -> np.ndarray:
    """:func:`part` from Python: part ``i`` of a packed array, as a view."""
    return a[int(a[2 * i]):int(a[2 * i + 1])]
