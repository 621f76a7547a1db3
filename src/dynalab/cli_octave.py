"""``dynalab export-m`` and ``dynalab compare`` (issue 4): the scenario as Octave/MATLAB
files, and dynalab against GNU Octave or a results file. With ``--control`` both are
`dynalab.cli_control`'s."""

from __future__ import annotations

import os
import sys

import numpy as np

from .cli_common import (MODEL_HELP, CliError, add_option_flags, check_out_folder, model_from_args,
                         one_line, options_from_args, parse_numbers, time_and_state,
                         u_count_error, wrote_line)
from .i18n import _


def add_scenario_flags(p, t_default="0,10", t_help=None):
    """The scenario flags of ``run`` (model, span, state, input, parameters, solver options)."""
    p.add_argument("model", help=_(MODEL_HELP))
    default = t_help or t_default or _("the file's first and last time (with --octave: 0,10; "
                                       "with --control: the scenario's span)")
    p.add_argument("--t", default=t_default,
                   help=_("time span t0,tf or output times (s), default {default}")
                   .format(default=default))
    p.add_argument("--x0", help=_("initial state, comma-separated, in state order"))
    p.add_argument("--u", help=_("input: numbers '3,2,0,30' or expressions of t and the "
                                 "states, e.g. '0.02*sin(2*pi*t)'"))
    p.add_argument("--set", action="append", metavar=_("NAME=VALUE"),
                   help=_("change a parameter (repeatable), e.g. --set m1=10"))
    p.add_argument("--solver", default="ode45", choices=("ode45", "ode23"),
                   help=_("ode45 (default) or ode23, run the same way in Octave"))
    add_option_flags(p)
    p.add_argument("--out", default="out", help=_("output folder, default ./out"))


def scenario_from_args(args):
    """Model, tspan (None if not given), x0, u (array or expression text) and options."""
    model = model_from_args(args.model, args.set)
    tspan, x0 = time_and_state(args, model)
    u = None
    if args.u is not None:
        try:
            u = np.array(parse_numbers(args.u, "--u"))
        except CliError:
            u = args.u  # an input expression, checked by the export or the simulation
        if isinstance(u, np.ndarray) and u.size != model.n_inputs:
            raise CliError(u_count_error(model, u.size))
    return model, tspan, x0, u, options_from_args(args)


def cmd_export_m(args) -> int:
    """``dynalab export-m``: the scenario as ``<model>_rhs.m`` and ``<model>_run.m``."""
    from .cli_control import check_control_flags, export_control
    from .export_m import ExportError, export_m

    if args.control is not None:
        return export_control(args)
    check_control_flags(args)
    if args.t is None:
        args.t = "0,10"
    check_out_folder(args.out)
    model, tspan, x0, u, options = scenario_from_args(args)
    stem = os.path.join(args.out, model.name)
    existed = {p for p in (f"{stem}_rhs.m", f"{stem}_run.m") if os.path.exists(p)}
    try:
        files = export_m(model, args.out, tspan=tspan, x0=x0, u=u, options=options,
                         solver=args.solver)
    except ExportError as exc:
        raise CliError(one_line(exc)) from None
    print(_("{model}: exported for GNU Octave and MATLAB").format(model=model.name))
    print(wrote_line(files.rhs, files.rhs in existed))
    print(wrote_line(files.run, files.run in existed))
    print(_("  run it: cd {out} && octave-cli {name}_run.m  (writes {csv})")
          .format(out=args.out, name=files.name, csv=os.path.basename(files.csv)))
    return 0


def cmd_compare(args) -> int:
    """``dynalab compare``: dynalab against GNU Octave (``--octave``) or a file (``--with``)."""
    from .cli_control import check_control_flags, compare_control
    from .compare import CompareError, compare_with_file, compare_with_octave
    from .export_m import ExportError

    if args.control is not None:
        return _report_comparison(args, compare_control(args))
    check_control_flags(args)
    check_out_folder(args.out)
    model, tspan, x0, u, options = scenario_from_args(args)
    try:
        if args.octave:
            cmp = compare_with_octave(model, args.out, tspan=tspan or (0.0, 10.0), x0=x0, u=u,
                                      options=options, solver=args.solver,
                                      timeout=300.0 if args.timeout is None else args.timeout)
        else:
            cmp = compare_with_file(model, args.with_file, args.out, tspan=tspan, x0=x0, u=u,
                                    options=options, solver=args.solver)
    except (CompareError, ExportError) as exc:
        raise CliError(one_line(exc)) from None
    return _report_comparison(args, cmp)


def _report_comparison(args, cmp) -> int:
    """Print a comparison's table and files; exit 1 when ``--tol`` is exceeded."""
    print(cmp.table())
    if not cmp.result.success:
        print(_("  warning: {message}").format(message=cmp.result.message))
    for path in cmp.info["files"].values():
        print(wrote_line(path, path in cmp.replaced))
    if cmp.figure_error is not None:
        sys.stdout.flush()
        raise CliError(_("{error} (compare.json was written)").format(error=cmp.figure_error))
    if args.tol is not None and cmp.max_rel_diff > args.tol:
        print(_("  max_rel_diff {diff:.3e} exceeds --tol {tol:g}")
              .format(diff=cmp.max_rel_diff, tol=args.tol))
        return 1
    return 0
