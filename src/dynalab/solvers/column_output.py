"""The states of every variant of a vectorised sweep at explicit output times, in one pass.

``batch[i].x`` of a sweep run at an explicit ``tspan`` is made by
:func:`dynalab.solvers.store.assemble_output` from the variant's steps, gathered from the
column store (:class:`.store.StepColumns`). :func:`states_at_times` gives the same rows
for all variants at once, without building the runs: for every (variant, time) pair it
finds the step that holds the time, gathers that step's data from the store as
``batch.py``'s ``build`` does, and calls the step interpolant on all the pairs together.
The interpolants act on each pair on its own: element by element ufuncs, and ``matmul``
products that NumPy makes one per pair (a stacked product loops over its leading axis),
here on arrays of the same shapes and layout as ``build``'s (``(pairs, stages, n)``
contiguous), so the values are the same bits whatever the number of pairs in a call
(tested from blocks of one pair to whole sweeps: ``tests/test_sweep_at_times.py``).
"""

from __future__ import annotations

import numpy as np

__all__ = ["states_at_times", "rows_at", "BLOCK_FLOATS"]

#: Stage values (floats) gathered per block of pairs: ~8 MB, whatever the chunk.
BLOCK_FLOATS = 2 ** 20


def rows_at(t, x, times, n):
    """The rows of an output ``(t, x)`` at ``times``, NaN where the output has none.

    Parameters
    ----------
    t : ndarray, shape (m,)
        Output times, monotonic in the direction of ``times``.
    x : ndarray, shape (m, n)
        Output states.
    times : ndarray, shape (T,)
        The times to pick (increasing, or decreasing for a backward run).
    n : int
        Number of states.

    Returns
    -------
    ndarray, shape (T, n)
    """
    out = np.full((len(times), n), np.nan)
    sign = -1.0 if len(times) > 1 and times[-1] < times[0] else 1.0  # a backward run's
    rows = np.minimum(np.searchsorted(sign * t, sign * times), len(t) - 1)
    hit = t[rows] == times
    out[hit] = x[rows[hit]]
    return out


def _first_not_below(ends, lo, hi, q):
    """Per pair, the first position p in [lo, hi) with ``ends[p] >= q``, else hi: what
    ``np.searchsorted(ends[lo:hi], q, side="left")`` gives, for all pairs together."""
    a, b = lo.copy(), hi.copy()
    top = len(ends) - 1
    while True:
        open_ = a < b
        if not open_.any():
            return a
        mid = (a + b) // 2
        below = open_ & (ends[np.minimum(mid, top)] < q)
        a = np.where(below, mid + 1, a)
        b = np.where(open_ & ~below, mid, b)


def states_at_times(kernel, times, x0, order, bounds, t_old, h, x_new, stage_rows, kept,
                    stages, k_final, direction):
    """Each variant's output rows at the explicit ``times``, as ``batch[i].x`` holds them.

    Parameters
    ----------
    kernel : callable
        The step interpolant (:func:`.dense.dp5_quartic`, :func:`.dense.hermite_cubic`).
    times : ndarray, shape (T,)
        The explicit tspan (``times[0]`` = t0).
    x0 : ndarray, shape (size, n)
    order, bounds : ndarray
        The store's columns of variant i, in time order: ``order[bounds[i]:bounds[i + 1]]``.
    t_old, h : ndarray, shape (columns,)
    x_new : ndarray, shape (n, columns)
    stage_rows : list of ndarray, shape (n, columns)
        The stored stages, stage ``kept[slot]`` in ``stage_rows[slot]``.
    kept : tuple of int
    stages : int
        The pair's number of stages.
    k_final : ndarray, shape (size, n)
        The first stage after each variant's last step (its last step's last stage).
    direction : float
        +1.0 or -1.0.

    Returns
    -------
    ndarray, shape (size, T, n)
        Row t0 is x0; NaN at the times a variant did not reach (it stopped early).
    """
    size, n = x0.shape
    out = np.full((size, len(times), n), np.nan)
    out[:, 0] = x0
    lo, hi = bounds[:-1], bounds[1:]
    has = hi > lo
    if len(times) < 2 or not has.any():
        return out
    last = order[np.maximum(hi - 1, 0)]
    # Where build's output stops: the last step's end, t_old + h (t0 without steps).
    t_reach = np.where(has, t_old[last] + h[last], times[0])
    reach = has[:, None] & (direction * times[None, 1:] <= direction * t_reach[:, None])
    vi, tj = np.nonzero(reach)
    tj += 1
    # The step ends as PiecewiseInterpolant.step_index searches them, variant by variant.
    ends = direction * (t_old[order] + h[order])
    p = _first_not_below(ends, lo[vi], hi[vi], direction * times[tj])
    p = np.minimum(p, hi[vi] - 1)
    block = max(1, BLOCK_FLOATS // (stages * n))
    with np.errstate(over="ignore", invalid="ignore"):  # as assemble_output
        for start in range(0, len(vi), block):
            part = slice(start, start + block)
            out[vi[part], tj[part]] = _interpolate(
                kernel, times[tj[part]], vi[part], p[part], lo, hi, x0, order, t_old, h,
                x_new, stage_rows, kept, stages, k_final)
    return out


def _interpolate(kernel, tq, vi, p, lo, hi, x0, order, t_old, h, x_new, stage_rows, kept,
                 stages, k_final):
    """The interpolant at ``tq`` in the step at position ``p`` of variant ``vi``, pair by
    pair, from the same numbers and array layouts as ``build``'s ``assemble_output``."""
    n = x0.shape[1]
    # The block's steps (positions a .. b - 1 of ``order``, in variant order) read once
    # from the store: the pairs (a few per step) then gather from these small arrays.
    a, b = int(p[0]), int(p[-1]) + 1
    steps, here = order[a:b], p - a
    before = order[max(a - 1, 0):b]  # and the step before the first: the x_old
    x_steps = np.ascontiguousarray(x_new[:, before].T)
    here_new = here + (a > 0)
    # np.take along axis 0: the same copies as fancy indexing, a few times faster here.
    x_new_a = np.take(x_steps, here_new, axis=0)
    # A step starts where the previous one ended (a variant's first one at x0).
    x_old_a = np.take(x_steps, np.maximum(here_new - 1, 0), axis=0)
    first = p == lo[vi]
    x_old_a[first] = x0[vi[first]]
    # (steps, stages, n) as build's ks: then ks[here] contiguous, the same matmul path.
    ks = np.zeros((b - a, stages, n))
    for slot, j in enumerate(kept):
        ks[:, j] = stage_rows[slot][:, steps].T
    # First same as last: the next step's first stage, k_final after a variant's last.
    ks[:-1, -1] = ks[1:, 0]
    if b < len(order) and 0 in kept:
        ks[-1, -1] = stage_rows[kept.index(0)][:, order[b]]
    inside = np.arange(vi[0], vi[-1] + 1)
    inside = inside[(hi[inside] > lo[inside]) & (hi[inside] - 1 < b)]
    ks[hi[inside] - 1 - a, -1] = k_final[inside]
    ks = np.take(ks, here, axis=0)
    t_old_a, h_a = t_old[steps][here], h[steps][here]
    s = ((tq - t_old_a) / h_a)[:, None]
    y = kernel(x_old_a, x_new_a, ks, h_a, s)[:, 0]
    at_end = tq == t_old_a + h_a
    y[at_end] = x_new_a[at_end]
    return y
