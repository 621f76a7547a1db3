"""The ``dynalab`` command line: ``list``, ``show``, ``run``, ``paper``, ``demo``,
``export-m``, ``compare``.

Every user mistake ends in one clear line on stderr and exit code 2, never a
traceback.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

__all__ = ["main", "PAPER_RUNS"]

#: The paper's two runs (section III): model, time span (s), input. The Furuta
#: pendulum's input is its model default (the paper gives none; see `dynalab show furuta`).
PAPER_RUNS = (
    ("scara", (0.0, 10.0), [3.0, 2.0, 0.0, 30.0]),
    ("furuta", (0.0, 10.0), None),
)
FORMATS = ("csv", "mat", "png", "svg", "pdf")


class CliError(Exception):
    """A user error: printed as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, not the usage block
        raise CliError(f"{message} (see: dynalab {self.prog.split()[-1]} --help)"
                       if " " in self.prog else f"{message} (see: dynalab --help)")


def _numbers(text: str, what: str) -> list[float]:
    items = [item.strip() for item in text.replace(";", ",").split(",") if item.strip()]
    try:
        values = [float(item) for item in items]
    except ValueError:
        raise CliError(f"{what}: expected numbers separated by commas, got {text!r}") from None
    if not values or not all(np.isfinite(values)):
        raise CliError(f"{what}: expected finite numbers separated by commas, got {text!r}")
    return values


def _model_from_args(name: str, settings):
    from .models import get_model

    params = {}
    for item in settings or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise CliError(f"--set: expected NAME=VALUE, got {item!r}")
        try:
            params[key.strip()] = float(value)
        except ValueError:
            raise CliError(f"--set {key.strip()}: expected a number, got {value!r}") from None
    try:
        return get_model(name, **params)
    except (TypeError, ValueError) as exc:
        raise CliError(str(exc)) from None


def _input_from_args(model, text):
    if text is None:
        return None
    try:
        return np.array(_numbers(text, "--u"))
    except CliError:
        pass
    from .expressions import compile_input

    try:
        law = compile_input(text, model.input_names, model.state_names)
    except ValueError as exc:
        raise CliError(str(exc)) from None

    def feedback(t, x):  # two parameters: simulate passes the state
        return law(t, x)
    return feedback


def _options_from_args(args):
    from . import odeset

    values = {"RelTol": args.reltol, "AbsTol": args.abstol, "Refine": args.refine,
              "MaxStep": args.maxstep, "InitialStep": args.initialstep}
    try:
        return odeset(**{k: v for k, v in values.items() if v is not None})
    except (TypeError, ValueError) as exc:
        raise CliError(str(exc)) from None


def _write_outputs(result, out_dir, stem, formats):
    os.makedirs(out_dir, exist_ok=True)
    written = []
    for fmt in formats:
        path = os.path.join(out_dir, f"{stem}.{fmt}")
        if fmt == "csv":
            result.to_csv(path)
        elif fmt == "mat":
            result.to_mat(path)
        else:
            result.plot(path)
        written.append(path)
    return written


def _summary(result, elapsed, written):
    names = result.model.state_names
    units = result.model.state_units
    lines = [f"{result.model.name}: {result.solver}, t = {result.t[0]:g} .. {result.t[-1]:g} s, "
             f"{result.stats.nsteps} steps, {result.stats.nfailed} failed, "
             f"{result.stats.nfevals} f-evals, {len(result.t)} rows, {elapsed * 1e3:.0f} ms"]
    if not result.success:
        lines.append(f"  warning: {result.message}")
    final = ", ".join(f"{n}={v:.6g}{(' ' + u) if u else ''}"
                      for n, u, v in zip(names, units, result.x[-1]))
    lines.append(f"  final state: {final}")
    check = getattr(result, "check", None)
    if check is not None:
        lines.append(f"  check: {check.verdict()}")
        if check.energy_drift is not None:
            lines.append(f"  energy drift of the reference run (from t = "
                         f"{check.energy_drift_from:g} s, no input, no friction): "
                         f"{check.energy_drift:.2g} of the energy exchanged")
    lines.extend(f"  wrote {path}" for path in written)
    return "\n".join(lines)


def cmd_list(args) -> int:
    from .models import list_models

    entries = list_models()
    width = max(len(name) for name, _ in entries)
    for name, description in entries:
        print(f"{name:<{width}}  {description}")
    return 0


def cmd_show(args) -> int:
    model = _model_from_args(args.model, None)
    print(f"{model.name}: {model.description}")
    print("\nstates:")
    for name, unit, x0 in zip(model.state_names, model.state_units, model.default_x0):
        print(f"  {name:<8} [{unit}]  initial {x0:g}")
    if model.n_inputs:
        print("inputs:")
        for name, unit in zip(model.input_names, model.input_units):
            print(f"  {name:<8} [{unit}]")
        print(f"  default: {model.default_u!r}")
    print("parameters:")
    for p in model.parameters:
        unit = f" [{p.unit}]" if p.unit else ""
        print(f"  {p.name:<8} = {model.params[p.name]:g}{unit}  {p.description}")
    if model.equations:
        print("\nequations:")
        import textwrap

        for paragraph in model.equations.strip().split("\n\n"):
            print(textwrap.fill(" ".join(paragraph.split()), width=88, initial_indent="  ",
                                subsequent_indent="  "))
    return 0


def _time_and_state(args, model):
    """``--t`` (None if not given) and ``--x0`` (None if not given), checked."""
    tspan = None
    if args.t is not None:
        tspan = _numbers(args.t, "--t")
        if len(tspan) < 2:
            raise CliError(f"--t: expected at least two times t0,tf, got {args.t!r}")
    x0 = None if args.x0 is None else _numbers(args.x0, "--x0")
    if x0 is not None and len(x0) != model.n_states:
        raise CliError(f"--x0 needs {model.n_states} values "
                       f"({', '.join(model.state_names)}), got {len(x0)}")
    return tspan, x0


def cmd_run(args) -> int:
    from .simulate import simulate

    model = _model_from_args(args.model, args.set)
    tspan, x0 = _time_and_state(args, model)
    u = _input_from_args(model, args.u)
    if isinstance(u, np.ndarray) and u.size != model.n_inputs:
        raise CliError(f"--u needs {model.n_inputs} values ({', '.join(model.input_names)}), "
                       f"got {u.size}")
    formats = [f.strip().lower() for f in args.format.split(",") if f.strip()]
    unknown = [f for f in formats if f not in FORMATS]
    if unknown:
        raise CliError(f"--format: unknown format {unknown[0]!r}; choose from {', '.join(FORMATS)}")
    options = _options_from_args(args)
    start = time.perf_counter()
    try:
        result = simulate(model, tspan, x0=x0, u=u, solver=args.solver,
                          options=None if args.solver in ("euler", "heun", "rk4") else options,
                          h=args.h, check=args.check)
    except (TypeError, ValueError) as exc:
        raise CliError(str(exc)) from None
    elapsed = time.perf_counter() - start
    written = _write_outputs(result, args.out, model.name, formats)
    print(_summary(result, elapsed, written))
    return 0 if result.success else 1


def cmd_paper(args) -> int:
    from .models import get_model
    from .simulate import simulate

    for name, tspan, u in PAPER_RUNS:
        model = get_model(name)
        start = time.perf_counter()
        result = simulate(model, tspan, u=u, check=True)
        elapsed = time.perf_counter() - start
        written = _write_outputs(result, args.out, name, ("csv", "png"))
        print(_summary(result, elapsed, written))
    return 0


def _van_der_pol(t, y, mu=1.0):
    return [y[1], mu * (1 - y[0] ** 2) * y[1] - y[0]]


def cmd_demo(args) -> int:
    """Solve the Van der Pol oscillator with ode45 and ode23 and print what happened."""
    from . import ode23, ode45, odeset

    print("Van der Pol oscillator, mu = 1, y(0) = [2, 0], t in [0, 20]")
    for solver in (ode45, ode23):
        for rtol in (1e-3, 1e-6):
            sol = solver(_van_der_pol, [0, 20], [2.0, 0.0], odeset(RelTol=rtol, AbsTol=rtol * 1e-3))
            y_end = sol.y[-1]
            print(f"  {sol.solver:6s} RelTol={rtol:<6g} steps={sol.stats.nsteps:<5d} "
                  f"failed={sol.stats.nfailed:<4d} f-evals={sol.stats.nfevals:<6d} "
                  f"y(20) = [{y_end[0]: .8f}, {y_end[1]: .8f}]")
    return 0


# -- export-m and compare (issue 4) ---------------------------------------------


def _add_scenario_flags(p, t_default="0,10"):
    """The scenario flags of ``run`` (model, span, state, input, parameters, solver options)."""
    p.add_argument("model")
    p.add_argument("--t", default=t_default,
                   help="time span t0,tf or output times (s), default "
                        + (t_default or "the file's first and last time"))
    p.add_argument("--x0", help="initial state, comma-separated, in state order")
    p.add_argument("--u", help="input: numbers '3,2,0,30' or expressions of t and the "
                               "states, e.g. '0.02*sin(2*pi*t)'")
    p.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="change a parameter (repeatable), e.g. --set m1=10")
    p.add_argument("--solver", default="ode45", choices=("ode45", "ode23"))
    p.add_argument("--reltol", type=float)
    p.add_argument("--abstol", type=float)
    p.add_argument("--refine", type=int)
    p.add_argument("--maxstep", type=float)
    p.add_argument("--initialstep", type=float)
    p.add_argument("--out", default="out", help="output folder, default ./out")


def _scenario_from_args(args):
    """Model, tspan (None if not given), x0, u (array or expression text) and options."""
    model = _model_from_args(args.model, args.set)
    tspan, x0 = _time_and_state(args, model)
    u = None
    if args.u is not None:
        try:
            u = np.array(_numbers(args.u, "--u"))
        except CliError:
            u = args.u  # an input expression, checked by the export or the simulation
        if isinstance(u, np.ndarray) and u.size != model.n_inputs:
            raise CliError(f"--u needs {model.n_inputs} values "
                           f"({', '.join(model.input_names)}), got {u.size}")
    return model, tspan, x0, u, _options_from_args(args)


def cmd_export_m(args) -> int:
    from .export_m import ExportError, export_m

    model, tspan, x0, u, options = _scenario_from_args(args)
    try:
        files = export_m(model, args.out, tspan=tspan, x0=x0, u=u, options=options,
                         solver=args.solver)
    except ExportError as exc:
        raise CliError(str(exc)) from None
    print(f"{model.name}: exported for GNU Octave and MATLAB")
    print(f"  wrote {files.rhs}")
    print(f"  wrote {files.run}")
    print(f"  run it: cd {args.out} && octave-cli {files.name}_run.m  "
          f"(writes {os.path.basename(files.csv)})")
    return 0


def cmd_compare(args) -> int:
    from .compare import CompareError, compare_with_file, compare_with_octave
    from .export_m import ExportError

    model, tspan, x0, u, options = _scenario_from_args(args)
    if args.timeout is not None and not args.timeout > 0:
        raise CliError(f"--timeout must be positive, got {args.timeout:g}")
    try:
        if args.octave:
            cmp = compare_with_octave(model, args.out, tspan=tspan or (0.0, 10.0), x0=x0, u=u,
                                      options=options, solver=args.solver,
                                      timeout=args.timeout or 300.0)
        else:
            cmp = compare_with_file(model, args.with_file, args.out, tspan=tspan, x0=x0, u=u,
                                    options=options, solver=args.solver)
    except (CompareError, ExportError) as exc:
        raise CliError(str(exc)) from None
    print(cmp.table())
    if not cmp.result.success:
        print(f"  warning: {cmp.result.message}")
    for path in cmp.info["files"].values():
        print(f"  wrote {path}")
    if args.tol is not None and cmp.max_rel_diff > args.tol:
        print(f"  max_rel_diff {cmp.max_rel_diff:.3e} exceeds --tol {args.tol:g}")
        return 1
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="dynalab",
                     description="dynalab: simulate nonlinear dynamical systems.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    p = sub.add_parser("list", help="list the models")
    p.set_defaults(func=cmd_list)

    p = sub.add_parser("show", help="states, inputs, parameters and equations of a model")
    p.add_argument("model")
    p.set_defaults(func=cmd_show)

    p = sub.add_parser("run", help="simulate a model and write CSV/MAT/figures")
    p.add_argument("model")
    p.add_argument("--t", default="0,10", help="time span t0,tf or output times (s), default 0,10")
    p.add_argument("--x0", help="initial state, comma-separated, in state order")
    p.add_argument("--u", help="input: numbers '3,2,0,30' or expressions of t and the "
                               "states, e.g. '0.02*sin(2*pi*t)'")
    p.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="change a parameter (repeatable), e.g. --set m1=10")
    p.add_argument("--solver", default="ode45",
                   choices=("ode45", "ode23", "ode15s", "ode23s", "euler", "heun", "rk4"))
    p.add_argument("--h", type=float, help="step size for euler/heun/rk4 (s)")
    p.add_argument("--reltol", type=float)
    p.add_argument("--abstol", type=float)
    p.add_argument("--refine", type=int)
    p.add_argument("--maxstep", type=float)
    p.add_argument("--initialstep", type=float)
    p.add_argument("--format", default="csv,png", help=f"any of {','.join(FORMATS)}")
    p.add_argument("--out", default="out", help="output folder, default ./out")
    p.add_argument("--check", action="store_true",
                   help="also solve 1000x tighter and say whether the curves are converged")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("paper", help="reproduce the paper's two runs (CSV + figures)")
    p.add_argument("--out", default="out", help="output folder, default ./out")
    p.set_defaults(func=cmd_paper)

    p = sub.add_parser("demo", help="solve a small problem with ode45 and ode23")
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("export-m", help="write the model and scenario as Octave/MATLAB .m files")
    _add_scenario_flags(p)
    p.set_defaults(func=cmd_export_m)

    p = sub.add_parser("compare", help="compare dynalab with GNU Octave or with a results file")
    _add_scenario_flags(p, t_default=None)
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--octave", action="store_true",
                        help="export the scenario, run it in octave-cli and compare")
    source.add_argument("--with", dest="with_file", metavar="FILE",
                        help="compare with a CSV (t, states) or .mat (t, x) file")
    p.add_argument("--timeout", type=float, help="seconds Octave may take, default 300")
    p.add_argument("--tol", type=float,
                   help="exit with code 1 if max_rel_diff exceeds this value")
    p.set_defaults(func=cmd_compare)
    return parser


def main(argv=None) -> int:
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help()
            return 0
        return args.func(args)
    except CliError as exc:
        print(f"dynalab: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"dynalab: error: {exc.strerror or exc}: {exc.filename or ''}".rstrip(": "),
              file=sys.stderr)
        return 2
