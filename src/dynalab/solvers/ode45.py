"""``ode45``: Dormand–Prince 5(4) with GNU Octave's step control."""

from __future__ import annotations

from .adaptive import integrate_adaptive
from .dense import dp5_quartic
from .step_control import AdaptiveMethod
from .tableaus import DORMAND_PRINCE_54

__all__ = ["ode45"]

ODE45 = AdaptiveMethod("ode45", DORMAND_PRINCE_54, dp5_quartic, refine_default=4)


def ode45(f, tspan, y0, options=None, *extra, loop="auto", backend="auto"):
    """Solve a non-stiff ODE ``y' = f(t, y)`` as GNU Octave's and MATLAB's ``ode45``.

    Dormand–Prince 5(4) pair [1]_ with local extrapolation (the 5th-order
    solution is propagated), first-same-as-last, and GNU Octave's step
    control: automatic initial step, max-norm error test
    ``max_i |e_i| / max(AbsTol_i, RelTol*max(|y_new_i|, |y_old_i|)) <= 1``,
    step factor ``min(1.5, max(0.8, 0.38^(1/6) * err^(-1/6)))``. With
    ``Refine=1`` and a two-element ``tspan`` the rows, step counts and values
    are those of Octave 7.3's ``ode45`` (to round-off).

    Parameters
    ----------
    f : callable
        ``f(t, y, *extra)`` returning dy/dt (list, tuple or array of len(y0)).
    tspan : array_like
        ``[t0, tf]`` (output at every step, refined) or ``[t0, t1, ..., tf]``
        (output exactly at those times). May decrease (backward in time).
    y0 : array_like
        Initial state.
    options : OdeOptions, optional
        From :func:`dynalab.odeset`. Defaults: RelTol 1e-3, AbsTol 1e-6,
        MaxStep ``0.1*|tf - t0|``, Refine 4 (each step adds rows at
        ``linspace(t_old, t_new, 5)[1:]`` from the quartic interpolant of
        Shampine [2]_, as MATLAB and Octave >= 8 do).
    *extra
        Extra arguments passed to ``f`` (and to Events) after ``t, y``.
    loop : {"auto", "numpy", "scalar"}, optional
        Which loop takes the steps (keyword only): "scalar", the generated scalar
        loop (at most 24 states, no Events, OutputFcn, Mass or NonNegative; several
        times less overhead per step), "numpy", the NumPy loop (every option), or
        "auto" (default), the scalar loop where it fits. Both take Octave's steps
        and give the same numbers to round-off.
    backend : {"auto", "numba", "python"}, optional
        Who runs the loop (keyword only; :mod:`dynalab.solvers.compiled`). A Python
        function ``f`` runs the Python loops: "numba" raises one line saying so (the
        compiled loop runs a model's kernel: ``dynalab.simulate(model, ...,
        backend="numba")``); "auto" and "python" are today's loops.

    Returns
    -------
    OdeResult
        ``t, y = sol``; ``sol.stats``; ``sol.te, sol.ye, sol.ie``; ``sol(tq)``.

    Notes
    -----
    Events are located by root finding on the interpolant; all components
    that fire in a step are recorded in time order and a terminal event ends
    the solution exactly at the event time (MATLAB's and Octave >= 8's
    behaviour, not Octave 7's straight-line estimate).

    References
    ----------
    .. [1] J. R. Dormand, P. J. Prince, "A family of embedded Runge-Kutta
       formulae", J. Comput. Appl. Math. 6 (1980) 19-26.
    .. [2] L. F. Shampine, "Some practical Runge-Kutta formulas", Math. Comp.
       46 (1986) 135-150.

    Examples
    --------
    >>> import dynalab
    >>> t, y = dynalab.ode45(lambda t, y: -y, [0, 1], [1.0])
    >>> round(float(y[-1, 0]), 4)
    0.3679
    """
    return integrate_adaptive(ODE45, f, tspan, y0, options, extra, loop, backend)
