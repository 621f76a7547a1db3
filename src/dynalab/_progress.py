"""The progress line of ``dynalab.sweep`` on stderr."""

from __future__ import annotations

import sys
import time

from .i18n import _

__all__ = ["Progress"]


class Progress:
    """A one-line progress report on stderr (``sweep: done/total variants done``), at most
    every 0.2 s; silent unless ``enabled``."""

    def __init__(self, total, enabled):
        self.total, self.enabled, self.last = total, enabled, 0.0

    def update(self, done):
        if not self.enabled:
            return
        now = time.monotonic()
        if now - self.last > 0.2 or done == self.total:
            self.last = now
            sys.stderr.write("\r" + _("sweep: {done}/{total} variants done")
                             .format(done=done, total=self.total))
            sys.stderr.flush()

    def close(self):
        if self.enabled:
            sys.stderr.write("\n")
