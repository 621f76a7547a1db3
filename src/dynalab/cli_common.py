"""What every ``dynalab`` command shares: the one-line user error (`CliError`), the
checked parsing of numbers, folders, parameters, inputs and solver options, the
format and solver-flag checks."""

from __future__ import annotations

import argparse
import math
import os

import numpy as np

from .i18n import N_, _, ngettext
from .solvers.step_control import ABSTOL_DEFAULT, RELTOL_DEFAULT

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
MODEL_HELP = N_("a model name (see: dynalab list), e.g. scara, or the path of a model file "
                "ending in .toml, e.g. examples/models/damped_pendulum.toml")


class CliError(Exception):
    """A user error: printed as one line, exit code 2."""


def one_line(exc: BaseException) -> str:
    """A message on one line (library messages may span several)."""
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


def parse_numbers(text: str, what: str) -> list[float]:
    """``--t``/``--x0``/``--u`` text as finite numbers (commas or semicolons between them)."""
    items = [item.strip() for item in text.replace(";", ",").split(",") if item.strip()]
    try:
        values = [float(item) for item in items]
    except ValueError:
        raise CliError(_("{what}: expected numbers separated by commas, got {text!r}")
                       .format(what=what, text=text)) from None
    if not values or not all(np.isfinite(values)):
        raise CliError(_("{what}: expected finite numbers separated by commas, got {text!r}")
                       .format(what=what, text=text))
    return values


def finite_float(minimum: float, strict: bool):
    """An argparse type: a finite number > `minimum` (strict) or >= `minimum`."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(_("expected a number, got {text!r}")
                                             .format(text=text)) from None
        ok = math.isfinite(value) and (value > minimum if strict else value >= minimum)
        if not ok:
            bound = f"{'>' if strict else '>='} {minimum:g}"
            raise argparse.ArgumentTypeError(_("expected a finite number {bound}, got {text!r}")
                                             .format(bound=bound, text=text))
        return value
    parse.__name__ = "number"
    return parse


def check_out_folder(text: str) -> str:
    """Check an ``--out`` folder before anything runs: a clear line, not an OS error later."""
    if not text.strip() or "\0" in text:
        raise CliError(_("--out: expected a folder name, got {text!r}").format(text=text))
    full = os.path.abspath(text)
    try:
        path_max = os.pathconf(os.path.dirname(full) if os.path.isdir(os.path.dirname(full))
                               else "/", "PC_PATH_MAX")
        name_max = os.pathconf("/", "PC_NAME_MAX")
    except (OSError, ValueError, AttributeError):
        path_max, name_max = 4096, 255
    depth = full.count(os.sep)
    if depth > MAX_OUT_DEPTH:
        raise CliError(_("--out: the folder is {depth} levels deep; use one at most "
                         "{most} levels deep").format(depth=depth, most=MAX_OUT_DEPTH))
    longest = max(len(os.fsencode(part)) for part in full.split(os.sep))
    if longest > name_max:
        raise CliError(_("--out: a folder name is {longest} bytes long; the system allows "
                         "{most}").format(longest=longest, most=name_max))
    # 64 bytes of room for the file names written inside (e.g. double_pendulum_octave.csv)
    if len(os.fsencode(full)) + 64 > path_max:
        raise CliError(_("--out: the folder path is {length} bytes long; the system allows "
                         "{most} with the file names (use a shorter path)")
                       .format(length=len(os.fsencode(full)), most=path_max))
    if os.path.exists(full) and not os.path.isdir(full):
        raise CliError(_("--out {text}: this is a file, not a folder").format(text=text))
    return text


def wrote_line(path: str, existed: bool) -> str:
    """``  wrote <path>``, with ``(replaced)`` when the file existed before."""
    if existed:
        return _("  wrote {path} (replaced)").format(path=path)
    return _("  wrote {path}").format(path=path)


def parse_settings(settings) -> dict:
    """``--set NAME=VALUE`` (repeatable) as a dict of parameter values."""
    params = {}
    for item in settings or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise CliError(_("--set: expected NAME=VALUE, got {item!r}").format(item=item))
        try:
            params[key.strip()] = float(value)
        except ValueError:
            raise CliError(_("--set {name}: expected a number, got {value!r}")
                           .format(name=key.strip(), value=value)) from None
    return params


def model_from_args(name: str, settings):
    """The model named on the command line, with the ``--set`` parameter values."""
    from .models import get_model

    params = parse_settings(settings)
    try:
        return get_model(name, **params)
    except (TypeError, ValueError) as exc:
        raise CliError(str(exc)) from None


def input_from_args(model, text):
    """``--u``: None, constant numbers, or an input expression as a feedback law ``u(t, x)``."""
    if text is None:
        return None
    try:
        return np.array(parse_numbers(text, "--u"))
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


def options_from_args(args):
    """The solver option flags as `dynalab.odeset` options (``--refine`` bounded)."""
    from . import odeset

    if args.refine is not None and not 1 <= args.refine <= MAX_REFINE:
        raise CliError(_("--refine: expected an integer from 1 to {most} (output points "
                         "per step), got {got}").format(most=MAX_REFINE, got=args.refine))
    values = {"RelTol": args.reltol, "AbsTol": args.abstol, "Refine": args.refine,
              "MaxStep": args.maxstep, "InitialStep": args.initialstep,
              "MaxSteps": args.maxsteps, "MaxRows": args.maxrows}
    try:
        return odeset(**{k: v for k, v in values.items() if v is not None})
    except (TypeError, ValueError) as exc:
        raise CliError(str(exc)) from None


def add_option_flags(p):
    """The solver option flags (odeset's options), with their defaults in the help."""
    def short(value):  # 1e-3, as MATLAB's documentation writes it
        return format(value, ".0e").replace("e-0", "e-")

    p.add_argument("--reltol", type=float,
                   help=_("relative tolerance RelTol (default {default})")
                   .format(default=short(RELTOL_DEFAULT)))
    p.add_argument("--abstol", type=float,
                   help=_("absolute tolerance AbsTol (default {default})")
                   .format(default=short(ABSTOL_DEFAULT)))
    p.add_argument("--refine", type=int,
                   help=_("output rows per step, Refine (default 4 for ode45, 1 for ode23)"))
    p.add_argument("--maxstep", type=float,
                   help=_("largest step MaxStep in s (default |tf-t0|/10)"))
    p.add_argument("--initialstep", type=float,
                   help=_("first step InitialStep in s (default: chosen automatically)"))
    p.add_argument("--maxsteps", type=int,
                   help=_("stop after this many step attempts, MaxSteps (default 1000000)"))
    p.add_argument("--maxrows", type=int,
                   help=_("stop when the output reaches this many rows, MaxRows "
                          "(default 5000000)"))


def time_and_state(args, model):
    """``--t`` (None if not given) and ``--x0`` (None if not given), checked."""
    tspan = None
    if args.t is not None:
        tspan = parse_numbers(args.t, "--t")
        if len(tspan) < 2:
            raise CliError(_("--t: expected at least two times t0,tf, got {got!r}")
                           .format(got=args.t))
    x0 = None if args.x0 is None else parse_numbers(args.x0, "--x0")
    if x0 is not None and len(x0) != model.n_states:
        raise CliError(x0_count_error(model, len(x0)))
    return tspan, x0


def parse_formats(text: str) -> list[str]:
    """``--format``: the formats in the order given, each once, every one known."""
    formats = []
    for item in text.split(","):
        fmt = item.strip().lower()
        if fmt and fmt not in formats:
            formats.append(fmt)
    if not formats:
        raise CliError(_("--format: expected one or more of {formats}, got {text!r}")
                       .format(formats=", ".join(FORMATS), text=text))
    unknown = [f for f in formats if f not in FORMATS]
    if unknown:
        raise CliError(_("--format: unknown format {name!r}; choose from {formats}")
                       .format(name=unknown[0], formats=", ".join(FORMATS)))
    return formats


def check_solver_flags(args) -> None:
    """Refuse every flag the chosen solver would not use (nothing is silently ignored)."""
    given = [flag for flag, name in OPTION_FLAGS if getattr(args, name, None) is not None]
    h = getattr(args, "h", None)
    if args.solver in FIXED_STEP:
        if given:
            raise CliError(_("{flag} is not used by the fixed-step solver {solver}, which "
                             "takes only --h (the step size); remove it or choose "
                             "--solver ode45").format(flag=given[0], solver=args.solver))
        if h is None:
            raise CliError(_("--solver {solver} is fixed-step: give the step size h with "
                             "--h (s), e.g. --h 0.01").format(solver=args.solver))
        return
    if h is not None:
        raise CliError(_("--h is only for the fixed-step solvers ({fixed}); {solver} chooses "
                         "its own steps (use --reltol, --abstol, --maxstep)")
                       .format(fixed=", ".join(FIXED_STEP), solver=args.solver))
    if args.solver in STIFF and args.refine is not None:
        raise CliError(_("--refine is not used by {solver} (scipy's solver returns its own "
                         "steps); remove it or choose --solver ode45").format(solver=args.solver))


def x0_count_error(model, got: int) -> str:
    """``--x0 needs 4 values (th1, th2, dth1, dth2), got 3``."""
    return ngettext("--x0 needs {n} value ({names}), got {got}",
                    "--x0 needs {n} values ({names}), got {got}", model.n_states).format(
        n=model.n_states, names=", ".join(model.state_names), got=got)


def u_count_error(model, got: int) -> str:
    """``--u needs 4 values (tau1, ...), got 3``."""
    return ngettext("--u needs {n} value ({names}), got {got}",
                    "--u needs {n} values ({names}), got {got}", model.n_inputs).format(
        n=model.n_inputs, names=", ".join(model.input_names), got=got)
