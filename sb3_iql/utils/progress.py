"""Progress that a log file can show: plain lines when the output is not a terminal.

A rich progress bar redraws one line in place; written to a file or a pipe (``sb3-iql compare ... >
log``, CI, ``nohup``) it shows nothing until the run ends. :class:`LineProgress` prints a line
instead, at most every :data:`EVERY_SECONDS` and once at the end, each flushed:
``compare: 12/40 cells (30 %), 1:05 elapsed``.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import IO, Any

#: seconds between two lines of :class:`LineProgress`
EVERY_SECONDS = 10.0


def is_terminal(stream: Any = None) -> bool:
    """Whether ``stream`` (default: ``sys.stdout``) is an interactive terminal (a bar can redraw there)."""
    stream = sys.stdout if stream is None else stream
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):  # no isatty, or a closed stream
        return False


def _clock_text(seconds: float) -> str:
    seconds = int(seconds)
    hours, rest = divmod(seconds, 3600)
    return f"{hours}:{rest // 60:02d}:{rest % 60:02d}" if hours else f"{rest // 60}:{rest % 60:02d}"


class LineProgress:
    """Progress of ``total`` units as plain lines: ``<what>: done/total <unit> (p %), m:ss elapsed``.

    :param total: the units of the whole run (a budget of env steps, a number of cells).
    :param what: what runs, the line's first word (``compare``, ``IQL.learn``).
    :param unit: what is counted (``cells``, ``env steps``).
    :param stream: where the lines go (default: ``sys.stdout`` at each line).
    :param every: seconds between two lines (the first update and the last always print).
    :param clock: the time source (tests pass their own).
    """

    def __init__(
        self,
        total: int,
        what: str,
        unit: str,
        stream: IO[str] | None = None,
        every: float = EVERY_SECONDS,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.total, self.what, self.unit = max(0, int(total)), what, unit
        self.stream, self.every, self.clock = stream, float(every), clock
        self.start = clock()
        self.last: float | None = None
        self.done = 0
        self.shown = -1  # the count of the last line printed
        self.lines = 0

    def update(self, done: int) -> None:
        """``done`` units finished so far: a line if :attr:`every` seconds passed since the last one (the first
        update and the one that reaches :attr:`total` always print)."""
        self.done = int(done)
        now = self.clock()
        finished = self.total > 0 and self.done >= self.total and self.shown < self.total
        if self.last is None or now - self.last >= self.every or finished:
            self._line(now)

    def advance(self, n: int = 1) -> None:
        self.update(self.done + n)

    def close(self) -> None:
        """The last count, unless the last line showed it (``, stopped``: before the total)."""
        if self.shown != self.done:
            self._line(self.clock(), " stopped" if self.done < self.total else "")

    def _line(self, now: float, end: str = "") -> None:
        share = f" ({100 * self.done / self.total:.0f} %)" if self.total else ""
        elapsed = _clock_text(now - self.start)
        text = f"{self.what}: {self.done:,}/{self.total:,} {self.unit}{share}, {elapsed} elapsed" + (
            f",{end}" if end else ""
        )
        print(text, file=self.stream if self.stream is not None else sys.stdout, flush=True)
        self.last, self.shown, self.lines = now, self.done, self.lines + 1


class Bar:
    """Progress of ``total`` units: a rich bar on a terminal, :class:`LineProgress` lines where the output is a
    file or a pipe.

    :param total: the units of the whole run.
    :param what: what runs (the bar's label, the line's first word).
    :param unit: what is counted (``env steps``, ``iterations``).
    """

    def __init__(self, total: int, what: str, unit: str) -> None:
        self.lines: LineProgress | None = None
        if not is_terminal():
            self.lines = LineProgress(total, what, unit)
            self.lines.update(0)
            return
        from rich import progress as rp

        self.bar = rp.Progress(
            rp.TextColumn(f"{what} {{task.description}}"), rp.BarColumn(), rp.MofNCompleteColumn(),
            rp.TimeElapsedColumn(), rp.TimeRemainingColumn(),
        )  # fmt: skip
        self.task = self.bar.add_task(unit, total=total)
        self.bar.start()

    def update(self, done: int, description: str | None = None) -> None:
        """``done`` units finished; ``description`` replaces the text after the bar's label (a terminal only)."""
        if self.lines is not None:
            self.lines.update(done)
        elif description is None:
            self.bar.update(self.task, completed=done)
        else:
            self.bar.update(self.task, completed=done, description=description)

    def close(self) -> None:
        if self.lines is not None:
            self.lines.close()
        else:
            self.bar.stop()
