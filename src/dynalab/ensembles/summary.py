"""``sweep(..., output="summary")``: mean, std, min, max and quantiles on a common time grid.

Julia's ``EnsembleSummary`` is the anchor. Every chunk runs its variants with
``tspan`` = the grid (with t0 and tf added): explicit output times are interpolated and
do not change the steps (Octave's rule, tested), so each variant's states at the grid's
times come from its own run. A chunk's part holds, per time and state, the count, the
mean, ``M2`` (the sum of squared deviations from the mean), min, max and one
:class:`.QuantileSketch` per time point; the fold merges the parts in variant order
(:class:`.chunks.OrderedFold`): Chan, Golub & LeVeque's parallel update for mean and M2
("Updating formulae and a pairwise algorithm for computing sample variances", 1979) and
:meth:`.QuantileSketch.merge`. Nothing of size n (variants) is kept: memory is flat in n.

* Exact quantiles while every time point holds <= ``capacity`` values: then they equal
  ``np.quantile(x, q, axis=0, method="linear")`` of all the variants bit for bit.
* The mean and std are summed in chunks, NumPy's ``np.mean`` pairwise: they agree to
  round-off (~1e-15 relative), and two chunkings agree to round-off, not bit for bit.
  The same chunking gives the same bits whatever the order the chunks complete in.
* A variant that fails (its run stops before tf, a sampled value outside its parameter's
  domain) counts at the times it reached (``count`` per time), is counted in ``failed``
  and the sweep warns once; the first :data:`MESSAGES_KEPT` messages are kept.

One sketch per time point (not one of shape ``(T, n_states)``): a failed variant adds
values at fewer times, and a sketch takes the same number of values in all its cells.
"""

from __future__ import annotations

import numbers
import os
import warnings

import numpy as np

from .._files import atomic_open
from ..i18n import _, language, ngettext
from ..solvers.step_control import SolverWarning
from .quantiles import QuantileSketch

__all__ = ["Summary", "EnsembleSummary", "SummaryFold", "summary_part", "level_name",
           "MESSAGES_KEPT", "DEFAULT_POINTS"]

#: The failed variants' messages a summary keeps (the first ones, with their indices).
MESSAGES_KEPT = 10
#: Time points of the default grid when ``tspan`` only gives t0 and tf.
DEFAULT_POINTS = 101
#: The rank error of an inexact sketch, as a fraction of the count (``quantiles.py``).
RANK_ERROR = 2.5


def level_name(q: float) -> str:
    """A quantile level's column name: ``0.05 -> "q05"``, ``0.5 -> "q50"``, ``0.025 -> "q2.5"``."""
    pct = float(f"{100 * q:.10g}")
    text = f"{pct:.10g}"
    return "q" + ("0" + text if pct < 10 and pct == int(pct) else text)


def _increasing(value):
    """``value`` as a 1-D float array of finite, strictly increasing numbers, or None."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return None
    if arr.ndim != 1 or arr.size == 0 or not np.isfinite(arr).all() or np.any(np.diff(arr) <= 0):
        return None
    return arr


class Summary:
    """What ``sweep(..., output=Summary(...))`` computes (``output="summary"``: the defaults).

    Parameters
    ----------
    times : array_like or None, optional
        The common time grid (s): 1-D, increasing, within ``tspan``. None: the sweep's
        ``tspan`` when it lists more than 2 times, else 101 equally spaced times from t0
        to tf.
    quantiles : sequence of float, optional
        The levels, increasing, in [0, 1] (default 5, 50 and 95 %).
    capacity : int, optional
        The values a time point's sketch keeps (>= 2, default 200): the quantiles are
        exact up to this many variants, within a rank error of ``2.5 / capacity`` of the
        count beyond (:class:`dynalab.ensembles.QuantileSketch`).

    Raises
    ------
    ValueError
        One line naming the bad argument.
    """

    def __init__(self, times=None, quantiles=(0.05, 0.5, 0.95), capacity: int = 200):
        self.times = None if times is None else _increasing(times)
        if times is not None and self.times is None:
            raise ValueError(_("times must be a non-empty 1-D sequence of increasing finite "
                               "numbers (s), got {got!r}").format(got=times))
        levels = _increasing(quantiles)
        if levels is None:
            raise ValueError(_("quantiles must be a non-empty 1-D sequence of increasing "
                               "levels in [0, 1], got {got!r}").format(got=quantiles))
        if levels.min() < 0 or levels.max() > 1:
            raise ValueError(_("quantiles must be levels in [0, 1], got {got!r}")
                             .format(got=quantiles))
        names = [level_name(q) for q in levels]
        if len(set(names)) < len(names):
            raise ValueError(_("quantiles must differ in their first 10 digits (as "
                               "percentages), got {got!r}").format(got=quantiles))
        self.quantiles = levels
        if isinstance(capacity, bool) or not isinstance(capacity, numbers.Integral) \
                or capacity < 2:
            raise ValueError(_("capacity must be an integer >= 2 (the values kept per time "
                               "point), got {got!r}").format(got=capacity))
        self.capacity = int(capacity)
        self.run_tspan = None

    def __repr__(self) -> str:
        times = None if self.times is None else f"<{len(self.times)} times>"
        return (f"Summary(times={times}, quantiles={self.quantiles.tolist()}, "
                f"capacity={self.capacity})")

    def on(self, tspan) -> Summary:
        """This summary for a sweep over ``tspan``: its times set, and the chunks' tspan.

        Raises
        ------
        ValueError
            ``tspan`` decreasing, or a time outside it.
        """
        tspan = np.asarray(tspan, dtype=float)
        t0, tf = float(tspan[0]), float(tspan[-1])
        if tf <= t0:
            raise ValueError(_("output=\"summary\" needs an increasing tspan, got t0 = {t0!r} "
                               "and tf = {tf!r}").format(t0=t0, tf=tf))
        times = self.times
        if times is None:
            times = tspan.copy() if len(tspan) > 2 else np.linspace(t0, tf, DEFAULT_POINTS)
        elif times[0] < t0 or times[-1] > tf:
            raise ValueError(_("times must lie within tspan [{t0!r}, {tf!r}] s, got "
                               "{first!r} to {last!r}").format(t0=t0, tf=tf,
                                                               first=float(times[0]),
                                                               last=float(times[-1])))
        bound = Summary(times, self.quantiles, self.capacity)
        bound.run_tspan = np.unique(np.concatenate([[t0], times, [tf]]))
        return bound


def _moments(X):
    """count (T,), mean, M2, min, max (T, n) of ``X`` (m, T, n), NaN rows not counted."""
    reached = ~np.isnan(X).any(axis=2)                     # (m, T)
    count = reached.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.nansum(X, axis=0) / count[:, None]
        M2 = np.nansum((X - mean) ** 2, axis=0)
    empty = count == 0
    mean[empty], M2[empty] = 0.0, 0.0
    # inf where a variant did not reach: the extremes of the others (+-inf where none)
    lo = np.min(np.where(reached[..., None], X, np.inf), axis=0, initial=np.inf)
    hi = np.max(np.where(reached[..., None], X, -np.inf), axis=0, initial=-np.inf)
    return reached, count, mean, M2, lo, hi


def summary_part(spec, start, stop, batch, good, problems) -> dict:
    """The summary of variants [start, stop): ``batch`` ran the ``good`` ones (in order)."""
    summary, n = spec.output, spec.model.n_states
    times = summary.times
    messages = [(start + j, problems[j]) for j in sorted(problems)]
    rows = np.flatnonzero(good)
    X = np.empty((0, len(times), n))
    if len(rows):  # the runs' rows at the grid, among those at run_tspan (t0, grid, tf)
        run_tspan = summary.run_tspan
        X = batch.at_times(run_tspan)[:, np.searchsorted(run_tspan, times)]
    for k, j in enumerate(rows.tolist()):
        if not batch.success[k]:
            messages.append((start + j, _("variant {i}: {message}").format(
                i=start + j, message=batch.message(k))))
    messages.sort()
    reached, count, mean, M2, lo, hi = _moments(X)
    sketches = []
    for t in range(len(times)):  # seeded by place: the same bits on any worker
        sketch = QuantileSketch((n,), summary.capacity, seed=start * len(times) + t)
        sketches.append(sketch.add(X[reached[:, t], t]))
    return {"start": start, "stop": stop, "count": count, "mean": mean, "M2": M2, "min": lo,
            "max": hi, "sketches": sketches, "failed": len(messages),
            "messages": messages[:MESSAGES_KEPT]}


class SummaryFold:
    """The summary's parts folded in variant order (``add(part)``, then ``result()``)."""

    def __init__(self, spec):
        self.spec = spec
        self.acc = None

    def add(self, part: dict) -> None:
        """Merge one chunk's part (the next in variant order) into the summary so far."""
        if self.acc is None:
            self.acc = {key: part[key] for key in ("count", "mean", "M2", "min", "max",
                                                   "sketches", "failed", "messages")}
            return
        acc = self.acc
        na, nb = acc["count"][:, None], part["count"][:, None]
        total = na + nb
        with np.errstate(invalid="ignore", divide="ignore"):
            delta = part["mean"] - acc["mean"]
            mean = np.where(total > 0, acc["mean"] + delta * (nb / total), 0.0)
            M2 = np.where(total > 0, acc["M2"] + part["M2"] + delta ** 2 * (na * nb / total),
                          0.0)
        acc.update(count=acc["count"] + part["count"], mean=mean, M2=M2,
                   min=np.minimum(acc["min"], part["min"]),
                   max=np.maximum(acc["max"], part["max"]), failed=acc["failed"] + part["failed"],
                   messages=(acc["messages"] + part["messages"])[:MESSAGES_KEPT])
        for mine, theirs in zip(acc["sketches"], part["sketches"]):
            if theirs.count:
                mine.merge(theirs)

    def result(self) -> EnsembleSummary:
        """The :class:`EnsembleSummary` (one warning when variants failed)."""
        spec, acc = self.spec, self.acc
        summary, model = spec.output, spec.model
        count = acc["count"]
        shape = (len(summary.times), model.n_states)
        empty = (count == 0)[:, None]
        with np.errstate(invalid="ignore", divide="ignore"):
            std = np.where((count >= 2)[:, None], np.sqrt(acc["M2"] / (count[:, None] - 1)),
                           np.nan)
        nan = np.full(shape, np.nan)
        levels = summary.quantiles
        quantiles = np.full((len(levels), *shape), np.nan)
        for t, sketch in enumerate(acc["sketches"]):
            if sketch.count:
                quantiles[:, t] = sketch.quantiles(levels, method="linear")
        exact = all(s.exact for s in acc["sketches"])
        result = EnsembleSummary(
            t=summary.times, mean=np.where(empty, nan, acc["mean"]), std=std,
            min=np.where(empty, nan, acc["min"]), max=np.where(empty, nan, acc["max"]),
            quantile_levels=levels, quantiles=quantiles, count=count, size=spec.size,
            failed=acc["failed"], messages=acc["messages"], exact=exact,
            rank_error=0.0 if exact else RANK_ERROR / summary.capacity, seed=spec.seed,
            model_name=model.name, state_names=model.state_names, units=model.state_units)
        if result.failed:
            warnings.warn(ngettext("sweep: {failed} variant of {size} failed (see res.failed "
                                   "and res.messages)",
                                   "sweep: {failed} variants of {size} failed (see res.failed "
                                   "and res.messages)", result.failed)
                          .format(failed=result.failed, size=result.size), SolverWarning,
                          stacklevel=6)
        return result


class EnsembleSummary:
    """The summary of a sweep on a common time grid (``sweep(..., output="summary")``).

    Attributes
    ----------
    t : ndarray, shape (T,)
        The time grid (s).
    mean, std, min, max : ndarray, shape (T, n_states)
        Over the variants that reached each time (``std``: ddof=1, MATLAB's ``std``; nan
        where ``count < 2``; all nan where ``count == 0``). In the states' units.
    quantile_levels : ndarray, shape (Q,)
    quantiles : ndarray, shape (Q, T, n_states)
        ``np.quantile(x, quantile_levels, axis=0, method="linear")`` while :attr:`exact`.
    count : ndarray of int, shape (T,)
        The variants that reached each time.
    size : int
        The variants asked for.
    failed : int
        The variants that failed (stopped early, or a sampled value outside its domain).
    messages : list of (int, str)
        The first failed variants (index, message), at most 10.
    exact : bool
        True while every time point held <= ``capacity`` values.
    rank_error : float
        The bound on a quantile's rank error, as a fraction of ``count`` (0 when exact).
    seed, state_names, units, model_name, lang
    """

    def __init__(self, *, t, mean, std, min, max, quantile_levels, quantiles, count, size,
                 failed, messages, exact, rank_error, seed, model_name, state_names, units):
        self.t, self.mean, self.std, self.min, self.max = t, mean, std, min, max
        self.quantile_levels, self.quantiles, self.count = quantile_levels, quantiles, count
        self.size, self.failed, self.messages = int(size), int(failed), list(messages)
        self.exact, self.rank_error, self.seed = bool(exact), float(rank_error), seed
        self.model_name = model_name
        self.state_names, self.units = list(state_names), list(units)
        self.lang = None  # sweep(..., lang=)

    def __repr__(self) -> str:
        return (f"EnsembleSummary(model={self.model_name!r}, size={self.size}, "
                f"failed={self.failed}, times={len(self.t)}, exact={self.exact})")

    def quantile(self, q) -> np.ndarray:
        """The quantile of level ``q`` (one of :attr:`quantile_levels`), shape (T, n_states)."""
        hit = np.flatnonzero(np.isclose(self.quantile_levels, q, rtol=0, atol=1e-12))
        if not hit.size:
            raise ValueError(_("q must be one of the summary's levels {levels}, got {got!r}")
                             .format(levels=", ".join(f"{v:g}" for v in self.quantile_levels),
                                     got=q))
        return self.quantiles[hit[0]]

    def columns(self) -> tuple[list, np.ndarray]:
        """The CSV's column names and values, shape (T, columns)."""
        names, cols = ["t"], [self.t]
        for k, state in enumerate(self.state_names):
            stats = [("mean", self.mean), ("std", self.std), ("min", self.min),
                     ("max", self.max)]
            stats += [(level_name(q), self.quantiles[j])
                      for j, q in enumerate(self.quantile_levels)]
            for label, values in stats:
                names.append(f"{state}_{label}")
                cols.append(values[:, k])
        names.append("count")
        cols.append(self.count.astype(float))
        return names, np.column_stack(cols)

    def to_csv(self, path) -> None:
        """Write one row per time: ``t``, per state ``NAME_mean, NAME_std, NAME_min,
        NAME_max, NAME_q05, NAME_q50, NAME_q95`` (from the levels), then ``count``.

        Numbers with full (``repr``) precision and a decimal point whatever the language
        (``nan`` where undefined); ``count`` as an integer. Written atomically."""
        names, values = self.columns()
        with atomic_open(path, "w", newline="", encoding="utf-8") as fh:
            fh.write(",".join(names) + "\n")
            for row, count in zip(values[:, :-1], self.count):
                fh.write(",".join([*(repr(float(v)) for v in row), str(int(count))]) + "\n")

    def plot(self, states=None, *, path: str | os.PathLike | None = None,
             lang: str | None = None, title: str | None = None, figsize=None, dpi=None):
        """The quantile bands per state against time (:func:`dynalab.plotting.bands.band_figure`).

        Parameters
        ----------
        states : list of str, optional
            Only these states (names), one panel each.
        path : str or path, optional
            Save the figure there too (``.png``, ``.svg``, ``.pdf``; atomically).
        lang : {"en", "es"} or None, optional
            The language of the texts (None: ``self.lang``, else the current one).
        title, figsize, dpi : optional
            The figure's title (default: model, variants, failed), inches, dots per inch.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from ..plotting.bands import band_figure
        from ..simulation_result import save_figure

        with language(lang or self.lang):
            fig = band_figure(self, states, title, figsize, dpi)
            if path is not None:
                save_figure(fig, path, self.quantiles, dpi=dpi or 150)
        return fig

    def save_figure(self, path, states=None, *, lang: str | None = None, dpi=150) -> str:
        """Draw the band figure into ``path`` (``.png``, ``.svg``, ``.pdf``), atomically.

        Returns the path written; raises ``FigureError`` / ``FileWriteError`` as
        :func:`dynalab.simulation_result.save_figure`."""
        self.plot(states, path=path, lang=lang, dpi=dpi)
        return os.fspath(path)
