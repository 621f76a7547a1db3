"""Issue 14 benchmark: a 10 s SCARA animation at 30 fps to GIF, HTML and MP4, next to the run.

Run: ``MPLBACKEND=Agg .venv/bin/python benchmarks/bench_animation.py [--profile]``. Prints
the median of 3 (seconds) of the simulation and of ``res.animate(path)`` for each format
(MP4 only when ffmpeg is installed), each file's size and its ratio to the run itself.
Target: the GIF in under 15 s on the project's 2-core machine. ``--profile`` adds the
cProfile table (cumulative time) of one HTML export: where the time goes.
"""

from __future__ import annotations

import cProfile
import os
import pstats
import statistics
import sys
import tempfile
import time

from dynalab import simulate
from dynalab.animation_writers import ffmpeg_path

ROUNDS = 3


def _timed(fn):
    start = time.perf_counter()
    out = fn()
    return time.perf_counter() - start, out


def main(profile: bool = False) -> None:
    formats = ["gif", "html"] + (["mp4"] if ffmpeg_path() else [])
    runs, files, sizes, res, anim = [], {f: [] for f in formats}, {}, None, None
    with tempfile.TemporaryDirectory() as folder:
        for _ in range(ROUNDS):
            seconds, res = _timed(lambda: simulate("scara", (0, 10), u=[3, 2, 0, 30]))
            runs.append(seconds)
            for fmt in formats:
                path = os.path.join(folder, f"scara.{fmt}")
                seconds, anim = _timed(lambda: res.animate(path, fps=30))
                files[fmt].append(seconds)
                sizes[fmt] = os.path.getsize(path)
        run = statistics.median(runs)
        print(f"scara 10 s run:              median {run * 1e3:8.1f} ms")
        for fmt in formats:
            median = statistics.median(files[fmt])
            goal = "; target < 15 s" if fmt == "gif" else ""
            print(f"scara {fmt:4s} {anim.n_frames} frames 30 fps: median {median:7.2f} s "
                  f"({sizes[fmt] / 1e6:5.1f} MB; {median / run:6.0f}x the run{goal})")
        if profile:
            path = os.path.join(folder, "scara.html")
            stats_file = os.path.join(folder, "html.prof")
            cProfile.runctx("res.animate(path, fps=30)", globals(), {"res": res, "path": path},
                            stats_file)
            pstats.Stats(stats_file).sort_stats("cumulative").print_stats(20)


if __name__ == "__main__":
    main(profile="--profile" in sys.argv[1:])
