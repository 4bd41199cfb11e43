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
        k = int(30 * done / self.total)
        if wall > 0 and computed:  # else no rate yet (nothing solved, or read back from disk)
            rate = computed / wall
            speed = f"{rate:8.0f} cells/s  {(self.total - done) / rate:6.1f} s left"
        else:
            speed = f"{'-':>8} cells/s  {'-':>6} s left"
        sys.stderr.write(f"\rbasin [{'#' * k}{'-' * (30 - k)}] {done}/{self.total} cells  "
                         f"{speed}")
        if done >= self.total:
            sys.stderr.write("\n")
        sys.stderr.flush()
