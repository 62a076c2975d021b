"""Process-wide memory-allocator settings for the compute-heavy commands.

glibc's malloc gives blocks above its mmap threshold (128 KiB, raised dynamically only up to
the largest block freed so far) straight back to the kernel when they are freed, and trims the
top of the heap as soon as more than twice that is free. A training step allocates and frees
~40 tensors of 1–10 MB, so every step page-faulted many of them in afresh: thousands of minor
faults and a system-CPU cost that varied from run to run (benchmarks/bench_training.py prints
the faults; docs/tuning.md, "Allocator: keep freed memory in the process"). Keeping freed
memory in the process, as jemalloc and tcmalloc do by default, is the remedy; the cost is that
the process keeps its peak heap.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging
import sys

log = logging.getLogger(__name__)

_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc <malloc.h>
_MMAP_AT = 1 << 30  # blocks below 1 GiB come from the heap
_TRIM_AT = (1 << 31) - 1  # never give the heap top back (the largest value mallopt takes)


def retain_freed_memory() -> bool:
    """Tell glibc's malloc to keep freed blocks for reuse (no per-block mmap, no heap trim).

    A no-op returning False off Linux/glibc (musl, macOS, Windows have no `mallopt` or other
    defaults). Safe to call more than once."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    ok = mallopt(_M_MMAP_THRESHOLD, _MMAP_AT) == 1 and mallopt(_M_TRIM_THRESHOLD, _TRIM_AT) == 1
    if not ok:
        log.debug("mallopt refused the thresholds; glibc's defaults stay")
    return ok
