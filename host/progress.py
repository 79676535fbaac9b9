"""Progress displays on stderr.

On a terminal a display redraws one line (at most ten times a second); elsewhere (CI logs,
pipes) it prints a line every tenth of the way, so long runs show they are alive without
flooding the log. `ProgressLine` is that behaviour; `Progress` shows a mission's simulated
time with it, and host.experiments.progress a sweep's runs. Warnings meant for the user are
not progress: `print_warning` prints each as one line, whether progress is shown or not.
"""

from __future__ import annotations

import sys
import time
from typing import Callable, TextIO


def print_warning(message, category, filename, lineno, file=None, line=None) -> None:  # type: ignore[no-untyped-def]
    """A ``warnings.showwarning`` for the commands: ``swarm-emu: warning: MESSAGE``, one line on
    stderr (a robot on a clamped edge, a damaged plate cache, a cache that cannot be written)."""
    print(f"swarm-emu: warning: {message}", file=sys.stderr, flush=True)


def bar(fraction: float, width: int = 30) -> str:
    """``[####......]``: ``fraction`` (0..1) of ``width`` characters filled."""
    filled = int(min(max(fraction, 0.0), 1.0) * width)
    return f"[{'#' * filled}{'.' * (width - filled)}]"


class ProgressLine:
    """The one line of a progress display: redrawn on a terminal, a line a tenth elsewhere.

    Parameters
    ----------
    stream
        Where the line goes (default ``sys.stderr``).
    enabled
        ``False`` makes every call a no-op.
    clock
        Wall clock in seconds for the terminal's redraw rate (default ``time.perf_counter``).
    """

    def __init__(self, stream: TextIO | None = None, enabled: bool = True,
                 clock: Callable[[], float] = time.perf_counter) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.tty = self.stream.isatty()
        self._clock = clock
        self._last_draw: float | None = None
        self._last_tenth = -1
        self._width = 0

    def show(self, fraction: float, terminal: Callable[[], str], log: Callable[[], str]) -> None:
        """Shows the state at ``fraction`` (0..1) of the way.

        ``terminal()`` is the text of the redrawn line, ``log()`` the text of a log line; each
        is called only when it is written. On a terminal the line is redrawn if 0.1 s have
        passed since the last draw, the first time, and at the end (``fraction`` 1).
        """
        if not self.enabled:
            return
        if self.tty:
            wall = self._clock()
            if self._last_draw is not None and wall - self._last_draw < 0.1 and fraction < 1.0:
                return
            self._last_draw = wall
            text = terminal()
            # Blank what a longer earlier line left behind.
            self.stream.write(f"\r{text}{' ' * max(self._width - len(text), 0)}")
            self._width = len(text)
            self.stream.flush()
        else:
            tenth = int(fraction * 10)
            if tenth > self._last_tenth:
                self._last_tenth = tenth
                self.stream.write(f"{log()}\n")
                self.stream.flush()

    def close(self) -> None:
        """Ends the redrawn line on a terminal (nothing to do in a log)."""
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()


class Progress:
    """A progress bar over a mission's simulated time."""

    def __init__(self, total_us: int, label: str, stream: TextIO | None = None,
                 enabled: bool = True) -> None:
        self.total_us = max(total_us, 1)
        self.label = label
        self._line = ProgressLine(stream, enabled)
        self.stream = self._line.stream
        self.enabled = enabled

    def update(self, now_us: int) -> None:
        fraction = min(now_us / self.total_us, 1.0)

        self._line.show(fraction,
                        lambda: (f"{self.label} {bar(fraction)} "
                                 f"{fraction:6.1%}  sim {now_us / 1e6:8.1f} s"),
                        lambda: f"{self.label}: {fraction:.0%} (sim {now_us / 1e6:.1f} s)")

    def finish(self, now_us: int) -> None:
        """The end of the run: the display reaches its end whenever the mission ended (a
        mission that is done before its time limit says when)."""
        early = now_us < self.total_us
        note = f"done at sim {now_us / 1e6:.1f} s" if early else f"sim {now_us / 1e6:.1f} s"
        self._line.show(1.0, lambda: f"{self.label} {bar(1.0)} 100.0%  {note}",
                        lambda: f"{self.label}: 100% ({note})")
        self._line.close()
