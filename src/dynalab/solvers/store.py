"""The accepted steps of a run and what is made from them: stored stages, output rows.

Every loop (:mod:`.adaptive`, :mod:`.fast`, :mod:`dynalab.batch`) keeps per accepted
step its start time, size, start and end state and the stages its interpolant needs;
the output rows (``Refine`` rows per step, or the explicit ``tspan`` times) and the
dense output are built here, vectorised over the steps, by the same code for all.
"""

from __future__ import annotations

import numpy as np

from .dense import dp5_quartic, hermite_cubic
from .tableaus import DP5_MIDPOINT_WEIGHTS

__all__ = ["stored_stages", "unpack_steps", "StepColumns", "step_interpolator", "step_rows",
           "assemble_output", "refine_fractions"]


_STORED: dict = {}


def stored_stages(method) -> tuple:
    """Stages kept per accepted step: those the interpolant uses, but the last (FSAL)."""
    if method.name not in _STORED:
        _STORED[method.name] = _stored_stages(method)
    return _STORED[method.name]


def _stored_stages(method) -> tuple:
    s = method.pair.stages
    if method.kernel is dp5_quartic:
        return tuple(j for j in range(s - 1) if j == 0 or DP5_MIDPOINT_WEIGHTS[j] != 0)
    if method.kernel is hermite_cubic:
        return (0,)
    return tuple(range(s - 1))


def unpack_steps(method, steps, t0, x0, k_last, n):
    """Arrays t_old, h, x_old, x_new, K (m, stages, n), t_new from the generated loop's
    packed rows (``t_new, x_new, stages kept``: :func:`dynalab.solvers.fast.integrator_source`)."""
    stages = method.pair.stages
    kept = stored_stages(method)
    table = np.frombuffer(b"".join(steps), dtype=float).reshape(-1, 1 + n + len(kept) * n)
    m = len(table)
    t_new = table[:, 0]
    x_news = table[:, 1:1 + n]
    t_olds = np.empty(m)
    t_olds[0] = t0
    t_olds[1:] = t_new[:-1]
    x_olds = np.empty((m, n))
    x_olds[0] = x0
    x_olds[1:] = x_news[:-1]
    K = np.zeros((m, stages, n))
    blocks = table[:, 1 + n:].reshape(m, len(kept), n)
    for slot, j in enumerate(kept):
        K[:, j] = blocks[:, slot]
    K[:-1, -1] = K[1:, 0]           # first same as last
    K[-1, -1] = k_last
    return t_olds, t_new - t_olds, x_olds, x_news, K, t_new


class StepColumns:
    """The accepted steps of all variants, one column per step, in the order they come.

    Rows: ``t_old``, ``h``, ``x_new`` (n rows), then the stages ``0 .. depth - 1``
    (n rows each); ``variant`` says whose step a column is. Columns are written in
    place (no list of pieces to concatenate at the end); the arrays grow by doubling.
    """

    def __init__(self, n, depth, capacity):
        self.n, self.depth = n, depth
        self.data = np.empty((2 + n * (1 + depth), max(capacity, 16)))
        self.variant = np.empty(self.data.shape[1], dtype=np.intp)
        self.used = 0

    def add(self, variants, t_old, h, block):
        """Append one attempt of every active variant: ``variants`` holds each one's
        index, or -1 where the attempt was rejected (such a column belongs to nobody:
        copying all columns at once is cheaper than picking the accepted ones).

        ``block``: shape (1 + depth, n, k), ``x_new`` then the stages, k active variants.
        """
        count = len(variants)
        self._reserve(count)
        cols = slice(self.used, self.used + count)
        self.variant[cols] = variants
        self.data[0, cols] = t_old
        self.data[1, cols] = h
        self.data[2:, cols] = block.reshape(-1, count)
        self.used += count

    def add_rows(self, variant, t_start, rows, kept):
        """Append the steps of one variant from the scalar loop's packed rows
        (``t_new, x_new, stages kept``: see :func:`dynalab.solvers.fast.integrator_source`)."""
        n = self.n
        table = np.frombuffer(b"".join(rows), dtype=float).reshape(len(rows), -1)
        count = len(table)
        self._reserve(count)
        cols = slice(self.used, self.used + count)
        self.variant[cols] = variant
        t_new = table[:, 0]
        t_old = self.data[0, cols]
        t_old[0] = t_start
        t_old[1:] = t_new[:-1]      # a step starts where the previous one ended
        np.subtract(t_new, t_old, out=self.data[1, cols])
        self.data[2:2 + n, cols] = table[:, 1:1 + n].T
        for slot, j in enumerate(kept):
            self.data[2 + n * (1 + j):2 + n * (2 + j), cols] = \
                table[:, 1 + n * (1 + slot):1 + n * (2 + slot)].T
        self.used += count

    def _reserve(self, count):
        if self.used + count > self.data.shape[1]:
            grown = np.empty((self.data.shape[0], 2 * (self.used + count)))
            grown[:, :self.used] = self.data[:, :self.used]
            self.data = grown
            self.variant = np.concatenate((self.variant[:self.used],
                                           np.empty(grown.shape[1] - self.used, np.intp)))

    def columns(self):
        """``(variant, data)`` of the steps stored so far."""
        return self.variant[:self.used], self.data[:, :self.used]


def step_interpolator(kernel, t_old, h, x_old, x_new, K):
    """Interpolant of one step as a function of time (for event location)."""
    x_old_b, x_new_b, K_b, h_b = x_old[None], x_new[None], K[None], np.array([h])

    def interpolate(t):
        s = np.array([[(t - t_old) / h]])
        return kernel(x_old_b, x_new_b, K_b, h_b, s)[0, 0]

    return interpolate


def refine_fractions(refine):
    """Positions of the refined rows inside a step, as fractions; the last is the step end."""
    return np.arange(1, refine + 1) / refine


def step_rows(kernel, t_old, h, x_old, x_new, K, refine, times, out_index, t_end, direction):
    """Output rows of one accepted step (for OutputFcn)."""
    t_new = t_old + h
    if times is None:
        tq = t_old + h * refine_fractions(refine)
        tq[-1] = t_new
    else:
        later = times[out_index:]
        tq = later[direction * later <= direction * t_new]
    tq = tq[direction * tq <= direction * t_end]
    if t_end != t_new and (tq.size == 0 or tq[-1] != t_end):
        tq = np.append(tq, t_end)
    s = ((tq - t_old) / h)[None, :]
    y = kernel(x_old[None], x_new[None], K[None], np.array([h]), s)[0]
    y[tq == t_new] = x_new
    return tq, y


def assemble_output(*args):
    """Output rows ``t_out, y_out`` from the stored steps, vectorised over the steps.

    Arguments: ``kernel, t0, x0, t_olds, hs, x_olds, x_news, stages, interpolant, refine,
    times, direction, terminal_event, t_news`` (``times`` None unless explicit).

    (Under NumPy's "ignore": a run near the overflow limit has steps whose interpolant
    overflows, and inf is then the value, as the loop itself computes it.)
    """
    with np.errstate(over="ignore", invalid="ignore"):
        return _assemble_rows(*args)


def _assemble_rows(kernel, t0, x0, t_olds, hs, x_olds, x_news, stage_list, interpolant,
                   refine, times, direction, terminal_event, t_news=None):
    n = x0.size
    m = len(t_olds)
    if times is not None:
        t_reach = terminal_event[0] if terminal_event is not None else (
            t_olds[-1] + hs[-1] if m else t0)
        later = times[1:]
        tq = later[direction * later <= direction * t_reach]
        if terminal_event is not None and (tq.size == 0 or tq[-1] != t_reach):
            tq = np.append(tq, t_reach)
        if tq.size == 0:
            return times[:1].copy(), x0[None, :].copy()
        idx = interpolant.step_index(tq)
        t_old_a = np.asarray(t_olds)[idx]
        h_a = np.asarray(hs)[idx]
        x_new_a = np.asarray(x_news)[idx]
        s = ((tq - t_old_a) / h_a)[:, None]
        y = kernel(np.asarray(x_olds)[idx], x_new_a, np.asarray(stage_list)[idx], h_a, s)[:, 0]
        at_end = tq == t_old_a + h_a
        y[at_end] = x_new_a[at_end]
        if terminal_event is not None:
            y[-1] = terminal_event[1]
        return np.concatenate(([t0], tq)), np.vstack((x0[None, :], y))

    if m == 0:
        return np.array([t0]), x0[None, :].copy()
    t_old_a = np.asarray(t_olds)
    h_a = np.asarray(hs)
    x_new_a = np.asarray(x_news)
    # The step ends as computed by the loop (t_old + h can differ from t_new by an ulp).
    t_end_a = t_old_a + h_a if t_news is None else np.asarray(t_news)
    rows = 1 + refine * m
    t_out = np.empty(rows)
    y_out = np.empty((rows, n))
    t_out[0] = t0
    y_out[0] = x0
    if refine == 1:
        t_out[1:] = t_end_a
        y_out[1:] = x_new_a
    else:
        frac = refine_fractions(refine)
        # The same points as linspace(t_old, t_new, refine + 1)[1:] in each step.
        t_grid = t_out[1:].reshape(m, refine)
        np.multiply(h_a[:, None], frac[None, :-1], out=t_grid[:, :-1])
        t_grid[:, :-1] += t_old_a[:, None]
        t_grid[:, -1] = t_end_a
        s = frac[:-1] if kernel is dp5_quartic else np.broadcast_to(frac[:-1], (m, refine - 1))
        y_grid = y_out[1:].reshape(m, refine, n)
        y_grid[:, :-1] = kernel(np.asarray(x_olds), x_new_a, np.asarray(stage_list), h_a, s)
        y_grid[:, -1] = x_new_a
    if terminal_event is not None:
        te, ye = terminal_event[0], terminal_event[1]
        keep = np.concatenate(([True], direction * t_out[1:] < direction * te))
        t_out = np.append(t_out[keep], te)
        y_out = np.vstack((y_out[keep], ye[None, :]))
    return t_out, y_out
