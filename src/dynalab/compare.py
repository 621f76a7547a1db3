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
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from ._text import count

from ._files import atomic_open
from .export_m import effective_tolerances, export_m
from .models import Model

__all__ = ["Comparison", "CompareError", "compare_with_octave", "compare_closed_loop",
           "compare_with_file",
           "compare_result", "read_results", "run_octave_script", "octave_executable"]

#: Flags of every octave-cli run: no GUI, no user start-up files, no banner.
OCTAVE_FLAGS = ("--no-gui", "--norc", "--quiet")


class CompareError(ValueError):
    """Octave is missing or failed, or a results file is malformed or does not match."""


def octave_executable() -> str:
    """The Octave command: ``$DYNALAB_OCTAVE`` if set, else ``octave-cli``."""
    return os.environ.get("DYNALAB_OCTAVE", "").strip() or "octave-cli"


# ----------------------------------------------------------------------------- reading


def _finite_rows(rows: list[list[str]], first_line: int, path: str) -> np.ndarray:
    width = len(rows[0])
    data = np.empty((len(rows), width))
    for i, row in enumerate(rows):
        line = first_line + i
        if len(row) != width:
            raise CompareError(f"{path}, line {line}: {count(len(row), 'value')}, expected {width}")
        for j, item in enumerate(row):
            try:
                data[i, j] = float(item)
            except ValueError:
                raise CompareError(f"{path}, line {line}: not a number: {item.strip()[:30]!r}") from None
    if not np.all(np.isfinite(data)):
        line = first_line + int(np.argmax(~np.all(np.isfinite(data), axis=1)))
        raise CompareError(f"{path}, line {line}: value is not finite (NaN or Inf)")
    return data


def _match_columns(names: Sequence[str], model: Model, path: str) -> list[int]:
    """Column index of each state of `model` in `names` (after the time column)."""
    clean = [n.strip() for n in names]
    missing = [s for s in model.state_names if s not in clean]
    if missing:
        raise CompareError(f"{path}: no column for the state(s) {', '.join(missing)} "
                           f"(expected t,{','.join(model.state_names)})")
    extra = [n for n in clean if n not in model.state_names and n not in model.input_names]
    if extra:
        raise CompareError(f"{path}: unknown column {extra[0]!r} "
                           f"(expected t,{','.join(model.state_names)})")
    if len(set(clean)) != len(clean):
        raise CompareError(f"{path}: duplicate column names")
    return [clean.index(s) for s in model.state_names]


def _read_csv(path: str, model: Model) -> tuple[np.ndarray, np.ndarray]:
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            rows = [row for row in csv.reader(fh) if any(cell.strip() for cell in row)]
    except UnicodeDecodeError:
        raise CompareError(f"{path}: not a text CSV file") from None
    if not rows:
        raise CompareError(f"{path}: the file is empty")
    header = rows[0]
    try:
        [float(v) for v in header]
        numeric_header = True
    except ValueError:
        numeric_header = False
    if numeric_header:  # no header: t then the states in model order
        if len(header) != 1 + model.n_states:
            raise CompareError(f"{path}: {len(header)} columns and no header; expected "
                               f"{1 + model.n_states} (t,{','.join(model.state_names)})")
        data = _finite_rows(rows, 1, path)
        return data[:, 0], data[:, 1:]
    if header[0].strip().lower() not in ("t", "time"):
        raise CompareError(f"{path}: the first column must be t, got {header[0].strip()!r}")
    index = _match_columns(header[1:], model, path)
    if len(rows) < 2:
        raise CompareError(f"{path}: no data rows")
    data = _finite_rows(rows[1:], 2, path)
    if data.shape[1] != len(header):
        raise CompareError(f"{path}: {count(data.shape[1], 'value')} per row, "
                           f"{count(len(header), 'header name')}")
    return data[:, 0], data[:, [1 + k for k in index]]


def _read_mat(path: str, model: Model) -> tuple[np.ndarray, np.ndarray]:
    from scipy.io import loadmat

    try:
        data = loadmat(path)
    except NotImplementedError:
        raise CompareError(f"{path}: MATLAB v7.3 (HDF5) files are not supported; "
                           "save with save(..., '-v7')") from None
    except Exception as exc:  # scipy raises ValueError, TypeError, MatReadError ...
        raise CompareError(f"{path}: not a MATLAB .mat file (in Octave: save -v7 ...): "
                           f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}") from None

    def numeric(name: str) -> np.ndarray:
        value = data[name]
        if not isinstance(value, np.ndarray) or value.dtype.kind not in "iuf":
            raise CompareError(f"{path}: variable {name!r} is not a numeric array")
        return np.asarray(value, dtype=float)

    tname = "t" if "t" in data else "tout" if "tout" in data else None
    if tname is None:
        raise CompareError(f"{path}: no variable t (the times)")
    t = numeric(tname)
    if t.ndim != 2 or 1 not in t.shape:
        raise CompareError(f"{path}: t must be a vector, got shape {t.shape}")
    t = t.reshape(-1)
    n = t.size
    if "x" in data:
        x = numeric("x")
        if x.shape == (model.n_states, n) and x.shape != (n, model.n_states):
            x = x.T
        if x.shape != (n, model.n_states):
            raise CompareError(f"{path}: x must be {n} x {model.n_states} "
                               f"({','.join(model.state_names)}), got "
                               f"{' x '.join(str(k) for k in x.shape)}")
    else:
        missing = [s for s in model.state_names if s not in data]
        if missing:
            raise CompareError(f"{path}: no variable x and none for the state(s) "
                               f"{', '.join(missing)}")
        columns = []
        for s in model.state_names:
            v = numeric(s)
            if v.size != n:
                raise CompareError(f"{path}: {s} has {count(v.size, 'value')}, t has {n}")
            columns.append(v.reshape(-1))
        x = np.column_stack(columns)
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(x))):
        raise CompareError(f"{path}: values are not finite (NaN or Inf)")
    return t, x


def read_results(path: str | os.PathLike, model: Model) -> tuple[np.ndarray, np.ndarray]:
    """Read times and states of `model` from a CSV or ``.mat`` file.

    Parameters
    ----------
    path : str or path
        ``*.mat``: variables ``t`` (or ``tout``) and ``x`` (one column per state,
        in the model's state order), or one variable per state name. Any other
        name: CSV with a header ``t,<state names>`` (any column order; input
        columns are ignored), or without a header ``t`` then every state in order.
    model : Model

    Returns
    -------
    t : ndarray, shape (n,)
    x : ndarray, shape (n, n_states)

    Raises
    ------
    CompareError
        Malformed or mismatched file, with the file name and line.
    OSError
        The file cannot be opened.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise CompareError(f"no such file: {path}")
    t, x = (_read_mat if path.lower().endswith(".mat") else _read_csv)(path, model)
    if t.size < 1:
        raise CompareError(f"{path}: no data rows")
    if np.any(np.diff(t) < 0):
        raise CompareError(f"{path}: the times must not decrease")
    return t, x


# ----------------------------------------------------------------------------- octave


def run_octave_script(folder: str, script_name: str, timeout: float = 300.0,
                      no_plot: bool = True) -> tuple[str, str]:
    """Run ``<script_name>.m`` in `folder` with octave-cli; return (stdout, Octave's version).

    Raises
    ------
    CompareError
        octave-cli is missing, timed out, or exited with an error.
    """
    exe = shutil.which(octave_executable())
    if exe is None:
        raise CompareError(f"GNU Octave not found ({octave_executable()}); install it "
                           "(e.g. sudo apt install octave) or compare with --with FILE")
    prelude = "dynalab_no_plot = true; " if no_plot else ""
    code = (f"fprintf('dynalab-octave-version %s\\n', version()); {prelude}{script_name}")
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"} if no_plot else None
    try:
        proc = subprocess.run([exe, *OCTAVE_FLAGS, "--eval", code], cwd=folder,
                              capture_output=True, text=True, timeout=timeout, env=env)
    except subprocess.TimeoutExpired:
        raise CompareError(f"octave-cli did not finish within {timeout:g} s") from None
    except OSError as exc:
        raise CompareError(f"cannot start octave-cli: {exc.strerror or exc}") from None
    version = ""
    for line in proc.stdout.splitlines():
        if line.startswith("dynalab-octave-version "):
            version = line.split(" ", 1)[1].strip()
    if proc.returncode != 0:
        errors = [ln.strip() for ln in proc.stderr.splitlines() if ln.strip().startswith("error:")]
        detail = errors[0] if errors else (proc.stderr.strip().splitlines() or ["no message"])[-1]
        raise CompareError(f"octave-cli failed (exit code {proc.returncode}): {detail}")
    return proc.stdout, version


# ----------------------------------------------------------------------------- comparing


@dataclass
class Comparison:
    """dynalab's run against a reference, at the reference's times.

    Attributes
    ----------
    model : Model
    t : ndarray, shape (n,)
        The reference's times (s), where both are compared.
    reference, dynalab : ndarray, shape (n, n_states)
        The reference's states and dynalab's dense output at `t`.
    result : SimulationResult
        dynalab's run.
    reference_name : str
        ``"GNU Octave 7.3.0"`` or the file name.
    info : dict
        Extra facts for the JSON (tolerances, Octave version, files).
    """

    model: Model
    t: np.ndarray
    reference: np.ndarray
    dynalab: np.ndarray
    result: Any
    reference_name: str
    alignment: str
    info: dict = field(default_factory=dict)
    #: Output files that existed before and were replaced (for "wrote ... (replaced)").
    replaced: set = field(default_factory=set)
    #: Why ``compare.png`` could not be drawn (None when it was); ``compare.json`` is kept.
    figure_error: str | None = None
    #: A sampled closed loop (`compare_closed_loop`): the reference's samples ``(t_k, x_k, u_k)``.
    reference_samples: tuple | None = None

    @property
    def diff(self) -> np.ndarray:
        """``dynalab - reference``, shape (n, n_states)."""
        return self.dynalab - self.reference

    @property
    def max_abs_diff(self) -> dict[str, float]:
        """Largest ``|dynalab - reference|`` of each state, by state name."""
        worst = np.max(np.abs(self.diff), axis=0)
        return {name: float(v) for name, v in zip(self.model.state_names, worst)}

    @property
    def max_abs_state(self) -> dict[str, float]:
        """Largest ``|state|`` of each state over both solutions."""
        worst = np.maximum(np.max(np.abs(self.reference), axis=0),
                           np.max(np.abs(self.dynalab), axis=0))
        return {name: float(v) for name, v in zip(self.model.state_names, worst)}

    @property
    def state_range(self) -> dict[str, float]:
        """Range ``max - min`` of each state in the reference run, by state name."""
        if not len(self.t):
            return {name: 0.0 for name in self.model.state_names}
        span = np.max(self.reference, axis=0) - np.min(self.reference, axis=0)
        return {name: float(v) for name, v in zip(self.model.state_names, span)}

    @property
    def per_state_rel_diff(self) -> dict[str, float]:
        """Each state's largest ``|difference|`` over that state's own range in the reference.

        The honest per-state figure: a small state (an angle that hardly moves)
        is not measured against the largest state of the run. A state that does
        not move in the reference (range 0) is measured against its largest
        ``|value|``, and reports its absolute difference when that is 0 too.
        """
        scale = self.max_abs_state
        out = {}
        for name, diff in self.max_abs_diff.items():
            span = self.state_range[name]
            ref = span if span > 0 else scale[name]
            out[name] = float(diff / ref) if ref > 0 else float(diff)
        return out

    @property
    def max_per_state_rel_diff(self) -> float:
        """The largest of `per_state_rel_diff` (0 for a model without states)."""
        return max(self.per_state_rel_diff.values(), default=0.0)

    @property
    def max_rel_diff(self) -> float:
        """The largest absolute difference over the largest ``|state|`` (one number)."""
        diff = max(self.max_abs_diff.values())
        scale = max(self.max_abs_state.values())
        return float(diff / scale) if scale > 0 else float(diff)

    def to_dict(self) -> dict[str, Any]:
        """Everything ``compare.json`` holds."""
        diff = np.abs(self.diff)
        row = np.unravel_index(int(np.argmax(diff)), diff.shape)[0] if diff.size else 0
        scale = self.max_abs_state
        return {
            "model": self.model.name,
            "model_repr": repr(self.model),
            "reference": self.reference_name,
            "n_points": int(len(self.t)),
            "alignment": self.alignment,
            "state_names": list(self.model.state_names),
            "state_units": list(self.model.state_units),
            "max_abs_diff": self.max_abs_diff,
            "max_abs_state": scale,
            "max_rel_diff": self.max_rel_diff,
            "max_rel_diff_per_state": {k: (v / scale[k] if scale[k] > 0 else v)
                                       for k, v in self.max_abs_diff.items()},
            # each state's max |difference| over that state's range in the reference run
            "state_range": self.state_range,
            "per_state_rel_diff": self.per_state_rel_diff,
            "max_per_state_rel_diff": self.max_per_state_rel_diff,
            "t_of_max_diff": float(self.t[row]) if len(self.t) else None,
            "solver": self.result.solver,
            "dynalab_rows": int(len(self.result.t)),
            "dynalab_stats": {"nsteps": self.result.stats.nsteps,
                              "nfailed": self.result.stats.nfailed,
                              "nfevals": self.result.stats.nfevals},
            **self.info,
        }

    def to_json(self, path: str | os.PathLike) -> str:
        """Write `to_dict` as JSON; return the path."""
        text = json.dumps(self.to_dict(), indent=2) + "\n"  # complete before the file is opened
        with atomic_open(path, "w", encoding="utf-8") as fh:
            fh.write(text)
        return os.fspath(path)

    def table(self) -> str:
        """A plain-text table, one row per state, to paste into a lab sheet."""
        ref = self.reference_name
        lines = [f"{self.model.name}: dynalab {self.result.solver} vs {ref}, "
                 f"{len(self.t)} points, at the reference's times"]
        width = max(len(n) for n in self.model.state_names + ("state",))
        uwidth = max(len(u) for u in self.model.state_units + ("unit",))
        lines.append(f"  {'state':<{width}}  {'unit':<{uwidth}}  {'max |difference|':>16}  "
                     f"{'range':>12}  {'of range':>9}  {'max |state|':>12}  {'relative':>9}")
        scale, span, per_state = self.max_abs_state, self.state_range, self.per_state_rel_diff
        for name, unit in zip(self.model.state_names, self.model.state_units):
            d, s = self.max_abs_diff[name], scale[name]
            rel = f"{d / s:9.2e}" if s > 0 else f"{'-':>9}"
            lines.append(f"  {name:<{width}}  {unit:<{uwidth}}  {d:16.3e}  {span[name]:12.5g}  "
                         f"{per_state[name]:9.2e}  {s:12.5g}  {rel}")
        if per_state:
            worst = max(per_state, key=per_state.get)
            lines.append(f"  per state: largest difference {per_state[worst]:.2e} of that "
                         f"state's range ({worst}; range in the reference run)")
        lines.append(f"  max_rel_diff = {self.max_rel_diff:.3e} "
                     "(largest difference / largest |state|, over all states)")
        samples = self.info.get("samples")
        if samples:
            lines.append(f"  samples: {samples['n']}, max |t_k difference| "
                         f"{samples['max_abs_diff_t']:.3e} s, x_k {samples['max_rel_diff_x']:.3e}, "
                         f"u_k {samples['max_rel_diff_u']:.3e} (of the largest |value|)")
        return "\n".join(lines)

    def plot(self, path: str | os.PathLike | None = None, dpi: int = 120):
        """Both solutions overlaid per state, their difference below; save it if `path`."""
        import matplotlib as mpl
        from matplotlib.figure import Figure

        from .plotting import PROJECTOR_STYLE

        names, units = self.model.state_names, self.model.state_units
        m = len(names)
        cols = 1 if m <= 3 else 2
        rows = int(math.ceil(m / cols))
        with mpl.rc_context({**PROJECTOR_STYLE, "font.size": 10, "axes.titlesize": 11,
                             "axes.labelsize": 10, "legend.fontsize": 9,
                             "xtick.labelsize": 9, "ytick.labelsize": 9}):
            fig = Figure(figsize=(6.0 * cols, 3.2 * rows + 0.8), dpi=dpi, layout="constrained")
            outer = fig.add_gridspec(rows, cols)
            res = self.result
            for k in range(m):
                cell = outer[k // cols, k % cols].subgridspec(2, 1, height_ratios=(3, 1), hspace=0)
                top = fig.add_subplot(cell[0])
                bottom = fig.add_subplot(cell[1], sharex=top)
                label = f"{names[k]} [{units[k]}]" if units[k] else names[k]
                top.plot(res.t, res.x[:, k], color="C0", label="dynalab")
                top.plot(self.t, self.reference[:, k], color="C3", linestyle="none",
                         marker=".", markersize=4, label=self.reference_name)
                top.set_ylabel(label)
                top.set_title(names[k], loc="left")
                top.tick_params(labelbottom=False)
                if k == 0:
                    top.legend(loc="best")
                bottom.plot(self.t, self.diff[:, k], color="C2")
                bottom.set_ylabel("difference", fontsize=8)
                bottom.ticklabel_format(axis="y", style="sci", scilimits=(-2, 3))
                if k + cols >= m:
                    bottom.set_xlabel("t [s]")
            fig.suptitle(f"{self.model.name}: dynalab vs {self.reference_name} "
                         f"(max_rel_diff {self.max_rel_diff:.2e})")
        if path is not None:
            from .simulate import save_figure

            save_figure(fig, path, np.concatenate((self.reference.ravel(), self.dynalab.ravel())),
                        dpi=dpi)
        return fig


def _simulation_input(model: Model, u: Any):
    """`simulate`'s form of `u`: an input expression (str) becomes a feedback law."""
    if not isinstance(u, str):
        return u
    from .expressions import compile_input

    law = compile_input(u, model.input_names, model.state_names)

    def feedback(t, x):  # two parameters: simulate passes the state
        return law(t, x)
    return feedback


def compare_result(result, t_ref, x_ref, reference_name: str, alignment: str | None = None,
                   info: dict | None = None) -> Comparison:
    """Compare a `SimulationResult` with reference times and states.

    dynalab's solution is evaluated at ``t_ref`` by its dense output.

    Raises
    ------
    CompareError
        Times outside dynalab's span, or a solver without dense output.
    """
    t_ref = np.asarray(t_ref, dtype=float).reshape(-1)
    x_ref = np.asarray(x_ref, dtype=float)
    lo, hi = sorted((float(result.t[0]), float(result.t[-1])))
    slack = 1e-9 * max(hi - lo, abs(lo), abs(hi), 1e-300)
    outside = (t_ref < lo - slack) | (t_ref > hi + slack)
    if np.any(outside):
        bad = float(t_ref[outside][0])
        raise CompareError(f"{reference_name}: time {bad:g} s is outside the simulated span "
                           f"[{lo:g}, {hi:g}] s (set it with --t)")
    tq = np.clip(t_ref, lo, hi)
    try:
        x_dyn = np.asarray(result(tq), dtype=float).reshape(len(tq), -1)
    except ValueError as exc:
        raise CompareError(f"cannot evaluate dynalab's solution at the reference times: {exc}") from None
    if alignment is None:
        alignment = (f"dynalab's dense output ({result.solver} interpolant) evaluated at the "
                     f"reference's {len(tq)} times; dynalab returned {len(result.t)} rows")
    return Comparison(result.model, t_ref, x_ref, x_dyn, result, reference_name, alignment,
                      dict(info or {}))


def _simulate(model, tspan, x0, u, solver, options):
    from .simulate import simulate

    try:
        return simulate(model, tspan, x0=x0, u=_simulation_input(model, u), solver=solver,
                        options=options)
    except ArithmeticError as exc:
        raise CompareError(f"dynalab's run overflowed ({exc}); check the initial state, "
                           "the input and the parameters") from None
    except (TypeError, ValueError) as exc:
        raise CompareError(str(exc)) from None


def _finish(cmp: Comparison, out_dir: str) -> Comparison:
    """Write ``compare.json``, then ``compare.png``; a figure that fails leaves the JSON.

    The figure's failure is kept in ``cmp.figure_error`` (and in the JSON), not raised:
    the numbers of the comparison are the result, the figure only shows them.
    """
    from .simulate import FigureError

    os.makedirs(out_dir, exist_ok=True)
    json_path = os.path.join(out_dir, "compare.json")
    png_path = os.path.join(out_dir, "compare.png")
    cmp.info.setdefault("files", {})
    cmp.info["files"].update({"json": json_path, "png": png_path})
    cmp.replaced.update(p for p in (json_path, png_path) if os.path.exists(p))
    cmp.to_json(json_path)
    try:
        cmp.plot(png_path)
    except FigureError as exc:
        cmp.figure_error = str(exc)
        del cmp.info["files"]["png"]
        cmp.replaced.discard(png_path)
        cmp.info["figure_error"] = cmp.figure_error
        cmp.to_json(json_path)  # say in the JSON that there is no figure
    return cmp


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
        _, version = run_octave_script(work, f"{staged.name}_run", timeout=timeout)
        if not os.path.isfile(staged.csv):
            raise CompareError(f"Octave ran but did not write {os.path.basename(staged.csv)}")
        t_ref, x_ref = read_results(staged.csv, model)
        result = _simulate(model, tspan, x0, u, solver, options)
        files, replaced = {}, set()
        for key, path in (("rhs", staged.rhs), ("run", staged.run), ("octave_csv", staged.csv)):
            target = os.path.join(out_dir, os.path.basename(path))
            if os.path.exists(target):
                replaced.add(target)
            os.replace(path, target)  # same file system: atomic
            files[key] = target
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
    return _finish(cmp, out_dir)


def _read_samples(path: str, model: Model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(t_k, x_k, u_k)`` from the ``<name>_samples.csv`` of a sampled closed loop."""
    with open(path, newline="", encoding="utf-8") as fh:
        rows = [row for row in csv.reader(fh) if row]
    expected = ["t", *model.state_names, *model.input_names]
    if not rows or [c.strip() for c in rows[0]] != expected:
        raise CompareError(f"{path}: expected the header {','.join(expected)}")
    data = _finite_rows(rows[1:], 2, path) if len(rows) > 1 else np.empty((0, len(expected)))
    n = model.n_states
    return data[:, 0], data[:, 1:1 + n], data[:, 1 + n:]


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
    from .control import Sampled, simulate_closed_loop
    from .export_control import closed_loop_files, export_closed_loop

    out_dir = os.fspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    work = tempfile.mkdtemp(prefix=".dynalab-octave-", dir=out_dir)  # as compare_with_octave
    sampled = isinstance(controller, Sampled)
    try:
        written = export_closed_loop(model, controller, tspan, x0, work, options=options, name=name)
        stem = os.path.basename(written[-1])[:-len("_run.m")]
        staged = closed_loop_files(work, stem)
        _, version = run_octave_script(work, f"{stem}_run", timeout=timeout)
        keys = ("rhs", "ctrl", "run", "csv") + (("samples",) if sampled else ())
        for key in keys[3:]:
            if not os.path.isfile(staged[key]):
                raise CompareError(f"Octave ran but did not write {os.path.basename(staged[key])}")
        # (a sampled run's times step back by an ulp at a sample: Octave ends each
        # ode45 call at its Kahan-summed time, the next starts at t0 + k Ts)
        t_ref, x_ref = _read_csv(staged["csv"], model)
        samples = _read_samples(staged["samples"], model) if sampled else None
        try:
            result = simulate_closed_loop(model, tspan, x0, controller, options=options)
        except ArithmeticError as exc:
            raise CompareError(f"dynalab's run overflowed ({exc})") from None
        except (TypeError, ValueError) as exc:
            raise CompareError(str(exc)) from None
        files, replaced = {}, set()
        for key in keys:
            target = os.path.join(out_dir, os.path.basename(staged[key]))
            if os.path.exists(target):
                replaced.add(target)
            os.replace(staged[key], target)
            files[key] = target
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
        tk, xk, uk = result.samples
        if len(tk) != len(samples[0]):
            raise CompareError(f"Octave took {len(samples[0])} samples, dynalab {len(tk)}")
        info["samples"] = {"n": int(len(tk)), "Ts": controller.Ts,
                           "max_abs_diff_t": float(np.max(np.abs(tk - samples[0]))),
                           "max_rel_diff_x": _relative(xk, samples[1]),
                           "max_rel_diff_u": _relative(uk, samples[2])}
    cmp = compare_result(result, t_ref, x_ref, reference, alignment, info)
    cmp.reference_samples = samples
    cmp.replaced.update(replaced)
    return _finish(cmp, out_dir)


#: A gap between two times of a results file larger than this many times the file's
#: median gap is taken as a mistake (a row from another run, a time in ms): the run over
#: the file's span would take dynalab (and the file's solver) hours, so it is refused.
MAX_GAP_RATIO = 1e4


def _check_sampling(t_ref: np.ndarray, path: str) -> None:
    """Refuse a file whose times leave one absurd gap (a run of that span would not end)."""
    gaps = np.diff(t_ref)
    if gaps.size < 3:
        return
    typical = float(np.median(gaps))
    widest = int(np.argmax(gaps))
    if typical > 0 and gaps[widest] > MAX_GAP_RATIO * typical:
        raise CompareError(
            f"{path}: the times jump from {t_ref[widest]:g} to {t_ref[widest + 1]:g} s, "
            f"{gaps[widest] / typical:.3g} times the file's usual spacing of {typical:.3g} s; "
            "check the file (a row from another run?) or give the span with --t")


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
            raise CompareError(f"{path}: the times do not span an interval; give --t")
        _check_sampling(t_ref, path)
        tspan = (float(t_ref[0]), float(t_ref[-1]))
    result = _simulate(model, tspan, x0, u, solver, options)
    info = {"tolerances": effective_tolerances(options),
            "tspan": [float(v) for v in np.asarray(tspan, dtype=float).reshape(-1)],
            "reference_file": path, "files": {}}
    cmp = compare_result(result, t_ref, x_ref, os.path.basename(path), None, info)
    return _finish(cmp, os.fspath(out_dir))


