"""Progress of a long command: a line per stage with the time since the command started, so that a
run of a minute or more shows what it is doing (and where the time goes) as it goes."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """``progress("stage")`` prints ``[  12.3 s] stage`` (seconds since this object was made) to
    stream (default: stdout at the time of the call), flushed at once: the lines must show while the
    command runs, also through a pipe."""

    def __init__(self, stream: TextIO | None = None):
        self.stream = stream
        self.start = time.monotonic()

    def elapsed(self) -> float:
        return time.monotonic() - self.start

    def __call__(self, text: str) -> None:
        print(f"[{self.elapsed():7.1f} s] {text}", file=self.stream or sys.stdout, flush=True)


def quiet(text: str) -> None:
    """A progress callback that prints nothing."""
