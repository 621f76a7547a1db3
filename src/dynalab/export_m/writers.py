"""The two exported files: ``<name>_rhs.m`` (the model function) and ``<name>_run.m``
(the script), with the hooks `dynalab.export_control` uses (``u`` as an argument, a
replaced solve block, extra CSV columns), and the ``odeset`` call."""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from ..i18n import _, language, ngettext
from ..models import Model
from ..solvers.step_control import ABSTOL_DEFAULT, RELTOL_DEFAULT
from .builtin_models import GENERATORS
from .octave_text import (ExportError, comment_block, octave_comment_text, octave_name,
                          octave_number, octave_string, octave_vector, unit_label)
from .symbolic_models import (first_order_equations, is_first_order, is_lagrangian,
                              lagrangian_equations)

__all__ = ["rhs_file", "run_file", "odeset_call", "effective_tolerances", "DEFAULT_TOLERANCES"]

#: Options the run script passes to ``odeset`` (others cannot be written as data).
_EXPORT_OPTIONS = ("RelTol", "AbsTol", "NormControl", "InitialStep", "MaxStep", "Refine",
                   "NonNegative")

#: Default tolerances of dynalab, GNU Octave and MATLAB alike.
DEFAULT_TOLERANCES = {"RelTol": RELTOL_DEFAULT, "AbsTol": ABSTOL_DEFAULT}


def rhs_file(model: Model, name: str, u_lines: list[str], u_what: str,
             u_argument: bool = False) -> str:
    """The text of ``<name>_rhs.m``; with `u_argument` the input is its third argument
    (``dx = <name>_rhs(t, x, u)``, for a controller computed elsewhere) and `u_lines` unused."""
    fn = f"{name}_rhs"
    text = octave_comment_text
    args = "t, x, u" if u_argument else "t, x"
    states = ", ".join(unit_label(n, u) for n, u in zip(model.state_names, model.state_units))
    lines = [
        f"function dx = {fn}({args})",
        f"%{fn.upper()}  State derivative of the {text(model.name)} model: dx = {fn}({args}).",
        f"%   {text(model.description)}.",
    ]
    lines += comment_block(f"State x = [{states}].")
    if model.n_inputs:
        inputs = ", ".join(unit_label(n, u) for n, u in zip(model.input_names, model.input_units))
        lines += comment_block(f"Input u = [{inputs}]: {u_what}.")
    lines += ["%", "%   Equations (printed by dynalab from the model's symbolic source):"]
    lines += comment_block("\n\n".join(_equation_paragraphs(model)))
    lines += [
        "%",
        f"%   Written by dynalab export-m from {text(repr(model))}; runs in GNU Octave and MATLAB.",
        f"%   Solve it with {name}_run.m.",
        "",
        "% Parameters",
    ]
    if is_lagrangian(model) or is_first_order(model):  # printed from the sympy equations
        make = lagrangian_equations if is_lagrangian(model) else first_order_equations
        equations, var = make(model, u_lines)
        if not model.parameters:
            lines.append("% (none)")
    else:
        equations = GENERATORS[type(model)](model)
        var = {p.name: octave_name(p.name, "parameter name") for p in model.parameters}
    width = max((len(f"{var[p.name]} = {octave_number(model.params[p.name])};")
                 for p in model.parameters), default=0)
    for p in model.parameters:
        stmt = f"{var[p.name]} = {octave_number(model.params[p.name])};"
        unit = f" [{p.unit}]" if p.unit and p.unit != "1" else ""
        renamed = f" (parameter {p.name})" if var[p.name] != p.name else ""
        lines.append(f"{stmt:<{width}}  % {text(p.description + unit + renamed)}")
    if u_lines and not u_argument:
        lines += ["", f"% Input: {text(u_what)}"] + u_lines
    lines += ["", "% Equations"]
    lines += equations
    lines.append("end")
    return "\n".join(lines) + "\n"


def odeset_call(options, n_states: int) -> tuple[str, dict[str, Any]]:
    """``odeset(...)`` text for `options`, and the effective tolerances."""
    given = dict(options.items()) if options is not None else {}
    unsupported = [k for k in given if k not in _EXPORT_OPTIONS and k != "Stats"]
    if unsupported:
        raise ExportError(_("the option {option} cannot be exported to Octave "
                            "(exportable: {exportable})")
                          .format(option=unsupported[0], exportable=", ".join(_EXPORT_OPTIONS)))
    values = {**DEFAULT_TOLERANCES, **{k: v for k, v in given.items() if k != "Stats"}}
    args = []
    for key in _EXPORT_OPTIONS:
        if key not in values:
            continue
        value = values[key]
        if key == "NormControl":
            text = octave_string("on" if value in (True, "on") else "off")
        elif key == "NonNegative":
            text = "[" + " ".join(str(int(i) + 1) for i in value) + "]"  # 1-based in Octave
        elif key == "AbsTol" and np.ndim(value) > 0:
            if np.size(value) != n_states:
                size = int(np.size(value))
                raise ExportError(_("AbsTol has {values}, the model has {states}").format(
                    values=ngettext("{n} value", "{n} values", size).format(n=size),
                    states=ngettext("{n} state", "{n} states", n_states).format(n=n_states)))
            text = octave_vector(value)
        else:
            text = octave_number(value)
        args.append(f"{octave_string(key)}, {text}")
    return "odeset(" + ", ".join(args) + ")", effective_tolerances(options)


def _plot_layout(model: Model) -> tuple[int, int, list[int]]:
    """Rows, columns and the state shown in each panel, as `dynalab.plotting` lays them out."""
    names = list(model.state_names)
    n_dof = getattr(model, "n_dof", None)
    if n_dof and 2 * n_dof == len(names):
        return n_dof, 2, [i + j * n_dof for i in range(n_dof) for j in (0, 1)]
    cols = 1 if len(names) <= 3 else 2
    return int(math.ceil(len(names) / cols)), cols, list(range(len(names)))


def _plot_lines(model: Model, name: str, solver: str) -> list[str]:
    """The run script's plot block: the states laid out as `dynalab.plotting` draws them,
    off screen and saved as ``<name>_octave.png`` without a display."""
    rows, cols, order = _plot_layout(model)
    names = "{" + ", ".join(octave_string(s) for s in model.state_names) + "}"
    units = "{" + ", ".join(octave_string(u) for u in model.state_units) + "}"
    return [
        "% Plot, laid out as dynalab draws it"
        + (": one row per coordinate, position left, velocity right."
           if cols == 2 and getattr(model, "n_dof", None) else ": one panel per state."),
        "% Without a display (e.g. octave-cli in a terminal) the figure is drawn off screen",
        f"% and saved as {name}_octave.png; without any graphics it is skipped.",
        "if ~exist('dynalab_no_plot', 'var') || ~dynalab_no_plot",
        "  try",
        "    headless = isunix() && ~ismac() && isempty(getenv('DISPLAY'));",
        "    if headless",
        "      fig = figure('visible', 'off');",
        "    else",
        "      fig = figure();",
        "    end",
        f"    names = {names};",
        f"    units = {units};",
        f"    order = [{' '.join(str(k + 1) for k in order)}];  % the state shown in each panel",
        "    for k = 1:numel(order)",
        f"      subplot({rows}, {cols}, k);",
        "      plot(t, x(:, order(k)));",
        "      grid on;",
        "      if isempty(units{order(k)})",
        "        ylabel(names{order(k)});",
        "      else",
        "        ylabel(sprintf('%s [%s]', names{order(k)}, units{order(k)}));",
        "      end",
        f"      if k > numel(order) - {cols}",
        "        xlabel('t [s]');",
        "      end",
        "      if k == 1",
        f"        title({octave_string(f'{model.name} ({solver})')});",
        "      end",
        "    end",
        "    if headless",
        f"      print(fig, fullfile(here, {octave_string(name + '_octave.png')}), '-dpng');",
        "    end",
        "  catch err",
        f"    fprintf('{name}_run: no plot (%s)\\n', err.message);",
        "  end",
        "end",
    ]


def run_file(model: Model, name: str, tspan: np.ndarray, x0: np.ndarray, odeset: str,
             solver: str, u_what: str, solve: Sequence[str] | None = None,
             extra_columns: Sequence[str] = (), extra: str = "") -> str:
    """The text of ``<name>_run.m``.

    `solve` replaces the solver call (statements that set the column ``t`` and the
    matrix ``x``); `extra_columns` name further CSV columns after the states, held in
    the matrix variable `extra` (one row per time).
    """
    n = model.n_states + len(extra_columns)
    states = ", ".join(unit_label(s, u) for s, u in zip(model.state_names, model.state_units))
    header = ",".join(("t",) + tuple(model.state_names) + tuple(extra_columns))
    if solve is None:
        solve = [f"[t, x] = {solver}(@(t, x) {name}_rhs(t, x), tspan, x0, opts);"]
    tspan_text = "[" + " ".join(octave_number(v) for v in tspan) + "]"
    csv = f"{name}_octave.csv"
    text = octave_comment_text
    lines = [
        f"%{name.upper()}_RUN  Simulate the {text(model.name)} model with {solver} and write {csv}.",
        f"%   {text(model.description)}.",
        *comment_block(f"The equations, the parameters and the input are in {name}_rhs.m"
                       + (f" (input: {u_what})." if model.n_inputs else ".")),
        *comment_block(f"Run this script from its folder, in GNU Octave (octave-cli "
                       f"{name}_run.m) or MATLAB ({name}_run)."),
        f"%   It writes {csv} next to it: a header line t,<states> and one row per output",
        "%   time at full precision (17 significant digits), and plots the states. To skip",
        "%   the plot, set dynalab_no_plot = true before running it.",
        f"%   Written by dynalab export-m from {text(repr(model))}.",
        "",
        *comment_block(f"Initial state: {states}", indent="% "),
        f"x0 = {octave_vector(x0)};",
        "",
        "% Time span (s): [t0 tf], or the output times",
        f"tspan = {tspan_text};",
        "",
        "% Solver options (RelTol and AbsTol are the defaults of dynalab, Octave and MATLAB",
        "% unless they were changed)",
        f"opts = {odeset};",
        "",
        "% Solve: t is a column of times, x has one column per state",
        *solve,
        "",
        "% Write t and the states next to this script",
        "here = fileparts(mfilename('fullpath'));",
        "if isempty(here)",
        "  here = pwd;",
        "end",
        f"csvfile = fullfile(here, {octave_string(csv)});",
        "fid = fopen(csvfile, 'w');",
        "if fid < 0",
        f"  error('{name}_run: cannot write %s', csvfile);",
        "end",
        f"fprintf(fid, '%s\\n', {octave_string(header)});",
        f"fprintf(fid, [repmat('%.17g,', 1, {n}), '%.17g\\n'], [t, x{', ' + extra if extra else ''}].');",
        "fclose(fid);",
        f"fprintf('{name}_run: %d rows written to %s\\n', numel(t), csvfile);",
        "",
        *_plot_lines(model, name, solver),
    ]
    return "\n".join(lines) + "\n"


def effective_tolerances(options) -> dict[str, Any]:
    """The tolerances a run uses: RelTol and AbsTol (defaults filled in) and the step options set."""
    values = {**DEFAULT_TOLERANCES, **(dict(options.items()) if options is not None else {})}
    return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in values.items()
            if k in ("RelTol", "AbsTol", "NormControl", "InitialStep", "MaxStep", "Refine")}


def _equation_paragraphs(model) -> list[str]:
    """The derived equations, then the model's notes; without sympy, the notes alone.

    In English whatever the user's language: an exported file is the same file for all.
    """
    try:
        from ..symbolic import equations_paragraphs
    except ImportError:
        return [model.equations]
    with language("en"):
        return equations_paragraphs(model)
