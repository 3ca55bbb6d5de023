"""Kernels compiled twice: numba-parallel for large foams, serial for small ones.

A parallel region costs a few microseconds to start (far more when the cores are busy), which
dominates for a few hundred bubbles; below ``PARALLEL_MIN`` bubbles the serial build runs instead.
Both are cached on disk (``cache=True``).

The serial build is compiled without reference counting (``_nrt=False``, as the renderer's
kernels are) unless the kernel allocates (``@kernel(allocates=True)``; a kernel that allocates
without saying so fails to compile, naming the allocation). In a serial loop numba counted the
references of an inlined helper's array arguments every iteration, unpruned:
``forces.stiffest`` over 1,000 bubbles took 27 us with them and 3.8 us without, and a step of
``slide`` (700 bubbles) 0.89 x the time without, the same positions bit for bit
(docs/performance.md). The parallel build's outlined loop bodies do not pay it.
"""

from __future__ import annotations

import functools
import os
import types

import numba as nb

PARALLEL_MIN = int(os.environ.get("FOAMLAB_PARALLEL_MIN", "2000"))


class Kernel:
    """``k(*args)`` runs the parallel build when ``len(args[0]) >= PARALLEL_MIN``, else the serial one."""

    def __init__(self, fn, allocates: bool = False, **opts):
        self.__doc__ = fn.__doc__
        self.__name__ = fn.__name__
        self.par = nb.njit(cache=True, parallel=True, **opts)(fn)
        twin = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__ + "_serial",
                                  fn.__defaults__, fn.__closure__)
        twin.__qualname__ = fn.__qualname__ + "_serial"
        twin.__module__ = fn.__module__
        self.ser = nb.njit(cache=True, **(opts if allocates else dict(opts, _nrt=False)))(twin)

    def __call__(self, *args):
        return (self.par if len(args[0]) >= PARALLEL_MIN else self.ser)(*args)


def runs(n: int) -> int:
    """How many runs of rows a kernel that splits its rows over threads (per-run buffers, counts)
    should use for ``n`` rows: one per thread where :class:`Kernel` runs the parallel build, else
    one."""
    return nb.get_num_threads() if n >= PARALLEL_MIN else 1


@nb.njit(cache=True, inline="always")
def run_length(n, chunks):
    """Rows in each of ``chunks`` runs of ``n`` rows (the last may hold fewer; at least 1): the
    split that kernels sharing per-run work must agree on (``neighbours.cross_pairs`` and
    ``forces.repulsion_owned``)."""
    return max(1, (n + chunks - 1) // chunks)


def kernel(fn=None, allocates: bool = False, **opts):
    """Decorator: a :class:`Kernel` (parallel and serial builds) of ``fn``; ``allocates``: the
    kernel creates arrays (its serial build keeps numba's reference counting, see above)."""
    if fn is None:
        return lambda f: Kernel(f, allocates, **opts)
    return Kernel(fn, allocates, **opts)


def specialised(make, allocates: bool = False, **opts):
    """Kernels built for each combination of compile-time flags: ``make(*flags)`` returns the
    function to compile for those flags, holding them in its closure, so numba folds the branches
    on them (a test the pair loop would otherwise make every pair) and caches each combination on
    its own (numba's cache key includes a closure's values). Returns ``build(*flags)``, the
    :class:`Kernel` of that combination, built when it is first asked for."""

    @functools.lru_cache(maxsize=None)
    def build(*flags):
        return Kernel(make(*flags), allocates, **opts)

    return build
