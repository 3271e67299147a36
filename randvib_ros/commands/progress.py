"""
The progress bar of every long job: fraction done, count and time left, on a terminal only.

`randvib sweep`, `envelope`, `rank`, `bag verify` and `ros sweep` draw the same bar on
stderr, redrawn in place. When stderr is not a terminal (a pipe, a file, a CI log) the bar
writes nothing at all, not even a last line: stderr then carries only errors and warnings,
the same with or without a bar. `--quiet` hides it on a terminal too. Standard library only,
so that the analysis commands and the ROS tools import it alike.
"""

from __future__ import annotations

from collections.abc import Callable
import sys
import time

WIDTH = 30
"""Characters of the bar itself."""

REDRAW_S = 0.1
"""Shortest interval between two redraws [s]; the first and the last state are always drawn."""

QUIET_HELP = 'no progress bar (drawn on stderr only when stderr is a terminal)'
"""Help of the long commands' `--quiet`."""


def is_terminal(stream) -> bool:
    """True when `stream` is a terminal (a stream without `isatty` is not)."""
    isatty = getattr(stream, 'isatty', None)
    try:
        return bool(isatty and isatty())
    except ValueError:                      # a closed stream
        return False


def duration_text(seconds: float) -> str:
    """'m:ss', or 'h:mm:ss' from an hour up, for a duration [s]."""
    whole = max(0, int(round(seconds)))
    hours, rest = divmod(whole, 3600)
    minutes, secs = divmod(rest, 60)
    return f'{hours}:{minutes:02d}:{secs:02d}' if hours else f'{minutes}:{secs:02d}'


class ProgressBar:
    """
    A bar on stderr, redrawn in place: ``sweep [#####.....]  50.0 % 500/1000 ETA 0:07``.

    Usable as the core's progress callback (``progress(done, total)``, never cancels) and as
    a context manager that ends the bar's line. The time left is extrapolated from the rate
    since the first update; the finished bar shows the time taken instead.

    Parameters
    ----------
    label : str
        What runs ('sweep', 'verify').
    stream : text stream, optional
        Where to draw (default `sys.stderr`).
    quiet : bool
        Draw nothing (the commands' `--quiet`).
    clock : callable() -> float
        Monotonic time [s] (a test's own clock).

    """

    def __init__(self, label: str, stream=None, quiet: bool = False,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = not quiet and is_terminal(self.stream)
        self._clock = clock
        self._first: tuple[float, int] | None = None    # (time [s], done) of the first update
        self._last_draw = -float('inf')
        self._width = 0                                 # length of the line drawn
        self._open = False                              # a line is drawn and not ended
        self._finished = False

    def __enter__(self) -> ProgressBar:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __call__(self, done: int, total: int) -> bool:
        """Show `done` of `total`; True (go on), so that the bar never stops a core job."""
        self.update(done, total)
        return True

    def update(self, done: int, total: int) -> None:
        """Show `done` of `total` (at most every `REDRAW_S`, and when done; then no more)."""
        if not self.enabled or self._finished:
            return
        now = self._clock()
        if self._first is None:
            self._first = (now, done)
        finished = total > 0 and done >= total
        if not finished and now - self._last_draw < REDRAW_S:
            return
        self._last_draw = now
        self._finished = finished
        self._draw(self.line(done, total, now), finished)

    def line(self, done: int, total: int, now: float) -> str:
        """The text of the bar for `done` of `total` at time `now` [s]."""
        fraction = min(max(done / total, 0.0), 1.0) if total > 0 else 0.0
        filled = int(WIDTH * fraction)
        start, done_first = self._first if self._first is not None else (now, done)
        elapsed = now - start
        if total > 0 and done >= total:
            timing = f'in {duration_text(elapsed)}'
        elif done > done_first and elapsed > 0:
            timing = f'ETA {duration_text(elapsed * (total - done) / (done - done_first))}'
        else:
            timing = 'ETA -:--'
        return (f'{self.label} [{"#" * filled}{"." * (WIDTH - filled)}] '
                f'{100 * fraction:5.1f} % {done}/{total} {timing}')

    def close(self) -> None:
        """End the bar's line (after a finished, failed or interrupted job alike)."""
        if self._open:
            self.stream.write('\n')
            self.stream.flush()
            self._open = False

    def _draw(self, text: str, finished: bool) -> None:
        padding = ' ' * max(0, self._width - len(text))     # wipe a longer previous line
        self._width = len(text)
        self.stream.write(f'\r{text}{padding}')
        self._open = True
        if finished:
            self.close()
        else:
            self.stream.flush()
