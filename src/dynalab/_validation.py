"""Argument checks shared by every solver, with messages that name the argument."""

from __future__ import annotations

import numbers

import numpy as np

from .i18n import _, ngettext

__all__ = ["check_fun", "check_tspan", "check_y0", "check_step", "wrap_rhs", "check_options",
           "is_failed_evaluation", "nan_on_failure"]


def is_failed_evaluation(exc: BaseException) -> bool:
    """True if ``exc``, raised by a right-hand side inside a step, means a non-finite value.

    Python's floats raise where IEEE arithmetic (NumPy, Octave) gives inf or nan:
    ``math.exp(1000)``, ``1e200 ** 2``, ``1 / 0.0``, ``math.sqrt(-1)``. Inside a step,
    such a value is a failed step (rejected, the step shrinks), as in Octave. Other
    errors (a wrong length, a bug in the user's function) are not.
    """
    if isinstance(exc, ArithmeticError):  # OverflowError, ZeroDivisionError, FloatingPointError
        return True
    return isinstance(exc, ValueError) and str(exc) == "math domain error"


def nan_on_failure(rhs, n):
    """``rhs`` that gives nan where Python's floats raise (see :func:`is_failed_evaluation`).

    For solvers that take ``rhs`` as a black box (fixed-step, scipy's stiff solvers): a
    non-finite value is what IEEE arithmetic would give, and those solvers handle it.
    """
    def guarded(t, y):
        try:
            return rhs(t, y)
        except Exception as exc:
            if not is_failed_evaluation(exc):
                raise
            return np.full(n, np.nan)
    return guarded


def check_fun(fun, name="f"):
    if not callable(fun):
        raise TypeError(_("{name} must be a function f(t, y) returning dy/dt, got {got}")
                        .format(name=name, got=type(fun).__name__))


def check_tspan(tspan):
    """Return ``tspan`` as a 1-D float array with at least 2 finite, monotonic entries."""
    if type(tspan) in (tuple, list) and len(tspan) == 2 \
            and all(type(v) in (int, float) for v in tspan):
        # The common call (t0, tf): checked without NumPy's per-call overhead.
        t0, tf = float(tspan[0]), float(tspan[1])
        if t0 - t0 == 0.0 and tf - tf == 0.0 and t0 != tf:
            return np.array((t0, tf))
    if isinstance(tspan, (str, bytes)) or isinstance(tspan, numbers.Number):
        raise ValueError(_("tspan must be a vector [t0, tf] or [t0, t1, ..., tf], got {tspan!r}")
                         .format(tspan=tspan))
    try:
        arr = np.asarray(tspan, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(_("tspan must be a vector of numbers, got {tspan!r}")
                         .format(tspan=tspan)) from None
    if arr.ndim != 1 or arr.size < 2:
        raise ValueError(_("tspan must have at least 2 elements [t0, tf], got {tspan!r}")
                         .format(tspan=tspan))
    if not np.all(np.isfinite(arr)):
        raise ValueError(_("tspan must contain finite numbers, got {tspan!r}").format(tspan=tspan))
    if arr[0] == arr[-1] or arr[0] == arr[1]:
        raise ValueError(_("tspan must have different start and end times, got {tspan!r}")
                         .format(tspan=tspan))
    steps = np.diff(arr) * np.sign(arr[-1] - arr[0])
    if np.any(steps <= 0):
        raise ValueError(_("tspan must be strictly increasing or strictly decreasing"))
    return arr


def check_y0(y0):
    """Return ``y0`` as a 1-D float array of finite numbers."""
    if type(y0) is np.ndarray and y0.dtype == np.float64 and y0.ndim == 1 and y0.size \
            and np.isfinite(y0).all():
        return y0.copy()  # already a clean vector (the common case inside dynalab)
    if isinstance(y0, (str, bytes)):
        raise ValueError(_("y0 must be a number or a vector of numbers, got {y0!r}").format(y0=y0))
    try:
        arr = np.asarray(y0, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(_("y0 must be a number or a vector of numbers, got {y0!r}")
                         .format(y0=y0)) from None
    if np.iscomplexobj(np.asarray(y0)):
        raise ValueError(_("y0 must be real; complex initial values are not supported"))
    arr = arr.reshape(-1).copy()
    if arr.size == 0:
        raise ValueError(_("y0 must have at least one component"))
    if not np.all(np.isfinite(arr)):
        raise ValueError(_("y0 must contain finite numbers, got {y0!r}").format(y0=y0))
    return arr


def check_step(h, name="h"):
    if isinstance(h, bool) or not isinstance(h, (numbers.Real, np.floating, np.integer)) \
            or not np.isfinite(h) or h <= 0:
        raise ValueError(_("{name} must be a positive finite step size, got {h!r}")
                         .format(name=name, h=h))
    return float(h)


def _mass_solver(mass, n):
    """Return a function (t, y, rhs) -> M(t, y) \\ rhs, or None without a mass matrix."""
    if mass is None:
        return None
    import scipy.linalg  # only here: importing scipy costs a third of a second at start-up

    if callable(mass):
        def solve(t, y, rhs):
            m = np.asarray(mass(t, y), dtype=float)
            if m.shape != (n, n):
                raise ValueError(_("Mass(t, y) must return a {n}x{n} matrix, got shape {shape}")
                                 .format(n=n, shape=m.shape))
            try:
                return np.linalg.solve(m, rhs)
            except np.linalg.LinAlgError:
                raise ValueError(_("Mass(t, y) is singular at t = {t:.6g} (dynalab's explicit "
                                   "solvers need M invertible)").format(t=t)) from None
        return solve
    if mass.shape != (n, n):
        raise ValueError(_("Mass must be a {n}x{n} matrix for {n} components, got shape {shape}")
                         .format(n=n, shape=mass.shape))
    # As Octave's backslash: Cholesky for a symmetric positive definite matrix, else LU.
    if np.array_equal(mass, mass.T):
        try:
            factor = scipy.linalg.cho_factor(mass, lower=True)
            return lambda t, y, rhs: scipy.linalg.cho_solve(factor, rhs)
        except np.linalg.LinAlgError:
            pass
    lu = scipy.linalg.lu_factor(mass)
    if np.any(np.diag(lu[0]) == 0):
        raise ValueError(_("Mass must be non-singular (dynalab's explicit solvers need M invertible)"))
    return lambda t, y, rhs: scipy.linalg.lu_solve(lu, rhs)


def wrap_rhs(fun, t0, y0, extra, mass=None, name="f"):
    """Check ``fun`` at the initial point and return ``rhs(t, y) -> ndarray (n,)``.

    The first evaluation is checked for length and finiteness so that a wrong
    model is reported before any step is taken; later calls are left fast.
    """
    check_fun(fun, name)
    n = y0.size
    solve = _mass_solver(mass, n)
    try:
        first = fun(t0, y0.copy(), *extra)
    except Exception as exc:  # the user's function: say where it failed
        if is_failed_evaluation(exc):  # (no step to shrink at the initial point)
            raise ValueError(_("{name}(t0, y0) cannot be evaluated: no finite value "
                               "({error}: {exc})").format(name=name, error=type(exc).__name__,
                                                          exc=exc)) from None
        raise type(exc)(_("{name}(t0, y0) raised {error}: {exc}")
                        .format(name=name, error=type(exc).__name__, exc=exc)) from exc
    try:
        first = np.asarray(first, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(_("{name}(t, y) must return a vector of {n} numbers, got {first!r}")
                         .format(name=name, n=n, first=first)) from None
    if first.size != n:
        raise ValueError(ngettext("{name}(t, y) must return {n} value (one per component of y0), "
                                  "got {got}",
                                  "{name}(t, y) must return {n} values (one per component of y0), "
                                  "got {got}", n).format(name=name, n=n, got=first.size))
    if not np.all(np.isfinite(first)):
        raise ValueError(_("{name}(t0, y0) returned non-finite values {values!r}")
                         .format(name=name, values=first.reshape(-1)))
    column = first.shape != (n,)

    # Checked at every call (a shape test costs little next to f): an f whose output
    # changes length later in the run is named, not a broadcasting error.
    def wrong_length(value, t):
        return ValueError(ngettext("{name}(t, y) must return {n} value at every call; at "
                                   "t = {t:.6g} it returned {got}",
                                   "{name}(t, y) must return {n} values at every call; at "
                                   "t = {t:.6g} it returned {got}", n)
                          .format(name=name, n=n, t=t, got=np.size(value)))

    shape = (n,)
    if solve is None and not column and not extra:
        def rhs(t, y):
            value = np.asarray(fun(t, y), dtype=float)
            if value.shape != shape:
                if value.size != n:
                    raise wrong_length(value, t)
                value = value.reshape(n)
            return value
    else:
        def rhs(t, y):
            value = np.asarray(fun(t, y, *extra), dtype=float)
            if value.size != n:
                raise wrong_length(value, t)
            value = value.reshape(n)
            return value if solve is None else solve(t, y, value)
    return rhs


def check_options(options):
    from .options import OdeOptions

    if options is None:
        return OdeOptions()
    if not isinstance(options, OdeOptions):
        raise TypeError(_("options must be made by dynalab.odeset(...), got {got}")
                        .format(got=type(options).__name__))
    return options
