"""Export a model and a scenario to GNU Octave / MATLAB ``.m`` files.

`export_m` writes two readable, commented files in the shape of the source
paper's annex:

* ``<name>_rhs.m``: a function ``dx = <name>_rhs(t, x)`` holding the model's
  parameters (with units), the input ``u(t, x)`` and the equations (for the
  mechanical models the matrices ``M(q)``, ``C(q, dq)``, the gravity and
  friction forces, solved with Octave's backslash), returning ``dx/dt``;
* ``<name>_run.m``: a script with the initial state, the time span, the
  ``odeset`` options, the ``ode45`` (or ``ode23``) call, a plot laid out as
  dynalab draws it, and ``<name>_octave.csv`` written next to it: a header
  ``t,<state names>`` and one row per output time at full precision
  (``%.17g``).

Both files use only syntax that GNU Octave and MATLAB share (``%`` comments,
``fprintf``, ``~=``, ``end``), so they run unchanged in either.

No text becomes code: whatever a user typed or a model file holds reaches the
files only through a printer that can emit nothing but the token it means.
Names pass `octave_name` (an ASCII identifier, no keyword), numbers
`octave_number` (printed from floats), free text (descriptions, units, the
input expression shown in a comment) `octave_comment_text` (one line: control
characters and line separators become spaces, no block-comment marker) and
`octave_string` (the same, in quotes, ``'`` doubled). The finished files are
checked once more for any line-breaking character before they are written.

The Octave form of each built-in model is written by hand in `builtin_models`
(table `GENERATORS`, keyed by model class) from the model's documented
equations, with the parameter values of the model instance. Inputs export
when they are constant vectors, the signals of `dynalab.signals` or an
input expression (the text typed after ``--u``); a Python function cannot be
translated and is refused with a message, as is a model class that has no
Octave form here.

A model derived by `dynalab.symbolic.from_lagrangian` (also from a TOML model
file, `dynalab.symbolic.load_model`) exports from its sympy derivation: the
mass matrix ``M(q)`` and the forcing ``F(q, dq, u, t)`` are printed with
sympy's Octave printer (common subexpressions named ``w1, w2, ...``), the
states and inputs are bound by name, and ``dx = [dq; M \\ F]``. A first-order
model (`dynalab.symbolic.from_equations`, a model file with ``[states]``) exports
its derivatives the same way, one statement ``dx(k) = ...`` per state.

The package: `octave_text` (the printers above, `ExportError`), `inputs` (``u``
as Octave statements), `builtin_models` and `symbolic_models` (the equations),
`writers` (the two files and the ``odeset`` call); this module checks the
arguments and writes the files.

Examples
--------
>>> from dynalab.models import Scara
>>> files = export_m(Scara(), "octave_scara", tspan=(0, 10))   # doctest: +SKIP
>>> files.run                                                   # doctest: +SKIP
'octave_scara/scara_run.m'
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ..i18n import _, ngettext
from ..models import Model
from .builtin_models import GENERATORS, MECHANICAL_TERMS
from .inputs import octave_input
from .octave_text import (OCTAVE_KEYWORDS, OCTAVE_NAME, ExportError, check_generated,
                          octave_comment_text, octave_name, octave_number, octave_string, one_line)
from .symbolic_models import is_first_order, is_lagrangian
from .writers import DEFAULT_TOLERANCES, effective_tolerances, odeset_call, rhs_file, run_file

__all__ = ["export_m", "ExportError", "ExportedFiles", "GENERATORS", "EXPORT_SOLVERS",
           "octave_input", "octave_number", "octave_name", "octave_comment_text", "octave_string",
           # what dynalab.export_control and the CLI use
           "MECHANICAL_TERMS", "DEFAULT_TOLERANCES", "effective_tolerances", "check_exportable",
           "check_scenario", "check_generated", "odeset_call", "rhs_file", "run_file"]

#: Solvers with an Octave/MATLAB counterpart that takes the same steps.
EXPORT_SOLVERS = ("ode45", "ode23")


@dataclass(frozen=True)
class ExportedFiles:
    """Paths written by `export_m`.

    Attributes
    ----------
    rhs : str
        ``<name>_rhs.m``, the model function.
    run : str
        ``<name>_run.m``, the script to run.
    csv : str
        ``<name>_octave.csv``, written by the script when it runs.
    name : str
        The stem used in the file and function names.
    """

    rhs: str
    run: str
    csv: str
    name: str

def check_exportable(model: Model, name: str | None) -> str:
    """`ExportError` unless `model` has an Octave form; the checked file stem (`name` or the default)."""
    if not isinstance(model, Model):
        raise ExportError(_("expected a dynalab model, got {got}").format(got=type(model).__name__))
    lagrangian = is_lagrangian(model) or is_first_order(model)
    if type(model) not in GENERATORS and not lagrangian:
        raise ExportError(
            _("cannot export the model {model!r} (class {cls}): dynalab has no Octave form of "
              "its equations; the built-in models and those of dynalab.symbolic "
              "(from_lagrangian, from_equations, TOML model files) export: {exportable}")
            .format(model=model.name or type(model).__name__, cls=type(model).__name__,
                    exportable=", ".join(cls.name for cls in GENERATORS)))
    if name is None:
        name = model.name.replace("-", "_") if lagrangian else model.name
    if not (isinstance(name, str) and OCTAVE_NAME.fullmatch(name) and len(name) <= 50
            and name not in OCTAVE_KEYWORDS):
        raise ExportError(_("name {name!r} is not a valid Octave identifier (ASCII "
                            "letters, digits and '_', starting with a letter, at most 50)")
                          .format(name=one_line(name)))
    for state in model.state_names:  # the CSV header and the plot labels
        octave_name(state, "state name")
    return name


def check_scenario(model: Model, tspan: Any, x0: Any) -> tuple[np.ndarray, np.ndarray]:
    """`tspan` and `x0` (default ``model.default_x0``) as float arrays, or `ExportError`."""
    tspan = np.asarray((0.0, 10.0) if tspan is None else tspan, dtype=float).reshape(-1)
    if tspan.size < 2 or not np.all(np.isfinite(tspan)):
        raise ExportError(_("tspan must be at least two finite times, got {got}")
                          .format(got=tspan.tolist()))
    x0 = np.asarray(model.default_x0 if x0 is None else x0, dtype=float).reshape(-1)
    if x0.size != model.n_states or not np.all(np.isfinite(x0)):
        n = model.n_states
        raise ExportError(ngettext("x0 needs {n} finite value ({states}), got {got}",
                                   "x0 needs {n} finite values ({states}), got {got}", n)
                          .format(n=n, states=", ".join(model.state_names), got=x0.size))
    return tspan, x0


def export_m(model: Model, out_dir: str | os.PathLike, tspan: Sequence[float] = (0.0, 10.0),
             x0: Sequence[float] | None = None, u: Any = None, options=None,
             solver: str = "ode45", name: str | None = None) -> ExportedFiles:
    """Write ``<name>_rhs.m`` and ``<name>_run.m`` for `model` and a scenario.

    Parameters
    ----------
    model : Model
        A built-in model instance (see `GENERATORS`) or a model made by
        `dynalab.symbolic.from_lagrangian` / a TOML model file, with its
        parameter values.
    out_dir : str or path
        Folder to write into (created if needed).
    tspan : sequence of float, optional
        ``(t0, tf)`` or output times (s). Default ``(0, 10)``.
    x0 : sequence of float, optional
        Initial state (default ``model.default_x0``).
    u : None, array_like, Signal or str, optional
        The input (default ``model.default_u``); see `octave_input`.
    options : OdeOptions, optional
        Solver options from `dynalab.odeset`. RelTol, AbsTol, NormControl,
        InitialStep, MaxStep, Refine and NonNegative export (NonNegative
        becomes 1-based); Events, OutputFcn and Mass do not.
    solver : {"ode45", "ode23"}, optional
    name : str, optional
        Stem of the file and function names (default ``model.name``, ``-``
        read as ``_`` for a derived model); a valid Octave identifier.

    Returns
    -------
    ExportedFiles

    Raises
    ------
    ExportError
        The model, input, solver or an option cannot be exported, or a scenario
        value is malformed.
    """
    name = check_exportable(model, name)
    if solver not in EXPORT_SOLVERS:
        raise ExportError(_("solver {solver!r} cannot be exported: use {choices}, "
                            "which Octave and MATLAB have with the same steps")
                          .format(solver=solver, choices=_(" or ").join(EXPORT_SOLVERS)))
    tspan, x0 = check_scenario(model, tspan, x0)
    u_lines, u_what = octave_input(model, u)
    odeset_text = odeset_call(options, model.n_states)[0]

    rhs_text = rhs_file(model, name, u_lines, u_what)  # both texts first: no half-written files
    run_text = run_file(model, name, tspan, x0, odeset_text, solver, u_what)
    check_generated(rhs_text, f"{name}_rhs.m")
    check_generated(run_text, f"{name}_run.m")

    os.makedirs(out_dir, exist_ok=True)
    rhs_path = os.path.join(os.fspath(out_dir), f"{name}_rhs.m")
    run_path = os.path.join(os.fspath(out_dir), f"{name}_run.m")
    from .._files import atomic_open  # (a failed write leaves the old file whole)

    with atomic_open(rhs_path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(rhs_text)
    with atomic_open(run_path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(run_text)
    return ExportedFiles(rhs=rhs_path, run=run_path,
                         csv=os.path.join(os.fspath(out_dir), f"{name}_octave.csv"), name=name)
