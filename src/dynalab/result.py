"""The result every dynalab solver returns."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from .i18n import _

__all__ = ["OdeStats", "OdeResult"]


@dataclass
class OdeStats:
    """Work counters, as GNU Octave reports them.

    Attributes
    ----------
    nsteps : int
        Accepted steps.
    nfailed : int
        Rejected step attempts.
    nfevals : int
        Right-hand-side evaluations as Octave counts them (for ode45,
        ``6*attempts + 1``; the two evaluations of the automatic initial-step
        probe are not counted, as in Octave).
    npds, ndecomps, nlinsols : int
        Jacobian evaluations, LU decompositions and linear solves (stiff solvers).
    """

    nsteps: int = 0
    nfailed: int = 0
    nfevals: int = 0
    npds: int = 0
    ndecomps: int = 0
    nlinsols: int = 0

    def report(self) -> str:
        """The three lines Octave prints with ``Stats = "on"``."""
        return (_("Number of successful steps: {nsteps}\n"
                  "Number of failed attempts:  {nfailed}\n"
                  "Number of function calls:   {nfevals}")
                .format(nsteps=self.nsteps, nfailed=self.nfailed, nfevals=self.nfevals))


@dataclass
class OdeResult:
    """Solution of an initial value problem.

    Unpacks like Octave's two outputs: ``t, y = sol``, with ``t`` of shape
    ``(n,)`` and ``y`` of shape ``(n, m)`` (one column per component).
    Call it to evaluate the solution anywhere in its interval, like
    MATLAB's ``deval``: ``sol(0.5)`` has shape ``(m,)``, ``sol([0.1, 0.2])``
    shape ``(2, m)``.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Output times.
    y : ndarray, shape (n, m)
        Solution at those times.
    stats : OdeStats
        Step and evaluation counters.
    te, ye, ie : ndarray
        Event times ``(k,)``, states ``(k, m)`` and 0-based indices ``(k,)``
        of the event-function components that fired, in time order.
    success : bool
        False if the integration stopped before the end of ``tspan`` for any
        reason other than a terminal event.
    message : str
        Why the integration stopped.
    solver : str
        Name of the solver ("ode45", ...).
    loop : str
        The loop that ran ("numpy", "scalar", "scalar-kernel": the model's kernel pasted
        into the generated loop, "vectorised": a sweep); "" for other solvers.
    """

    t: np.ndarray
    y: np.ndarray
    stats: OdeStats = field(default_factory=OdeStats)
    te: np.ndarray = field(default_factory=lambda: np.empty(0))
    ye: np.ndarray = field(default_factory=lambda: np.empty((0, 0)))
    ie: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=int))
    success: bool = True
    message: str = ""
    solver: str = ""
    terminated_by_event: bool = False
    interpolant: Optional[Callable] = field(default=None, repr=False)
    loop: str = ""

    def __iter__(self):
        return iter((self.t, self.y))

    def __len__(self) -> int:
        return 2

    def __call__(self, tq):
        """Evaluate the solution at time(s) ``tq`` inside its interval."""
        if self.interpolant is None:
            if not self.solver:
                raise ValueError(_("this solver keeps no dense output"))
            raise ValueError(_("{solver} keeps no dense output").format(solver=self.solver))
        return self.interpolant(tq)

    def __repr__(self) -> str:
        m = self.y.shape[1] if self.y.ndim == 2 else 0
        return (f"OdeResult(solver={self.solver!r}, success={self.success}, "
                f"rows={len(self.t)}, components={m}, nsteps={self.stats.nsteps}, "
                f"nfailed={self.stats.nfailed}, nfevals={self.stats.nfevals}, "
                f"events={len(self.te)}, message={self.message!r})")
