"""``ode23``: Bogacki–Shampine 3(2) with GNU Octave's step control."""

from __future__ import annotations

from .adaptive import integrate_adaptive
from .dense import hermite_cubic
from .step_control import AdaptiveMethod
from .tableaus import BOGACKI_SHAMPINE_32

__all__ = ["ode23"]

ODE23 = AdaptiveMethod("ode23", BOGACKI_SHAMPINE_32, hermite_cubic, refine_default=1)


def ode23(f, tspan, y0, options=None, *extra, loop="auto", backend="auto"):
    """Solve a non-stiff ODE ``y' = f(t, y)`` as GNU Octave's and MATLAB's ``ode23``.

    Bogacki–Shampine 3(2) pair [1]_ (the 3rd-order solution is propagated,
    first-same-as-last, 3 new evaluations per attempt) with the same step
    control as :func:`dynalab.ode45`, exponent 1/4. Defaults: RelTol 1e-3,
    AbsTol 1e-6, MaxStep ``0.1*|tf - t0|``, Refine 1. Output between steps
    (explicit ``tspan`` times and ``sol(tq)``) uses the cubic Hermite
    interpolant from the step's end values and slopes.

    Parameters (``loop`` and ``backend`` too) and result are those of :func:`dynalab.ode45`.

    References
    ----------
    .. [1] P. Bogacki, L. F. Shampine, "A 3(2) pair of Runge-Kutta formulas",
       Appl. Math. Lett. 2 (1989) 321-325.
    """
    return integrate_adaptive(ODE23, f, tspan, y0, options, extra, loop, backend)
