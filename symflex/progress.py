"""Progress reports of long loops (sweep points, bench cases) to a ``progress`` callable.

Library code reports through the ``progress`` callable it was given (``progress(message)``); a
callable that also has a ``count(label, done, total, note)`` method (the command line's reporter,
:class:`Progress`) gets the counts themselves and draws a bar on a terminal. Only the command line
creates a :class:`Progress` (library code never writes to the terminal itself).
"""

from __future__ import annotations

import sys
import time


def count(progress, label: str, done: int, total: int, note: str = "") -> None:
    """Report that ``done`` of ``total`` steps of ``label`` are finished.

    Parameters
    ----------
    progress : callable or None
        ``progress(message)``; its ``count`` method, if any, is called instead.
    label : str
        What is counted (``"sweep"``, ``"work-precision"``).
    done, total : int
        Steps finished, and in all.
    note : str
        The step just finished, in words.
    """
    if progress is None:
        return
    counter = getattr(progress, "count", None)
    if counter is not None:
        counter(label, done, total, note)
    else:
        progress(f"{label}: {done}/{total} done" + (f" ({note})" if note else ""))


class Progress:
    """The commands' progress messages on stderr, ``[elapsed s] message``; silent when ``quiet``.

    :meth:`count` (sweep points, bench cases; :func:`symflex.progress.count`) draws a bar that is
    rewritten in place on a terminal (``sys.stderr.isatty()``) and prints plain lines otherwise.
    """

    WIDTH = 24

    def __init__(self, quiet: bool = False, stream=None):
        self.quiet, self.stream, self.t0 = quiet, stream or sys.stderr, time.perf_counter()
        isatty = getattr(self.stream, "isatty", None)
        self.tty = bool(isatty and isatty())
        self._bar = False

    def _stamp(self) -> str:
        return f"[{time.perf_counter() - self.t0:6.2f} s]"

    def __call__(self, msg: str) -> None:
        if self.quiet:
            return
        if self._bar:                 # end the bar's line before a message
            self.stream.write("\n")
            self._bar = False
        print(f"{self._stamp()} {msg}", file=self.stream, flush=True)

    def count(self, label: str, done: int, total: int, note: str = "") -> None:
        if self.quiet:
            return
        if not self.tty:
            return self(f"{label}: {done}/{total} done" + (f" ({note})" if note else ""))
        fill = round(self.WIDTH * done / max(total, 1))
        line = f"{self._stamp()} {label} [{'#' * fill}{'.' * (self.WIDTH - fill)}] {done}/{total} {note}"
        self.stream.write("\r" + line[:160] + "\033[K")
        self._bar = done < total
        if not self._bar:
            self.stream.write("\n")
        self.stream.flush()
