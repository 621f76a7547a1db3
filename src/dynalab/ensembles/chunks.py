"""Chunked sweeps: ``n`` variants split into chunks, each run by :func:`run_chunk`.

A chunk is variants ``[start, stop)``: it draws its own random values by slice
(:mod:`.sampling`, the same values whatever the chunking), runs the sweep's loop on them
and returns its part of the output (:mod:`.outputs`). :func:`run_chunk` is a pure function
of picklable arguments (a :class:`ChunkSpec` and the bounds): what a Dask worker will run.
"""

from __future__ import annotations

import sys
import time
import warnings
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from ..i18n import _
from .._progress import Progress
from ..solvers.step_control import SolverWarning
from .outputs import chunk_output, output_fold
from .sampling import draw_all, place_draws

__all__ = ["CHUNK_SECONDS", "ChunkSpec", "DEFAULT_CHUNK", "FLOOR_SECONDS", "OrderedFold",
           "PILOT", "check_chunk", "chunk_bounds", "guided_bounds", "run_chunk",
           "run_ensemble"]

#: Variants per chunk when ``chunk=None`` and the output is not "full" (memory stays flat).
DEFAULT_CHUNK = 4096
#: With a cluster, output "full" and ``chunk=None``: this many chunks (about 4 per worker
#: of a few machines), of at least FULL_CHUNK_MIN variants (not many tiny tasks).
FULL_CHUNKS, FULL_CHUNK_MIN = 16, 256
#: On a cluster, ``chunk=None`` and output "final" or a callable: chunks sized for at most
#: CHUNK_SECONDS and at least FLOOR_SECONDS of work each (a Dask task costs milliseconds:
#: many tiny tasks are Dask's known anti-pattern), from the time of a first chunk of PILOT
#: variants run here (:func:`guided_bounds`). 1 s, not less: a chunk's loop has a fixed
#: cost per step, so small chunks are slower per variant (SCARA: 20 us a variant in chunks
#: of 512, 14 us in chunks of 20 000), and the pilot (512 variants, that cost included)
#: sees a variant about twice as slow as it runs in large chunks. With 0.25 s, 10^5 SCARA
#: variants on 2 workers reached 76-79 % parallel efficiency; with 1 s, 78-84 %, median
#: 82 % (docs/ensembles-design.md).
CHUNK_SECONDS, FLOOR_SECONDS, PILOT = 1.0, 0.1, 512


def check_chunk(chunk):
    """``sweep(chunk=)`` as an int >= 1 or None, or one line naming chunk."""
    if chunk is None:
        return None
    if isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer)) or chunk < 1:
        raise ValueError(_("chunk must be an integer >= 1 (variants per chunk) or None, "
                           "got {got!r}").format(got=chunk))
    return int(chunk)


def chunk_bounds(n: int, chunk: int | None, output="full", distributed=False) -> list:
    """The ``(start, stop)`` of each chunk of ``n`` variants (see :data:`DEFAULT_CHUNK`;
    ``distributed``: output "full" in :data:`FULL_CHUNKS` chunks too)."""
    if chunk is None:
        if not (isinstance(output, str) and output == "full"):
            chunk = min(n, DEFAULT_CHUNK)
        elif distributed:  # the runs come back anyway: chunked only to share the work
            chunk = min(n, max(FULL_CHUNK_MIN, -(-n // FULL_CHUNKS)))
        else:
            chunk = n
        chunk = max(chunk, 1)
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
    store: Any = None  # sweep(store=): where each chunk's runs are written

    @property
    def size(self) -> int:
        """The number of variants."""
        return len(self.X0)

    def __getstate__(self):
        # A value shared by all variants is a broadcast view (one row): pickled as that row,
        # so a spec sent to a worker does not grow with the number of variants.
        state = dict(self.__dict__)
        state["X0"], state["U"] = _compact(self.X0), _compact(self.U)
        state["P"] = {name: _compact(arr) for name, arr in self.P.items()}
        return state

    def __setstate__(self, state):
        state["X0"], state["U"] = _expand(state["X0"]), _expand(state["U"])
        state["P"] = {name: _expand(arr) for name, arr in state["P"].items()}
        self.__dict__.update(state)


def _compact(arr):
    """A broadcast view as ("broadcast", its first row, its shape); other arrays as they are."""
    if isinstance(arr, np.ndarray) and arr.ndim and arr.shape[0] > 1 and arr.strides[0] == 0:
        return ("broadcast", np.array(arr[0]), arr.shape)
    return arr


def _expand(value):
    if isinstance(value, tuple) and value and value[0] == "broadcast":
        return np.broadcast_to(value[1], value[2])
    return value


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
    tuning = spec.tuning
    if _only_ends(spec):
        tuning = dict(tuning, keep_steps=False)
    if good.any():
        sub = (X0[good], None if U is None else U[good], {k: v[good] for k, v in P.items()})
        with warnings.catch_warnings():
            if not full:  # the failures are in the output, one warning for the sweep
                warnings.simplefilter("ignore", SolverWarning)
            batch = spec.runner(spec.model, spec.solver, spec.tspan, spec.opts, int(good.sum()),
                                sub[0], sub[1], spec.signal, sub[2], False, tuning)
    part = chunk_output(spec, start, stop, batch, good, problems, X0, U, P, samples)
    if spec.store is not None:  # the runs to write, taken off the part by OrderedFold.add
        from .store import store_part

        part["store"] = store_part(spec, start, stop, batch, good)
    return part


def _only_ends(spec: ChunkSpec) -> bool:
    """Whether the chunk's output needs each run's end only: "final", no store, and no
    output times (with times, a run that stops early ends its output at the last time it
    reached, an interpolated row)."""
    return (isinstance(spec.output, str) and spec.output == "final" and spec.store is None
            and len(spec.tspan) == 2)


def guided_bounds(start: int, size: int, per_variant: float, workers: int,
                  keeps_steps: bool) -> list:
    """The chunks of variants ``[start, size)`` on a cluster of ``workers``, for variants
    that take ``per_variant`` seconds each: large first, smaller towards the end (guided
    self-scheduling: each a ``1 / (2 x workers)`` share of the variants left), so that no
    worker waits long for the last one. Each chunk holds :data:`CHUNK_SECONDS` of work at
    most (and :data:`DEFAULT_CHUNK` variants at most for outputs whose chunks keep every
    step: memory) and :data:`FLOOR_SECONDS` at least, but for the last."""
    per_variant = max(per_variant, 1e-9)
    cap = max(1, int(CHUNK_SECONDS / per_variant))
    if keeps_steps:
        cap = min(cap, DEFAULT_CHUNK)
    floor = max(1, min(cap, int(FLOOR_SECONDS / per_variant)))
    bounds, lo = [], start
    while lo < size:
        rest = size - lo
        chunk = min(cap, max(floor, -(-rest // (2 * max(workers, 1)))))
        if rest - chunk < floor:  # (no last chunk smaller than the floor)
            chunk = rest
        bounds.append((lo, lo + chunk))
        lo += chunk
    return bounds


class OrderedFold:
    """The chunks' parts taken in any order, folded into the output in variant order.

    So the result does not depend on the order the chunks complete in (a summary's sums
    are added in one order: the same bits for any number of workers). A part's runs for
    ``sweep(store=)`` are written as it arrives. ``bounds``: the chunks, in variant order
    (more with :meth:`expect`)."""

    def __init__(self, spec: ChunkSpec, bounds=()):
        self.spec = spec
        self.fold = output_fold(spec)
        self.starts: list = []
        self.next = 0
        self.pending: dict = {}
        self.expect(bounds)

    def expect(self, bounds) -> None:
        """The chunks ``bounds`` follow those expected so far."""
        self.starts.extend(start for start, _stop in bounds)

    def add(self, part: dict) -> None:
        stored = part.pop("store", None)
        if stored is not None:
            from .store import write_part

            write_part(self.spec.store, part["start"], part["stop"], stored)
        self.pending[part["start"]] = part
        while self.next < len(self.starts) and self.starts[self.next] in self.pending:
            self.fold.add(self.pending.pop(self.starts[self.next]))
            self.next += 1

    def result(self):
        """The output, once every part has been added."""
        return self.fold.result()


def run_ensemble(spec: ChunkSpec, chunk, progress, client=None, later=None):
    """All the chunks of ``spec``: here one after the other (``client`` None), or on a
    Dask cluster (:mod:`.distributed`); their parts folded into the sweep's result.
    ``later(seconds, bar)``: told once, after the first chunk here, how many seconds the
    chunks left should take (an "auto" sweep's background compile)."""
    size = spec.size
    if progress is None:  # as the unchunked sweep
        progress = size >= 100 and hasattr(sys.stderr, "isatty") and sys.stderr.isatty()
    bar = Progress(size, progress)
    fold = OrderedFold(spec)
    # Sized by a pilot where each variant's row does not depend on the chunks ("final",
    # callables); a summary's sums do, in their last bits: fixed chunks, the same bits
    # in every run.
    per_variant = callable(spec.output) or (isinstance(spec.output, str)
                                            and spec.output == "final")
    if client is None or chunk is not None or not per_variant or size <= PILOT:
        bounds = chunk_bounds(size, chunk, spec.output, distributed=client is not None)
        fold.expect(bounds)
    else:  # sized on the cluster, once its workers are known
        bounds = _Pilot(spec, fold, bar).plan
    if client is None:
        began, done = time.perf_counter(), 0
        for start, stop in bounds:
            fold.add(run_chunk(spec, start, stop))
            bar.update(stop)
            done += stop - start
            if later is not None and done < size:
                later((time.perf_counter() - began) / done * (size - done), bar)
                later = None
    else:
        from .distributed import run_on_cluster

        run_on_cluster(spec, bounds, client, fold, bar)
    bar.close()
    return fold.result()


class _Pilot:
    """The first :data:`PILOT` variants run here and timed; the other chunks sized from
    that time (:func:`guided_bounds`) for the cluster's workers."""

    def __init__(self, spec, fold, bar):
        self.spec, self.fold, self.bar = spec, fold, bar

    def plan(self, workers: int) -> list:
        """Run the pilot chunk into the fold; the bounds of the chunks left."""
        spec, size = self.spec, self.spec.size
        self.fold.expect([(0, PILOT)])
        start = time.perf_counter()
        self.fold.add(run_chunk(spec, 0, PILOT))
        per_variant = (time.perf_counter() - start) / PILOT
        self.bar.update(PILOT)
        bounds = guided_bounds(PILOT, size, per_variant, workers, not _only_ends(spec))
        self.fold.expect(bounds)
        return bounds
