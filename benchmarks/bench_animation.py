"""Issue 14 benchmark: a 10 s SCARA animation at 30 fps to GIF, next to the run itself.

Run: ``MPLBACKEND=Agg .venv/bin/python benchmarks/bench_animation.py``. Prints the median
of 3 (seconds) of the simulation and of ``res.animate("scara.gif")``; target: the GIF
in under 15 s on the project's 2-core machine.
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time

from dynalab import simulate

ROUNDS = 3


def main() -> None:
    runs, gifs = [], []
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "scara.gif")
        for _ in range(ROUNDS):
            start = time.perf_counter()
            res = simulate("scara", (0, 10), u=[3, 2, 0, 30])
            runs.append(time.perf_counter() - start)
            start = time.perf_counter()
            anim = res.animate(path, fps=30)
            gifs.append(time.perf_counter() - start)
        size = os.path.getsize(path)
    print(f"scara 10 s run:            median {statistics.median(runs) * 1e3:8.1f} ms")
    print(f"scara GIF, {anim.n_frames} frames 30 fps: median {statistics.median(gifs):8.2f} s "
          f"({size / 1e6:.1f} MB; target < 15 s)")


if __name__ == "__main__":
    main()
