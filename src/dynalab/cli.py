"""The ``dynalab`` command line: ``list``, ``show``, ``run``, ``animate``, ``paper``, ``demo``,
``export-m``, ``compare``, ``serve``.

Every failure ends in one clear line on stderr and exit code 2, never a traceback
(Ctrl-C: one line and exit code 130). Exit code 1 means the run finished but with a
warning (stopped early, or ``compare --tol`` exceeded). Every output file is written
atomically: a failed write leaves the old file as it was.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
import warnings

import numpy as np

from ._text import count

__all__ = ["main", "PAPER_RUNS"]

#: The paper's two runs (section III): model, time span (s), input. The Furuta
#: pendulum's input is its model default (the paper gives none; see `dynalab show furuta`).
PAPER_RUNS = (
    ("scara", (0.0, 10.0), [3.0, 2.0, 0.0, 30.0]),
    ("furuta", (0.0, 10.0), None),
)
FORMATS = ("csv", "mat", "png", "svg", "pdf", "gif", "html", "mp4")
DATA_FORMATS = ("csv", "mat")
#: Animation formats (`SimulationResult.animate`): one file each, after the figures.
ANIMATION_FORMATS = ("gif", "html", "mp4")
FIXED_STEP = ("euler", "heun", "rk4")
STIFF = ("ode15s", "ode23s")
#: The solver option flags and their odeset names.
OPTION_FLAGS = (("--reltol", "reltol"), ("--abstol", "abstol"), ("--refine", "refine"),
                ("--maxstep", "maxstep"), ("--initialstep", "initialstep"),
                ("--maxsteps", "maxsteps"), ("--maxrows", "maxrows"))
#: Deepest ``--out`` accepted (os.makedirs recurses once per missing level).
MAX_OUT_DEPTH = 256
#: Largest --refine accepted: more output points per step than this only fills the disk
#: (1e5 made a 1 s pendulum run take over 20 s, writing the CSV).
MAX_REFINE = 1000
#: Exit code after Ctrl-C (128 + SIGINT), as shells report it.
EXIT_INTERRUPTED = 130
#: Exit code when stdout is closed early (``dynalab show scara | head -2``): 128 + SIGPIPE,
#: what a shell reports for ``cat`` in the same place.
EXIT_BROKEN_PIPE = 141

MODEL_HELP = ("a model name (see: dynalab list), e.g. scara, or the path of a model file "
              "ending in .toml, e.g. examples/models/damped_pendulum.toml")
FORMAT_HELP = (f"any of {','.join(FORMATS)}, comma-separated (default csv,png). Data files "
               "are written first; if a figure cannot be drawn (values too large to plot) "
               "the data files are kept and dynalab stops with one error line, exit code 2")


class CliError(Exception):
    """A user error: printed as one line, exit code 2."""


def _one_line(exc: BaseException) -> str:
    """A message on one line (library messages may span several)."""
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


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


def _finite_float(minimum: float, strict: bool):
    """An argparse type: a finite number > `minimum` (strict) or >= `minimum`."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        ok = math.isfinite(value) and (value > minimum if strict else value >= minimum)
        if not ok:
            bound = f"{'>' if strict else '>='} {minimum:g}"
            raise argparse.ArgumentTypeError(f"expected a finite number {bound}, got {text!r}")
        return value
    parse.__name__ = "number"
    return parse


def _out_folder(text: str) -> str:
    """Check an ``--out`` folder before anything runs: a clear line, not an OS error later."""
    if not text.strip() or "\0" in text:
        raise CliError(f"--out: expected a folder name, got {text!r}")
    full = os.path.abspath(text)
    try:
        path_max = os.pathconf(os.path.dirname(full) if os.path.isdir(os.path.dirname(full))
                               else "/", "PC_PATH_MAX")
        name_max = os.pathconf("/", "PC_NAME_MAX")
    except (OSError, ValueError, AttributeError):
        path_max, name_max = 4096, 255
    depth = full.count(os.sep)
    if depth > MAX_OUT_DEPTH:
        raise CliError(f"--out: the folder is {depth} levels deep; use one at most "
                       f"{MAX_OUT_DEPTH} levels deep")
    longest = max(len(os.fsencode(part)) for part in full.split(os.sep))
    if longest > name_max:
        raise CliError(f"--out: a folder name is {longest} bytes long; the system allows "
                       f"{name_max}")
    # 64 bytes of room for the file names written inside (e.g. double_pendulum_octave.csv)
    if len(os.fsencode(full)) + 64 > path_max:
        raise CliError(f"--out: the folder path is {len(os.fsencode(full))} bytes long; "
                       f"the system allows {path_max} with the file names (use a shorter path)")
    if os.path.exists(full) and not os.path.isdir(full):
        raise CliError(f"--out {text}: this is a file, not a folder")
    return text


def _wrote(path: str, existed: bool) -> str:
    return f"  wrote {path}{' (replaced)' if existed else ''}"


def parse_settings(settings) -> dict:
    """``--set NAME=VALUE`` (repeatable) as a dict of parameter values."""
    params = {}
    for item in settings or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise CliError(f"--set: expected NAME=VALUE, got {item!r}")
        try:
            params[key.strip()] = float(value)
        except ValueError:
            raise CliError(f"--set {key.strip()}: expected a number, got {value!r}") from None
    return params


def _model_from_args(name: str, settings):
    from .models import get_model

    params = parse_settings(settings)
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

    if args.refine is not None and not 1 <= args.refine <= MAX_REFINE:
        raise CliError(f"--refine: expected an integer from 1 to {MAX_REFINE} (output points "
                       f"per step), got {args.refine}")
    values = {"RelTol": args.reltol, "AbsTol": args.abstol, "Refine": args.refine,
              "MaxStep": args.maxstep, "InitialStep": args.initialstep,
              "MaxSteps": args.maxsteps, "MaxRows": args.maxrows}
    try:
        return odeset(**{k: v for k, v in values.items() if v is not None})
    except (TypeError, ValueError) as exc:
        raise CliError(str(exc)) from None


def _write_outputs(result, out_dir, stem, formats, figures=(("", {}),)):
    """Write the data files, then the figures; return the lines and a figure error.

    `figures` lists (file name suffix, keywords of ``result.plot``), one file each.

    Returns
    -------
    lines : list of str
        ``"  wrote <path>"``, with ``(replaced)`` when the file existed.
    error : str or None
        Why a figure could not be drawn (the data files are written by then).
    """
    from .simulate import FigureError

    os.makedirs(out_dir, exist_ok=True)
    lines = []
    ordered = [f for f in formats if f in DATA_FORMATS] + [f for f in formats
                                                           if f not in DATA_FORMATS]
    for fmt in ordered:
        single = fmt in DATA_FORMATS or fmt in ANIMATION_FORMATS
        for suffix, plot_kwargs in ((("", {}),) if single else figures):
            path = os.path.join(out_dir, f"{stem}{suffix}.{fmt}")
            existed = os.path.exists(path)
            if fmt == "csv":
                result.to_csv(path)
            elif fmt == "mat":
                result.to_mat(path)
            elif fmt in ANIMATION_FORMATS:
                try:
                    result.animate(path)
                except FigureError as exc:
                    return lines, str(exc)
            else:
                try:
                    result.plot(path, **plot_kwargs)
                except FigureError as exc:
                    return lines, str(exc)
            lines.append(_wrote(path, existed))
    return lines, None


def _g(value) -> str:
    """A number as a teacher writes it: ``1e-3`` and ``1e-6``, not ``0.001`` or ``1e-06``."""
    value = float(value)
    text = f"{value:.6g}" if value == 0 or abs(value) >= 0.01 else f"{value:.5e}"
    if "e" in text:
        mantissa, exponent = text.split("e")
        text = f"{float(mantissa):g}e{int(exponent)}"
    return text


def _numbers_text(values) -> str:
    return ", ".join(_g(v) for v in np.ravel(np.asarray(values, dtype=float)))


def _sine_text(amplitude, frequency, phase, offset) -> str:
    omega = 2.0 * math.pi * frequency
    if abs(phase - math.pi / 2) < 1e-12:
        core = f"{_g(amplitude)}*cos({_g(omega)}*t)"
    elif phase == 0:
        core = f"{_g(amplitude)}*sin({_g(omega)}*t)"
    else:
        core = f"{_g(amplitude)}*sin({_g(omega)}*t {'+' if phase > 0 else '-'} {_g(abs(phase))})"
    return core if offset == 0 else f"{_g(offset)} + {core}"


def describe_input(u, n_inputs: int) -> list[str] | str:
    """A short text of an input: one text per channel, or one text for all.

    Constants give their numbers, the signals of :mod:`dynalab.signals` their
    formula (``14.715*cos(2.08806*t)``, ``0.01 for 0 <= t < 0.1 s, else 0``),
    other functions their name. Used by ``show`` (the model's default) and by
    every run's scenario line, so nobody runs a driven model without knowing.

    Parameters
    ----------
    u : array_like, Signal or callable
        What ``model.default_u`` returns, or what ``simulate`` was given.
    n_inputs : int

    Returns
    -------
    list of str or str
        A list of ``n_inputs`` texts where each channel has its own, else one text.
    """
    from . import signals

    def each(*arrays):
        arrays = [np.broadcast_to(np.ravel(np.asarray(a, dtype=float)), (n_inputs,))
                  for a in arrays]
        return [tuple(float(a[i]) for a in arrays) for i in range(n_inputs)]

    if isinstance(u, signals.Constant):
        u = u.value
    if isinstance(u, signals.Step):
        return [(f"{_g(a)} from t = {_g(t0)} s, 0 before" if o == 0 else
                 f"{_g(o)}, {_g(o + a)} from t = {_g(t0)} s")
                for a, o, t0 in each(u.amplitude, u.offset, u.t0)]
    if isinstance(u, signals.Pulse):
        every = "" if u.period is None else f", repeated every {_g(u.period)} s"
        return [f"{_g(o + a)} for {_g(u.t0)} <= t < {_g(u.t0 + u.width)} s, else {_g(o)}{every}"
                for a, o in each(u.amplitude, u.offset)]
    if isinstance(u, signals.Ramp):
        return [(f"{_g(o)} + " if o else "") + f"{_g(k)}*"
                + ("t" if u.t0 == 0 else f"max(t - {_g(u.t0)}, 0)")
                for k, o in each(u.slope, u.offset)]
    if isinstance(u, signals.Sine):
        return [_sine_text(*v) for v in each(u.amplitude, u.frequency, u.phase, u.offset)]
    if isinstance(u, signals.Chirp):
        return [(f"{_g(o)} + " if o else "") + f"{_g(a)}*sin(...) sweeping {_g(u.f0)} to "
                f"{_g(u.f1)} Hz over {_g(u.t1)} s ({u.method})"
                for a, o in each(u.amplitude, u.offset)]
    if isinstance(u, signals.Sampled):
        return (f"sampled at {u.times.size} times from {_g(u.times[0])} to "
                f"{_g(u.times[-1])} s ({'held' if u.hold else 'interpolated'} between samples)")
    if callable(u):
        name = getattr(u, "__name__", "") or type(u).__name__
        return "a Python function" if name == "<lambda>" else f"the Python function {name}"
    try:
        values = np.ravel(np.asarray(u, dtype=float))
    except (TypeError, ValueError):
        return repr(u)
    if values.size == 1 and n_inputs > 1:
        values = np.full(n_inputs, values[0])
    return [_g(v) for v in values] if values.size == n_inputs else _numbers_text(values)


def _input_with_units(model, u) -> str:
    """``tau = 14.715*cos(2.08806*t) [N m]``, per input; ``no input`` for none."""
    if not model.n_inputs:
        return "no input"
    text = describe_input(u, model.n_inputs)
    if isinstance(text, str):
        return text
    return ", ".join(f"{name} = {item}{f' [{unit}]' if unit else ''}"
                     for name, unit, item in zip(model.input_names, model.input_units, text))


def _scenario_line(model, u_text, solver, options, h, tspan, x0) -> str:
    """The run in one line: model, input, solver and tolerances used, span, x0.

    `u_text` is what the user typed (``--u``), or None for the model's default.
    """
    if not model.n_inputs:
        inp = "no input"
    elif u_text is None:
        inp = f"u = model default: {_input_with_units(model, model.default_u)}"
    else:
        inp = f"u = {u_text.strip()}"
    if solver in FIXED_STEP:
        how = f"{solver}, fixed step h = {_g(h)} s"
    else:
        from .export_m import effective_tolerances

        used = effective_tolerances(options)
        parts = [f"RelTol {_g(used['RelTol'])}", f"AbsTol {_numbers_text(used['AbsTol'])}"]
        parts += [f"{k} {_numbers_text(v)}" for k, v in dict(options.items()).items()
                  if k not in ("RelTol", "AbsTol")] if options is not None else []
        how = f"{solver}, {', '.join(parts)}"
    span = ("t = 0 .. 10 s" if tspan is None else
            f"t = {_g(tspan[0])} .. {_g(tspan[-1])} s" if len(tspan) == 2 else
            f"t = {_g(tspan[0])} .. {_g(tspan[-1])} s ({len(tspan)} output times)")
    start = "" if x0 is None else f", x0 = {_numbers_text(x0)}"
    return f"{model.name}: {inp}; {how}; {span}{start}"


def _summary(result, elapsed, wrote_lines):
    from .plotting import unit_suffix

    names = result.model.state_names
    units = result.model.state_units
    lines = [f"{result.model.name}: {result.solver}, t = {result.t[0]:g} .. {result.t[-1]:g} s, "
             f"{result.stats.nsteps} steps, {result.stats.nfailed} failed, "
             f"{result.stats.nfevals} f-evals, {len(result.t)} rows, {elapsed * 1e3:.0f} ms"]
    if not result.success:
        lines.append(f"  warning: {result.message}")
    final = ", ".join(f"{n}={v:.6g}{unit_suffix(u)}"
                      for n, u, v in zip(names, units, result.x[-1]))
    lines.append(f"  final state: {final}")
    check = getattr(result, "check", None)
    if check is not None:
        lines.append(f"  check: {check.verdict()}")
        if check.energy_drift is not None:
            lines.append(f"  energy drift of the reference run (from t = "
                         f"{check.energy_drift_from:g} s, no input, no friction): "
                         f"{check.energy_drift:.2g} of the energy exchanged")
    lines.extend(wrote_lines)
    return "\n".join(lines)


def cmd_list(args) -> int:
    from .models import list_models

    entries = list_models()
    width = max(len(name) for name, _ in entries)
    for name, description in entries:
        print(f"{name:<{width}}  {description}")
    return 0


def _file_descriptions(path: str) -> dict:
    """``{"coordinates": {name: text}, "inputs": {name: text}}`` of a model file.

    The loader checks these texts but its models do not keep them, so ``show``
    reads them from the file (already parsed once by the loader: it is valid TOML).
    """
    if not path.lower().endswith(".toml") or not os.path.isfile(path):
        return {}
    try:
        import tomllib
    except ImportError:  # Python 3.10
        import tomli as tomllib  # type: ignore[no-redef]
    from .symbolic.model_file import read_model_text

    try:
        data = tomllib.loads(read_model_text(path))
    except (OSError, ValueError):
        return {}
    found = {}
    for table in ("coordinates", "inputs"):
        entries = data.get(table)
        if isinstance(entries, dict):
            found[table] = {k: v["description"].strip() for k, v in entries.items()
                            if isinstance(v, dict) and isinstance(v.get("description"), str)}
    return found


def _descriptions(model, path: str, kind: str, names) -> list[str]:
    """One description per name ('' where there is none).

    A model attribute ``<kind>_descriptions`` (``state``, ``coordinate``,
    ``input``) is used when it has one text per name; else a model file's own
    texts. Velocities get their coordinate's text only through an attribute.
    """
    texts = getattr(model, f"{kind}_descriptions", None)
    if isinstance(texts, (tuple, list)) and len(texts) == len(names):
        return [str(x) for x in texts]
    if kind == "state":
        coordinates = getattr(model, "coordinates", ())
        by_coordinate = dict(zip(coordinates, _descriptions(model, path, "coordinate",
                                                            coordinates)))
        return [by_coordinate.get(name, "") for name in names]
    table = _file_descriptions(path).get("inputs" if kind == "input" else "coordinates", {})
    return [table.get(name, "") for name in names]


def cmd_show(args) -> int:
    if args.linear:
        from .cli_control import show_linear

        return show_linear(args)
    if args.x0 is not None:
        raise CliError("--x0 is for --linear (the point to linearize about); add --linear")
    model = _model_from_args(args.model, None)
    print(f"{model.name}: {model.description}")
    print("\nstates:")
    texts = _descriptions(model, args.model, "state", model.state_names)
    width = max((len(u) for u in model.state_units + model.input_units), default=0) + 2
    starts = [f"initial {x0:g}" for x0 in model.default_x0]
    swidth = max(len(x) for x in starts)
    for name, unit, start, text in zip(model.state_names, model.state_units, starts, texts):
        print(f"  {name:<8} {f'[{unit}]':<{width}}  {start:<{swidth}}  {text}".rstrip())
    if model.n_inputs:
        print("inputs:")
        texts = _descriptions(model, args.model, "input", model.input_names)
        for name, unit, text in zip(model.input_names, model.input_units, texts):
            print(f"  {name:<8} {f'[{unit}]':<{width}}  {text}".rstrip())
        print(f"  default: {_input_with_units(model, model.default_u)}")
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
        raise CliError(f"--x0 needs {count(model.n_states, 'value')} "
                       f"({', '.join(model.state_names)}), got {len(x0)}")
    return tspan, x0


def _formats(text: str) -> list[str]:
    formats = []
    for item in text.split(","):
        fmt = item.strip().lower()
        if fmt and fmt not in formats:
            formats.append(fmt)
    if not formats:
        raise CliError(f"--format: expected one or more of {', '.join(FORMATS)}, got {text!r}")
    unknown = [f for f in formats if f not in FORMATS]
    if unknown:
        raise CliError(f"--format: unknown format {unknown[0]!r}; choose from {', '.join(FORMATS)}")
    return formats


def _check_solver_flags(args) -> None:
    """Refuse every flag the chosen solver would not use (nothing is silently ignored)."""
    given = [flag for flag, name in OPTION_FLAGS if getattr(args, name, None) is not None]
    h = getattr(args, "h", None)
    if args.solver in FIXED_STEP:
        if given:
            raise CliError(f"{given[0]} is not used by the fixed-step solver {args.solver}, "
                           "which takes only --h (the step size); remove it or choose "
                           "--solver ode45")
        if h is None:
            raise CliError(f"--solver {args.solver} is fixed-step: give the step size h "
                           "with --h (s), e.g. --h 0.01")
        return
    if h is not None:
        raise CliError(f"--h is only for the fixed-step solvers ({', '.join(FIXED_STEP)}); "
                       f"{args.solver} chooses its own steps (use --reltol, --abstol, --maxstep)")
    if args.solver in STIFF and args.refine is not None:
        raise CliError(f"--refine is not used by {args.solver} (scipy's solver returns its "
                       "own steps); remove it or choose --solver ode45")


def _finish_outputs(summary_first, wrote_lines, figure_error) -> int:
    print(summary_first)
    if figure_error is not None:
        sys.stdout.flush()
        raise CliError(f"{figure_error} (the data files were written)"
                       if wrote_lines else figure_error)
    return 0


def cmd_run(args) -> int:
    from .cli_control import check_control_flags, run_control
    from .simulate import simulate

    formats = _formats(args.format)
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
    _check_solver_flags(args)
    _out_folder(args.out)
    model = _model_from_args(args.model, args.set)
    tspan, x0 = _time_and_state(args, model)
    u = _input_from_args(model, args.u)
    if isinstance(u, np.ndarray) and u.size != model.n_inputs:
        raise CliError(f"--u needs {count(model.n_inputs, 'value')} "
                       f"({', '.join(model.input_names)}), "
                       f"got {u.size}")
    options = _options_from_args(args)
    figures = _plot_figures(args, model, formats)
    start = time.perf_counter()
    from .solvers.monitor import reporting

    # The scenario first: a long run (progress lines, a stiffness warning) says what it is.
    print(_scenario_line(model, args.u, args.solver, options, args.h, tspan, x0), flush=True)
    try:
        with reporting():  # a progress line on stderr once a run takes over 2 s
            result = simulate(model, tspan, x0=x0, u=u, solver=args.solver,
                              options=None if args.solver in FIXED_STEP else options,
                              h=args.h, check=args.check)
    except (ArithmeticError, ValueError) as exc:
        if (isinstance(exc, ArithmeticError) or str(exc).startswith("math ")
                or "cannot be evaluated: no finite value" in str(exc)):
            # math.sin(inf), x**3 of 1e308: the state or input is out of any sensible range
            raise CliError(f"the model's equations cannot be evaluated ({_one_line(exc)}); "
                           "check --x0, --u and --set") from None
        raise CliError(_one_line(exc)) from None
    except TypeError as exc:
        raise CliError(_one_line(exc)) from None
    elapsed = time.perf_counter() - start
    wrote_lines, figure_error = _write_outputs(result, args.out, model.name, formats, figures)
    _finish_outputs(_summary(result, elapsed, wrote_lines), wrote_lines, figure_error)
    return 0 if result.success else 1


def _add_plot_flags(p):
    """The figure flags of ``run``: ``--plot`` (which figures) and ``--wrap`` (angles)."""
    p.add_argument("--plot", metavar="VIEWS",
                   help="figures, comma-separated: 'time' (states and inputs against t, "
                        "the default: <model>.png) and/or 'phase:X,Y' (phase portrait, state "
                        "Y against state X: <model>_phase.png; more pairs: phase:X,Y,X2,Y2). "
                        "Both: time,phase:th,dth (two files, as two MATLAB figures)")
    p.add_argument("--wrap", action="store_true",
                   help="show angles (states in rad) in (-pi, pi], the line broken at each "
                        "wrap; velocities (rad/s) are never wrapped")


def _plot_figures(args, model, formats):
    """(file suffix, plot keywords) per figure of ``--plot``/``--wrap``, checked before the run."""
    from .plotting import parse_plot_spec

    if (args.plot is not None or args.wrap) and all(f in DATA_FORMATS + ANIMATION_FORMATS
                                                    for f in formats):
        flag = "--plot" if args.plot is not None else "--wrap"
        raise CliError(f"{flag} is for figures: add png, svg or pdf to --format")
    try:
        views = parse_plot_spec("time" if args.plot is None else args.plot, model.state_names)
    except ValueError as exc:
        raise CliError(f"--plot: {_one_line(exc)}") from None
    # for the title: what was typed, or the model's default in short form
    label = args.u
    if label is None and model.n_inputs:
        text = describe_input(model.default_u, model.n_inputs)
        label = text if isinstance(text, str) else ", ".join(text)
    base = {"wrap": args.wrap, "input_label": label}
    return tuple(("", base) if kind == "time" else ("_phase", {**base, "phase": pairs})
                 for kind, pairs in views)


def cmd_paper(args) -> int:
    from .models import get_model
    from .simulate import simulate

    _out_folder(args.out)
    for name, tspan, u in PAPER_RUNS:
        model = get_model(name)
        start = time.perf_counter()
        result = simulate(model, tspan, u=u, check=True)
        elapsed = time.perf_counter() - start
        # the paper's own title (the model's description names the paper's case)
        title = f"{model.description} ({result.solver}, {result.stats.nsteps} steps)"
        formats = ("csv", "png", "gif") if args.animate else ("csv", "png")
        wrote_lines, figure_error = _write_outputs(result, args.out, name, formats,
                                                   (("", {"title": title}),))
        scenario = _scenario_line(model, None if u is None else _numbers_text(u), "ode45",
                                  None, None, tspan, None)
        _finish_outputs(scenario + "\n" + _summary(result, elapsed, wrote_lines), wrote_lines,
                        figure_error)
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


def _add_scenario_flags(p, t_default="0,10", t_help=None):
    """The scenario flags of ``run`` (model, span, state, input, parameters, solver options)."""
    p.add_argument("model", help=MODEL_HELP)
    p.add_argument("--t", default=t_default,
                   help="time span t0,tf or output times (s), default "
                        + (t_help or t_default or "the file's first and last time (with "
                           "--octave: 0,10; with --control: the scenario's span)"))
    p.add_argument("--x0", help="initial state, comma-separated, in state order")
    p.add_argument("--u", help="input: numbers '3,2,0,30' or expressions of t and the "
                               "states, e.g. '0.02*sin(2*pi*t)'")
    p.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="change a parameter (repeatable), e.g. --set m1=10")
    p.add_argument("--solver", default="ode45", choices=("ode45", "ode23"),
                   help="ode45 (default) or ode23, run the same way in Octave")
    _add_option_flags(p)
    p.add_argument("--out", default="out", help="output folder, default ./out")


def _add_option_flags(p):
    """The solver option flags (odeset's options), with their defaults in the help."""
    p.add_argument("--reltol", type=float, help="relative tolerance RelTol (default 1e-3)")
    p.add_argument("--abstol", type=float, help="absolute tolerance AbsTol (default 1e-6)")
    p.add_argument("--refine", type=int,
                   help="output rows per step, Refine (default 4 for ode45, 1 for ode23)")
    p.add_argument("--maxstep", type=float, help="largest step MaxStep in s (default |tf-t0|/10)")
    p.add_argument("--initialstep", type=float,
                   help="first step InitialStep in s (default: chosen automatically)")
    p.add_argument("--maxsteps", type=int,
                   help="stop after this many step attempts, MaxSteps (default 1000000)")
    p.add_argument("--maxrows", type=int,
                   help="stop when the output reaches this many rows, MaxRows (default 5000000)")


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
            raise CliError(f"--u needs {count(model.n_inputs, 'value')} "
                           f"({', '.join(model.input_names)}), got {u.size}")
    return model, tspan, x0, u, _options_from_args(args)


def cmd_export_m(args) -> int:
    from .cli_control import check_control_flags, export_control
    from .export_m import ExportError, export_m

    if args.control is not None:
        return export_control(args)
    check_control_flags(args)
    if args.t is None:
        args.t = "0,10"
    _out_folder(args.out)
    model, tspan, x0, u, options = _scenario_from_args(args)
    stem = os.path.join(args.out, model.name)
    existed = {p for p in (f"{stem}_rhs.m", f"{stem}_run.m") if os.path.exists(p)}
    try:
        files = export_m(model, args.out, tspan=tspan, x0=x0, u=u, options=options,
                         solver=args.solver)
    except ExportError as exc:
        raise CliError(_one_line(exc)) from None
    print(f"{model.name}: exported for GNU Octave and MATLAB")
    print(_wrote(files.rhs, files.rhs in existed))
    print(_wrote(files.run, files.run in existed))
    print(f"  run it: cd {args.out} && octave-cli {files.name}_run.m  "
          f"(writes {os.path.basename(files.csv)})")
    return 0


def cmd_compare(args) -> int:
    from .cli_control import check_control_flags, compare_control
    from .compare import CompareError, compare_with_file, compare_with_octave
    from .export_m import ExportError

    if args.control is not None:
        return _report_comparison(args, compare_control(args))
    check_control_flags(args)
    _out_folder(args.out)
    model, tspan, x0, u, options = _scenario_from_args(args)
    try:
        if args.octave:
            cmp = compare_with_octave(model, args.out, tspan=tspan or (0.0, 10.0), x0=x0, u=u,
                                      options=options, solver=args.solver,
                                      timeout=300.0 if args.timeout is None else args.timeout)
        else:
            cmp = compare_with_file(model, args.with_file, args.out, tspan=tspan, x0=x0, u=u,
                                    options=options, solver=args.solver)
    except (CompareError, ExportError) as exc:
        raise CliError(_one_line(exc)) from None
    return _report_comparison(args, cmp)


def _report_comparison(args, cmp) -> int:
    """Print a comparison's table and files; exit 1 when ``--tol`` is exceeded."""
    print(cmp.table())
    if not cmp.result.success:
        print(f"  warning: {cmp.result.message}")
    for path in cmp.info["files"].values():
        print(_wrote(path, path in cmp.replaced))
    if cmp.figure_error is not None:
        sys.stdout.flush()
        raise CliError(f"{cmp.figure_error} (compare.json was written)")
    if args.tol is not None and cmp.max_rel_diff > args.tol:
        print(f"  max_rel_diff {cmp.max_rel_diff:.3e} exceeds --tol {args.tol:g}")
        return 1
    return 0


def _add_run_parser(sub, command, default_format):
    """``run`` and ``animate``: the same flags; ``animate`` writes a GIF by default."""
    if command == "run":
        help_text = "simulate a model and write CSV/MAT/figures"
    else:
        help_text = "simulate a model and write an animation (GIF; --format html or mp4)"
    p = sub.add_parser(command, help=help_text,
                       description=f"{help_text[0].upper()}{help_text[1:]}. Exit code 0: "
                                   "done; 1: the run stopped early (warning printed); 2: an "
                                   "error (one line on stderr; files already written are "
                                   "kept, none is left half-written); 130: interrupted; "
                                   "141: stdout was closed (| head).")
    p.add_argument("model", help=MODEL_HELP)
    p.add_argument("--t", help="time span t0,tf or output times (s), default 0,10 (with "
                               "--control: the scenario's span)")
    p.add_argument("--x0", help="initial state, comma-separated, in state order (default: the "
                                "model's, or the scenario's with --control)")
    p.add_argument("--u", help="input: numbers '3,2,0,30' or expressions of t and the "
                               "states, e.g. '0.02*sin(2*pi*t)'")
    p.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="change a parameter (repeatable), e.g. --set m1=10")
    p.add_argument("--solver", default="ode45",
                   choices=("ode45", "ode23", "ode15s", "ode23s", "euler", "heun", "rk4"),
                   help="ode45 (default), ode23: Octave's adaptive solvers; ode15s, ode23s: "
                        "for stiff models; euler, heun, rk4: fixed step, need --h")
    p.add_argument("--h", type=_finite_float(0.0, strict=True),
                   help="step size for euler/heun/rk4 (s); refused for the other solvers")
    _add_option_flags(p)
    p.add_argument("--format", default=default_format,
                   help=FORMAT_HELP.replace("default csv,png", f"default {default_format}"))
    p.add_argument("--out", default="out", help="output folder, default ./out")
    p.add_argument("--check", action="store_true",
                   help="also solve 1000x tighter and say whether the curves are converged")
    _add_plot_flags(p)
    from .cli_control import add_control_flags

    add_control_flags(p)
    p.set_defaults(func=cmd_run)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="dynalab",
                     description="dynalab: simulate nonlinear dynamical systems.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    p = sub.add_parser("list", help="list the models")
    p.set_defaults(func=cmd_list)

    p = sub.add_parser("show", help="states, inputs, parameters and equations of a model")
    p.add_argument("model", help=MODEL_HELP)
    p.add_argument("--linear", action="store_true",
                   help="print the linearization about --x0 instead: A, B (named rows and "
                        "columns), the poles, the LQR gain with its Q, R and the closed-loop "
                        "poles")
    p.add_argument("--x0", help="with --linear: the equilibrium, comma-separated in state "
                                "order (default all zeros; e.g. the Furuta pendulum upright)")
    p.set_defaults(func=cmd_show)

    for command, default_format in (("run", "csv,png"), ("animate", "gif")):
        _add_run_parser(sub, command, default_format)

    p = sub.add_parser("paper", help="reproduce the paper's two runs (CSV + figures)")
    p.add_argument("--out", default="out", help="output folder, default ./out")
    p.add_argument("--animate", action="store_true",
                   help="also write the two animations, scara.gif and furuta.gif, beside the "
                        "figures (default: figures only)")
    p.set_defaults(func=cmd_paper)

    p = sub.add_parser("demo", help="solve the Van der Pol oscillator with ode45 and ode23 "
                                    "at two tolerances (steps, failed steps, f-evals)")
    p.set_defaults(func=cmd_demo)

    from .cli_control import add_control_flags

    p = sub.add_parser("export-m", help="write the model and scenario as Octave/MATLAB .m files")
    _add_scenario_flags(p, t_default=None,
                        t_help="0,10 (with --control: the scenario's span)")
    add_control_flags(p)
    p.set_defaults(func=cmd_export_m)

    p = sub.add_parser("compare", help="compare dynalab with GNU Octave or with a results file")
    _add_scenario_flags(p, t_default=None)
    add_control_flags(p)
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--octave", action="store_true",
                        help="export the scenario, run it in octave-cli and compare")
    source.add_argument("--with", dest="with_file", metavar="FILE",
                        help="compare with a CSV (t, states) or .mat (t, x) file")
    p.add_argument("--timeout", type=_finite_float(0.0, strict=True),
                   help="seconds Octave may take (finite, > 0), default 300")
    p.add_argument("--tol", type=_finite_float(0.0, strict=False),
                   help="exit with code 1 if max_rel_diff exceeds this value (finite, >= 0)")
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("serve", help="start the browser lab (a local web page; needs "
                                     "dynalab[lab])")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to listen on, default 127.0.0.1 (this computer only); "
                        "0.0.0.0 opens it to the network (a warning is printed)")
    p.add_argument("--port", type=int, default=8050, help="port, default 8050")
    p.add_argument("--models", metavar="DIR",
                   help="a folder of model files (*.toml) offered beside the built-in models")
    p.set_defaults(func=cmd_serve)
    return parser


def _is_loopback(host: str) -> bool:
    import ipaddress

    if host.strip().lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def cmd_serve(args) -> int:
    """``dynalab serve``: the browser lab on uvicorn (`dynalab.lab`)."""
    import socket

    if not 1 <= args.port <= 65535:
        raise CliError(f"--port: expected a port from 1 to 65535, got {args.port}")
    if args.models is not None and not os.path.isdir(args.models):
        raise CliError(f"--models: {args.models!r} is not a folder")
    try:
        import uvicorn

        from .lab.app import create_app
    except ImportError as exc:
        raise CliError(f"dynalab serve needs the package {getattr(exc, 'name', None) or exc!s}"
                       " (pip install 'dynalab[lab]', or on Debian: apt install "
                       "python3-starlette python3-uvicorn)") from None
    try:  # a clear line now, not uvicorn's log after start-up
        family = socket.AF_INET6 if ":" in args.host else socket.AF_INET
        with socket.socket(family, socket.SOCK_STREAM) as probe:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            probe.bind((args.host.strip("[]"), args.port))
    except OSError as exc:
        raise CliError(f"--host {args.host} --port {args.port}: cannot listen there "
                       f"({exc.strerror or exc})") from None
    app = create_app(args.models)
    for file, why in app.state.catalog.skipped:
        print(f"dynalab: warning: --models: {file} left out: {why}", file=sys.stderr)
    if not _is_loopback(args.host):
        print(f"dynalab: warning: --host {args.host} lets other computers on the network use "
              "this lab (no password); use it only on a classroom network", file=sys.stderr)
    shown = f"[{args.host}]" if ":" in args.host else args.host
    print(f"dynalab lab: http://{shown}:{args.port}/  (Ctrl-C to stop)", flush=True)
    uvicorn.run(app, host=args.host.strip("[]"), port=args.port, log_level="warning")
    return 0


#: Flags whose value may start with "-" (a negative number or expression: --x0 -0.1,0).
_VALUE_FLAGS = ("--port", "--t", "--x0", "--u", "--set", "--h", "--reltol", "--abstol", "--refine",
                "--maxstep", "--initialstep", "--maxsteps", "--maxrows", "--tol", "--timeout",
                "--umax", "--Ts")


def _glue_negative_values(argv):
    """``--x0 -0.1,0`` as ``--x0=-0.1,0``: argparse would take ``-0.1,0`` for a flag."""
    argv = list(sys.argv[1:] if argv is None else argv)
    out, i = [], 0
    while i < len(argv):
        token = argv[i]
        nxt = argv[i + 1] if i + 1 < len(argv) else None
        if (token in _VALUE_FLAGS and isinstance(nxt, str) and nxt.startswith("-")
                and not nxt.startswith("--")):
            out.append(f"{token}={nxt}")
            i += 2
        else:
            out.append(token)
            i += 1
    return out


def _show_warning(message, category, filename, lineno, file=None, line=None):
    """A library warning (e.g. RelTol below 100*eps) as one line, without source lines."""
    print(f"dynalab: warning: {_one_line(message)}", file=sys.stderr)


def _error(message: str) -> int:
    print(f"dynalab: error: {message}", file=sys.stderr)
    return 2


def _closed_stdout() -> int:
    """The reader of stdout went away (``| head``): end quietly, as ``cat`` does.

    stdout is pointed at the null device so that Python's flush at exit does not
    fail a second time with "Exception ignored ... BrokenPipeError".
    """
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):
        pass  # stdout without a file descriptor (a test's capture): nothing to flush
    return EXIT_BROKEN_PIPE


def main(argv=None) -> int:
    """Run the ``dynalab`` command; return its exit code (0, 1, 2, 130 or 141).

    Everything a user can trigger ends in one line on stderr: user errors and
    library errors (exit 2), Ctrl-C (exit 130). A closed stdout (``| head``)
    ends quietly with exit code 141, as ``cat`` does. Only an unexpected bug
    gets the line ``internal error: ... (please report)``, still without a
    traceback.
    """
    try:
        code = _main(argv)
        # buffered output meets a closed pipe here, not in Python's flush at exit
        sys.stdout.flush()
    except BrokenPipeError:
        return _closed_stdout()
    return code


def _main(argv) -> int:
    from ._files import FileWriteError

    try:
        with warnings.catch_warnings():
            warnings.showwarning = _show_warning
            parser = build_parser()
            args = parser.parse_args(_glue_negative_values(argv))
            if args.command is None:
                parser.print_help()
                return 0
            return args.func(args)
    except CliError as exc:
        return _error(_one_line(exc))
    except KeyboardInterrupt:
        print("dynalab: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except FileWriteError as exc:
        return _error(_one_line(exc))
    except BrokenPipeError:
        raise  # stdout closed: main ends quietly
    except OSError as exc:
        text = f"{exc.strerror or _one_line(exc)}: {exc.filename or ''}".rstrip(": ")
        return _error(text)
    except MemoryError:
        return _error("out of memory (use a shorter --t, fewer output times or --refine 1)")
    except RecursionError:
        return _error("too deeply nested (a path or an expression): make it shorter")
    except (ValueError, TypeError, ArithmeticError) as exc:
        return _error(_one_line(exc))
    except SystemExit as exc:  # --help and --version exit through argparse
        return exc.code if isinstance(exc.code, int) else 0
    except Exception as exc:  # a bug: still one line, so a lab sheet shows what to report
        return _error(f"internal error: {type(exc).__name__}: {_one_line(exc)} (please report)")
