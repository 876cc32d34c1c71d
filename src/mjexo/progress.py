"""Progress of long jobs, on a terminal and off it.

On a terminal, a tqdm bar on stderr. Elsewhere (a log file, CI, a pipe), where a bar would print
nothing or a mess of carriage returns, one plain line on stderr every `every_s` seconds and one at
the end: `mjexo: DESC: DONE/TOTAL UNIT (P %), T s`.
"""

from __future__ import annotations

import sys
import time


class Progress:
    """`update(done)` with the total done so far, or `advance(n)`; `close()` once. A context manager."""

    def __init__(self, total: int, desc: str, unit: str, every_s: float = 5.0, stream=None):
        self.total, self.desc, self.unit, self.every_s = int(total), desc, unit, every_s
        self.stream = stream if stream is not None else sys.stderr
        self.done = 0
        self.postfix = ""
        self._start = self._last = time.monotonic()
        self._bar = None
        self._closed = False
        if _is_terminal(self.stream):
            from tqdm import tqdm
            self._bar = tqdm(total=self.total, desc=desc, unit=unit, file=self.stream, leave=False)

    def update(self, done: float) -> None:
        if self._bar is not None:
            self._bar.update(done - self.done)
        else:
            now = time.monotonic()
            if now - self._last >= self.every_s and done < self.total:
                self._last = now
                self._line(done, now)
        self.done = done

    def advance(self, n: float = 1) -> None:
        """`n` more done."""
        self.update(self.done + n)

    def set_postfix(self, text: str) -> None:
        """A short status beside the count (the bar's postfix; off a terminal, the next line's)."""
        self.postfix = text
        if self._bar is not None:
            self._bar.set_postfix_str(text)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._bar is not None:
            self._bar.close()
        elif time.monotonic() - self._start >= self.every_s:  # a job that took long says it ended
            self._line(self.done, time.monotonic())

    def _line(self, done: int, now: float) -> None:
        share = f" ({100.0 * done / self.total:.0f} %)" if self.total else ""
        extra = f", {self.postfix}" if self.postfix else ""
        print(f"mjexo: {self.desc}: {done:.0f}/{self.total} {self.unit}{share}, {now - self._start:.0f} s{extra}",
              file=self.stream, flush=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _is_terminal(stream) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False
