"""Watching a long run: a progress line, and a warning when the problem looks stiff.

The adaptive loops call a :class:`RunMonitor` every ``CHECK_EVERY`` step attempts
(microseconds per call: nothing next to 2048 steps). It does two things a student
needs when a run takes long:

* it warns, once, when the run looks stiff. On a stiff problem an explicit method is
  held at the edge of its stability region: ``|h| * rho(J)`` stays near the method's
  real stability boundary (about 3.3 for Dormand-Prince 5(4), 2.5 for Bogacki-Shampine
  3(2)) step after step, however loose the tolerance (Hairer & Wanner, Solving ODEs II,
  sec. IV.2, the stiffness test of DOPRI5). The monitor estimates ``rho(J)`` by a few
  power iterations on finite differences of f at the current state (5 extra calls of f,
  only in windows of tiny steps), and warns, naming ``ode15s``, when ``|h| rho`` is
  above ``STIFF_FRACTION`` of the boundary at two looks in a row.
* when a reporter is installed (the command line does, see :func:`reporting`), it
  prints a progress line once the run has taken ``PROGRESS_AFTER`` seconds: the
  simulated time, the steps and the rate, so that a run of millions of steps does not
  look hung.
"""

from __future__ import annotations

import contextlib
import math
import sys
import time
import warnings

from ..i18n import _

__all__ = ["RunMonitor", "reporting", "spectral_radius_estimate", "real_stability_boundary",
           "boundary_of", "CHECK_EVERY", "PROGRESS_AFTER"]

#: Step attempts between two looks of the monitor.
CHECK_EVERY = 2048
#: Only windows whose mean accepted step is below this fraction of |tf - t0| are examined.
STIFF_STEP = 1e-3
#: |h| rho(J) above this fraction of the stability boundary counts as held by stability.
STIFF_FRACTION = 0.8
#: Looks in a row that must find it so.
STIFF_LOOKS = 2
#: Seconds a run may take before the progress line appears, and between two lines.
PROGRESS_AFTER = 2.0
PROGRESS_EVERY = 1.0

_reporter = None  # where progress lines go (a text stream), set by `reporting`


@contextlib.contextmanager
def reporting(stream=None):
    """Print progress lines of long runs to ``stream`` (default stderr) inside the block."""
    global _reporter
    previous, _reporter = _reporter, (sys.stderr if stream is None else stream)
    try:
        yield
    finally:
        _reporter = previous


class RunMonitor:
    """What the loops call every ``CHECK_EVERY`` attempts (see the module docstring).

    Parameters
    ----------
    solver : str
        The solver's name, for the messages.
    t0, tf : float
        The run's span (s).
    max_attempts : int
        MaxSteps: the loop stops there, so the monitor never asks for a later look.
    f : callable
        ``f(t, x) -> sequence`` on lists of floats (the run's right-hand side), for the
        stiffness estimate.
    boundary : float
        Where the method's stability region ends on the negative real axis.
    """

    def __init__(self, solver: str, t0: float, tf: float, max_attempts: int, f, boundary):
        self.solver = solver
        self.t0, self.tf = t0, tf
        self.max_attempts = max_attempts
        self.f, self.boundary = f, boundary
        self.stream = _reporter
        self.start = self.last_print = time.perf_counter()
        self.printed = False
        self.warned = False
        self.held = 0  # looks in a row that found the step held by stability
        self._t, self._accepted = t0, 0

    def first_check(self) -> int:
        """The attempt count at which the loop first calls the monitor."""
        return min(CHECK_EVERY, self.max_attempts)

    def __call__(self, t: float, accepted: int, attempts: int, h: float, x) -> int:
        """Look at the run after ``attempts`` attempts; return when to look next.

        ``h`` is the last step attempted, ``x`` the state at ``t`` (a sequence of floats).
        """
        passed = accepted - self._accepted
        mean_step = abs(t - self._t) / passed if passed else 0.0
        self._t, self._accepted = t, accepted
        if not self.warned:
            self._look_for_stiffness(t, h, list(x), mean_step)
        if self.stream is not None:
            now = time.perf_counter()
            if now - self.start >= PROGRESS_AFTER and now - self.last_print >= PROGRESS_EVERY:
                self.last_print = now
                self._print(t, accepted, attempts, now)
        return min(attempts + CHECK_EVERY, self.max_attempts)

    def _look_for_stiffness(self, t, h, x, mean_step):
        if not 0 < mean_step < STIFF_STEP * abs(self.tf - self.t0):
            self.held = 0
            return
        rho = spectral_radius_estimate(self.f, t, x)
        if rho is None or abs(h) * rho < STIFF_FRACTION * self.boundary:
            self.held = 0
            return
        self.held += 1
        if self.held >= STIFF_LOOKS:
            self.warned = True
            from .step_control import SolverWarning

            warnings.warn(
                _("{solver}: the problem looks stiff at t = {t:.6g} s: the steps (about "
                  "{h:.2g} s) are held at the edge of the method's stability "
                  "(|h|*rho(J) = {hrho:.2g}), far below what the tolerances ask; an "
                  "implicit solver takes far fewer steps here: try ode15s")
                .format(solver=self.solver, t=t, h=abs(h), hrho=abs(h) * rho),
                SolverWarning, stacklevel=4)

    def _print(self, t, accepted, attempts, now):
        rate = attempts / (now - self.start)
        line = (_("{solver}: t = {t:.6g} of {tf:g} s, {accepted} steps ({failed} failed), "
                  "{rate:,.0f} steps/s, {elapsed:.0f} s")
                .format(solver=self.solver, t=t, tf=self.tf, accepted=accepted,
                        failed=attempts - accepted, rate=rate, elapsed=now - self.start))
        if _is_terminal(self.stream):  # one line, rewritten in place
            self.stream.write("\r" + line + "\033[K")
        else:
            self.stream.write(line + "\n")
        self.stream.flush()
        self.printed = True

    def close(self) -> None:
        """End the progress line (on a terminal the next output starts on a new line)."""
        if self.printed and _is_terminal(self.stream):
            self.stream.write("\n")
            self.stream.flush()


def spectral_radius_estimate(f, t, x, iterations: int = 4):
    """A lower estimate of the spectral radius of df/dx at (t, x), or None.

    Power iteration on J v, with J v taken by a forward difference of f: where one
    eigenvalue dominates (the stiff case) a few iterations find its size.
    """
    try:
        f0 = [float(v) for v in f(t, x)]
        scale = math.sqrt(sum(v * v for v in x)) or 1.0
        v = [1.0 / math.sqrt(len(x))] * len(x)
        rho = 0.0
        for _iteration in range(iterations):
            eps = 1.4901161193847656e-08 * scale  # sqrt(eps) of the state's size
            f1 = f(t, [xi + eps * vi for xi, vi in zip(x, v)])
            w = [(a - b) / eps for a, b in zip(f1, f0)]
            norm = math.sqrt(sum(wi * wi for wi in w))
            if not norm > 0 or norm == math.inf:
                return None if norm != 0 else 0.0
            rho = norm
            v = [wi / norm for wi in w]
        return rho
    except Exception:  # (the state at the edge of the model's domain: no estimate)
        return None


_BOUNDARIES: dict = {}


def boundary_of(method) -> float:
    """:func:`real_stability_boundary` of an adaptive method's pair, computed once."""
    if method.name not in _BOUNDARIES:
        _BOUNDARIES[method.name] = real_stability_boundary(method.pair)
    return _BOUNDARIES[method.name]


def real_stability_boundary(pair) -> float:
    """Where |R(-r)| first exceeds 1, R the stability polynomial of the pair's solution.

    ``R(z) = 1 + sum_k z^k b^T A^(k-1) 1`` for an explicit method; found on a grid
    of step 1e-3 (enough for a threshold).
    """
    import numpy as np

    a, b = np.asarray(pair.a, dtype=float), np.asarray(pair.b, dtype=float)
    coefficients = [1.0]
    power = np.ones(len(b))
    for _iteration in range(len(b)):
        coefficients.append(float(b @ power))
        power = a @ power
    r = np.arange(1, 20001) * 1e-3
    values = np.polyval(coefficients[::-1], -r)
    outside = np.flatnonzero(np.abs(values) > 1 + 1e-12)
    return float(r[outside[0]]) if outside.size else float(r[-1])


def _is_terminal(stream) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False
