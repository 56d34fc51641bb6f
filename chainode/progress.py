"""Progress reports of long runs: a tqdm bar on a terminal, plain lines everywhere else.

One helper for every long loop (sweeps today). ``progress`` means the same wherever it is
accepted:

- ``None`` (default): a bar when standard error is a terminal; otherwise progress lines
  through :mod:`logging` (logger ``"chainode.progress"``, level INFO), which appear when
  the application configures logging (``logging.basicConfig(level=logging.INFO)``) and
  stay silent otherwise;
- ``True``: a bar on a terminal; otherwise progress lines, through logging when it is
  configured and on standard error when it is not (a batch job's log gets them);
- ``False``: nothing.

A progress line reads ``sweep: 12/40 points (30 %), 4.1 s elapsed, about 9.6 s left``;
lines are written at the start, at most every ``interval`` seconds, and at the end.
"""

from __future__ import annotations

import logging
import sys
import time
from typing import Any

__all__ = ["progress_bar", "ProgressLines", "progress_mode", "LOGGER_NAME"]

#: Name of the logger that progress lines go through.
LOGGER_NAME = "chainode.progress"


def progress_mode(progress: bool | None) -> str:
    """``'bar'``, ``'lines'``, ``'log'`` (lines through logging only) or ``'off'`` for a ``progress`` value."""
    from .errors import InputError

    if progress is not None and not isinstance(progress, bool):
        raise InputError(f"progress: expected True, False or None, got {progress!r}")
    if progress is False:
        return "off"
    tty = bool(getattr(sys.stderr, "isatty", lambda: False)())
    if tty:
        return "bar"
    return "lines" if progress else "log"


class ProgressLines:
    """A tqdm-like counter that writes one plain line per report (for logs and batch jobs).

    Parameters
    ----------
    total : int
        Units of work in all.
    initial : int
        Units already done (a resumed sweep).
    desc, unit : str
        What is counted: ``"sweep"``, ``"point"``.
    interval : float
        Least time between two lines, in s (the first and last are always written).
    fallback : bool
        Write to standard error when logging has no handler; False: through logging only.
    """

    def __init__(self, total: int, *, initial: int = 0, desc: str = "", unit: str = "it", interval: float = 10.0,
                 fallback: bool = True) -> None:
        self.total, self.n, self.desc, self.unit = int(total), int(initial), desc, unit
        self.interval, self.fallback = float(interval), fallback
        self._initial = int(initial)
        self._t0 = time.monotonic()
        self._last = -float("inf")
        self._logger = logging.getLogger(LOGGER_NAME)
        self._emit(force=True)

    def line(self) -> str:
        """The current report."""
        elapsed = time.monotonic() - self._t0
        pct = 100.0 * self.n / self.total if self.total else 100.0
        text = f"{self.desc}: {self.n}/{self.total} {self.unit}s ({pct:.0f} %), {elapsed:.1f} s elapsed"
        done_here = self.n - self._initial
        if 0 < done_here and self.n < self.total:
            text += f", about {elapsed / done_here * (self.total - self.n):.1f} s left"
        return text

    def _emit(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._last < self.interval:
            return
        self._last = now
        text = self.line()
        if self._logger.hasHandlers() or not self.fallback:
            self._logger.info(text)
        else:
            print(text, file=sys.stderr, flush=True)

    def update(self, n: int = 1) -> None:
        self.n += int(n)
        self._emit(force=self.n >= self.total)

    def close(self) -> None:
        pass

    def __enter__(self) -> ProgressLines:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def progress_bar(total: int, *, initial: int = 0, desc: str = "", unit: str = "it", progress: bool | None = None,
                 interval: float = 10.0) -> Any:
    """A context manager counting work: a tqdm bar, :class:`ProgressLines`, or a silent counter.

    See the module docstring for what ``progress`` selects. The object has ``update(n)``.
    """
    mode = progress_mode(progress)
    if mode in ("lines", "log"):
        return ProgressLines(total, initial=initial, desc=desc, unit=unit, interval=interval,
                             fallback=mode == "lines")
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit=unit, desc=desc, disable=mode == "off", dynamic_ncols=True)
