"""Fixed-step Runge–Kutta methods for teaching: ``euler``, ``heun``, ``rk4``.

They take the step ``h`` the student chooses, with no error control, and
return the same :class:`~dynalab.result.OdeResult` as the adaptive solvers.
"""

from __future__ import annotations

import numpy as np

from ..i18n import _
from .._validation import check_step, check_tspan, check_y0, nan_on_failure, wrap_rhs
from ..result import OdeResult, OdeStats
from .dense import PiecewiseInterpolant, hermite_cubic
from .tableaus import EULER, HEUN, RK4, FixedTableau

__all__ = ["euler", "heun", "rk4"]

#: Refuse runs that would take more steps than this (a mistyped h, never a hang).
MAX_FIXED_STEPS = 10_000_000


def _grid(t_a, t_b, h):
    """Times from t_a to t_b with steps of h (the last one shorter if needed)."""
    span = t_b - t_a
    count = int(np.ceil(abs(span) / h * (1 - 1e-12)))
    count = max(count, 1)
    times = t_a + np.sign(span) * h * np.arange(count + 1)
    times[-1] = t_b
    return times


def integrate_fixed(tableau: FixedTableau, name, f, tspan, y0, h, extra):
    tspan = check_tspan(tspan)
    x0 = check_y0(y0)
    h = check_step(h, "h")
    expected = np.sum(np.ceil(np.abs(np.diff(tspan)) / h))
    if expected > MAX_FIXED_STEPS:
        raise ValueError(_("h = {h:g} would take about {expected:.3g} steps (more than "
                           "{most:.0e}); choose a larger h")
                         .format(h=h, expected=expected, most=MAX_FIXED_STEPS))
    rhs = nan_on_failure(wrap_rhs(f, tspan[0], x0, extra), x0.size)
    explicit = tspan.size > 2
    grid = np.concatenate([_grid(a, b, h)[(1 if i else 0):]
                           for i, (a, b) in enumerate(zip(tspan[:-1], tspan[1:]))])
    steps = grid.size - 1
    stages = len(tableau.c)
    n = x0.size
    X = np.empty((steps + 1, n))
    F = np.empty((steps + 1, n))  # f at the grid points, for the dense output
    X[0] = x0
    K = np.empty((stages, n))
    a, b, c = tableau.a, tableau.b, tableau.c
    x = x0
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(steps):
            t = grid[k]
            dt = grid[k + 1] - t
            K[0] = F[k] = rhs(t, x)
            for i in range(1, stages):
                K[i] = rhs(t + c[i] * dt, x + dt * (a[i, :i] @ K[:i]))
            x = x + dt * (b @ K)
            X[k + 1] = x
        F[-1] = rhs(grid[-1], x)
    finite = np.all(np.isfinite(X), axis=1)
    success = bool(finite.all())
    message = _("integration reached tf") if success else (
        _("the solution became non-finite at t = {t:.6g}; h may be too large for this "
          "problem (unstable)").format(t=grid[np.argmin(finite)]))
    hs = np.diff(grid)
    interpolant = PiecewiseInterpolant(grid[:-1], hs, X[:-1], X[1:],
                                       np.stack((F[:-1], F[1:]), axis=1), hermite_cubic, grid[-1])
    if explicit:
        rows = np.searchsorted(np.sign(tspan[-1] - tspan[0]) * grid,
                               np.sign(tspan[-1] - tspan[0]) * tspan)
        t_out, y_out = tspan.copy(), X[rows]
    else:
        t_out, y_out = grid, X
    stats = OdeStats(nsteps=steps, nfailed=0, nfevals=stages * steps + 1)
    if not success:
        import warnings

        from .step_control import SolverWarning
        warnings.warn(_("{solver}: {message}").format(solver=name, message=message),
                      SolverWarning, stacklevel=3)
    return OdeResult(t=t_out, y=y_out, stats=stats, success=success, message=message,
                     solver=name, interpolant=interpolant)


def euler(f, tspan, y0, h, *extra):
    """Forward Euler with fixed step ``h`` (order 1).

    Parameters
    ----------
    f : callable
        ``f(t, y, *extra)`` returning dy/dt.
    tspan : array_like
        ``[t0, tf]`` gives every step; with more elements, each interval
        between them is taken in steps of ``h`` (the last one shorter if
        ``h`` does not divide it) and only those times are returned.
    y0 : array_like
        Initial state.
    h : float
        Step size (positive; the direction comes from ``tspan``).

    Returns
    -------
    OdeResult
        ``stats.nfevals`` counts one call per stage plus one at the end
        (used by the dense output ``sol(tq)``, a cubic Hermite interpolant).
    """
    return integrate_fixed(EULER, "euler", f, tspan, y0, h, extra)


def heun(f, tspan, y0, h, *extra):
    """Heun's method (explicit trapezoidal rule, order 2) with fixed step ``h``.

    See :func:`euler` for the parameters.
    """
    return integrate_fixed(HEUN, "heun", f, tspan, y0, h, extra)


def rk4(f, tspan, y0, h, *extra):
    """The classical 4-stage Runge–Kutta method (order 4) with fixed step ``h``.

    See :func:`euler` for the parameters.
    """
    return integrate_fixed(RK4, "rk4", f, tspan, y0, h, extra)
