"""Keep freed work arrays in the process instead of handing them back to the kernel (glibc only).

A step allocates and frees arrays of a few hundred kilobytes (contact tables, solver vectors,
integrator stages): numpy's and numba's own arrays, through ``malloc``. glibc serves blocks over its
mmap threshold (128 KiB, then adjusted as blocks are freed) with fresh ``mmap`` pages and trims the
top of its heap when more than twice that is free, so the next step faults every page in again. On
this project's machine a minor page fault costs about 2 microseconds (a VM): 250 to 360 of them a
step at N = 10,000, a quarter to a third of a ``draft`` step (docs/performance.md).

:func:`keep_freed_memory` raises both thresholds once (``mallopt``): blocks up to 32 MiB come from
the heap and up to 256 MiB of free heap stay mapped. The process's resident size then stays at its
peak rather than falling after a large foam is dropped; the peak itself does not change. Set
``FOAMLAB_MALLOC=default`` to leave glibc's settings alone.
"""

from __future__ import annotations

import ctypes
import os
import sys

M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD = 32 * 1024 * 1024   # glibc's upper limit for this setting on 64-bit
TRIM_THRESHOLD = 256 * 1024 * 1024

_state = {"done": False, "applied": False}


def keep_freed_memory() -> bool:
    """Apply the thresholds above once per process; True when they are in effect (glibc, and not
    switched off by ``FOAMLAB_MALLOC=default``)."""
    if _state["done"]:
        return _state["applied"]
    _state["done"] = True
    if os.environ.get("FOAMLAB_MALLOC", "").strip().lower() == "default":
        return False
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None)
        libc.gnu_get_libc_version  # glibc only: musl's mallopt ignores these
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    ok = mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD) == 1
    ok = mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD) == 1 and ok
    _state["applied"] = ok
    return ok
