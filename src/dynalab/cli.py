"""The ``dynalab`` command line: ``list``, ``show``, ``run``, ``animate``, ``paper``, ``demo``,
``export-m``, ``compare``, ``serve``.

Every failure ends in one clear line on stderr and exit code 2, never a traceback
(Ctrl-C: one line and exit code 130). Exit code 1 means the run finished but with a
warning (stopped early, or ``compare --tol`` exceeded). Every output file is written
atomically: a failed write leaves the old file as it was.

This module is the parser and `main`; the commands live beside it: `cli_show`
(``list``, ``show``), `cli_run` (``run``, ``animate``, ``paper``, ``demo``),
`cli_octave` (``export-m``, ``compare``), `cli_serve` (``serve``), `cli_control`
(``--control``, ``show --linear``), on the shared `cli_common` (errors, argument
checks), `cli_text` (what is printed) and `cli_outputs` (the files written).
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings

from .cli_common import (FORMATS, MODEL_HELP, CliError, add_option_flags, finite_float,
                         one_line)
from .cli_octave import add_scenario_flags, cmd_compare, cmd_export_m
from .cli_outputs import add_plot_flags
from .cli_run import PAPER_RUNS, cmd_demo, cmd_paper, cmd_run
from .cli_serve import cmd_serve
from .cli_show import cmd_list, cmd_show
from .cli_text import describe_input

__all__ = ["main", "PAPER_RUNS", "describe_input", "build_parser", "CliError"]


#: Exit code after Ctrl-C (128 + SIGINT), as shells report it.
EXIT_INTERRUPTED = 130
#: Exit code when stdout is closed early (``dynalab show scara | head -2``): 128 + SIGPIPE,
#: what a shell reports for ``cat`` in the same place.
EXIT_BROKEN_PIPE = 141
FORMAT_HELP = (f"any of {','.join(FORMATS)}, comma-separated (default csv,png). Data files "
               "are written first; if a figure cannot be drawn (values too large to plot) "
               "the data files are kept and dynalab stops with one error line, exit code 2")


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, not the usage block
        raise CliError(f"{message} (see: dynalab {self.prog.split()[-1]} --help)"
                       if " " in self.prog else f"{message} (see: dynalab --help)")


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
    p.add_argument("--h", type=finite_float(0.0, strict=True),
                   help="step size for euler/heun/rk4 (s); refused for the other solvers")
    add_option_flags(p)
    p.add_argument("--format", default=default_format,
                   help=FORMAT_HELP.replace("default csv,png", f"default {default_format}"))
    p.add_argument("--out", default="out", help="output folder, default ./out")
    p.add_argument("--check", action="store_true",
                   help="also solve 1000x tighter and say whether the curves are converged")
    add_plot_flags(p)
    from .cli_control import add_control_flags

    add_control_flags(p)
    p.set_defaults(func=cmd_run)


def build_parser() -> argparse.ArgumentParser:
    """The ``dynalab`` parser: one sub-parser per command, each with its ``func``."""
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
    add_scenario_flags(p, t_default=None,
                        t_help="0,10 (with --control: the scenario's span)")
    add_control_flags(p)
    p.set_defaults(func=cmd_export_m)

    p = sub.add_parser("compare", help="compare dynalab with GNU Octave or with a results file")
    add_scenario_flags(p, t_default=None)
    add_control_flags(p)
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--octave", action="store_true",
                        help="export the scenario, run it in octave-cli and compare")
    source.add_argument("--with", dest="with_file", metavar="FILE",
                        help="compare with a CSV (t, states) or .mat (t, x) file")
    p.add_argument("--timeout", type=finite_float(0.0, strict=True),
                   help="seconds Octave may take (finite, > 0), default 300")
    p.add_argument("--tol", type=finite_float(0.0, strict=False),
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
    print(f"dynalab: warning: {one_line(message)}", file=sys.stderr)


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
        return _error(one_line(exc))
    except KeyboardInterrupt:
        print("dynalab: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except FileWriteError as exc:
        return _error(one_line(exc))
    except BrokenPipeError:
        raise  # stdout closed: main ends quietly
    except OSError as exc:
        text = f"{exc.strerror or one_line(exc)}: {exc.filename or ''}".rstrip(": ")
        return _error(text)
    except MemoryError:
        return _error("out of memory (use a shorter --t, fewer output times or --refine 1)")
    except RecursionError:
        return _error("too deeply nested (a path or an expression): make it shorter")
    except (ValueError, TypeError, ArithmeticError) as exc:
        return _error(one_line(exc))
    except SystemExit as exc:  # --help and --version exit through argparse
        return exc.code if isinstance(exc.code, int) else 0
    except Exception as exc:  # a bug: still one line, so a lab sheet shows what to report
        return _error(f"internal error: {type(exc).__name__}: {one_line(exc)} (please report)")
