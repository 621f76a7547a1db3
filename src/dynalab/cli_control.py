"""The closed-loop parts of the ``dynalab`` command (issue 13).

* ``dynalab run furuta --control lqr|swing-up [--umax U] [--Ts T]`` and
  ``dynalab run scara --control computed-torque|pd --track pick-place``: a ready
  scenario (`dynalab.control.scenario`), its CSV (states, inputs, reference and
  tracking-error columns), its figure (references dashed, input limits, hand-over
  marks) and animations, and a short summary (hand-over, settle time, tracking errors);
* ``dynalab show MODEL --linear [--x0 ...]``: A and B with named rows and columns,
  the poles, the LQR gain with its Q and R, the closed-loop poles.

`dynalab.cli` owns the parser and calls this module; the shared helpers are
`dynalab.cli_common`'s, the texts `dynalab.cli_text`'s, the files `dynalab.cli_outputs`'s.
"""

from __future__ import annotations

import inspect
import os
import textwrap
import time

import numpy as np

from .cli_common import (ANIMATION_FORMATS, DATA_FORMATS, CliError, check_out_folder,
                         check_solver_flags, finite_float, model_from_args, one_line,
                         options_from_args, parse_numbers, parse_settings,
                         time_and_state, wrote_line, x0_count_error)
from .i18n import _
from .cli_outputs import finish_outputs, plot_figures
from .cli_text import numbers_text, run_summary, scenario_line

__all__ = ["add_control_flags", "run_control", "control_scenario", "show_linear",
           "plot_extras", "write_csv", "CONTROL_FLAGS", "EQUILIBRIUM_TOL"]

#: The flags that only mean something with --control.
CONTROL_FLAGS = ("track", "umax", "Ts")
#: ``show --linear``: the point must satisfy ``max |dx/dt| <= EQUILIBRIUM_TOL`` (state units per s).
EQUILIBRIUM_TOL = 1e-8


def add_control_flags(p) -> None:
    """``--control``, ``--track``, ``--umax``, ``--Ts`` of ``run`` and ``animate``."""
    from .control.scenarios import SCENARIOS, SWING_UP_UMAX, TRACKS

    positive = finite_float(0.0, strict=True)
    listing = "; ".join(f"{m}: {', '.join(c)}" for m, c in SCENARIOS.items())
    p.add_argument("--control", metavar=_("NAME"),
                   help=_("run a ready closed-loop scenario instead of an input --u "
                          "({listing}); default: none (open loop)").format(listing=listing))
    p.add_argument("--track", metavar=_("NAME"),
                   help=_("reference of a SCARA tracking control: {tracks} (default "
                          "{default}, three via points in 4 s)")
                   .format(tracks=", ".join(TRACKS), default=TRACKS[0]))
    p.add_argument("--umax", type=positive,
                   help=_("input limit |u| <= UMAX (N m; N for the SCARA's q4), default "
                          "{umax:g} for swing-up, unlimited otherwise").format(umax=SWING_UP_UMAX))
    p.add_argument("--Ts", type=positive,
                   help=_("sample period (s) of a zero-order-hold loop (not with swing-up), "
                          "default continuous"))


def check_control_flags(args) -> None:
    """Refuse --track/--umax/--Ts without --control, and the flags --control makes meaningless."""
    if args.control is None:
        for name in CONTROL_FLAGS:
            if getattr(args, name, None) is not None:
                raise CliError(_("--{name} needs --control (e.g. --control lqr)")
                               .format(name=name))
        return
    if getattr(args, "u", None) is not None:
        raise CliError(_("--u cannot be used with --control (the controller computes the "
                         "input); remove it"))
    if getattr(args, "h", None) is not None:
        raise CliError(_("--h cannot be used with --control (closed loops run on ode45); "
                         "remove it"))
    if args.solver != "ode45":
        raise CliError(_("--solver {solver} cannot be used with --control (closed loops run "
                         "on ode45, segment by segment); remove it").format(solver=args.solver))
    if getattr(args, "check", False):
        raise CliError(_("--check cannot be used with --control (a closed loop is not rerun "
                         "tighter); remove it, or tighten with --reltol"))


def control_scenario(args):
    """The scenario of ``--control`` (``sweep``), every flag checked; None without
    ``--control`` (then ``--track``, ``--umax``, ``--Ts`` are refused)."""
    check_control_flags(args)
    return None if args.control is None else _build(args)


def _build(args):
    """The scenario of the command line, every flag checked."""
    from .control.scenarios import SCENARIOS, scenario

    if args.model not in SCENARIOS:
        raise CliError(_("--control: no ready scenario for {model!r}; scenarios exist for "
                         "{models} (see: dynalab run --help)")
                       .format(model=args.model, models=", ".join(SCENARIOS)))
    model = model_from_args(args.model, args.set)
    tspan, x0 = time_and_state(args, model)
    if tspan is not None and len(tspan) != 2:
        raise CliError(_("--t: with --control give t0,tf (two times), got {got!r}")
                       .format(got=args.t))
    try:
        return scenario(args.model, args.control, track=args.track, umax=args.umax, Ts=args.Ts,
                        x0=x0, params=parse_settings(args.set), tspan=tspan)
    except (TypeError, ValueError) as exc:
        raise CliError(one_line(exc)) from None


def plot_extras(scn, res) -> dict:
    """The keywords of ``plot_simulation`` that draw the scenario."""
    marks = [(switch[0], _("hand-over t = {t:.3f} s").format(t=switch[0]))
             for switch in getattr(res, "switches", ())]
    refs = scn.reference if scn.reference is not None else scn.target
    title = "\n".join(textwrap.wrap(_("{description}; {solver}, {steps} steps").format(
        description=_(scn.description), solver=res.solver, steps=res.stats.nsteps),
        width=100))
    return {"references": refs, "input_limits": scn.input_limits, "marks": marks, "title": title}


def animation_keywords(res, scn) -> dict:
    """``reference``/``target`` for ``res.animate`` when it accepts them (issue 13's animations)."""
    from . import animation

    accepted = set(inspect.signature(animation.animate).parameters)
    accepted |= set(inspect.signature(res.animate).parameters)
    kw = {}
    if "reference" in accepted and scn.reference is not None:
        kw["reference"] = scn.reference
    if "target" in accepted and scn.target is not None:
        kw["target"] = scn.target
    return kw


def write_csv(path, names, data) -> None:
    """A scenario's CSV: the header `names`, then each row at full precision (``%.17g``)."""
    import csv

    from ._files import atomic_open

    with atomic_open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(names)
        for row in data:
            writer.writerow([f"{v:.17g}" for v in row])


def _write_outputs(scn, res, out_dir, stem, formats, figures):
    """Data files, figures, animations; ``(wrote lines, figure error or None)``."""
    from .simulate import FigureError

    os.makedirs(out_dir, exist_ok=True)
    lines = []
    ordered = ([f for f in formats if f in DATA_FORMATS]
               + [f for f in formats if f not in DATA_FORMATS])
    for fmt in ordered:
        single = fmt in DATA_FORMATS or fmt in ANIMATION_FORMATS
        for suffix, kwargs in ((("", {}),) if single else figures):
            path = os.path.join(out_dir, f"{stem}{suffix}.{fmt}")
            existed = os.path.exists(path)
            try:
                if fmt == "csv":
                    write_csv(path, *scn.columns(res))
                elif fmt == "mat":
                    res.to_mat(path)
                elif fmt in ANIMATION_FORMATS:
                    res.animate(path, **animation_keywords(res, scn))
                else:
                    extras = plot_extras(scn, res)
                    if "phase" in kwargs:  # the title only: the rest is drawn against time
                        extras = {"title": extras["title"]}
                    res.plot(path, **{**kwargs, **extras})
            except FigureError as exc:
                return lines, str(exc)
            lines.append(wrote_line(path, existed))
    return lines, None


def run_control(args, formats) -> int:
    """``dynalab run MODEL --control NAME ...``: run the scenario, write and summarise it."""
    from .solvers.monitor import reporting

    check_control_flags(args)
    check_solver_flags(args)
    check_out_folder(args.out)
    scn = _build(args)
    options = options_from_args(args)
    figures = plot_figures(args, scn.model, formats)
    print(scenario_line(scn.model, _("{control} controller").format(control=scn.control),
                        "ode45", options, None, scn.tspan, scn.x0), flush=True)
    print(f"  {_(scn.description)}", flush=True)
    start = time.perf_counter()
    try:
        with reporting():
            res = scn.run(options)
    except (ArithmeticError, ValueError, TypeError) as exc:
        raise CliError(one_line(exc)) from None
    elapsed = time.perf_counter() - start
    stem = f"{scn.model.name}_{scn.control.replace('-', '_')}"
    wrote, figure_error = _write_outputs(scn, res, args.out, stem, formats, figures)
    text = "\n".join([run_summary(res, elapsed, []), *scn.summary(res), *wrote])
    finish_outputs(text, wrote, figure_error)
    return 0 if res.success else 1


# -- show --linear ---------------------------------------------------------------------


def _matrix_text(M, rows, cols, indent="  ") -> list[str]:
    cells = [[f"{v:.10g}" for v in row] for row in np.asarray(M, dtype=float)]
    width = max([len(c) for c in cols] + [len(c) for row in cells for c in row] + [1])
    head = max(len(r) for r in rows)
    lines = [indent + " " * head + "".join(f"  {c:>{width}}" for c in cols)]
    for name, row in zip(rows, cells):
        lines.append(indent + f"{name:<{head}}" + "".join(f"  {c:>{width}}" for c in row))
    return lines


def _values_text(values) -> str:
    out = []
    for z in np.asarray(values).ravel():
        z = complex(z)
        if z.imag == 0:
            out.append(f"{z.real:.8g}")
        else:
            out.append(f"{z.real:.8g}{'+' if z.imag > 0 else '-'}{abs(z.imag):.8g}j")
    return ", ".join(out)


def _weight_text(W) -> str:
    W = np.asarray(W, dtype=float)
    if W.shape == (1, 1):
        return f"{W[0, 0]:g}"
    if np.array_equal(W, np.diag(np.diag(W))):
        return f"diag({', '.join(f'{v:g}' for v in np.diag(W))})"
    return "[" + "; ".join(" ".join(f"{v:g}" for v in row) for row in W) + "]"


def _operating_point(model, x0):
    """``(u0, note)``: the input that makes `x0` an equilibrium (zero if it already is one)."""
    from .control import equilibrium

    u0 = np.zeros(model.n_inputs)
    r = float(np.max(np.abs(np.asarray(model.rhs(0.0, x0, u0), dtype=float))))
    if r <= EQUILIBRIUM_TOL:
        return u0, _("an equilibrium: max |dx/dt| = {r:.3g} with u = 0").format(r=r)
    point_text = numbers_text(x0)
    if model.n_inputs:
        try:  # a trim point: the same state, held by a constant input
            point = equilibrium(model, x0, free_inputs=True, free_states=[], tol=EQUILIBRIUM_TOL)
        except ValueError:
            point = None
        if point is not None:
            return point.u, _("a trim point: held by u = {u}").format(u=numbers_text(point.u))
    if model.n_inputs:
        raise CliError(_("--x0 {point} is not an equilibrium of {model}: max |dx/dt| = "
                         "{r:.3g} > {tol:g} with u = 0, and no constant input holds it; give "
                         "one with --x0").format(point=point_text, model=model.name, r=r,
                                                 tol=EQUILIBRIUM_TOL))
    raise CliError(_("--x0 {point} is not an equilibrium of {model}: max |dx/dt| = {r:.3g} > "
                     "{tol:g} with u = 0; give one with --x0")
                   .format(point=point_text, model=model.name, r=r, tol=EQUILIBRIUM_TOL))


def show_linear(args) -> int:
    """``dynalab show MODEL --linear [--x0 ...]``: the linearization and an LQR design."""
    from .control import linearize, lqr
    from .control.scenarios import lqr_weights

    model = model_from_args(args.model, None)
    x0 = (np.zeros(model.n_states) if args.x0 is None
          else np.array(parse_numbers(args.x0, "--x0")))
    if x0.size != model.n_states:
        raise CliError(x0_count_error(model, x0.size))
    u0, note = _operating_point(model, x0)
    try:
        sys = linearize(model, x0, u0)
    except (ValueError, ArithmeticError) as exc:
        raise CliError(f"--linear: {one_line(exc)}") from None  # i18n: not translated (names)
    names = list(model.state_names)
    print(_("{model}: linearized about x0 = {x0} ({note}); dx/dt = A dx + B du, deviations "
            "from x0, u0 ({method})").format(model=model.name, x0=numbers_text(x0), note=note,
                                             method=sys.method))
    print("\n" + _("A (row: d/dt of the state, column: per unit of the state):"))
    print("\n".join(_matrix_text(sys.A, names, names)))
    if model.n_inputs:
        print(_("B (column: per unit of the input):"))
        print("\n".join(_matrix_text(sys.B, names, list(model.input_names))))
    print(_("poles, eig(A): {poles}").format(
        poles=_values_text(np.sort_complex(np.linalg.eigvals(sys.A)))))
    if not model.n_inputs:
        print(_("LQR: the model has no input"))
        return 0
    Q, R = lqr_weights(model)
    if not sys.is_stabilizable():
        print(_("LQR: (A, B) is not stabilizable (an unstable pole no input reaches)"))
        return 0
    try:
        K = lqr(sys, Q, R)[0]
    except ValueError as exc:
        print(f"LQR: {one_line(exc)}")  # i18n: not translated (names)
        return 0
    print(_("LQR, u = u0 - K (x - x0), Q = {Q}, R = {R}:").format(Q=_weight_text(Q),
                                                                  R=_weight_text(R)))
    print("\n".join(_matrix_text(K, list(model.input_names), names)))
    poles = _values_text(np.sort_complex(np.linalg.eigvals(sys.A - sys.B @ K)))
    print(_("closed-loop poles, eig(A - B K): {poles}").format(poles=poles))
    return 0


# -- export-m / compare --octave with --control -------------------------------------


def _scenario_for_octave(args):
    """The scenario of ``export-m``/``compare`` with ``--control``, its flags checked."""
    check_control_flags(args)
    check_solver_flags(args)
    check_out_folder(args.out)
    return _build(args), options_from_args(args)


def export_control(args) -> int:
    """``dynalab export-m MODEL --control NAME ...``: the closed loop as Octave/MATLAB files."""
    from .export_control import closed_loop_files, export_closed_loop
    from .export_m import ExportError

    scn, options = _scenario_for_octave(args)
    name = f"{scn.model.name}_{scn.control.replace('-', '_')}"
    existed = {p for p in closed_loop_files(args.out, name).values() if os.path.exists(p)}
    try:
        files = export_closed_loop(scn.model, scn.controller, scn.tspan, scn.x0, args.out,
                                   options=options, name=name)
    except ExportError as exc:
        raise CliError(one_line(exc)) from None
    print(_("{model}: {control} closed loop exported for GNU Octave and MATLAB")
          .format(model=scn.model.name, control=scn.control))
    print(f"  {_(scn.description)}")
    for path in files:
        print(wrote_line(path, path in existed))
    run = next(p for p in files if p.endswith("_run.m"))
    print(_("  run it: cd {out} && octave-cli {file}").format(out=args.out,
                                                          file=os.path.basename(run)))
    return 0


def compare_control(args):
    """``dynalab compare MODEL --octave --control NAME``: the closed loop in Octave vs dynalab."""
    from .compare import CompareError, compare_closed_loop
    from .export_m import ExportError

    if not args.octave:
        raise CliError(_("--control compares with GNU Octave: use --octave instead of --with"))
    scn, options = _scenario_for_octave(args)
    name = f"{scn.model.name}_{scn.control.replace('-', '_')}"
    try:
        return compare_closed_loop(scn.model, scn.controller, scn.tspan, scn.x0, args.out,
                                   options=options, name=name,
                                   timeout=300.0 if args.timeout is None else args.timeout)
    except (CompareError, ExportError) as exc:
        raise CliError(one_line(exc)) from None
