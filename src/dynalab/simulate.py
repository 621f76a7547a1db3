"""Simulate a model: close the model over its input, call a solver, name the results.

``simulate(Scara(), (0, 10), u=[3, 2, 0, 30])`` is the paper's SCARA run and
returns what ``ode45`` returns on ``model.rhs`` with that input: the same steps,
rows and statistics, values equal to round-off. Models that give a scalar form
of their right-hand side (``model.scalar_rhs``) are solved by the generated
scalar loop of :mod:`dynalab.solvers.fast`, several times faster for small
systems; the rules, and so the step sequence, are those of ``ode45``.

Examples
--------
The names of a run, the same run with Octave's option names, and a free pendulum (no
drive: ``u=0``):

>>> from dynalab import odeset, simulate
>>> res = simulate("mass_spring_damper", (0, 2), reltol=1e-8, abstol=1e-10)
>>> res.state_names, res.input_names
(('x', 'dx'), ('F',))
>>> same = simulate("mass_spring_damper", (0, 2), options=odeset(RelTol=1e-8, AbsTol=1e-10))
>>> bool((same.x == res.x).all())
True
>>> free = simulate("pendulum", (0, 5), x0=[1, 0], u=0, refine=1)
>>> free.stats.nsteps == len(free.t) - 1   # Refine 1: one row per step
True
"""

from __future__ import annotations

import warnings
from typing import Callable

import numpy as np

from . import simulate_lane, solvers as _solvers
from .solvers import compiled, fast
from .solvers.loop_choice import choose_loop
from ._validation import check_options, check_y0
from .i18n import _, check_language, language, ngettext
from .models import Model, get_model
from .signals import as_input
from .simulation_result import FIGURE_FORMATS, FigureError, SimulationResult, save_figure  # noqa: F401 (the names simulate exported first)

__all__ = ["simulate", "SimulationResult", "SOLVERS", "FigureError", "save_figure",
           "KEYWORD_OPTIONS", "options_from_keywords", "resolve_model"]

#: Solvers by name. The fixed-step ones need the step ``h``.
SOLVERS: dict[str, Callable] = {
    "ode45": _solvers.ode45, "ode23": _solvers.ode23,
    "ode15s": _solvers.ode15s, "ode23s": _solvers.ode23s,
    "euler": _solvers.euler, "heun": _solvers.heun, "rk4": _solvers.rk4,
}
FIXED_STEP = ("euler", "heun", "rk4")


def _resolve_solver(solver):
    if callable(solver):
        return getattr(solver, "__name__", "solver"), solver
    if isinstance(solver, str) and solver.lower() in SOLVERS:
        return solver.lower(), SOLVERS[solver.lower()]
    raise ValueError(_("solver must be one of {choices} (or a function), got {solver!r}")
                     .format(choices=", ".join(SOLVERS), solver=solver))


#: The options each built-in solver reads; any other option set is refused, not ignored.
_USED_OPTIONS = {
    "ode15s": ("RelTol", "AbsTol", "MaxStep", "InitialStep", "Events", "Mass", "MaxSteps"),
    "ode23s": ("RelTol", "AbsTol", "MaxStep", "InitialStep", "Events", "Mass", "MaxSteps"),
}


def _check_solver_arguments(name, solve, options, h):
    """Refuse a step size for an adaptive solver and options a solver does not read."""
    if solve is not SOLVERS.get(name):
        return  # a user's own solver function: it decides what it takes
    if name in FIXED_STEP:
        if h is None:
            raise ValueError(_("solver {name!r} is fixed-step: give the step size h")
                             .format(name=name))
        set_options = [] if options is None else _option_names(options)
        if set_options:
            raise ValueError(_("options ({options}) are not used by the fixed-step solver "
                               "{name!r}; it takes only the step size h")
                             .format(options=", ".join(set_options), name=name))
        return
    if h is not None:
        raise ValueError(_("h is only for the fixed-step solvers ({fixed}); {name} chooses "
                           "its own steps (set RelTol, AbsTol, MaxStep instead)")
                         .format(fixed=", ".join(FIXED_STEP), name=name))
    used = _USED_OPTIONS.get(name)
    if used is not None and options is not None:
        unused = [k for k in _option_names(options) if k not in used]
        if unused:
            raise ValueError(_("option {option} is not used by {name}; it reads {used}")
                             .format(option=unused[0], name=name, used=", ".join(used)))


def _option_names(options):
    """Names of the options that are set."""
    from .options import OdeOptions

    if not isinstance(options, OdeOptions):
        raise TypeError(_("options must be made by dynalab.odeset(...), got {got}")
                        .format(got=type(options).__name__))
    return [k for k, _value in options.items()]


#: The option keywords of `simulate` and `sweep` and their odeset names.
KEYWORD_OPTIONS = {"reltol": "RelTol", "abstol": "AbsTol", "refine": "Refine",
                   "max_step": "MaxStep", "initial_step": "InitialStep",
                   "max_steps": "MaxSteps", "max_rows": "MaxRows"}


def options_from_keywords(options, solver, **keywords):
    """``options=odeset(...)`` built from the keywords ``reltol=``, ``refine=``, ...

    Parameters
    ----------
    options : OdeOptions or None
        What the caller passed as ``options``.
    solver : str or callable
        The solver, to refuse keywords a fixed-step solver would not read.
    **keywords
        The names of `KEYWORD_OPTIONS`; None means not given.

    Returns
    -------
    OdeOptions or None
        `options` when no keyword is given, else ``odeset`` of the keywords.

    Raises
    ------
    ValueError
        Keywords together with `options` (which one would win is a guess), a
        keyword for a fixed-step solver, or a bad value (odeset's message).
    """
    given = {k: v for k, v in keywords.items() if v is not None}
    if not given:
        return options
    names = ", ".join(f"{k}=" for k in given)
    if options is not None:
        raise ValueError(_("give the solver options either as keywords ({names}) or as "
                           "options=odeset(...), not both").format(names=names))
    name = solver.lower() if isinstance(solver, str) else None
    if name in FIXED_STEP:
        raise ValueError(ngettext("{names} is not used by the fixed-step solver {name!r}; "
                                  "it takes only the step size h",
                                  "{names} are not used by the fixed-step solver {name!r}; "
                                  "it takes only the step size h", len(given))
                         .format(names=names, name=name))
    from .options import odeset

    return odeset(**{KEYWORD_OPTIONS[k]: v for k, v in given.items()})


def simulate(model, tspan, x0=None, u=None, solver="ode45", options=None, h=None,
             check=False, check_band=None, check_tighten=None, *, reltol=None, abstol=None,
             refine=None, max_step=None, initial_step=None, max_steps=None, max_rows=None,
             loop="auto", backend="auto", lang=None):
    """Simulate ``model`` over ``tspan`` with input ``u``.

    Parameters
    ----------
    model : Model or str
        A model instance (``Scara(m1=10)``) or a registry name (``"scara"``).
    tspan : array_like
        ``(t0, tf)`` or explicit output times, in seconds.
    x0 : array_like, optional
        Initial state (``model.default_x0`` if omitted).
    u : None, number, array_like, callable u(t) or u(t, x), or controller, optional
        Input: a constant vector, a signal of time, or a feedback law (``model.default_u``
        if omitted; see :func:`dynalab.signals.as_input`). A controller with states
        (``dynalab.control.PID``) is integrated with the plant: the result has the
        plant's states, then the controller's (``int_e_th``); `x0` may give the plant's
        only. ``Switched``, ``Sampled``: ``simulate_closed_loop`` (ode45, `options`).
    solver : str or callable, optional
        ``"ode45"`` (default), ``"ode23"``, ``"ode15s"``, ``"ode23s"``, or a
        fixed-step ``"euler"``, ``"heun"``, ``"rk4"`` (these need ``h``).
    options : OdeOptions, optional
        From :func:`dynalab.odeset`. Refused (ValueError) for the fixed-step
        solvers unless None or empty, and when it sets an option the solver does
        not read (``Refine`` with ``ode15s``): nothing is silently ignored.
    h : float, optional
        Step size for the fixed-step solvers (s); refused for the others.
    check, check_band, check_tighten : bool, float, float, optional
        Also solve with both tolerances ``check_tighten`` (default 1000) times
        tighter and attach ``res.check`` (a :class:`dynalab.check.ConvergenceCheck`):
        is every state within ``check_band`` (default 0.01, i.e. 1%) of its range
        of that reference, and from when not (fixed-step solvers: against ode45 at
        RelTol 1e-9, AbsTol 1e-12).
    reltol, abstol, refine, max_step, initial_step, max_steps, max_rows : optional
        Shortcuts for ``options=odeset(RelTol=..., AbsTol=..., Refine=...,
        MaxStep=..., InitialStep=..., MaxSteps=..., MaxRows=...)`` (keyword only;
        defaults as in odeset: RelTol 1e-3, AbsTol 1e-6). Refused together with
        `options` and for the fixed-step solvers.
    loop : {"auto", "numpy", "scalar"}, optional
        Which loop takes ode45's or ode23's steps, as in :func:`dynalab.ode45`
        (keyword only; :func:`choose_loop` decides "auto"). ``res.solution.loop`` says
        which ran.
    backend : {"auto", "numba", "python"}, optional
        Who runs the scalar loop (keyword only; :mod:`dynalab.solvers.compiled`): "python",
        the generated Python loop; "numba", the loop compiled by numba (``pip install
        "dynalab[fast]"``; the same numbers bit for bit; compiled once per process, 2-15
        s; the signals of :mod:`dynalab.signals` run compiled; one clear error when the run
        cannot take it: no kernel, an input that is a Python function ``u(t)`` or
        ``u(t, x)``, options the scalar loop does not take); "auto" (default), the compiled
        loop only if numba is already imported and this loop is in memory or verified in
        the disk cache.
        ``res.solution.loop`` is "compiled" when it ran. Repeated "numba" calls on one
        model object (or a built-in's name) with the same solver, options and ``(t0, tf)``
        and a constant input (``x0`` and the input's values may change) take a lane of two
        compiled calls, about 33 us for the paper's SCARA run instead of 150 us, once the
        sweep's compiled function is there (``dynalab compile scara --sweep``, or any
        ``sweep(..., backend="numba")``): :mod:`dynalab.simulate_lane`. The same numbers,
        bit for bit.
    lang : {"en", "es"} or None, optional
        The language of the messages raised and warned while it runs (keyword only;
        None: the current one, ``--lang`` or the environment's). The result keeps it
        as ``res.lang``, so that ``res.plot()`` draws in it. The numbers do not depend
        on it.

    Returns
    -------
    SimulationResult
        With ``res.check`` set when ``check=True`` (else None), and ``res.lang``.

    Raises
    ------
    ValueError
        A bad argument (the message names it); options a solver does not read; a
        `lang` dynalab does not speak.

    Examples
    --------
    The step response of the mass-spring-damper (1 N on m = 1 kg, c = 1 N s/m,
    k = 20 N/m) against its closed form (more in the module's examples):

    >>> import math
    >>> from dynalab import simulate
    >>> res = simulate("mass_spring_damper", (0, 2), reltol=1e-8, abstol=1e-10)
    >>> wd, a = math.sqrt(20 - 0.5**2), 0.5      # damped frequency, decay rate c/(2 m)
    >>> exact = (1 - math.exp(-2 * a) * (math.cos(2 * wd) + a / wd * math.sin(2 * wd))) / 20
    >>> abs(float(res["x"][-1]) - exact) < 1e-8
    True
    """
    lang = None if lang is None else check_language(lang, "lang")
    shortcuts = (reltol, abstol, refine, max_step, initial_step, max_steps, max_rows)
    key = None
    if backend == "numba" and loop == "auto" and h is None and check is False \
            and check_band is None and check_tighten is None:
        model = simulate_lane.named_model(model)
        key = simulate_lane.lane_key(model, tspan, u, solver, options, shortcuts)
        if key is not None:  # (a repeated call: its lane, if the first one left one)
            result = simulate_lane.run_lane(model, key, x0, lang)
            if result is not None:
                return result
    with language(lang):
        result = _simulate(model, tspan, x0, u, solver, options, h, check, check_band,
                           check_tighten, (loop, backend),
                           **dict(zip(KEYWORD_OPTIONS, shortcuts)))
    result.lang = lang
    if key is not None and simulate_lane.should_learn(model, key):
        _learn_lane(model, key, u, solver, options, shortcuts)
    return result


def _learn_lane(model, key, u, solver, options, shortcuts):
    """After a full run that a lane may repeat: keep its decisions
    (:mod:`dynalab.simulate_lane`), read again as the run read them (without a word:
    what warns is not kept, and the run has said it)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            opts = check_options(options_from_keywords(options, solver,
                                                        **dict(zip(KEYWORD_OPTIONS,
                                                                   shortcuts))))
            name, _solve = _resolve_solver(solver)
            u_fun = as_input(model.default_u if u is None else u, model.n_inputs)
            choice = choose_loop(model, name, opts, u_fun, "auto", "numba")
        except (ValueError, TypeError, ImportError):
            return
    simulate_lane.learn(model, key, choice, opts, name, bool(caught))


def _simulate(model, tspan, x0, u, solver, options, h, check, check_band, check_tighten,
              loop, **keywords):
    """:func:`simulate` in the language chosen (``keywords``: the option shortcuts;
    ``loop``: the pair ``(loop, backend)``)."""
    model = resolve_model(model)
    options = options_from_keywords(options, solver, **keywords)
    name, solve = _resolve_solver(solver)
    _check_solver_arguments(name, solve, options, h)
    if getattr(u, "_dynalab_loop", None):  # PID, Switched, Sampled of dynalab.control
        return _controlled(model, tspan, x0, u, solver, options, h, check, check_band,
                           check_tighten, loop)
    x0 = _initial_state(model, x0)
    u_fun = as_input(model.default_u if u is None else u, model.n_inputs)
    result = _run(model, tspan, x0, u_fun, name, solve, options, h, loop)
    if check:
        result.check = _convergence_check(result, model, tspan, x0, u_fun, name, solve,
                                          options, check_band, check_tighten, loop)
    return result


def _controlled(model, tspan, x0, u, solver, options, h, check, check_band, check_tighten,
                loop):
    """A run with a controller of dynalab.control (its own runs choose their loops)."""
    from .control.augmented import simulate_controlled

    if loop[0] != "auto":
        raise ValueError(_("loop= is not taken with a dynalab.control controller (its runs "
                           "choose their loops)"))
    if loop[1] != "auto":
        raise ValueError(_("backend= is not taken with a dynalab.control controller (its runs "
                           "choose their loops)"))
    return simulate_controlled(model, tspan, x0, u, solver=solver, options=options, h=h,
                               check=check, check_band=check_band, check_tighten=check_tighten)


def resolve_model(model) -> Model:
    """A model instance, or a registry name made into one; else a TypeError."""
    if isinstance(model, str):
        model = get_model(model)
    if not isinstance(model, Model):
        raise TypeError(_("model must be a dynalab model or a model name, got {got}")
                        .format(got=type(model).__name__))
    return model


def _initial_state(model, x0) -> np.ndarray:
    """``x0`` checked against the model's states (its default if None)."""
    x0 = check_y0(model.default_x0 if x0 is None else x0)
    if x0.size != model.n_states:
        raise ValueError(ngettext("x0 must have {n} value ({names}), got {got}",
                                  "x0 must have {n} values ({names}), got {got}",
                                  model.n_states)
                         .format(n=model.n_states, names=", ".join(model.state_names),
                                 got=x0.size))
    return x0


def _convergence_check(result, model, tspan, x0, u_fun, name, solve, options, check_band,
                       check_tighten, loop):
    """``res.check`` of :func:`simulate`: the run against one with tighter tolerances."""
    from .check import BAND, TIGHTEN, cannot_check, compare_runs, reference_options

    band = BAND if check_band is None else check_band
    tighten = TIGHTEN if check_tighten is None else check_tighten
    if name in FIXED_STEP:
        ref_name, ref_solve, ref_loop = "ode45", SOLVERS["ode45"], ("auto", "auto")
        ref_options, ref_h = _solvers_odeset(RelTol=1e-9, AbsTol=1e-12), None
    else:
        ref_name, ref_solve, ref_h, ref_loop = name, solve, None, loop
        ref_options, used = reference_options(options, tighten)
    if ref_options is None:  # no tighter run fits in double precision
        return cannot_check(result, options, band=band, tighten=tighten)
    if name not in FIXED_STEP:
        tighten = used  # (less than asked where RelTol meets its floor)
    reference = _run(model, tspan, x0, u_fun, ref_name, ref_solve, ref_options, ref_h, ref_loop)
    return compare_runs(result, reference, band=band, tighten=tighten)


def _solvers_odeset(**kw):
    from .options import odeset

    return odeset(**kw)


def _run(model, tspan, x0, u_fun, name, solve, options, h, loop=("auto", "auto")):
    choice = choose_loop(model, name if solve is SOLVERS.get(name) else None, options, u_fun,
                         *loop)
    if choice.f is not None:
        solution = fast.integrate_scalar(choice.method, choice.f, tspan, x0, options,
                                         kernel=choice.kernel,
                                         loop_for=compiled.loop_for(choice.backend))
        return SimulationResult(model, solution, _input_history(model, u_fun, solution), name)
    rhs_model = model.rhs
    if u_fun.kind == "constant":
        u_const = u_fun(0.0, x0)

        def rhs(t, x):
            return rhs_model(t, x, u_const)
    else:
        def rhs(t, x):
            return rhs_model(t, x, u_fun(t, x))

    if name in FIXED_STEP:
        if h is None:
            raise ValueError(_("solver {name!r} is fixed-step: give the step size h")
                             .format(name=name))
        solution = solve(rhs, tspan, x0, h)
    else:
        if h is not None:
            raise ValueError(_("h is only for the fixed-step solvers ({fixed})")
                             .format(fixed=", ".join(FIXED_STEP)))
        if choice.method is None:
            solution = solve(rhs, tspan, x0, options)
        else:  # (the loop chosen above: "scalar" here calls the model's NumPy rhs)
            solution = solve(rhs, tspan, x0, options, loop=choice.loop)
    return SimulationResult(model, solution, _input_history(model, u_fun, solution), name)


def _input_history(model, u_fun, solution):
    if not model.n_inputs:
        return np.empty((len(solution.t), 0))
    if u_fun.kind == "constant":
        u_const = np.asarray(u_fun(0.0, None), dtype=float)
        return np.repeat(u_const[None, :], len(solution.t), axis=0)
    u_history = np.array([u_fun(t, x) for t, x in zip(solution.t, solution.y)], dtype=float)
    return u_history.reshape(len(solution.t), model.n_inputs)
