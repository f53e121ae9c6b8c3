"""The progress bar of long commands (bench, simulate)."""

from __future__ import annotations

import math
import sys
import time
from typing import TextIO


class Progress:
    """A one-line progress bar on a terminal (items done, rate, ETA); silent otherwise. Call it
    with the items done and their total."""

    def __init__(self, unit: str = "cases", stream: TextIO = sys.stderr, force: bool = False) -> None:
        self.unit = unit
        self.stream = stream
        self.enabled = force or stream.isatty()
        self.started = time.monotonic()

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled:
            return
        elapsed = time.monotonic() - self.started
        rate = done / elapsed if elapsed > 0 and done else 0.0
        eta = (total - done) / rate if rate else math.inf
        width = 30
        filled = width * done // max(total, 1)
        eta_text = "--:--" if math.isinf(eta) else time.strftime("%H:%M:%S", time.gmtime(eta))
        self.stream.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} {self.unit}  {rate:.1f}/s  ETA {eta_text} ")
        if done == total:
            self.stream.write("\n")
        self.stream.flush()
