"""fsto.tune_allocator: large blocks stay in mmap after a freed one, where glibc would move them
into the heap. Each check runs in a child process, since the settings are process-wide."""

from __future__ import annotations

import subprocess
import sys

import pytest

import fsto

# Frees one 4 MiB block and allocates another, then prints whether glibc mmapped the second: bit 1
# (IS_MMAPPED) of the size word glibc keeps just before the block. Reading the block's own header,
# not a process-wide count, leaves other threads' allocations out. The blocks are larger than any
# free chunk importing fsto leaves in the heap, which would serve a smaller request whatever the
# thresholds (256 KiB blocks did, depending on the import).
PROBE = """
import ctypes, sys
import fsto
if sys.argv[1] == "tuned":
    assert fsto.tune_allocator()
libc = ctypes.CDLL(None)
libc.malloc.restype = ctypes.c_void_p
libc.malloc.argtypes = [ctypes.c_size_t]
libc.free.argtypes = [ctypes.c_void_p]
libc.free(libc.malloc(4 << 20))
block = libc.malloc(4 << 20)
print((ctypes.c_size_t.from_address(block - ctypes.sizeof(ctypes.c_size_t)).value >> 1) & 1)
libc.free(block)
"""


def mmapped_after_a_free(mode: str) -> int:
    run = subprocess.run([sys.executable, "-c", PROBE, mode], capture_output=True, text=True, check=True)
    return int(run.stdout)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc only")
def test_tuned_allocator_keeps_large_blocks_in_mmap() -> None:
    # glibc's own policy raised its threshold on the first free: the second block is a heap block.
    assert mmapped_after_a_free("default") == 0
    assert mmapped_after_a_free("tuned") == 1


@pytest.mark.parametrize("bad", [0, -5, 64 * 1024 * 1024, 1.5, True, "128k"])
def test_tune_allocator_rejects_bad_thresholds(bad: object) -> None:
    with pytest.raises(fsto.InvalidInputError, match="threshold_bytes"):
        fsto.tune_allocator(bad)  # type: ignore[arg-type]
