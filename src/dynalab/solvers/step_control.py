"""GNU Octave's step control for ``ode45``/``ode23``, written once for the three loops.

The loops that drive an embedded pair (the NumPy loop of :mod:`.adaptive`, the
generated scalar loop of :mod:`.fast`, the vectorised sweep of :mod:`dynalab.batch`)
take from here everything that decides a step: the default options, the automatic
initial step, Octave's error norm ``N(v, w)``, the step-size law and its constants,
the work limits, the stop reasons and their messages, and the statistics. Where a
loop needs a formula in its own representation (NumPy vectors, lists of Python
floats, arrays of shape ``(n, k)`` with one column per variant, or source text for
the generated loop), the representations stand side by side here, with the same
operations in the same order, so that they give the same numbers bit for bit.

The constants and formulas are Octave 7.3's documented behaviour (``docs/octave-ode23.md``
and the shared ``octave-ode45.md``, found by running Octave as a black box), and
Hairer, Nørsett & Wanner, *Solving Ordinary Differential Equations I*, 2nd ed.,
Springer 1993, §II.4 (the initial step, the error norm, the step law).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from itertools import repeat
from typing import Callable, NamedTuple

import numpy as np

from ..i18n import _
from ..options import MAX_ROWS_DEFAULT, MAX_STEPS_DEFAULT
from ..result import OdeStats
from .tableaus import EmbeddedPair

__all__ = ["AdaptiveMethod", "SolverWarning", "RELTOL_DEFAULT", "ABSTOL_DEFAULT", "EPS",
           "FACMIN", "FACMAX", "SAFETY_ERR", "MAX_CONSECUTIVE_REJECTIONS", "STOP_CODES",
           "default_max_step", "tolerances", "RunSettings", "run_settings", "step_law",
           "step_factor", "step_factor_columns", "step_factor_source", "pow_libm", "nfevals", "step_stats", "norm_scaled",
           "norm_vv_scalar", "norm_vv_columns", "probe_step", "first_step", "initial_step",
           "initial_step_scalar", "initial_step_columns", "work_limits", "stop_message"]

#: Default tolerances (Octave's, MATLAB's and dynalab's).
RELTOL_DEFAULT, ABSTOL_DEFAULT = 1e-3, 1e-6
#: Machine epsilon, added to the error before the step law (Octave's ``err += eps``).
EPS = float(np.finfo(float).eps)
#: Step-size law (Octave's constants): factor = clip(fac * (1/err)^(1/(p+1)), FACMIN, FACMAX)
#: with fac = SAFETY_ERR^(1/(p+1)).
FACMIN, FACMAX, SAFETY_ERR = 0.8, 1.5, 0.38
MAX_CONSECUTIVE_REJECTIONS = 5000

#: Why a loop stopped: None (tf reached) and the codes :func:`stop_message` explains, in
#: the order the vectorised loop numbers them.
STOP_CODES = (None, "small", "rejections", "maxsteps", "maxrows")


class SolverWarning(UserWarning):
    """The integration stopped before the end of tspan."""


@dataclass(frozen=True)
class AdaptiveMethod:
    """An embedded pair with what the loops need to know about it."""

    name: str
    pair: EmbeddedPair
    kernel: Callable  # interpolant inside a step, see dense.py
    refine_default: int


# -- options ----------------------------------------------------------------------------


def default_max_step(t0: float, tf: float) -> float:
    """MaxStep when the option is not set: a tenth of the interval (s)."""
    return 0.1 * abs(tf - t0)


def tolerances(opts, n: int, stacklevel: int = 2):
    """RelTol and AbsTol of a run (defaults filled in), checked against ``n`` states.

    AbsTol is returned as given (a float, or an array of ``n`` entries). A RelTol below
    100 eps gives a :class:`SolverWarning` (``stacklevel`` counted from the caller).
    """
    rtol = RELTOL_DEFAULT if opts.RelTol is None else opts.RelTol
    atol = ABSTOL_DEFAULT if opts.AbsTol is None else opts.AbsTol
    if isinstance(atol, np.ndarray) and atol.size != n:
        raise ValueError(_("AbsTol must be a scalar or have {n} entries (one per component), "
                           "got {got}").format(n=n, got=atol.size))
    if rtol < 100 * EPS:
        warnings.warn(_("RelTol = {rtol:g} is below 100*eps; results may be dominated by "
                        "round-off").format(rtol=rtol), SolverWarning, stacklevel=stacklevel + 1)
    return rtol, atol


class RunSettings(NamedTuple):
    """The options of one run as every loop uses them (defaults filled in, checked)."""

    t0: float
    tf: float
    direction: float       #: +1 forward, -1 backward in time
    rtol: float
    atol: object           #: float, or ndarray (n,)
    normcontrol: bool
    maxstep: float         #: s
    refine: int
    explicit: bool         #: output at the times of tspan (more than two)
    max_attempts: int      #: MaxSteps
    max_accepted: int      #: accepted steps that fit MaxRows (see work_limits)


def run_settings(method, opts, tspan, n: int, stacklevel: int = 2) -> RunSettings:
    """The :class:`RunSettings` of ``method`` on ``n`` states over ``tspan`` (checked: a
    run that cannot fit its work limits is refused here, see :func:`work_limits`)."""
    values = dict(opts.items())  # (one call: attribute reads of OdeOptions cost more)
    t0, tf = float(tspan[0]), float(tspan[-1])
    rtol, atol = tolerances(opts, n, stacklevel + 1)
    maxstep = values.get("MaxStep")
    maxstep = default_max_step(t0, tf) if maxstep is None else maxstep
    refine = values.get("Refine")
    refine = method.refine_default if refine is None else refine
    explicit = tspan.size > 2
    max_attempts, max_accepted = work_limits(opts, t0, tf, maxstep, refine, explicit)
    return RunSettings(t0, tf, 1.0 if tf > t0 else -1.0, rtol, atol,
                       bool(values.get("NormControl")), maxstep, refine, explicit,
                       max_attempts, max_accepted)


# -- the step law -----------------------------------------------------------------------


def step_law(order: int) -> tuple:
    """``(exponent, fac)`` of the step law for a pair of error order ``order``."""
    exponent = 1 / (order + 1)
    return exponent, SAFETY_ERR ** exponent


def step_factor(err, exponent: float, fac: float):
    """The factor of the next step after an attempt with error ``err`` (``EPS`` added).

    A NaN error (a failed evaluation) gives FACMIN, as ``not factor > FACMIN`` says.
    """
    factor = fac * (1.0 / err) ** exponent
    if not factor > FACMIN:
        factor = FACMIN
    if factor > FACMAX:
        factor = FACMAX
    return factor


def step_factor_source(indent: str, power: str | None = None) -> list:
    """:func:`step_factor` as lines of the generated loop (``err`` in, ``factor`` out;
    ``exponent`` and ``fac`` are the loop's locals). ``power``: the name of a function
    ``power(a, b)`` to write instead of ``a ** b`` (the compiled loop's libm ``pow``)."""
    law = "(1.0 / err) ** exponent" if power is None else f"{power}(1.0 / err, exponent)"
    return [f"{indent}err += {EPS!r}",
            f"{indent}factor = fac * {law}",
            f"{indent}if not factor > {float(FACMIN)!r}: factor = {float(FACMIN)!r}",
            f"{indent}if factor > {float(FACMAX)!r}: factor = {float(FACMAX)!r}"]


_POWER_IS_LIBM: dict = {}


def _power_is_libm(exponent) -> bool:
    """Whether NumPy's power gives libm's pow for this exponent (checked on a sample once:
    some builds vectorise it with their own algorithm, e.g. on x86 with AVX-512)."""
    if exponent not in _POWER_IS_LIBM:
        sample = np.geomspace(1e-4, 1e4, 4001)
        reference = [v ** exponent for v in sample.tolist()]
        _POWER_IS_LIBM[exponent] = np.array_equal(np.power(sample, exponent), reference)
    return _POWER_IS_LIBM[exponent]


def pow_libm(values: np.ndarray, exponent: float) -> np.ndarray:
    """``values ** exponent`` with the C library's pow, as Python floats compute it.

    The step sizes of a sweep must be those of the single runs, which use Python floats:
    NumPy's power is used where it agrees with libm, else pow element by element.
    """
    if _power_is_libm(exponent):
        return np.power(values, exponent)
    return np.fromiter(map(pow, values.tolist(), repeat(exponent, len(values))), float,
                       len(values))


def step_factor_columns(err: np.ndarray, exponent: float, fac: float) -> np.ndarray:
    """:func:`step_factor` for each variant of a sweep (``err`` shape (k,), ``EPS`` added).

    The power is libm's (:func:`pow_libm`) where the factor is not clipped; elsewhere
    NumPy's (at most an ulp or two off, far from the bounds) decides the clipping alone.
    """
    inverse = 1.0 / err
    if inverse.size <= 256 or _power_is_libm(exponent):  # (sorting out would cost more)
        factor = fac * pow_libm(inverse, exponent)
    else:
        factor = fac * np.power(inverse, exponent)
        near = np.flatnonzero((factor > FACMIN * (1 - 1e-9)) & (factor < FACMAX * (1 + 1e-9)))
        if near.size:
            factor[near] = fac * pow_libm(inverse[near], exponent)
    factor = np.where(factor > FACMIN, factor, FACMIN)  # (NaN gives FACMIN, as 'not >')
    return np.minimum(factor, FACMAX)


# -- statistics -------------------------------------------------------------------------


def nfevals(stages: int, attempts: int) -> int:
    """f evaluations as Octave counts them: ``stages - 1`` per attempt (FSAL) and the first
    (the initial-step probe is not counted)."""
    return (stages - 1) * attempts + 1


def step_stats(stages: int, accepted: int, attempts: int) -> OdeStats:
    """The :class:`~dynalab.result.OdeStats` of a run."""
    return OdeStats(nsteps=accepted, nfailed=attempts - accepted,
                    nfevals=nfevals(stages, attempts))


# -- Octave's norm and the initial step -------------------------------------------------


def norm_scaled(v, w, rtol, atol, normcontrol):
    """Octave's N(v, w): the error of v measured against the size of w (NumPy vectors)."""
    if normcontrol:
        nv = np.sqrt(v @ v)
        return nv / max(np.max(atol), rtol * max(nv, np.sqrt(w @ w)))
    return np.max(np.abs(v) / np.maximum(atol, rtol * np.maximum(np.abs(v), np.abs(w))))


def norm_vv_scalar(v, rtol, atol, normcontrol):
    """Octave's N(v, v) on a list of floats (``atol`` a list), as :func:`norm_scaled`."""
    if normcontrol:
        nv = math.sqrt(sum(vi * vi for vi in v))
        return nv / max(max(atol), rtol * nv)
    worst = 0.0
    for vi, ai in zip(v, atol):
        av = abs(vi)
        sc = rtol * av
        q = av / (sc if sc > ai else ai)
        if q > worst or q != q:
            worst = q
    return worst


def norm_vv_columns(v, rtol, atol, normcontrol):
    """Octave's N(v, v) for each variant (columns of v, shape (n, k); ``atol`` shape (n,))."""
    if normcontrol:
        nv = np.sqrt(np.sum(v * v, axis=0))
        return nv / np.maximum(np.max(atol), rtol * nv)
    av = np.abs(v)
    return np.max(av / np.maximum(atol[:, None], rtol * av), axis=0)


def probe_step(d0, d1):
    """The probe step of the automatic initial step, from N(x0, x0) and N(f0, f0) (s)."""
    return 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * (d0 / d1)


def first_step(h0, dmax, order):
    """The automatic initial step (unsigned, s) from the probe ``h0`` and ``dmax``, the
    larger of N(f0, f0) and the estimate of the second derivative (Hairer, Nørsett &
    Wanner, §II.4)."""
    if dmax <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / dmax) ** (1 / (order + 1))
    return min(100 * h0, h1)


def initial_step(rhs, t0, x0, f0, order, rtol, atol, normcontrol, failed):
    """Octave's automatic first step for NumPy vectors (one extra f call, not counted).

    ``failed(exc)`` says whether an exception of the probe is an IEEE overflow (then the
    estimate is inf, as in Octave) or must propagate.
    """
    d0 = norm_scaled(x0, x0, rtol, atol, normcontrol)
    d1 = norm_scaled(f0, f0, rtol, atol, normcontrol)
    h0 = probe_step(d0, d1)
    # The probe always goes forward, also when integrating backward.
    try:
        f1 = rhs(t0 + h0, x0 + h0 * f0)
        df = f1 - f0
        d2 = (1 / h0) * norm_scaled(df, df, rtol, atol, normcontrol)
    except Exception as exc:
        if not failed(exc):
            raise
        d2 = np.inf
    return first_step(h0, max(d1, d2), order)


def initial_step_scalar(f, t0, x0, f0, order, rtol, atol, normcontrol, failed):
    """:func:`initial_step` for lists of floats (``atol`` a list)."""
    d0 = norm_vv_scalar(x0, rtol, atol, normcontrol)
    d1 = norm_vv_scalar(f0, rtol, atol, normcontrol)
    h0 = probe_step(d0, d1)
    try:
        f1 = f(t0 + h0, [x + h0 * fx for x, fx in zip(x0, f0)])
        df = [a - b for a, b in zip(f1, f0)]
        d2 = (1 / h0) * norm_vv_scalar(df, rtol, atol, normcontrol)
    except Exception as exc:
        if not failed(exc):
            raise
        d2 = math.inf
    # (a NaN d2 wins here, where max() above keeps d1: the two loops have always done so)
    return first_step(h0, d1 if d1 > d2 else d2, order)


def initial_step_columns(f, x, k0, order, rtol, atol, normcontrol):
    """:func:`initial_step` for each variant of a sweep (columns; ``f(x) -> (n, k)``).

    (Under NumPy's "ignore": an overflow in the probe is inf.)
    """
    d0 = norm_vv_columns(x, rtol, atol, normcontrol)
    d1 = norm_vv_columns(k0, rtol, atol, normcontrol)
    h0 = np.where((d0 < 1e-5) | (d1 < 1e-5), 1e-6, 0.01 * (d0 / d1))
    df = f(x + h0 * k0) - k0
    d2 = (1 / h0) * norm_vv_columns(df, rtol, atol, normcontrol)
    dmax = np.maximum(d1, d2)
    h1 = np.where(dmax <= 1e-15, np.maximum(1e-6, h0 * 1e-3),
                  pow_libm(0.01 / dmax, 1 / (order + 1)))
    return np.minimum(100 * h0, h1)


# -- work limits and stop messages ------------------------------------------------------


def work_limits(opts, t0: float, tf: float, maxstep: float, refine: int, explicit: bool):
    """Most step attempts and most accepted steps of a run (options MaxSteps, MaxRows).

    A run that cannot fit them even at its largest steps (``MaxStep``) is refused
    before it starts, so that a typo such as ``MaxStep = 1e-12`` or
    ``Refine = 1e8`` is answered at once instead of filling memory. With explicit
    output times the rows are the caller's, and only MaxSteps applies.

    Returns
    -------
    max_attempts, max_accepted : int
    """
    max_steps = MAX_STEPS_DEFAULT if opts.MaxSteps is None else opts.MaxSteps
    max_rows = MAX_ROWS_DEFAULT if opts.MaxRows is None else opts.MaxRows
    least = math.ceil(abs(tf - t0) / maxstep)  # steps needed at MaxStep
    if least > max_steps:
        raise ValueError(_("MaxStep = {maxstep:g} s needs at least {least:.3g} steps over "
                           "tspan, more than MaxSteps = {max_steps}: take a larger MaxStep, or "
                           "raise MaxSteps").format(maxstep=maxstep, least=least,
                                                    max_steps=max_steps))
    if explicit:
        return max_steps, max_steps
    if 1 + refine * least > max_rows:
        raise ValueError(_("Refine = {refine} gives at least {rows:.3g} output rows, more "
                           "than MaxRows = {max_rows}: lower Refine, or raise MaxRows")
                         .format(refine=refine, rows=1 + refine * least, max_rows=max_rows))
    return max_steps, (max_rows - 1) // refine


def stop_message(why, t: float, tf: float, opts) -> str:
    """The message of a run, for every loop: ``why`` is a code of :data:`STOP_CODES` (None:
    tf reached); ``opts`` gives the limits named by ``"maxsteps"``, ``"maxrows"``."""
    if why is None:
        return _("integration reached tf")
    max_attempts = MAX_STEPS_DEFAULT if opts.MaxSteps is None else opts.MaxSteps
    max_rows = MAX_ROWS_DEFAULT if opts.MaxRows is None else opts.MaxRows
    if why == "rejections":
        reason = _("{n} consecutive step rejections at t = {t:.17g}: the problem may be "
                   "stiff (try ode15s) or singular").format(n=MAX_CONSECUTIVE_REJECTIONS, t=t)
    elif why == "small":
        reason = _("step size became too small at t = {t:.17g} (a singularity or blow-up? "
                   "if the problem is stiff, try ode15s)").format(t=t)
    elif why == "maxsteps":
        reason = _("{n} step attempts (MaxSteps) reached at t = {t:.6g}: raise MaxSteps, or "
                   "check the model (if it is stiff, try ode15s)").format(n=max_attempts, t=t)
    elif why == "maxrows":
        reason = _("the output reached MaxRows = {n} rows at t = {t:.6g}: lower Refine, give "
                   "output times in tspan, or raise MaxRows").format(n=max_rows, t=t)
    else:  # pragma: no cover - the loops only make the codes above
        raise AssertionError(why)
    return _("integration stopped before tf = {tf:g}: {reason}").format(tf=tf, reason=reason)
