"""Stiff solvers ``ode15s`` and ``ode23s``, backed by scipy.

dynalab does not write its own implicit solvers: ``ode15s`` runs scipy's
variable-order BDF method (``solve_ivp(method="BDF")``, orders 1-5, like
MATLAB's NDF-based ode15s) and ``ode23s`` runs scipy's Radau IIA method of
order 5 (``method="Radau"``; MATLAB's ode23s is a Rosenbrock method, which
scipy does not offer). They take the same call and return the same result
as :func:`dynalab.ode45`, but their step sequences are scipy's, not
MATLAB's or Octave's.
"""

from __future__ import annotations

import numpy as np

from ..i18n import _
from .._validation import check_options, check_tspan, check_y0, nan_on_failure, wrap_rhs
from ..options import MAX_STEPS_DEFAULT
from ..result import OdeResult, OdeStats
from .step_control import ABSTOL_DEFAULT, RELTOL_DEFAULT, default_max_step, work_limits

__all__ = ["ode15s", "ode23s"]


def _scipy_events(events, extra, t0, y0):
    """Turn a MATLAB-style events function into scipy's one-function-per-component form."""
    value, isterminal, direction = events(t0, y0, *extra)
    value = np.atleast_1d(np.asarray(value, dtype=float))
    isterminal = np.broadcast_to(np.atleast_1d(isterminal), value.shape)
    direction = np.broadcast_to(np.atleast_1d(direction), value.shape)
    out = []
    for i in range(value.size):
        def g(t, y, i=i):
            return float(np.atleast_1d(events(t, y, *extra)[0])[i])
        g.terminal = bool(isterminal[i])
        g.direction = float(np.sign(direction[i]))
        out.append(g)
    return out


def _budgeted(rhs, max_steps, name):
    """``rhs`` that refuses to be called more than a budget of times (never a hang).

    scipy's solvers have no step limit and do not expose their loop: the budget is
    ``4 * MaxSteps`` evaluations of f (a step takes one to a few, and a
    finite-difference Jacobian takes n now and then).
    """
    budget = 4 * max_steps
    calls = 0

    def counted(t, y):
        nonlocal calls
        calls += 1
        counted.last_t = t
        if calls > budget:
            raise ValueError(_("{name}: more than {budget} evaluations of f (MaxSteps = "
                               "{max_steps}) at t = {t:.6g}: raise MaxSteps, or check the "
                               "model").format(name=name, budget=budget, max_steps=max_steps,
                                               t=t))
        return rhs(t, y)
    counted.last_t = None
    return counted


def _solve_stiff(method, name, f, tspan, y0, options, extra):
    from scipy.integrate import solve_ivp  # imported when needed: it is slow to import

    opts = check_options(options)
    tspan = check_tspan(tspan)
    x0 = check_y0(y0)
    n = x0.size
    rhs = _budgeted(nan_on_failure(wrap_rhs(f, tspan[0], x0, extra, opts.Mass), n),
                    MAX_STEPS_DEFAULT if opts.MaxSteps is None else opts.MaxSteps, name)
    rtol = RELTOL_DEFAULT if opts.RelTol is None else opts.RelTol
    atol = ABSTOL_DEFAULT if opts.AbsTol is None else opts.AbsTol
    if isinstance(atol, np.ndarray) and atol.size != n:
        raise ValueError(_("AbsTol must be a scalar or have {n} entries (one per component), "
                           "got {got}").format(n=n, got=atol.size))
    kwargs = dict(method=method, rtol=rtol, atol=atol, dense_output=True)
    kwargs["max_step"] = (default_max_step(tspan[0], tspan[-1]) if opts.MaxStep is None
                          else opts.MaxStep)
    work_limits(opts, tspan[0], tspan[-1], kwargs["max_step"], 1, True)  # a tiny MaxStep: refused
    if opts.InitialStep is not None:
        kwargs["first_step"] = opts.InitialStep
    if tspan.size > 2:
        kwargs["t_eval"] = tspan
    if opts.Events is not None:
        kwargs["events"] = _scipy_events(opts.Events, extra, tspan[0], x0)
    with np.errstate(over="ignore", invalid="ignore"):
        try:
            sol = solve_ivp(rhs, (tspan[0], tspan[-1]), x0, **kwargs)
        except ValueError as exc:
            if "infs or NaNs" not in str(exc):  # (scipy's LU of a non-finite Jacobian)
                raise
            raise ValueError(_("{name}: f became non-finite near t = {t:.6g}, so its "
                               "Jacobian cannot be formed (a blow-up?)")
                             .format(name=name, t=rhs.last_t)) from None
    terminated = sol.status == 1
    success = sol.status >= 0
    stats = OdeStats(nsteps=max(len(sol.sol.ts) - 1, 0) if sol.sol is not None else 0,
                     nfailed=0, nfevals=sol.nfev, npds=sol.njev, ndecomps=sol.nlu,
                     nlinsols=0)
    result = OdeResult(t=sol.t, y=sol.y.T.copy(), stats=stats, success=success,
                       message=sol.message, solver=name, terminated_by_event=terminated,
                       interpolant=(lambda tq: _dense(sol.sol, tq)) if sol.sol else None)
    if opts.Events is not None:
        found = sorted((te, i) for i, times in enumerate(sol.t_events) for te in times)
        result.te = np.array([te for te, _i in found], dtype=float)
        result.ie = np.array([i for _te, i in found], dtype=int)
        result.ye = np.array([sol.sol(te) for te, _i in found], dtype=float).reshape(-1, n)
        if terminated and tspan.size > 2 and result.te.size:
            result.t = np.append(result.t, result.te[-1])
            result.y = np.vstack((result.y, result.ye[-1]))
    if not success:
        import warnings

        from .step_control import SolverWarning
        warnings.warn(_("{solver}: {message}").format(solver=name, message=sol.message),
                      SolverWarning, stacklevel=3)
    return result


def _dense(scipy_solution, tq):
    values = scipy_solution(np.asarray(tq, dtype=float))
    return values.T if values.ndim == 2 else values


def ode15s(f, tspan, y0, options=None, *extra):
    """Solve a stiff ODE with scipy's variable-order BDF method.

    Same call and result as :func:`dynalab.ode45`. Options used: RelTol,
    AbsTol, MaxStep, InitialStep, Events, Mass (a non-singular matrix or
    function; the problem is solved as ``y' = M \\ f``). ``stats.nfailed`` is
    0 because scipy does not report rejected steps; ``stats.npds`` and
    ``stats.ndecomps`` are scipy's Jacobian evaluations and LU decompositions.
    """
    return _solve_stiff("BDF", "ode15s", f, tspan, y0, options, extra)


def ode23s(f, tspan, y0, options=None, *extra):
    """Solve a stiff ODE with scipy's Radau IIA (order 5) method.

    MATLAB's ode23s is a Rosenbrock method that scipy does not have; Radau
    is the one-step implicit method scipy offers. Same call, options and
    result as :func:`ode15s`.
    """
    return _solve_stiff("Radau", "ode23s", f, tspan, y0, options, extra)
