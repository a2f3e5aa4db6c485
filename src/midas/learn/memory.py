"""glibc's allocator, set up for the learner's many MB-sized temporaries.

With glibc's defaults, memory freed at the top of the heap goes back to the system once more than
128 KiB of it is free, and large blocks may be served by ``mmap``; so each update's temporaries
(activations such as 128 × 32 × 128 floats, 2 MiB) are mapped, zero-filled by the kernel and
returned again, many times per update. Raising both thresholds keeps the freed memory in the heap
for the next update (about 8% off a MIDAS update on 2 cores; ``benchmarks/RESULTS.md``). Elsewhere
than on glibc nothing changes.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import platform

_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
#: The largest mmap threshold glibc accepts on 64-bit systems.
_MMAP_THRESHOLD_MAX = 32 * 1024 * 1024
_TRIM_THRESHOLD_KEPT = 1 << 30


def keep_freed_memory() -> bool:
    """Keep freed memory in the heap for reuse: raise glibc's trim and mmap thresholds.

    Process-wide and for the rest of the process (glibc's adaptive thresholds, once set, stay
    fixed). Returns whether it was applied (False where the C library is not glibc).
    """
    if platform.libc_ver()[0] != "glibc":
        return False
    name = ctypes.util.find_library("c")
    if name is None:
        return False
    mallopt = ctypes.CDLL(name).mallopt
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    ok = mallopt(_M_MMAP_THRESHOLD, _MMAP_THRESHOLD_MAX) == 1
    return bool(mallopt(_M_TRIM_THRESHOLD, _TRIM_THRESHOLD_KEPT) == 1 and ok)
