"""Results files: times and states from a CSV or ``.mat`` file (`read_results`),
a sampled closed loop's samples (`read_samples`), and the check of a file's time spacing."""

from __future__ import annotations

import csv
import os
from typing import Sequence

import numpy as np

from ..i18n import _, ngettext
from ..models import Model
from .errors import CompareError

__all__ = ["read_results", "read_csv", "read_samples", "check_sampling", "MAX_GAP_RATIO"]


def _finite_rows(rows: list[list[str]], first_line: int, path: str) -> np.ndarray:
    width = len(rows[0])
    data = np.empty((len(rows), width))
    for i, row in enumerate(rows):
        line = first_line + i
        if len(row) != width:
            raise CompareError(ngettext("{path}, line {line}: {n} value, expected {width}",
                                        "{path}, line {line}: {n} values, expected {width}",
                                        len(row)).format(path=path, line=line, n=len(row),
                                                         width=width))
        for j, item in enumerate(row):
            try:
                data[i, j] = float(item)
            except ValueError:
                raise CompareError(_("{path}, line {line}: not a number: {item!r}")
                                   .format(path=path, line=line, item=item.strip()[:30])) from None
    if not np.all(np.isfinite(data)):
        line = first_line + int(np.argmax(~np.all(np.isfinite(data), axis=1)))
        raise CompareError(_("{path}, line {line}: value is not finite (NaN or Inf)")
                           .format(path=path, line=line))
    return data


def _match_columns(names: Sequence[str], model: Model, path: str) -> list[int]:
    """Column index of each state of `model` in `names` (after the time column)."""
    clean = [n.strip() for n in names]
    missing = [s for s in model.state_names if s not in clean]
    if missing:
        raise CompareError(_("{path}: no column for the state(s) {missing} (expected t,{states})")
                           .format(path=path, missing=", ".join(missing),
                                   states=",".join(model.state_names)))
    extra = [n for n in clean if n not in model.state_names and n not in model.input_names]
    if extra:
        raise CompareError(_("{path}: unknown column {column!r} (expected t,{states})")
                           .format(path=path, column=extra[0], states=",".join(model.state_names)))
    if len(set(clean)) != len(clean):
        raise CompareError(_("{path}: duplicate column names").format(path=path))
    return [clean.index(s) for s in model.state_names]


def read_csv(path: str, model: Model) -> tuple[np.ndarray, np.ndarray]:
    """Times and states of `model` from a CSV file, with a header or without (`read_results`)."""
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            rows = [row for row in csv.reader(fh) if any(cell.strip() for cell in row)]
    except UnicodeDecodeError:
        raise CompareError(_("{path}: not a text CSV file").format(path=path)) from None
    if not rows:
        raise CompareError(_("{path}: the file is empty").format(path=path))
    header = rows[0]
    try:
        [float(v) for v in header]
        numeric_header = True
    except ValueError:
        numeric_header = False
    if numeric_header:  # no header: t then the states in model order
        if len(header) != 1 + model.n_states:
            raise CompareError(_("{path}: {got} columns and no header; expected {n} (t,{states})")
                               .format(path=path, got=len(header), n=1 + model.n_states,
                                       states=",".join(model.state_names)))
        data = _finite_rows(rows, 1, path)
        return data[:, 0], data[:, 1:]
    if header[0].strip().lower() not in ("t", "time"):
        raise CompareError(_("{path}: the first column must be t, got {got!r}")
                           .format(path=path, got=header[0].strip()))
    index = _match_columns(header[1:], model, path)
    if len(rows) < 2:
        raise CompareError(_("{path}: no data rows").format(path=path))
    data = _finite_rows(rows[1:], 2, path)
    if data.shape[1] != len(header):
        width, names = data.shape[1], len(header)
        raise CompareError(_("{path}: {values} per row, {names}").format(
            path=path, values=ngettext("{n} value", "{n} values", width).format(n=width),
            names=ngettext("{n} header name", "{n} header names", names).format(n=names)))
    return data[:, 0], data[:, [1 + k for k in index]]


def _read_mat(path: str, model: Model) -> tuple[np.ndarray, np.ndarray]:
    from scipy.io import loadmat

    try:
        data = loadmat(path)
    except NotImplementedError:
        raise CompareError(_("{path}: MATLAB v7.3 (HDF5) files are not supported; "
                             "save with save(..., '-v7')").format(path=path)) from None
    except Exception as exc:  # scipy raises ValueError, TypeError, MatReadError ...
        raise CompareError(_("{path}: not a MATLAB .mat file (in Octave: save -v7 ...): {error}")
                           .format(path=path, error=str(exc).splitlines()[0] if str(exc)
                                   else type(exc).__name__)) from None

    def numeric(name: str) -> np.ndarray:
        value = data[name]
        if not isinstance(value, np.ndarray) or value.dtype.kind not in "iuf":
            raise CompareError(_("{path}: variable {name!r} is not a numeric array")
                               .format(path=path, name=name))
        return np.asarray(value, dtype=float)

    tname = "t" if "t" in data else "tout" if "tout" in data else None
    if tname is None:
        raise CompareError(_("{path}: no variable t (the times)").format(path=path))
    t = numeric(tname)
    if t.ndim != 2 or 1 not in t.shape:
        raise CompareError(_("{path}: t must be a vector, got shape {shape}")
                           .format(path=path, shape=t.shape))
    t = t.reshape(-1)
    n = t.size
    if "x" in data:
        x = numeric("x")
        if x.shape == (model.n_states, n) and x.shape != (n, model.n_states):
            x = x.T
        if x.shape != (n, model.n_states):
            raise CompareError(_("{path}: x must be {n} x {n_states} ({states}), got {shape}")
                               .format(path=path, n=n, n_states=model.n_states,
                                       states=",".join(model.state_names),
                                       shape=" x ".join(str(k) for k in x.shape)))
    else:
        missing = [s for s in model.state_names if s not in data]
        if missing:
            raise CompareError(_("{path}: no variable x and none for the state(s) {missing}")
                               .format(path=path, missing=", ".join(missing)))
        columns = []
        for s in model.state_names:
            v = numeric(s)
            if v.size != n:
                raise CompareError(ngettext("{path}: {state} has {size} value, t has {n}",
                                            "{path}: {state} has {size} values, t has {n}",
                                            v.size).format(path=path, state=s, size=v.size, n=n))
            columns.append(v.reshape(-1))
        x = np.column_stack(columns)
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(x))):
        raise CompareError(_("{path}: values are not finite (NaN or Inf)").format(path=path))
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
        raise CompareError(_("no such file: {path}").format(path=path))
    t, x = (_read_mat if path.lower().endswith(".mat") else read_csv)(path, model)
    if t.size < 1:
        raise CompareError(_("{path}: no data rows").format(path=path))
    if np.any(np.diff(t) < 0):
        raise CompareError(_("{path}: the times must not decrease").format(path=path))
    return t, x


def read_samples(path: str, model: Model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(t_k, x_k, u_k)`` from the ``<name>_samples.csv`` of a sampled closed loop."""
    with open(path, newline="", encoding="utf-8") as fh:
        rows = [row for row in csv.reader(fh) if row]
    expected = ["t", *model.state_names, *model.input_names]
    if not rows or [c.strip() for c in rows[0]] != expected:
        raise CompareError(_("{path}: expected the header {header}")
                           .format(path=path, header=",".join(expected)))
    data = _finite_rows(rows[1:], 2, path) if len(rows) > 1 else np.empty((0, len(expected)))
    n = model.n_states
    return data[:, 0], data[:, 1:1 + n], data[:, 1 + n:]


#: A gap between two times of a results file larger than this many times the file's
#: median gap is taken as a mistake (a row from another run, a time in ms): the run over
#: the file's span would take dynalab (and the file's solver) hours, so it is refused.
MAX_GAP_RATIO = 1e4


def check_sampling(t_ref: np.ndarray, path: str) -> None:
    """Refuse a file whose times leave one absurd gap (a run of that span would not end)."""
    gaps = np.diff(t_ref)
    if gaps.size < 3:
        return
    typical = float(np.median(gaps))
    widest = int(np.argmax(gaps))
    if typical > 0 and gaps[widest] > MAX_GAP_RATIO * typical:
        raise CompareError(
            _("{path}: the times jump from {t1:g} to {t2:g} s, {ratio:.3g} times the file's "
              "usual spacing of {typical:.3g} s; check the file (a row from another run?) or "
              "give the span with --t")
            .format(path=path, t1=t_ref[widest], t2=t_ref[widest + 1],
                    ratio=gaps[widest] / typical, typical=typical))
