"""Progress displays: one tqdm bar on a terminal, nothing otherwise.

Every long job of the package (a headless run, a bag scan or read, a replay, a campaign) reports
progress as ``progress(done, total)`` calls; :class:`ProgressBar` turns those into a tqdm bar on
stderr when stderr is a terminal, and into nothing when it is not (logs, CI, pipes): a person
watching sees the bar, a log file gets no carriage-return noise.
"""

from __future__ import annotations

import sys
from typing import IO, Any

from tqdm import tqdm


class ProgressBar:
    """A tqdm bar fed by ``bar(done, total)`` calls (``done`` in ``unit`` after ``scale``).

    ``enabled`` defaults to whether ``stream`` (stderr) is a terminal. The bar is created at the
    first call (the total is known only then) and closed when ``done`` reaches ``total``.
    """

    def __init__(self, label: str, unit: str = '', scale: float = 1.0,
                 stream: IO[str] | None = None, enabled: bool | None = None) -> None:
        self.label = label
        self.unit = unit
        self.scale = scale
        self.stream = stream if stream is not None else sys.stderr
        isatty = getattr(self.stream, 'isatty', None)
        self.enabled = enabled if enabled is not None else bool(isatty and isatty())
        self._bar: Any = None

    def __call__(self, done: float, total: float) -> None:
        if not self.enabled:
            return
        if self._bar is None:
            self._bar = tqdm(total=round(total * self.scale, 1), desc=self.label, unit=self.unit,
                             file=self.stream, dynamic_ncols=True, leave=True,
                             bar_format=None if self.unit else
                             '{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f}')
        self._bar.n = min(round(done * self.scale, 1), self._bar.total)
        self._bar.refresh()
        if done >= total:
            self.close()

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
