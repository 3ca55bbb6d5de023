"""Kernels compiled twice: numba-parallel for large foams, serial for small ones.

A parallel region costs a few microseconds to start (far more when the cores are busy), which
dominates for a few hundred bubbles; below ``PARALLEL_MIN`` bubbles the serial build runs instead.
Both are cached on disk (``cache=True``).
"""

from __future__ import annotations

import os
import types

import numba as nb

PARALLEL_MIN = int(os.environ.get("FOAMLAB_PARALLEL_MIN", "2000"))


class Kernel:
    """``k(*args)`` runs the parallel build when ``len(args[0]) >= PARALLEL_MIN``, else the serial one."""

    def __init__(self, fn, **opts):
        self.__doc__ = fn.__doc__
        self.__name__ = fn.__name__
        self.par = nb.njit(cache=True, parallel=True, **opts)(fn)
        twin = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__ + "_serial",
                                  fn.__defaults__, fn.__closure__)
        twin.__qualname__ = fn.__qualname__ + "_serial"
        twin.__module__ = fn.__module__
        self.ser = nb.njit(cache=True, **opts)(twin)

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


def kernel(fn=None, **opts):
    """Decorator: a :class:`Kernel` (parallel and serial builds) of ``fn``."""
    if fn is None:
        return lambda f: Kernel(f, **opts)
    return Kernel(fn, **opts)
