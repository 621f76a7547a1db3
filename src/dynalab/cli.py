"""The ``dynalab`` command line: ``list``, ``show``, ``run``, ``animate``, ``sweep``,
``paper``, ``demo``, ``export-m``, ``compare``, ``serve``, ``compile``.

Every failure ends in one clear line on stderr and exit code 2, never a traceback
(Ctrl-C: one line and exit code 130). Exit code 1 means the run finished but with a
warning (stopped early, or ``compare --tol`` exceeded). Every output file is written
atomically: a failed write leaves the old file as it was.

The messages and the help are in the user's language (`dynalab.i18n`): ``--lang es|en``
on any command, read before the parser is built, else the environment (``LANGUAGE``,
``LC_ALL``, ``LC_MESSAGES``, ``LANG``). argparse's own texts come from our catalog too
(`HelpFormatter`, `Parser`). Numbers and the files written never change with the language.

This module is the parser and `main`; the commands live beside it: `cli_show`
(``list``, ``show``), `cli_run` (``run``, ``animate``, ``paper``, ``demo``), `cli_sweep`
(``sweep``),
`cli_octave` (``export-m``, ``compare``), `cli_serve` (``serve``), `cli_compile`
(``compile``), `cli_control`
(``--control``, ``show --linear``), on the shared `cli_common` (errors, argument
checks), `cli_text` (what is printed) and `cli_outputs` (the files written).
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import warnings

from .cli_common import (FORMATS, MODEL_HELP, CliError, add_option_flags, finite_float,
                         one_line)
from .i18n import LANGUAGES, N_, _, check_language, ngettext, set_language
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
FORMAT_HELP = N_("any of {formats}, comma-separated (default {default}). Data files are "
                 "written first; if a figure cannot be drawn (values too large to plot) the "
                 "data files are kept and dynalab stops with one error line, exit code 2")
#: The help of ``run`` and ``animate``, and their description's first sentence.
RUN_HELP = {"run": (N_("simulate a model and write CSV/MAT/figures"),
                    N_("Simulate a model and write CSV/MAT/figures.")),
            "animate": (N_("simulate a model and write an animation (GIF; --format html or mp4)"),
                        N_("Simulate a model and write an animation (GIF; --format html or "
                           "mp4)."))}


# -- argparse in the user's language ------------------------------------------------------
# argparse looks its own texts up with gettext.gettext in a domain for which Python ships no
# Spanish: the headings, the usage prefix and -h's help are given here (HelpFormatter,
# add_help=False), its error lines are translated in Parser.error from their English form.

#: argparse's error lines (Python 3.10 to 3.13), as regular expressions of the English.
_ARGPARSE_ERRORS = (
    ("required", r"the following arguments are required: (?P<args>.+)"),
    ("one_of", r"one of the arguments (?P<args>.+) is required"),
    ("choice", r"invalid choice: (?P<value>.+?) \(choose from (?P<choices>.*)\)"),
    ("unknown_parser", r"unknown parser (?P<value>.+?) \(choices: (?P<choices>.*)\)"),
    ("int", r"invalid int value: (?P<value>.+)"),
    ("float", r"invalid float value: (?P<value>.+)"),
    ("type", r"invalid (?P<type>\S+) value: (?P<value>.+)"),
    ("unrecognized", r"unrecognized arguments: (?P<args>.*)"),
    ("one", r"expected one argument"),
    ("at_most", r"expected at most one argument"),
    ("at_least", r"expected at least one argument"),
    ("n", r"expected (?P<n>\d+) arguments?"),
    ("ambiguous", r"ambiguous option: (?P<option>\S+) could match (?P<matches>.+)"),
    ("unexpected", r"unexpected option string: (?P<option>.+)"),
    ("not_allowed", r"not allowed with argument (?P<other>.+)"),
    ("ignored", r"ignored explicit argument (?P<value>.+)"),
)


def _argparse_text(key, found) -> str:
    """One of argparse's error lines (`_ARGPARSE_ERRORS`), in the current language."""
    if key == "n":
        n = int(found["n"])
        return ngettext("expected {n} argument", "expected {n} arguments", n).format(n=n)
    texts = {
        "required": _("the following arguments are required: {args}"),
        "one_of": _("one of the arguments {args} is required"),
        "choice": _("invalid choice: {value} (choose from {choices})"),
        "unknown_parser": _("unknown parser {value} (choices: {choices})"),
        "int": _("invalid int value: {value}"),
        "float": _("invalid float value: {value}"),
        "type": _("invalid {type} value: {value}"),
        "unrecognized": _("unrecognized arguments: {args}"),
        "one": _("expected one argument"),
        "at_most": _("expected at most one argument"),
        "at_least": _("expected at least one argument"),
        "ambiguous": _("ambiguous option: {option} could match {matches}"),
        "unexpected": _("unexpected option string: {option}"),
        "not_allowed": _("not allowed with argument {other}"),
        "ignored": _("ignored explicit argument {value}"),
    }
    return texts[key].format(**found)


def translate_argparse_error(message: str) -> str:
    """An error line of argparse (English: its gettext domain has no Spanish) in the
    current language; our own texts inside it (``argument --h: ...``) are already."""
    prefix = re.fullmatch(r"argument (?P<arg>.+?): (?P<rest>.*)", message, re.DOTALL)
    if prefix:
        return _("argument {arg}: {message}").format(
            arg=prefix["arg"], message=translate_argparse_error(prefix["rest"]))
    for key, pattern in _ARGPARSE_ERRORS:
        found = re.fullmatch(pattern, message, re.DOTALL)
        if found:
            return _argparse_text(key, found.groupdict())
    return message


class HelpFormatter(argparse.HelpFormatter):
    """argparse's help with its headings and ``usage:`` in the current language."""

    def add_usage(self, usage, actions, groups, prefix=None):
        super().add_usage(usage, actions, groups, _("usage: ") if prefix is None else prefix)

    def start_section(self, heading):
        headings = {"positional arguments": _("positional arguments"),
                    "options": _("options"), "optional arguments": _("options")}
        super().start_section(headings.get(heading, heading))


class Parser(argparse.ArgumentParser):
    """The parser of ``dynalab`` and of each command: errors as one line (a `CliError`),
    help in the current language, and ``--lang`` (read before the parser is built)."""

    def __init__(self, *args, add_help=True, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, add_help=False, **kwargs)
        if add_help:
            self.add_argument("-h", "--help", action="help", default=argparse.SUPPRESS,
                              help=_("show this help message and exit"))
        self.add_argument("--lang", metavar="{" + ",".join(LANGUAGES) + "}",
                          default=argparse.SUPPRESS,
                          help=_("language of the messages and the help (default: the "
                                 "environment's LANGUAGE, LC_ALL, LC_MESSAGES or LANG)"))

    def error(self, message):  # one line, not the usage block
        command = f"dynalab {self.prog.split()[-1]}" if " " in self.prog else "dynalab"
        raise CliError(_("{message} (see: {command} --help)").format(
            message=translate_argparse_error(message), command=command))


def language_of_argv(argv):
    """The language ``--lang X`` / ``--lang=X`` asks for in `argv` (None if not given).

    Raises
    ------
    ValueError
        One line naming ``--lang`` and the choices.
    """
    lang = None
    for i, token in enumerate(argv):
        if token == "--":
            break
        name, sep, value = token.partition("=")
        if len(name) < 4 or not "--lang".startswith(name):  # argparse takes --la, --lan
            continue
        if not sep:
            value = argv[i + 1] if i + 1 < len(argv) else None
        if value is None or value.startswith("-"):
            raise ValueError(_("--lang: expected a language, one of {choices}")
                             .format(choices=", ".join(LANGUAGES)))
        lang = check_language(value, "--lang")
    return lang


def _add_run_parser(sub, command, default_format):
    """``run`` and ``animate``: the same flags; ``animate`` writes a GIF by default."""
    help_text, first = RUN_HELP[command]
    p = sub.add_parser(command, help=_(help_text),
                       description=_(first) + " " + _(
                           "Exit code 0: done; 1: the run stopped early (warning printed); "
                           "2: an error (one line on stderr; files already written are kept, "
                           "none is left half-written); 130: interrupted; 141: stdout was "
                           "closed (| head)."))
    p.add_argument("model", help=_(MODEL_HELP))
    p.add_argument("--t", help=_("time span t0,tf or output times (s), default 0,10 (with "
                                 "--control: the scenario's span)"))
    p.add_argument("--x0", help=_("initial state, comma-separated, in state order (default: "
                                  "the model's, or the scenario's with --control)"))
    p.add_argument("--u", help=_("input: numbers '3,2,0,30' or expressions of t and the "
                                 "states, e.g. '0.02*sin(2*pi*t)'"))
    p.add_argument("--set", action="append", metavar=_("NAME=VALUE"),
                   help=_("change a parameter (repeatable), e.g. --set m1=10"))
    p.add_argument("--solver", default="ode45",
                   choices=("ode45", "ode23", "ode15s", "ode23s", "euler", "heun", "rk4"),
                   help=_("ode45 (default), ode23: Octave's adaptive solvers; ode15s, ode23s: "
                          "for stiff models; euler, heun, rk4: fixed step, need --h"))
    p.add_argument("--h", type=finite_float(0.0, strict=True),
                   help=_("step size for euler/heun/rk4 (s); refused for the other solvers"))
    add_option_flags(p)
    p.add_argument("--format", default=default_format,
                   help=_(FORMAT_HELP).format(formats=",".join(FORMATS),
                                                  default=default_format))
    p.add_argument("--out", default="out", help=_("output folder, default ./out"))
    p.add_argument("--check", action="store_true",
                   help=_("also solve 1000x tighter and say whether the curves are converged"))
    add_plot_flags(p)
    from .cli_control import add_control_flags

    add_control_flags(p)
    p.set_defaults(func=cmd_run)


def build_parser() -> argparse.ArgumentParser:
    """The ``dynalab`` parser: one sub-parser per command, each with its ``func``."""
    parser = Parser(prog="dynalab",
                    description=_("dynalab: simulate nonlinear dynamical systems."))
    sub = parser.add_subparsers(dest="command", metavar=_("COMMAND"), parser_class=Parser)

    p = sub.add_parser("list", help=_("list the models"))
    p.set_defaults(func=cmd_list)

    p = sub.add_parser("show", help=_("states, inputs, parameters and equations of a model"))
    p.add_argument("model", help=_(MODEL_HELP))
    p.add_argument("--linear", action="store_true",
                   help=_("print the linearization about --x0 instead: A, B (named rows and "
                          "columns), the poles, the LQR gain with its Q, R and the closed-loop "
                          "poles"))
    p.add_argument("--x0", help=_("with --linear: the equilibrium, comma-separated in state "
                                  "order (default all zeros; e.g. the Furuta pendulum upright)"))
    p.set_defaults(func=cmd_show)

    for command, default_format in (("run", "csv,png"), ("animate", "gif")):
        _add_run_parser(sub, command, default_format)
    from .cli_sweep import add_sweep_parser

    add_sweep_parser(sub)
    _add_other_parsers(sub)
    from .cli_compile import add_compile_parser

    add_compile_parser(sub)
    return parser


def _add_other_parsers(sub):
    """``paper``, ``demo``, ``export-m``, ``compare`` and ``serve``."""
    p = sub.add_parser("paper", help=_("reproduce the paper's two runs (CSV + figures)"))
    p.add_argument("--out", default="out", help=_("output folder, default ./out"))
    p.add_argument("--animate", action="store_true",
                   help=_("also write the two animations, scara.gif and furuta.gif, beside "
                          "the figures (default: figures only)"))
    p.set_defaults(func=cmd_paper)

    p = sub.add_parser("demo", help=_("solve the Van der Pol oscillator with ode45 and ode23 "
                                      "at two tolerances (steps, failed steps, f-evals)"))
    p.set_defaults(func=cmd_demo)

    from .cli_control import add_control_flags

    p = sub.add_parser("export-m",
                       help=_("write the model and scenario as Octave/MATLAB .m files"))
    add_scenario_flags(p, t_default=None,
                       t_help=_("0,10 (with --control: the scenario's span)"))
    add_control_flags(p)
    p.set_defaults(func=cmd_export_m)

    p = sub.add_parser("compare",
                       help=_("compare dynalab with GNU Octave or with a results file"))
    add_scenario_flags(p, t_default=None)
    add_control_flags(p)
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--octave", action="store_true",
                        help=_("export the scenario, run it in octave-cli and compare"))
    source.add_argument("--with", dest="with_file", metavar=_("FILE"),
                        help=_("compare with a CSV (t, states) or .mat (t, x) file"))
    p.add_argument("--timeout", type=finite_float(0.0, strict=True),
                   help=_("seconds Octave may take (finite, > 0), default 300"))
    p.add_argument("--tol", type=finite_float(0.0, strict=False),
                   help=_("exit with code 1 if max_rel_diff exceeds this value (finite, >= 0)"))
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("serve", help=_("start the browser lab (a local web page; needs "
                                       "dynalab[lab])"))
    p.add_argument("--host", default="127.0.0.1",
                   help=_("address to listen on, default 127.0.0.1 (this computer only); "
                          "0.0.0.0 opens it to the network (a warning is printed)"))
    p.add_argument("--port", type=int, default=8050, help=_("port, default 8050"))
    p.add_argument("--models", metavar=_("DIR"),
                   help=_("a folder of model files (*.toml) offered beside the built-in "
                          "models"))
    p.set_defaults(func=cmd_serve)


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
    print(_("dynalab: warning: {message}").format(message=one_line(message)), file=sys.stderr)


def _error(message: str) -> int:
    print(_("dynalab: error: {message}").format(message=message), file=sys.stderr)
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
    argv = _glue_negative_values(argv)
    try:
        # --lang before the parser is built, so that --help is in that language too
        lang = language_of_argv(argv)
    except ValueError as exc:
        return _error(one_line(exc))
    if lang is not None:
        set_language(lang)
    try:
        code = _main(argv)
        # buffered output meets a closed pipe here, not in Python's flush at exit
        sys.stdout.flush()
    except BrokenPipeError:
        return _closed_stdout()
    finally:
        if lang is not None:
            set_language(None)  # main() called again in the same process: the environment's
    return code


def _main(argv) -> int:
    from ._files import FileWriteError

    try:
        with warnings.catch_warnings():
            warnings.showwarning = _show_warning
            parser = build_parser()
            args = parser.parse_args(argv)
            if args.command is None:
                parser.print_help()
                return 0
            return args.func(args)
    except CliError as exc:
        return _error(one_line(exc))
    except KeyboardInterrupt:
        print(_("dynalab: interrupted"), file=sys.stderr)
        return EXIT_INTERRUPTED
    except FileWriteError as exc:
        return _error(one_line(exc))
    except BrokenPipeError:
        raise  # stdout closed: main ends quietly
    except OSError as exc:
        text = f"{exc.strerror or one_line(exc)}: {exc.filename or ''}".rstrip(": ")
        return _error(text)
    except MemoryError:
        return _error(_("out of memory (use a shorter --t, fewer output times or --refine 1)"))
    except RecursionError:
        return _error(_("too deeply nested (a path or an expression): make it shorter"))
    except (ValueError, TypeError, ArithmeticError) as exc:
        return _error(one_line(exc))
    except SystemExit as exc:  # --help and --version exit through argparse
        return exc.code if isinstance(exc.code, int) else 0
    except Exception as exc:  # a bug: still one line, so a lab sheet shows what to report
        return _error(_("internal error: {kind}: {message} (please report)")
                      .format(kind=type(exc).__name__, message=one_line(exc)))
