"""`compare_closed_loop`: an exported closed loop run in GNU Octave against dynalab's
`simulate_closed_loop` of it; a sampled loop sample by sample too."""

from __future__ import annotations

import os
import shutil
import tempfile

import numpy as np

from ..export_m import effective_tolerances
from ..i18n import _
from ..models import Model
from .comparison import Comparison, compare_result, write_comparison
from .errors import CompareError
from .octave_run import publish_files, run_octave_script
from .reading import read_csv, read_samples

__all__ = ["compare_closed_loop"]


def _relative(a: np.ndarray, b: np.ndarray) -> float:
    """max |a - b| over max(|a|, |b|) (the absolute difference when both are 0)."""
    diff = float(np.max(np.abs(a - b), initial=0.0))
    scale = max(float(np.max(np.abs(a), initial=0.0)), float(np.max(np.abs(b), initial=0.0)))
    return diff / scale if scale > 0 else diff


def compare_closed_loop(model: Model, controller, tspan, x0, out_dir: str | os.PathLike, *,
                        options=None, name: str | None = None,
                        timeout: float = 300.0) -> Comparison:
    """Export a closed-loop run, run it in GNU Octave, compare with dynalab's run of it.

    dynalab's side is `dynalab.control.simulate_closed_loop` with the same
    controller; the exported script (`dynalab.export_control.export_closed_loop`)
    closes the loop inside ``ode45`` for a static law, or calls ``ode45`` once per
    sample for a `Sampled` one, whose samples ``(t_k, x_k, u_k)`` are compared one
    by one too (``info["samples"]``, ``reference_samples``).

    Parameters
    ----------
    model, controller, tspan, x0
        The closed loop, as for `export_closed_loop`.
    out_dir : str or path
        Gets the three ``.m`` files, Octave's CSV files, ``compare.json``, ``compare.png``.
    options : OdeOptions, optional
    name : str, optional
        Stem of the exported files.
    timeout : float, optional
        Seconds Octave may take. Default 300.

    Returns
    -------
    Comparison

    Raises
    ------
    ExportError
        The controller, model or scenario cannot be exported (one line, naming it).
    CompareError
        Octave is missing or failed, or its output cannot be read.
    """
    from ..control import Sampled

    out_dir = os.fspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    work = tempfile.mkdtemp(prefix=".dynalab-octave-", dir=out_dir)  # as compare_with_octave
    sampled = isinstance(controller, Sampled)
    try:
        staged, version = _run_in_octave(model, controller, tspan, x0, work, options, name,
                                         timeout, sampled)
        # (a sampled run's times step back by an ulp at a sample: Octave ends each
        # ode45 call at its Kahan-summed time, the next starts at t0 + k Ts)
        t_ref, x_ref = read_csv(staged["csv"], model)
        samples = read_samples(staged["samples"], model) if sampled else None
        result = _dynalab_run(model, tspan, x0, controller, options)
        files, replaced = publish_files(staged, out_dir)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    reference = f"GNU Octave {version}".strip()
    alignment = (f"dynalab's dense output (ode45 interpolant, per solver call) evaluated at "
                 f"Octave's {len(t_ref)} output times; dynalab returned {len(result.t)} rows")
    info = {"octave_version": version, "octave_solver": "ode45",
            "controller": repr(controller), "tolerances": effective_tolerances(options),
            "tspan": [float(v) for v in np.asarray(tspan, dtype=float).reshape(-1)],
            "files": files}
    if sampled:
        info["samples"] = _sample_differences(result.samples, samples, controller.Ts)
    cmp = compare_result(result, t_ref, x_ref, reference, alignment, info)
    cmp.reference_samples = samples
    cmp.replaced.update(replaced)
    return write_comparison(cmp, out_dir)


def _run_in_octave(model, controller, tspan, x0, work, options, name, timeout, sampled):
    """Export the closed loop into `work` and run it in Octave.

    Returns the files to keep (key: path in `work`; the CSV files checked to exist)
    and Octave's version.
    """
    from ..export_control import closed_loop_files, export_closed_loop

    written = export_closed_loop(model, controller, tspan, x0, work, options=options, name=name)
    stem = os.path.basename(written[-1])[:-len("_run.m")]
    staged = closed_loop_files(work, stem)
    version = run_octave_script(work, f"{stem}_run", timeout=timeout)[1]
    keys = ("rhs", "ctrl", "run", "csv") + (("samples",) if sampled else ())
    for key in keys[3:]:
        if not os.path.isfile(staged[key]):
            raise CompareError(_("Octave ran but did not write {file}")
                               .format(file=os.path.basename(staged[key])))
    return {key: staged[key] for key in keys}, version


def _dynalab_run(model, tspan, x0, controller, options):
    """dynalab's side: `simulate_closed_loop`, its failures as `CompareError`."""
    from ..control import simulate_closed_loop

    try:
        return simulate_closed_loop(model, tspan, x0, controller, options=options)
    except ArithmeticError as exc:
        raise CompareError(_("dynalab's run overflowed ({error})").format(error=exc)) from None
    except (TypeError, ValueError) as exc:
        raise CompareError(str(exc)) from None


def _sample_differences(ours, theirs, Ts: float) -> dict:
    """``info["samples"]``: dynalab's samples ``(t_k, x_k, u_k)`` against Octave's."""
    tk, xk, uk = ours
    if len(tk) != len(theirs[0]):
        raise CompareError(_("Octave took {octave} samples, dynalab {dynalab}")
                           .format(octave=len(theirs[0]), dynalab=len(tk)))
    return {"n": int(len(tk)), "Ts": Ts,
            "max_abs_diff_t": float(np.max(np.abs(tk - theirs[0]))),
            "max_rel_diff_x": _relative(xk, theirs[1]),
            "max_rel_diff_u": _relative(uk, theirs[2])}
