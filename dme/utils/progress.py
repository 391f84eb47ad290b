"""Progress bars in logs: on a terminal, tqdm bars as usual; when stderr is not a terminal (CI, ``docker logs``, a
file) each bar prints a whole line at most every ``DME_PROGRESS_INTERVAL_S`` seconds (default 30) and its final state
when it closes.

    from dme.utils.progress import progress_for_logs
    progress_for_logs()     # first thing in every entry point: dme, dme-build-index, dme-serve
"""

from __future__ import annotations

import math
import os
import re
import sys
import time
from collections.abc import Callable
from typing import Any, TextIO

PROGRESS_INTERVAL_S = 30.0
_ESCAPES = re.compile(r"\x1b\[[0-9;]*[A-Za-z]")


class LogProgress:
    """A stderr for logs: tqdm's carriage-return redraws become whole lines, at most one per ``interval_s``,
    plus the bar's last state when it closes (a blank redraw or a newline after a redraw); other text passes
    through unchanged. Wraps ``stream``; every other attribute is the stream's."""

    dme_log_progress = True

    def __init__(self, stream: TextIO, interval_s: float, clock: Callable[[], float] = time.monotonic) -> None:
        self.stream = stream
        self.interval_s = interval_s
        self._clock = clock
        self._redraw: str | None = None  # text after the last "\r" of the current write
        self._latest = ""  # the last non-blank redraw
        self._shown = ""  # the last status line written
        self._last_t = -math.inf
        self._bar_open = False
        self._after_redraw = False  # nothing but a redraw since the last line: a newline now closes the bar

    def __getattr__(self, name: str) -> Any:
        return getattr(self.stream, name)

    def write(self, s: str) -> int:
        for piece in re.split(r"(\r|\n)", _ESCAPES.sub("", s)):
            if piece == "\r":
                self._commit()
                self._redraw = ""
            elif piece == "\n" and (self._redraw is not None or self._after_redraw):
                self._commit()
                self._close_bar()  # tqdm's close(leave=True): the final state, then its newline
            elif self._redraw is not None:
                self._redraw += piece
            elif piece:
                self._after_redraw = False
                self.stream.write(piece)
        self._commit()
        return len(s)

    def flush(self) -> None:
        self.stream.flush()

    def _commit(self) -> None:
        if self._redraw is None:
            return
        text, self._redraw = self._redraw.strip(), None
        if not text:  # a cleared bar (close with leave=False)
            self._close_bar()
            return
        self._latest, self._bar_open, self._after_redraw = text, True, True
        if self._clock() - self._last_t >= self.interval_s:
            self._show()

    def _close_bar(self) -> None:
        if self._bar_open:
            self._show()
        self._bar_open = self._after_redraw = False

    def _show(self) -> None:
        if self._latest and self._latest != self._shown:
            self.stream.write(self._latest + "\n")
            self.stream.flush()
            self._shown, self._last_t = self._latest, self._clock()


def progress_for_logs(interval_s: float | None = None) -> bool:
    """When stderr is not a terminal, make progress bars log-friendly: tqdm refreshes at most every third of
    ``interval_s`` (``TQDM_MININTERVAL``, read when tqdm is first imported; an explicit setting wins) and
    sys.stderr becomes a :class:`LogProgress` (a line per ``interval_s``). Idempotent; True when installed."""
    if getattr(
        sys.stderr, "dme_log_progress", False
    ):  # not isinstance: a module run twice (`python -m`) has two classes
        return True
    if sys.stderr is None or sys.stderr.isatty():
        return False
    interval = float(
        os.environ.get("DME_PROGRESS_INTERVAL_S", PROGRESS_INTERVAL_S) if interval_s is None else interval_s
    )
    os.environ.setdefault("TQDM_MININTERVAL", f"{interval / 3:g}")
    os.environ.setdefault("TQDM_MAXINTERVAL", f"{max(interval, 10.0):g}")
    os.environ.setdefault("TQDM_POSITION", "0")  # nested bars: no cursor moves, each redraw a line of its own
    sys.stderr = LogProgress(sys.stderr, interval)
    return True
