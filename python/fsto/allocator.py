"""glibc malloc settings for long-running planning services.

IPOPT and MUMPS allocate and free work arrays of megabytes on every solve. glibc raises its mmap
threshold each time such a block is freed, so later ones come from the heap, and the heap keeps
what fragments: the resident set of a long-running process grows while Python's own objects stay
flat. Fixed thresholds (what ``MALLOC_MMAP_THRESHOLD_`` and ``MALLOC_TRIM_THRESHOLD_`` set at
process start) keep large blocks in mmap and return freed heap tops (``benches/soak.py`` measures
the difference, ``docs/benchmarks.md`` has the figures).

The settings are process-wide: every later allocation of the threshold or more costs an mmap, so
fsto never applies them on its own.
"""

from __future__ import annotations

import ctypes

from fsto.errors import InvalidInputError, shown

# glibc's mallopt parameters (malloc.h) and its ceiling for the mmap threshold on 64-bit systems.
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_MMAP_THRESHOLD_MAX = 32 * 1024 * 1024


def tune_allocator(threshold_bytes: int = 128 * 1024) -> bool:
    """Fixes glibc's mmap and trim thresholds at ``threshold_bytes`` for this process, which stops
    the slow growth of resident memory over many plans. Returns False, changing nothing, where
    the C library is not glibc."""
    if isinstance(threshold_bytes, bool) or not isinstance(threshold_bytes, int) or not 0 < threshold_bytes <= _MMAP_THRESHOLD_MAX:
        raise InvalidInputError(f"threshold_bytes must be an integer in 1..{_MMAP_THRESHOLD_MAX}, got {shown(threshold_bytes)}")
    try:
        libc = ctypes.CDLL(None)
    except OSError:
        return False
    # gnu_get_libc_version exists in glibc alone, whose mallopt honours both parameters.
    if not (hasattr(libc, "gnu_get_libc_version") and hasattr(libc, "mallopt")):
        return False
    mallopt = libc.mallopt
    return bool(mallopt(_M_MMAP_THRESHOLD, threshold_bytes)) and bool(mallopt(_M_TRIM_THRESHOLD, threshold_bytes))
