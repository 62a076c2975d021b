"""`retain_freed_memory`: freed blocks stay in the process, so reusing one costs no page faults
(what a training step does ~40 times with 1–10 MB tensors)."""

import ctypes
import platform
import resource

import pytest

from common.allocator import retain_freed_memory


def _faults() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt


def _touch_and_free(mib: int) -> int:
    """Page faults of malloc, writing every byte and free of a ``mib`` MiB block (libc
    directly: numpy asks for huge pages on big arrays, which hides the faults)."""
    libc = ctypes.CDLL("libc.so.6")
    libc.malloc.restype, libc.malloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t]
    libc.free.argtypes = [ctypes.c_void_p]
    f0 = _faults()
    p = libc.malloc(mib << 20)
    ctypes.memset(p, 1, mib << 20)
    libc.free(p)
    return _faults() - f0


@pytest.mark.skipif(
    platform.system() != "Linux" or platform.libc_ver()[0] != "glibc",
    reason="mallopt is glibc's; elsewhere retain_freed_memory is a documented no-op",
)
def test_freed_blocks_are_reused_without_page_faults():
    assert retain_freed_memory() is True
    assert retain_freed_memory() is True  # idempotent
    _touch_and_free(48)  # the heap grows once
    faults = [_touch_and_free(48) for _ in range(5)]
    # glibc's defaults: a 48 MiB block (above the largest dynamic mmap threshold, 32 MiB) is
    # mmapped afresh every time, 12,288 faults
    assert max(faults) < 200, faults
