"""The result of :func:`dynalab.sweep` with ``output="full"``: every variant's run."""

from __future__ import annotations

import warnings

import numpy as np

from .i18n import _, language, ngettext
from .simulation_result import SimulationResult
from .solvers.column_output import rows_at
from .solvers.step_control import SolverWarning

__all__ = ["SweepResult", "warn_stopped"]


def warn_stopped(success: np.ndarray, stacklevel: int = 3) -> None:
    """The sweep's one warning when some variants stopped before the end of tspan."""
    if not success.all():
        size = len(success)
        warnings.warn(ngettext("sweep: {failed} of {size} variant stopped before the end of "
                               "tspan (see batch[i].message)",
                               "sweep: {failed} of {size} variants stopped before the end of "
                               "tspan (see batch[i].message)", size)
                      .format(failed=int(np.sum(~success)), size=size), SolverWarning,
                      stacklevel=stacklevel + 1)


class SweepResult:
    """The variants of a sweep: ``len(batch)``, ``batch[i]`` (a SimulationResult).

    Attributes
    ----------
    model : Model
        The base model (each variant's own model has its parameters).
    size : int
        Number of variants.
    x0 : ndarray, shape (size, n_states)
    u : ndarray, shape (size, n_inputs), or None for a shared signal
    params : dict
        Parameter values per variant, name -> ndarray (size,), for the swept ones.
    stats : list of OdeStats
    success : ndarray of bool, shape (size,)
    vectorised : bool
        True if the variants were integrated together.
    lang : str or None
        The language of ``sweep(..., lang=)`` (None: not given): ``batch[i]`` is made
        in it (its messages) and keeps it (its figures).
    seed : int or None
        The seed the random values were drawn from (``sweep(..., seed=)``, or the fresh
        one drawn for ``seed=None``): give it back to repeat the run. None: nothing random.
    samples : dict
        The drawn values, stream name (``"params.m1"``, ``"x0[1]"``, ``"u[0]"``) ->
        ndarray (size,); only the random ones.
    """

    def __init__(self, model, size, x0, u, params, builder, stats, success, vectorised,
                 final_states=None, ends=None, message_of=None, at_times=None):
        self.model = model
        self.size = size
        self.x0 = x0
        self.u = u
        self.params = params
        self._builder = builder
        self._cache: dict = {}
        self._stats = stats  # a list, or a function making it (on first use)
        self.success = success
        self.vectorised = vectorised
        self._final_states = final_states  # (size, n_states), or None: read from batch[i]
        self._ends = ends  # (t (size,), x (size, n)) of the output's last rows, or None
        self._message_of = message_of  # i -> batch[i].message without building it, or None
        self._at_times = at_times  # () -> the states at the explicit tspan (size, T, n), or None
        self.lang = None  # sweep(..., lang=)
        self.seed = None  # sweep(..., seed=), or the fresh one
        self.samples: dict = {}

    @property
    def stats(self) -> list:
        """Each variant's `OdeStats` (steps, failed attempts, evaluations)."""
        if callable(self._stats):
            self._stats = self._stats()
        return self._stats

    def __len__(self) -> int:
        return self.size

    def __getitem__(self, i: int) -> SimulationResult:
        if not isinstance(i, (int, np.integer)) or isinstance(i, bool):
            raise TypeError(_("batch index must be an integer, got {got}")
                            .format(got=type(i).__name__))
        if not -self.size <= i < self.size:
            raise IndexError(_("variant {i} out of range (the sweep has {size})")
                             .format(i=i, size=self.size))
        i = int(i) % self.size
        if i not in self._cache:
            with language(self.lang):  # its message in the sweep's language
                variant = self._builder(i)
            if variant.lang is None:
                variant.lang = self.lang
            self._cache[i] = variant
        return self._cache[i]

    def __iter__(self):
        return (self[i] for i in range(self.size))

    def final_states(self) -> np.ndarray:
        """The state at the end of each variant's run, shape (size, n_states)."""
        if self._final_states is not None:
            return self._final_states.copy()
        return np.array([self[i].x[-1] for i in range(self.size)])

    def ends(self) -> tuple:
        """``(t_final, x_final)``: each variant's last output row, ``batch[i].t[-1]`` (size,)
        and ``batch[i].x[-1]`` (size, n_states), without building the runs where it can."""
        if self._ends is not None:
            return self._ends[0].copy(), self._ends[1].copy()
        return (np.array([self[i].t[-1] for i in range(self.size)]),
                np.array([self[i].x[-1] for i in range(self.size)]))

    def at_times(self, tspan=None) -> np.ndarray:
        """Each variant's states at the sweep's explicit output times, shape (size, T,
        n_states): ``batch[i].x`` at those times bit for bit, NaN at the times variant i
        did not reach (it stopped early).

        Gathered in one pass over the sweep's steps, without building the runs, where the
        variants ran together at an explicit tspan (`tspan` is then not used). Otherwise
        the runs are built and their rows at `tspan` (the sweep's, T times) are picked;
        None: at the times of the longest run's output (the whole explicit tspan unless
        every variant stopped early).
        """
        if self._at_times is not None:
            return self._at_times()
        if tspan is None:
            times = max((self[i].t for i in range(self.size)), key=len)
        else:
            times = np.asarray(tspan, dtype=float)
        n = self.model.n_states
        out = np.empty((self.size, len(times), n))
        for i in range(self.size):
            res = self[i]
            out[i] = rows_at(res.t, res.x, times, n)
        return out

    def message(self, i: int) -> str:
        """``batch[i].message`` (why variant i stopped), without building its run where it can."""
        if self._message_of is not None and i not in self._cache:
            with language(self.lang):
                return self._message_of(int(i) % self.size)
        return self[i].message

    def __repr__(self) -> str:
        return (f"SweepResult(model={self.model.name!r}, size={self.size}, "
                f"vectorised={self.vectorised}, failed={int(np.sum(~self.success))})")
