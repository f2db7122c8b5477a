"""Progress of a long command on stderr: a bar on a terminal, plain lines elsewhere.

On a terminal, a tqdm bar with the count, the rate and the time left, and each finished item's
note printed above it. Elsewhere (a log file, CI, a pipe), one plain line per item that has a
note, or one every 10 % for those without, each with the count, the rate and the time left.
With ``quiet`` nothing at all. :func:`add_quiet` adds the ``--quiet`` flag to a command.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from typing import TextIO


class Progress:
    """``progress(done, total, note)`` after each finished item.

    Args:
        what: what is counted, the bar's label (``"compare"``).
        unit: the items' name (``"runs"``, ``"frames"``).
        quiet: print nothing.
        stream: where to print; default ``sys.stderr``.
    """

    def __init__(
        self, what: str, unit: str = "runs", *, quiet: bool = False, stream: TextIO | None = None
    ) -> None:
        self.what, self.unit, self.quiet = what, unit, quiet
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.start = time.perf_counter()
        self.bar = None
        self.decile = -1
        self.base = 0

    def begin(self, done: int) -> None:
        """Start counting from ``done`` items already finished (a resumed sweep's), now.

        The rate and the time left then count only the items finished from here on.
        """
        self.base, self.start = done, time.perf_counter()

    def _bar(self, total: int):
        if self.bar is None:
            from tqdm import tqdm

            self.bar = tqdm(
                total=total, desc=f"  {self.what}", unit=f" {self.unit}", file=self.stream,
                dynamic_ncols=True, leave=True, initial=self.base,
            )  # fmt: skip
        return self.bar

    def line(self, done: int, total: int) -> str:
        """The plain line's count, rate and time left, e.g. ``[ 3/24] 1.2 runs/s, 18 s left``."""
        elapsed = time.perf_counter() - self.start
        rate = (done - self.base) / elapsed if elapsed > 0 else math.nan
        left = (total - done) / rate if rate > 0 else math.nan
        eta = f"{left:.0f} s left" if math.isfinite(left) else "… left"
        width = len(str(total))
        return f"[{done:{width}d}/{total}] {rate:.2g} {self.unit}/s, {eta}"

    def __call__(self, done: int, total: int, note: str = "") -> None:
        """Report ``done`` of ``total`` items finished; ``note`` says how the last one went."""
        if self.quiet or total <= 0:
            return
        if self.tty:
            bar = self._bar(total)
            if note:
                bar.write(f"  {note}", file=self.stream)
            bar.update(done - bar.n)
            if done >= total:
                self.close()
            return
        decile = int(10 * done / total)
        if note or decile != self.decile or done == total:
            text = f"  {self.what} {self.line(done, total)}" + (f"  {note}" if note else "")
            print(text, file=self.stream, flush=True)
        self.decile = decile

    def close(self) -> None:
        """End the bar (a no-op without one)."""
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def add_quiet(parser: argparse.ArgumentParser) -> None:
    """``--quiet``: no progress on stderr (what the command prints on stdout stays)."""
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")
