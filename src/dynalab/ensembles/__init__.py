"""Ensembles (issue 18): many variants of a model, sampled or gridded (``docs/ensembles-design.md``).

Slice 1: :mod:`.sampling` (``dist.normal/uniform/lognormal``, ``grid``, the per-variant
draws that :func:`dynalab.sweep` takes with ``n=`` and ``seed=``). Slice 2:
:mod:`.chunks` (``sweep(chunk=)``, the chunk's task :func:`run_chunk`) and
:mod:`.outputs` (``sweep(output="final")`` -> :class:`EnsembleFinal`, ``output=f`` ->
:class:`EnsembleValues`). For the summaries to come: :mod:`.quantiles`
(:class:`QuantileSketch`, mergeable, exact up to its capacity) and :mod:`.summary`
(``sweep(output="summary")`` -> :class:`EnsembleSummary`, :class:`Summary` for its times,
levels and capacity). :mod:`.store`: ``sweep(store=)`` writes every run chunk by chunk
(:class:`Store`, :func:`load_store`).
"""

from .chunks import DEFAULT_CHUNK, ChunkSpec, run_chunk
from .outputs import EnsembleFinal, EnsembleValues
from .quantiles import QuantileSketch
from .store import Store, load_store
from .summary import EnsembleSummary, Summary
from .sampling import Distribution, LogNormal, Normal, Uniform, dist, grid

__all__ = ["Distribution", "Normal", "Uniform", "LogNormal", "dist", "grid",
           "EnsembleFinal", "EnsembleValues", "ChunkSpec", "run_chunk", "DEFAULT_CHUNK",
           "QuantileSketch", "Summary", "EnsembleSummary", "Store", "load_store"]
