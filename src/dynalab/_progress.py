"""The progress of ``dynalab.sweep`` on stderr: a tqdm bar when tqdm is installed, else a line.

Local and distributed sweeps report the variants done so far (:meth:`Progress.update` takes
the running total); the bar shows variants per second and the time left.
"""

from __future__ import annotations

import sys
import time

from .i18n import _

__all__ = ["Progress"]


class Progress:
    """The progress of ``total`` variants on stderr, silent unless ``enabled``.

    With tqdm (``pip install "dynalab[cluster]"``): a bar (``unit="variant"``); without
    it, one line (``sweep: done/total variants done``) rewritten at most every 0.2 s."""

    def __init__(self, total, enabled):
        self.total, self.enabled, self.last, self.done = total, enabled, 0.0, 0
        self.bar = _tqdm_bar(total) if enabled else None

    def update(self, done):
        """``done`` variants of ``total`` are done (a running total, not an increment)."""
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.update(done - self.done)
            self.done = done
            return
        now = time.monotonic()
        if now - self.last > 0.2 or done == self.total:
            self.last = now
            sys.stderr.write("\r" + _("sweep: {done}/{total} variants done")
                             .format(done=done, total=self.total))
            sys.stderr.flush()

    def note(self, text):
        """A line of its own on stderr (the Dask dashboard's address), above the bar."""
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.write(text, file=sys.stderr)
        else:
            sys.stderr.write(text + "\n")

    def close(self):
        """End the bar or the line (a second call does nothing)."""
        if not self.enabled:
            return
        self.enabled = False
        if self.bar is not None:
            self.bar.close()
        else:
            sys.stderr.write("\n")


def _tqdm_bar(total):
    """A tqdm bar on stderr, or None without tqdm (the line is shown instead).

    Its text is the line's (``sweep: 5/5 variants done``, translated), then the bar, the
    speed and the time left."""
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    text = _("sweep: {done}/{total} variants done").format(done="{n_fmt}", total="{total_fmt}")
    return tqdm(total=total, unit="variant", file=sys.stderr, dynamic_ncols=True,
                bar_format=text + " |{bar}| {rate_fmt} {remaining}")
