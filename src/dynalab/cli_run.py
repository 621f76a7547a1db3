"""``dynalab run`` (and ``animate``), ``paper`` and ``demo``: simulate and write the
results. ``run --control`` is `dynalab.cli_control`'s."""

from __future__ import annotations

import time

import numpy as np

from .cli_common import (FIXED_STEP, CliError, check_out_folder, check_solver_flags,
                         input_from_args, model_from_args, one_line, options_from_args,
                         parse_formats, time_and_state, u_count_error)
from .cli_outputs import finish_outputs, plot_figures, write_outputs
from .cli_text import numbers_text, run_summary, scenario_line
from .i18n import _


#: The paper's two runs (section III): model, time span (s), input. The Furuta
#: pendulum's input is its model default (the paper gives none; see `dynalab show furuta`).
PAPER_RUNS = (
    ("scara", (0.0, 10.0), [3.0, 2.0, 0.0, 30.0]),
    ("furuta", (0.0, 10.0), None),
)


def cmd_run(args) -> int:
    """``dynalab run`` and ``animate``: simulate, write the files, print the summary."""
    from .cli_control import check_control_flags, run_control
    from .simulate import simulate

    formats = parse_formats(args.format)
    if "mp4" in formats:  # before the run, not after it
        from .animation import require_ffmpeg
        from .simulate import FigureError

        try:
            require_ffmpeg()
        except FigureError as exc:
            raise CliError(str(exc)) from None
    if args.control is not None:
        return run_control(args, formats)
    check_control_flags(args)
    if args.t is None:
        args.t = "0,10"
    check_solver_flags(args)
    check_out_folder(args.out)
    model = model_from_args(args.model, args.set)
    tspan, x0 = time_and_state(args, model)
    u = input_from_args(model, args.u)
    if isinstance(u, np.ndarray) and u.size != model.n_inputs:
        raise CliError(u_count_error(model, u.size))
    options = options_from_args(args)
    figures = plot_figures(args, model, formats)
    start = time.perf_counter()
    from .solvers.monitor import reporting

    # The scenario first: a long run (progress lines, a stiffness warning) says what it is.
    print(scenario_line(model, args.u, args.solver, options, args.h, tspan, x0), flush=True)
    try:
        with reporting():  # a progress line on stderr once a run takes over 2 s
            result = simulate(model, tspan, x0=x0, u=u, solver=args.solver,
                              options=None if args.solver in FIXED_STEP else options,
                              h=args.h, check=args.check)
    except (ArithmeticError, ValueError) as exc:
        if _cannot_evaluate(exc):
            # math.sin(inf), x**3 of 1e308: the state or input is out of any sensible range
            raise CliError(_("the model's equations cannot be evaluated ({error}); check "
                             "--x0, --u and --set").format(error=one_line(exc))) from None
        raise CliError(one_line(exc)) from None
    except TypeError as exc:
        raise CliError(one_line(exc)) from None
    elapsed = time.perf_counter() - start
    wrote_lines, figure_error = write_outputs(result, args.out, model.name, formats, figures)
    finish_outputs(run_summary(result, elapsed, wrote_lines), wrote_lines, figure_error)
    return 0 if result.success else 1


def _cannot_evaluate(exc) -> bool:
    """True if the model's equations gave no finite value (Python's floats raised), whatever
    the language of the message: the solvers' "cannot be evaluated: no finite value" is
    raised ``from None`` inside the ``except`` of the failed evaluation (its context)."""
    from ._validation import is_failed_evaluation

    if isinstance(exc, ArithmeticError) or str(exc).startswith("math "):
        return True
    context = exc.__context__
    return (exc.__suppress_context__ and context is not None and is_failed_evaluation(context)
            or "cannot be evaluated: no finite value" in str(exc))


def cmd_paper(args) -> int:
    """``dynalab paper``: the paper's two runs (`PAPER_RUNS`), CSV and figures."""
    from .models import get_model
    from .simulate import simulate

    check_out_folder(args.out)
    for name, tspan, u in PAPER_RUNS:
        model = get_model(name)
        start = time.perf_counter()
        result = simulate(model, tspan, u=u, check=True)
        elapsed = time.perf_counter() - start
        # the paper's own title (the model's description names the paper's case)
        title = _("{description} ({solver}, {steps} steps)").format(
            description=model.describe(), solver=result.solver,
            steps=result.stats.nsteps)
        formats = ("csv", "png", "gif") if args.animate else ("csv", "png")
        wrote_lines, figure_error = write_outputs(result, args.out, name, formats,
                                                   (("", {"title": title}),))
        scenario = scenario_line(model, None if u is None else numbers_text(u), "ode45",
                                  None, None, tspan, None)
        finish_outputs(scenario + "\n" + run_summary(result, elapsed, wrote_lines), wrote_lines,
                        figure_error)
    return 0


def _van_der_pol(t, y, mu=1.0):
    return [y[1], mu * (1 - y[0] ** 2) * y[1] - y[0]]


def cmd_demo(args) -> int:
    """Solve the Van der Pol oscillator with ode45 and ode23 and print what happened."""
    from . import ode23, ode45, odeset

    print(_("Van der Pol oscillator, mu = 1, y(0) = [2, 0], t in [0, 20]"))
    for solver in (ode45, ode23):
        for rtol in (1e-3, 1e-6):
            sol = solver(_van_der_pol, [0, 20], [2.0, 0.0], odeset(RelTol=rtol, AbsTol=rtol * 1e-3))
            y_end = sol.y[-1]
            print(_("  {solver:6s} RelTol={rtol:<6g} steps={steps:<5d} failed={failed:<4d} "
                    "f-evals={fevals:<6d} y(20) = [{y1: .8f}, {y2: .8f}]").format(
                solver=sol.solver, rtol=rtol, steps=sol.stats.nsteps, failed=sol.stats.nfailed,
                fevals=sol.stats.nfevals, y1=y_end[0], y2=y_end[1]))
    return 0
