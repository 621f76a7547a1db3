"""Equilibria and trim points: ``f(t, x, u) = 0`` solved for the free states and inputs.

An *equilibrium* fixes the input and solves for the state; a *trim point*
fixes some states (e.g. the pendulum angle you want to hold) and solves for
the input that holds them, and for the other states ([1]_ sec. 5.3).

References
----------
.. [1] K. J. Åström, R. M. Murray, *Feedback Systems*, 2nd ed., Princeton
   University Press, 2021, sec. 5.3 (equilibrium points), 6.4.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..i18n import _
from . import _checks

__all__ = ["OperatingPoint", "equilibrium"]


@dataclass(frozen=True)
class OperatingPoint:
    """An equilibrium or trim point; unpacks as ``x, u = point``.

    Attributes
    ----------
    x : ndarray, shape (n_states,)
        State, in the model's state units.
    u : ndarray, shape (n_inputs,)
        Input, in the model's input units.
    residual : float
        ``max |f(t, x, u)|`` at the point (units of the state derivatives).
    free_states, free_inputs : tuple of str
        The names of the states and inputs that were solved for (the others
        kept their given values).
    nfev : int
        Evaluations of ``model.rhs``.
    """

    x: np.ndarray
    u: np.ndarray
    residual: float
    free_states: tuple
    free_inputs: tuple
    nfev: int

    def __iter__(self):
        return iter((self.x, self.u))


def equilibrium(model, x_guess, u=None, free_inputs=False, *, free_states=None, t: float = 0.0,
                tol: float = 1e-10, max_nfev: int = 2000) -> OperatingPoint:
    """Find ``(x, u)`` with ``f(t, x, u) = 0`` near a guess, by root finding.

    Parameters
    ----------
    model : Model
        Any dynalab model.
    x_guess : array_like, shape (n_states,)
        Starting state; the states that are not free keep these values.
    u : array_like, shape (n_inputs,), optional
        The input (a starting guess for the free inputs). Default zeros.
    free_inputs : bool or sequence of int or str, optional
        Inputs to solve for: False (default, an equilibrium at the given
        input), True (all: a trim point), or some input names / 0-based indices.
    free_states : sequence of int or str, optional, keyword-only
        States to solve for. Default: all of them. Fix the ones a trim
        point prescribes, e.g. ``free_states=["dth"]`` to hold ``th``.
    t : float, optional, keyword-only
        Time (s) for models with explicit time dependence. Default 0.
    tol : float, optional, keyword-only
        Accept the point when ``max |f| <= tol`` (units of the state
        derivatives). Default 1e-10.
    max_nfev : int, optional, keyword-only
        Budget of ``rhs`` evaluations. Default 2000.

    Returns
    -------
    OperatingPoint
        ``x, u = point``; also ``residual``, ``free_states``, ``free_inputs``.

    Raises
    ------
    ValueError
        Bad shapes or names, nothing free, or no point found (one line, with
        the residual reached).

    Notes
    -----
    `scipy.optimize.least_squares` on ``f``: Levenberg-Marquardt when there
    are at least as many equations as unknowns, trust-region reflective for
    fewer (then one of many solutions is returned). An equilibrium of a system with a cyclic
    coordinate (the Furuta arm angle) is not isolated; any of them is returned.

    Examples
    --------
    >>> from dynalab.models import get_model
    >>> x, u = equilibrium(get_model("pendulum"), [3.0, 0.0])
    >>> round(float(x[0]), 12)
    3.14159265359
    """
    from scipy.optimize import least_squares

    n, m = model.n_states, model.n_inputs
    x0 = _checks.vector(x_guess, "x_guess", n)
    u0 = np.zeros(m) if u is None else _checks.vector(u, "u", m)
    xs = tuple(range(n)) if free_states is None else _checks.indices(
        free_states, model.state_names, "free_states", "state")
    if free_inputs is True:
        us = tuple(range(m))
    elif free_inputs is False or free_inputs is None:
        us = ()
    else:
        us = _checks.indices(free_inputs, model.input_names, "free_inputs", "input")
    k = len(xs) + len(us)
    if k == 0:
        raise ValueError(_("equilibrium: nothing to solve for (no free state or input)."))
    t = float(t)
    nfev = [0]

    def split(z):
        x, uu = x0.copy(), u0.copy()
        x[list(xs)] = z[:len(xs)]
        uu[list(us)] = z[len(xs):]
        return x, uu

    def residual(z):
        nfev[0] += 1
        x, uu = split(z)
        f = np.asarray(model.rhs(t, x, uu), dtype=float).reshape(-1)
        return np.where(np.isfinite(f), f, 1e150)  # a failed evaluation pushes the solver away

    z0 = np.concatenate([x0[list(xs)], u0[list(us)]])
    try:
        # Levenberg-Marquardt for square and overdetermined systems: unlike Powell's hybrid
        # method it does not wander along a non-isolated set of equilibria (a cyclic angle)
        z = least_squares(residual, z0, method="lm" if n >= k else "trf", xtol=1e-15, ftol=1e-15,
                          gtol=1e-15, max_nfev=max_nfev).x
    except (ArithmeticError, np.linalg.LinAlgError) as exc:
        raise ValueError(_("equilibrium: the root finder failed near x_guess ({reason}).")
                         .format(reason=exc)) from None
    r = float(np.max(np.abs(residual(z))))
    if not r <= tol:
        if us:
            text = _("equilibrium: no trim point found near x_guess (max |dx/dt| = {residual:.3g} "
                     "after {nfev} evaluations of rhs); try another x_guess or u.")
        else:
            text = _("equilibrium: no equilibrium found near x_guess (max |dx/dt| = {residual:.3g} "
                     "after {nfev} evaluations of rhs); free an input, or try another x_guess.")
        raise ValueError(text.format(residual=r, nfev=nfev[0]))
    x, uu = split(z)
    return OperatingPoint(x, uu, r, tuple(model.state_names[i] for i in xs),
                          tuple(model.input_names[i] for i in us), nfev[0])
