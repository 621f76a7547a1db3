"""Compare a dynalab run with GNU Octave, or with results made elsewhere, point by point.

* `compare_with_octave` exports the model and scenario with
  `dynalab.export_m.export_m`, runs ``octave-cli`` on the exported script,
  reads the CSV it writes and compares it with dynalab's own run.
* `compare_with_file` compares dynalab's run with a CSV file (a header
  ``t,<state names>``) or a MATLAB ``.mat`` file (variables ``t`` and ``x``, or
  one variable per state name), e.g. exported from MATLAB or Simulink.

The two sides need not have the same rows (Octave 7 returns one row per step,
Octave 8 and dynalab four by default, MATLAB its own): dynalab's solution is
evaluated at the other side's times through its dense output (the solver's
own interpolant), so every row of the other side is compared.

The result, a `Comparison`, writes ``compare.json`` and ``compare.png`` and
prints a table.

The package: `reading` (results files), `octave_run` (``octave-cli`` and the
work folder), `comparison` (`Comparison`, `compare_result`), `closed_loop`
(`compare_closed_loop`); this module compares a scenario with Octave or a file.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from typing import Any

import numpy as np

from ..export_m import effective_tolerances, export_m
from ..i18n import _
from ..models import Model
from .closed_loop import compare_closed_loop
from .comparison import Comparison, compare_result, write_comparison
from .errors import CompareError
from .octave_run import OCTAVE_FLAGS, octave_executable, publish_files, run_octave_script
from .reading import MAX_GAP_RATIO, check_sampling, read_csv, read_results, read_samples

__all__ = ["Comparison", "CompareError", "compare_with_octave", "compare_closed_loop",
           "compare_with_file",
           "compare_result", "read_results", "run_octave_script", "octave_executable",
           "read_csv", "read_samples", "OCTAVE_FLAGS", "MAX_GAP_RATIO"]


def _simulation_input(model: Model, u: Any):
    """`simulate`'s form of `u`: an input expression (str) becomes a feedback law."""
    if not isinstance(u, str):
        return u
    from ..expressions import compile_input

    law = compile_input(u, model.input_names, model.state_names)

    def feedback(t, x):  # two parameters: simulate passes the state
        return law(t, x)
    return feedback


def _simulate(model, tspan, x0, u, solver, options):
    from ..simulate import simulate

    try:
        return simulate(model, tspan, x0=x0, u=_simulation_input(model, u), solver=solver,
                        options=options)
    except ArithmeticError as exc:
        raise CompareError(_("dynalab's run overflowed ({error}); check the initial state, "
                             "the input and the parameters").format(error=exc)) from None
    except (TypeError, ValueError) as exc:
        raise CompareError(str(exc)) from None


def compare_with_octave(model: Model, out_dir: str | os.PathLike, tspan=(0.0, 10.0), x0=None,
                        u=None, options=None, solver: str = "ode45",
                        timeout: float = 300.0) -> Comparison:
    """Export `model` and the scenario, run it in GNU Octave, compare with dynalab.

    Writes ``<model>_rhs.m``, ``<model>_run.m``, ``<model>_octave.csv`` (by
    Octave), ``compare.json`` and ``compare.png`` into `out_dir`.

    Parameters
    ----------
    model : Model
    out_dir : str or path
    tspan, x0, u, options, solver
        The scenario, as for `dynalab.export_m.export_m` (``u`` may be an
        input expression string).
    timeout : float, optional
        Seconds Octave may take. Default 300.

    Returns
    -------
    Comparison

    Raises
    ------
    ExportError
        The model or scenario cannot be exported.
    CompareError
        Octave is missing or failed, or its output cannot be read.
    """
    out_dir = os.fspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    # Export and run in a fresh sub-folder: an old <model>_octave.csv is never compared
    # with, and the user's files in out_dir stay as they are until Octave has succeeded.
    work = tempfile.mkdtemp(prefix=".dynalab-octave-", dir=out_dir)
    try:
        staged = export_m(model, work, tspan=tspan, x0=x0, u=u, options=options, solver=solver)
        version = run_octave_script(work, f"{staged.name}_run", timeout=timeout)[1]
        if not os.path.isfile(staged.csv):
            raise CompareError(_("Octave ran but did not write {file}")
                               .format(file=os.path.basename(staged.csv)))
        t_ref, x_ref = read_results(staged.csv, model)
        result = _simulate(model, tspan, x0, u, solver, options)
        files, replaced = publish_files({"rhs": staged.rhs, "run": staged.run,
                                         "octave_csv": staged.csv}, out_dir)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    name = f"GNU Octave {version}".strip()
    alignment = (f"dynalab's dense output ({solver} interpolant) evaluated at Octave's "
                 f"{len(t_ref)} output times; dynalab returned {len(result.t)} rows "
                 f"(Refine {options.Refine if options is not None and options.Refine else 'default'})")
    info = {"octave_version": version, "octave_solver": solver,
            "tolerances": effective_tolerances(options),
            "tspan": [float(v) for v in np.asarray(tspan, dtype=float).reshape(-1)],
            "files": files}
    cmp = compare_result(result, t_ref, x_ref, name, alignment, info)
    cmp.replaced.update(replaced)
    return write_comparison(cmp, out_dir)


def compare_with_file(model: Model, path: str | os.PathLike, out_dir: str | os.PathLike,
                      tspan=None, x0=None, u=None, options=None,
                      solver: str = "ode45") -> Comparison:
    """Compare dynalab's run of a scenario with results read from a CSV or ``.mat`` file.

    Parameters
    ----------
    model : Model
    path : str or path
        The results (see `read_results`).
    out_dir : str or path
        Where ``compare.json`` and ``compare.png`` go.
    tspan : sequence of float, optional
        dynalab's time span; default: from the file's first to its last time.
    x0, u, options, solver
        The rest of the scenario, as for `dynalab.simulate.simulate` (``u`` may
        be an input expression string).

    Returns
    -------
    Comparison

    Raises
    ------
    CompareError
        Malformed or mismatched file, or its times are outside the span.
    """
    path = os.fspath(path)
    t_ref, x_ref = read_results(path, model)
    if tspan is None:
        if t_ref[-1] <= t_ref[0]:
            raise CompareError(_("{path}: the times do not span an interval; give --t")
                               .format(path=path))
        check_sampling(t_ref, path)
        tspan = (float(t_ref[0]), float(t_ref[-1]))
    result = _simulate(model, tspan, x0, u, solver, options)
    info = {"tolerances": effective_tolerances(options),
            "tspan": [float(v) for v in np.asarray(tspan, dtype=float).reshape(-1)],
            "reference_file": path, "files": {}}
    cmp = compare_result(result, t_ref, x_ref, os.path.basename(path), None, info)
    return write_comparison(cmp, os.fspath(out_dir))
