"""fsto.tune_allocator: large blocks stay in mmap after a freed one, where glibc would move them
into the heap. Each check runs in a child process, since the settings are process-wide."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

import fsto

# Allocates and frees a 16 MiB block, then allocates an 8 MiB one, and prints whether glibc mmapped
# each: bit 1 (IS_MMAPPED) of the size word glibc keeps just before a block. Reading the blocks'
# own headers, not a process-wide count, leaves other threads' allocations out. Both sizes are
# far above any free chunk importing fsto leaves in the heap, which would serve a request whatever
# the thresholds, and below glibc's 32 MiB ceiling for its moving threshold.
PROBE = """
import ctypes, sys
import fsto
if sys.argv[1] == "tuned":
    assert fsto.tune_allocator()
libc = ctypes.CDLL(None)
libc.malloc.restype = ctypes.c_void_p
libc.malloc.argtypes = [ctypes.c_size_t]
libc.free.argtypes = [ctypes.c_void_p]
def mmapped(block):
    return (ctypes.c_size_t.from_address(block - ctypes.sizeof(ctypes.c_size_t)).value >> 1) & 1
first = libc.malloc(16 << 20)
first_mmapped = mmapped(first)
libc.free(first)
second = libc.malloc(8 << 20)
print(first_mmapped, mmapped(second))
libc.free(second)
"""


def mmapped_blocks(mode: str) -> tuple[int, int]:
    """Whether the first (freed) and the second block were mmapped, in a fresh process. glibc's
    MALLOC_*_ variables fix the thresholds as tune_allocator does (a dask nanny sets one in its
    process): the probe runs without them, whatever the environment."""
    env = {name: value for name, value in os.environ.items() if not name.startswith("MALLOC_")}
    run = subprocess.run([sys.executable, "-c", PROBE, mode], capture_output=True, text=True, check=True, env=env)
    first, second = run.stdout.split()
    return int(first), int(second)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc only")
def test_tuned_allocator_keeps_large_blocks_in_mmap() -> None:
    # glibc's own policy raised its threshold to 16 MiB on the first free: the second block is a heap
    # block. Fixed thresholds keep it in mmap.
    assert mmapped_blocks("default") == (1, 0)
    assert mmapped_blocks("tuned") == (1, 1)


@pytest.mark.parametrize("bad", [0, -5, 64 * 1024 * 1024, 1.5, True, "128k"])
def test_tune_allocator_rejects_bad_thresholds(bad: object) -> None:
    with pytest.raises(fsto.InvalidInputError, match="threshold_bytes"):
        fsto.tune_allocator(bad)  # type: ignore[arg-type]
