"""Many consecutive plans in one process: resident memory drift and failures.

    python benches/soak.py [--plans 10000] [--threads 1] [--warm-up 500] [--trim] [--tune-allocator]

Plans cycle through seeded Table II cases (N_obs 1..10). The planner is prepared first (every
solver built), then warmed up; resident memory (VmRSS) is read after the warm-up and at every
tenth of the run; the drift is the last reading less the first. Beside it: the Python objects
alive (``sys.getallocatedblocks``), which tells growth in Python from growth in native code, and
with ``--trim`` glibc's ``malloc_trim(0)`` before each reading, which tells memory held free by
the allocator from memory in use; with ``--tune-allocator``, :func:`fsto.tune_allocator` first.
"""

from __future__ import annotations

import argparse
import ctypes
import sys
import threading
import time
from collections import Counter

from fsto import Planner, tune_allocator
from fsto.scenarios import table2_case


def resident_mb() -> float:
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS in /proc/self/status")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--plans", type=int, default=10_000)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--warm-up", type=int, default=500)
    parser.add_argument("--trim", action="store_true", help="return free heap to the system before each reading")
    parser.add_argument("--tune-allocator", action="store_true", help="fix glibc's mmap and trim thresholds first")
    args = parser.parse_args()
    if args.tune_allocator and not tune_allocator():
        parser.error("--tune-allocator needs glibc")
    trim = ctypes.CDLL("libc.so.6").malloc_trim if args.trim else None

    def reading() -> tuple[float, int]:
        if trim is not None:
            trim(0)
        return resident_mb(), sys.getallocatedblocks()

    planner = Planner()
    planner.prepare(range(1, 11))
    outcomes: Counter[str] = Counter()
    lock = threading.Lock()

    def run(first: int, count: int, step: int) -> None:
        for index in range(first, first + count * step, step):
            status = planner.plan(table2_case(1 + index % 10, index // 10)).status.value
            with lock:
                outcomes[status] += 1

    def in_threads(offset: int, total: int) -> None:
        per_thread = total // args.threads
        threads = [threading.Thread(target=run, args=(offset + t, per_thread, args.threads)) for t in range(args.threads)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()

    in_threads(0, args.warm_up)
    (before, blocks_before), began = reading(), time.perf_counter()
    readings = []
    tenth = max(1, args.plans // 10)
    for offset in range(args.warm_up, args.warm_up + args.plans, tenth):
        in_threads(offset, min(tenth, args.warm_up + args.plans - offset))
        readings.append(reading())
    (after, blocks_after), elapsed = readings[-1], time.perf_counter() - began
    print("RSS after each tenth (MB): " + " ".join(f"{r:.1f}" for r, _ in readings))
    print("Python blocks after each tenth: " + " ".join(str(b) for _, b in readings))
    print(
        f"{args.plans} plans on {args.threads} thread(s) after {args.warm_up} warm-up plans"
        f"{' (malloc_trim)' if trim else ''}{' (tuned allocator)' if args.tune_allocator else ''}: "
        f"{elapsed:.0f} s, RSS {before:.1f} MB -> {after:.1f} MB (drift {after - before:+.1f} MB), Python blocks "
        f"{blocks_before} -> {blocks_after}; outcomes {dict(outcomes)}"
    )


if __name__ == "__main__":
    main()
