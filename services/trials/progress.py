"""A one-line progress bar for campaigns, on a terminal or a log stream."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """A one-line progress bar on a terminal stream."""

    def __init__(self, total: int, done: int, stream: TextIO = sys.stderr) -> None:
        self.total, self.done, self.stream = total, done, stream
        self.started = time.monotonic()
        self.new = 0

    def step(self) -> None:
        self.done += 1
        self.new += 1
        self.draw()

    def draw(self) -> None:
        if not self.stream.isatty() and 0 < self.done < self.total and self.new == 0:
            return
        width = 30
        filled = int(width * self.done / max(1, self.total))
        rate = self.new / max(1e-9, time.monotonic() - self.started)
        eta = (self.total - self.done) / rate if rate > 0 else float("nan")
        start, end = ("\r", "") if self.stream.isatty() else ("", "\n")
        self.stream.write(f"{start}[{'#' * filled}{'.' * (width - filled)}] {self.done}/"
                          f"{self.total} trials, eta {eta:5.0f} s{end}")
        if self.done >= self.total and self.stream.isatty():
            self.stream.write("\n")
        self.stream.flush()
