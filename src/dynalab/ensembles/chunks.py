"""Chunked sweeps: ``n`` variants split into chunks, each run by :func:`run_chunk`.

A chunk is variants ``[start, stop)``: it draws its own random values by slice
(:mod:`.sampling`, the same values whatever the chunking), runs the sweep's loop on them
and returns its part of the output (:mod:`.outputs`). :func:`run_chunk` is a pure function
of picklable arguments (a :class:`ChunkSpec` and the bounds): what a Dask worker will run.
"""

from __future__ import annotations

import sys
import warnings
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from ..i18n import _
from .._progress import Progress
from ..solvers.step_control import SolverWarning
from .outputs import chunk_output, merge_outputs
from .sampling import draw_all, place_draws

__all__ = ["ChunkSpec", "DEFAULT_CHUNK", "check_chunk", "chunk_bounds", "run_chunk",
           "run_chunks"]

#: Variants per chunk when ``chunk=None`` and the output is not "full" (memory stays flat).
DEFAULT_CHUNK = 4096


def check_chunk(chunk):
    """``sweep(chunk=)`` as an int >= 1 or None, or one line naming chunk."""
    if chunk is None:
        return None
    if isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer)) or chunk < 1:
        raise ValueError(_("chunk must be an integer >= 1 (variants per chunk) or None, "
                           "got {got!r}").format(got=chunk))
    return int(chunk)


def chunk_bounds(n: int, chunk: int | None, output="full") -> list:
    """The ``(start, stop)`` of each chunk of ``n`` variants (see :data:`DEFAULT_CHUNK`)."""
    if chunk is None:
        chunk = n if isinstance(output, str) and output == "full" else min(n, DEFAULT_CHUNK)
    return [(start, min(start + chunk, n)) for start in range(0, n, chunk)]


@dataclass
class ChunkSpec:
    """Everything a chunk needs, picklable (the model, arrays and module-level functions).

    ``X0``, ``U``, ``P``: the non-random values of all variants (``U`` None for a shared
    ``signal``); ``randoms``: the distributions (:func:`.sampling.split_random`);
    ``runner(model, solver, tspan, opts, size, X0, U, signal, P, progress, tuning)``
    returns a :class:`dynalab.SweepResult`; ``output``: "full", "final" or a callable."""

    model: Any
    solver: Any
    tspan: np.ndarray
    opts: Any
    X0: np.ndarray
    U: np.ndarray | None
    signal: Any
    P: dict
    randoms: list
    seed: int | None
    tuning: dict
    runner: Callable
    output: Any = "full"
    params: list = field(default_factory=list)  # the swept parameters' names, in order


def _chunk_values(spec: ChunkSpec, start: int, stop: int):
    """X0, U, P of variants [start, stop) with their draws; the draws; the problems."""
    X0 = spec.X0[start:stop].copy()
    U = None if spec.U is None else spec.U[start:stop].copy()
    P = {name: arr[start:stop].copy() for name, arr in spec.P.items()}
    samples = draw_all(spec.randoms, spec.seed, start, stop) if spec.randoms else {}
    problems = place_draws(spec.model.parameters, spec.randoms, samples, X0, U, P, start)
    return X0, U, P, samples, problems


def run_chunk(spec: ChunkSpec, start: int, stop: int):
    """Run variants ``[start, stop)`` of ``spec``: the chunk's part of the output.

    For output "full" a sampled value outside its parameter's domain raises (one line
    naming the variant); for "final" and callables it marks that variant failed."""
    X0, U, P, samples, problems = _chunk_values(spec, start, stop)
    full = isinstance(spec.output, str) and spec.output == "full"
    if full and problems:
        raise ValueError(problems[min(problems)])
    good = np.array([j not in problems for j in range(stop - start)], dtype=bool)
    batch = None
    if good.any():
        sub = (X0[good], None if U is None else U[good], {k: v[good] for k, v in P.items()})
        with warnings.catch_warnings():
            if not full:  # the failures are in the output, one warning for the sweep
                warnings.simplefilter("ignore", SolverWarning)
            batch = spec.runner(spec.model, spec.solver, spec.tspan, spec.opts, int(good.sum()),
                                sub[0], sub[1], spec.signal, sub[2], False, spec.tuning)
    return chunk_output(spec, start, stop, batch, good, problems, X0, U, P, samples)


def run_chunks(spec: ChunkSpec, chunk, progress):
    """All the chunks, here, one after the other; their outputs merged."""
    size = len(spec.X0)
    bounds = chunk_bounds(size, chunk, spec.output)
    if progress is None:  # as the unchunked sweep
        progress = size >= 100 and hasattr(sys.stderr, "isatty") and sys.stderr.isatty()
    bar = Progress(size, progress)
    parts = []
    for start, stop in bounds:
        parts.append(run_chunk(spec, start, stop))
        bar.update(stop)
    bar.close()
    return merge_outputs(spec, parts)
