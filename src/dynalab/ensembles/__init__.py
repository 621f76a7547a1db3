"""Ensembles (issue 18): many variants of a model, sampled or gridded (``docs/ensembles-design.md``).

Slice 1 (here): :mod:`.sampling` (``dist.normal/uniform/lognormal``, ``grid``, the
per-variant draws that :func:`dynalab.sweep` takes with ``n=`` and ``seed=``).
"""

from .sampling import Distribution, LogNormal, Normal, Uniform, dist, grid

__all__ = ["Distribution", "Normal", "Uniform", "LogNormal", "dist", "grid"]
