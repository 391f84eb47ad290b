"""Which family of SIMD kernels numpy dispatches to on this CPU: generated data is byte-identical run to run on
one family, not across them.

    from dme.utils.simd import simd_family
    simd_family()   # "avx512_skx" on CPUs with AVX-512 (Skylake-X and later, AMD Zen 4), else "baseline"

numpy picks its kernels for ``sin``, ``cos``, ``exp``, ``log``, ... at import from the CPU's features; the AVX-512
ones round some results differently in the last bit from the AVX2 / SSE ones (which agree with each other:
``NPY_DISABLE_CPU_FEATURES="AVX2 FMA3 F16C AVX"`` gives the same synthetic dataset as AVX2 does). A generator
built on those functions (the synthetic world's geometry) therefore makes one dataset per family, equal in every
structure and count and apart in the last bits of its coordinates; golden hashes are kept per family
(tests/data/test_household.py, tests/weights/test_default_checkpoint.py).
"""

from __future__ import annotations


def simd_family() -> str:
    """``"avx512_skx"`` when numpy dispatches to its AVX-512 (Skylake-X) kernels, else ``"baseline"``."""
    try:
        from numpy._core._multiarray_umath import __cpu_features__ as features
    except ImportError:  # numpy < 2: the same table under numpy.core
        from numpy.core._multiarray_umath import __cpu_features__ as features  # type: ignore[no-redef]
    return "avx512_skx" if features.get("AVX512_SKX") else "baseline"
