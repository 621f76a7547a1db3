"""Where a benchmark writes its figures: ``benchmarks/results/<stem>-<date>.json``.

A second run on the same day gets ``-2``, ``-3``, ... so no earlier result is overwritten.
"""

from __future__ import annotations

import datetime
import os

RESULTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results")


def results_path(stem: str) -> str:
    """A new file name for today's results of the benchmark ``stem`` (folder made)."""
    os.makedirs(RESULTS, exist_ok=True)
    base = os.path.join(RESULTS, f"{stem}-{datetime.date.today().isoformat()}")
    path, k = base + ".json", 2
    while os.path.exists(path):
        path, k = f"{base}-{k}.json", k + 1
    return path
