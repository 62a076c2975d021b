"""Pins of the CPU-dispatched kernels, so that the stages that train give the same bits on
every x86-64 host with AVX2 (docs/architecture.md §8).

torch picks its vectorised kernels by the CPU's widest extension (``default``, ``avx2``,
``avx512``), MKL its GEMM code path and oneDNN its convolution ISA the same way: on an AVX-512
host a training run differs in the last bits from one on an AVX2 host, and training amplifies
that into other weights. Pinned to AVX2 on every host, they agree; the pin cost nothing
measurable here (docs/tuning.md, "CPU kernel pins for training"). Each setting is a default:
a variable already set in the environment wins.
"""

from __future__ import annotations

import os

CPU_KERNEL_PINS = {
    "ATEN_CPU_CAPABILITY": "avx2",  # torch's own kernels (elementwise, reductions, softmax)
    "MKL_CBWR": "AVX2",  # MKL's conditional numerical reproducibility: the AVX2 code path
    "ONEDNN_MAX_CPU_ISA": "AVX2",  # oneDNN (convolutions of the critic)
}


def pin_cpu_kernels() -> dict[str, str]:
    """Set the pins as environment defaults; call before torch is imported. Returns what is in
    effect."""
    for name, value in CPU_KERNEL_PINS.items():
        os.environ.setdefault(name, value)
    return {name: os.environ[name] for name in CPU_KERNEL_PINS}
