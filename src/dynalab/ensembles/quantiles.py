"""A mergeable quantile sketch per cell of a grid: exact up to ``capacity``, KLL beyond.

An ensemble summary (``output="summary"``) keeps, for each of the ``T`` points of a common
time grid (and each state), the 5/50/95 % quantiles of up to 10^6 variants, computed chunk
by chunk on several workers with memory flat in ``n``. :class:`QuantileSketch` holds one
sketch per cell of an array of ``shape`` (``(T,)``, ``(T, n_states)``...), all cells
updated together by NumPy (no Python loop over the values).

* While a cell holds ``<= capacity`` values, the sketch keeps them all and
  :meth:`QuantileSketch.quantiles` is ``np.quantile(values, q, axis=0, method=method)``
  bit for bit.
* Beyond, it is a compactor hierarchy (Karnin, Lang and Liberty, "Optimal quantile
  approximation in streams", FOCS 2016): level ``h`` holds values of weight ``2**h``;
  a level that grows past ``capacity`` is sorted and every other value (a random offset,
  0 or 1, per cell) goes up one level with twice the weight. Each compaction moves the
  rank of any value by at most its weight, with mean 0, so the errors of the levels
  largely cancel.

Rank error (measured, ``tests/test_quantiles.py``): the value returned for ``q`` has its
rank among all ``n`` values within ``eps * n`` of ``q * n`` with ``eps = 2.5 / capacity``.
Measured (normal, uniform and bimodal data, n = 10^5 and 10^6, 3 cells, 7 to 21
probabilities from 0.01 to 0.99, chunks of 64 to 10^4 added or ~100 chunks merged in any
order): capacity 200, 120 runs on 60 seeds: largest error ``1.62 / capacity``, median
``1.06 / capacity``; capacity 16, 32 and 1000, 10 seeds each: largest ``1.47``, ``0.97``
and ``1.87 / capacity``. Whatever the random offsets, the error is at most
``(floor(log2(n / capacity)) + 1) / capacity``: a level ``h`` compacts at most
``n / (2**h * capacity)`` times, each moving a rank by at most ``2**h``.

Memory: at most ``capacity`` values on each of at most ``floor(log2(n / capacity)) + 2``
levels: ``O(capacity * log2(n / capacity))`` floats per cell. Capacity 200, n = 10^6: at
most 14 levels * 200 floats = 22.4 kB per cell; measured 6.0 kB per cell at the end
(9.0 kB at most) with chunks of 1000, 3.8 kB with chunks of 5000, as the cascades leave
the low levels nearly empty (:attr:`QuantileSketch.nbytes`). Time: a chunk of 1000
samples on 2000 cells (500 time points, 4 states) is added in ~40 ms.
"""

from __future__ import annotations

import numbers
import reprlib

import numpy as np

from ..i18n import _
from .sampling import check_seed, fresh_seed

__all__ = ["QuantileSketch", "METHODS"]

#: The ``method`` names of ``np.quantile`` (used while a sketch is exact).
METHODS = ("inverted_cdf", "averaged_inverted_cdf", "closest_observation",
           "interpolated_inverted_cdf", "hazen", "weibull", "linear", "median_unbiased",
           "normal_unbiased", "lower", "higher", "midpoint", "nearest")


def _check_shape(shape) -> tuple[int, ...]:
    if isinstance(shape, (numbers.Integral, np.integer)) and not isinstance(shape, bool):
        shape = (shape,)
    try:
        dims = tuple(shape)
    except TypeError:
        dims = None
    if dims is None or not all(isinstance(d, (int, np.integer)) and not isinstance(d, bool)
                               and d >= 0 for d in dims):
        raise ValueError(_("shape must be an integer >= 0 or a tuple of them (the cells, "
                           "as (T,) time points), got {got!r}").format(got=shape))
    return tuple(int(d) for d in dims)


def _check_capacity(capacity) -> int:
    if (isinstance(capacity, bool) or not isinstance(capacity, (int, np.integer))
            or capacity < 2):
        raise ValueError(_("capacity must be an integer >= 2 (the values kept per level), "
                           "got {got!r}").format(got=capacity))
    return int(capacity)


class QuantileSketch:
    """Quantiles of many samples per cell, mergeable, in memory flat in the number of samples.

    Parameters
    ----------
    shape : int or tuple of int
        The cells: ``(T,)`` for ``T`` time points, ``(T, n_states)``...
    capacity : int, optional
        The values kept per level and cell (>= 2, default 200): exact up to this many
        samples, rank error within ``2.5 / capacity`` beyond (see the module's notes).
    seed : int or None, optional
        The seed of the compactions' random offsets (NumPy ``Generator(PCG64)``); the same
        seed and the same calls give the same numbers. None: fresh entropy, kept in
        :attr:`seed`.

    Notes
    -----
    Every cell receives the same number of samples (one row of ``values`` per sample),
    so all cells share one hierarchy of levels and are compacted together. NaN values
    are refused (:meth:`add` raises, the sketch unchanged): a caller drops its failed
    variants first. Infinite values are accepted and sort as the extremes (an interpolating
    ``method`` then gives NaN between two of them, as ``np.quantile`` does).

    References
    ----------
    Z. Karnin, K. Lang, E. Liberty, "Optimal quantile approximation in streams",
    FOCS 2016, arXiv:1603.05346.

    Examples
    --------
    >>> import numpy as np
    >>> s = QuantileSketch((3,), capacity=100, seed=1)
    >>> s.add(np.random.default_rng(0).normal(size=(50, 3)))
    QuantileSketch(shape=(3,), capacity=100, seed=1, count=50)
    >>> s.quantiles([0.05, 0.5, 0.95]).shape
    (3, 3)
    """

    def __init__(self, shape, capacity: int = 200, seed=0):
        self.shape = _check_shape(shape)
        self.capacity = _check_capacity(capacity)
        self.seed = fresh_seed() if seed is None else check_seed(seed)
        self.count = 0
        self._rng = np.random.Generator(np.random.PCG64(self.seed))
        # _levels[h]: the values of weight 2**h, shape (*shape, size_h): the samples on the
        # last axis, contiguous per cell, because sorting along it is ~4x faster.
        self._levels = [self._empty()]

    def __repr__(self):
        return (f"QuantileSketch(shape={self.shape}, capacity={self.capacity}, "
                f"seed={self.seed}, count={self.count})")

    def _empty(self) -> np.ndarray:
        return np.empty((*self.shape, 0))

    @property
    def exact(self) -> bool:
        """True while every value added is kept (no compaction yet)."""
        return len(self._levels) == 1

    @property
    def nbytes(self) -> int:
        """The bytes of the values held (all cells, all levels)."""
        return sum(level.nbytes for level in self._levels)

    def add(self, values) -> QuantileSketch:
        """Add ``m`` samples to every cell: ``values`` of shape ``(m, *shape)``.

        Raises
        ------
        ValueError
            One line naming ``values``: a wrong shape, not numbers, or a NaN.
        """
        try:
            values = np.asarray(values, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(_("values must be numbers of shape (m, {shape}), got {got}")
                             .format(shape=", ".join(map(str, self.shape)),
                                     got=reprlib.repr(values))) from None
        if values.ndim != len(self.shape) + 1 or values.shape[1:] != self.shape:
            raise ValueError(_("values must have shape (m, {shape}) (m samples per cell), "
                               "got shape {got}")
                             .format(shape=", ".join(map(str, self.shape)), got=values.shape))
        bad = np.isnan(values)
        if bad.any():
            first = tuple(int(i) for i in np.argwhere(bad)[0])
            raise ValueError(_("values: NaN at index {index} ({k} NaN in all); drop the "
                               "failed variants before adding").format(index=first,
                                                                       k=int(bad.sum())))
        if len(values):
            self._levels[0] = np.concatenate([self._levels[0], np.moveaxis(values, 0, -1)],
                                             axis=-1)
            self.count += len(values)
            self._compress()
        return self

    def merge(self, other: QuantileSketch) -> QuantileSketch:
        """Add ``other``'s samples (a disjoint set: another chunk's) to this sketch.

        ``other`` is not changed; this sketch's generator draws the new offsets.

        Raises
        ------
        ValueError
            ``other`` is not a :class:`QuantileSketch` of the same shape and capacity.
        """
        if not isinstance(other, QuantileSketch):
            raise ValueError(_("other must be a QuantileSketch, got {got}")
                             .format(got=type(other).__name__))
        if other is self:
            raise ValueError(_("other must be another sketch (a disjoint set of samples), "
                               "not this one"))
        if other.shape != self.shape or other.capacity != self.capacity:
            raise ValueError(_("other must have shape {shape} and capacity {capacity}, got "
                               "shape {oshape} and capacity {ocapacity}")
                             .format(shape=self.shape, capacity=self.capacity,
                                     oshape=other.shape, ocapacity=other.capacity))
        for h, level in enumerate(other._levels):
            if h == len(self._levels):
                self._levels.append(self._empty())
            self._levels[h] = np.concatenate([self._levels[h], level], axis=-1)
        self.count += other.count
        self._compress()
        return self

    def _compress(self) -> None:
        # One pass from the bottom: a compaction feeds the level above, which may then
        # overflow in turn; each level ends with <= capacity values.
        h = 0
        while h < len(self._levels):
            if self._levels[h].shape[-1] > self.capacity:
                if h + 1 == len(self._levels):
                    self._levels.append(self._empty())
                keep, up = self._compact(self._levels[h])
                self._levels[h] = keep
                self._levels[h + 1] = np.concatenate([self._levels[h + 1], up], axis=-1)
            h += 1

    def _compact(self, buffer):
        """Sorted ``buffer`` -> (held back, every other value of the rest from an offset)."""
        ordered = np.sort(buffer, axis=-1)
        even = ordered.shape[-1] // 2 * 2
        # An odd buffer holds its largest value back at its own weight (no rank error).
        held = ordered[..., even:]
        offset = self._rng.integers(0, 2, size=(*self.shape, 1))
        index = offset + 2 * np.arange(even // 2)
        return held, np.take_along_axis(ordered[..., :even], index, axis=-1)

    def quantiles(self, q, method: str = "linear") -> np.ndarray:
        """The quantiles ``q`` of each cell's samples.

        Parameters
        ----------
        q : float or sequence of float
            Probabilities in ``[0, 1]`` (0.05, 0.5, 0.95 for a 90 % band and the median).
        method : str, optional
            ``np.quantile``'s method, used while the sketch is :attr:`exact` (the result is
            then ``np.quantile(values, q, axis=0, method=method)`` bit for bit). Beyond,
            the estimate is the weighted ``"inverted_cdf"``: the smallest held value whose
            weighted rank reaches ``q * count``, whatever ``method``.

        Returns
        -------
        ndarray, shape ``(len(q), *shape)`` (``shape`` for a scalar ``q``)
        """
        probs = np.asarray(q, dtype=float) if _numbers(q) else None
        if probs is None or probs.ndim > 1 or np.isnan(probs).any() or (
                probs.size and (probs.min() < 0 or probs.max() > 1)):
            raise ValueError(_("q must be a probability or a 1-D sequence of them, each in "
                               "[0, 1], got {got!r}").format(got=q))
        if method not in METHODS:
            raise ValueError(_("method must be one of {choices}, got {got!r}")
                             .format(choices=", ".join(METHODS), got=method))
        if self.count == 0:
            raise ValueError(_("the sketch has no samples yet: add() values before asking "
                               "for quantiles"))
        if self.exact:
            return np.quantile(self._levels[0], probs, axis=-1, method=method)
        items = np.concatenate(self._levels, axis=-1)
        weights = np.concatenate([np.full(level.shape[-1], 2 ** h, dtype=np.int64)
                                  for h, level in enumerate(self._levels)])
        order = np.argsort(items, axis=-1, kind="stable")
        values = np.take_along_axis(items, order, axis=-1)
        cum = np.cumsum(weights[order], axis=-1)
        out = np.empty((probs.size, *self.shape))
        for j, p in enumerate(probs.reshape(-1)):      # a few probabilities, all cells at once
            # The first held value (in order) whose cumulative weight reaches p * count.
            index = np.minimum((cum < p * self.count).sum(axis=-1, keepdims=True),
                               items.shape[-1] - 1)
            out[j] = np.take_along_axis(values, index, axis=-1)[..., 0]
        return out.reshape(probs.shape + self.shape)


def _numbers(q) -> bool:
    try:
        np.asarray(q, dtype=float)
    except (TypeError, ValueError):
        return False
    return True
