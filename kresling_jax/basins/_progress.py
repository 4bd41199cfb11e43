"""The progress report of a map: a plain-text line on stderr."""

from __future__ import annotations

import sys


class _Progress:
    """Plain-text progress line on stderr: cells done, cells per second (of solve time,
    compilation excluded), time left. Silent unless `enabled` (with several processes only
    process 0 enables it)."""

    def __init__(self, total: int, enabled: bool):
        self.total, self.enabled = total, enabled

    def __call__(self, done: int, computed: int, wall: float) -> None:
        if not self.enabled:
            return
        rate = computed / wall if wall > 0 and computed else float("nan")
        left = (self.total - done) / rate if rate == rate and rate > 0 else float("nan")
        k = int(30 * done / self.total)
        sys.stderr.write(f"\rbasin [{'#' * k}{'-' * (30 - k)}] {done}/{self.total} cells  "
                         f"{rate:8.0f} cells/s  {left:6.1f} s left")
        if done >= self.total:
            sys.stderr.write("\n")
        sys.stderr.flush()
