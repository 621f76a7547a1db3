"""The outputs of a chunked sweep: each chunk's part, and the parts merged.

* ``"full"``: today's :class:`dynalab.SweepResult` (every variant's run, ``batch[i]``);
* ``"final"``: :class:`EnsembleFinal`, the end time, final state, success and message of
  each variant, nothing more per variant;
* a callable ``f(res_i)``: :class:`EnsembleValues`, the number(s) ``f`` returns for each
  variant's :class:`dynalab.SimulationResult`;
* ``"summary"`` or a :class:`.summary.Summary`: an :class:`.summary.EnsembleSummary`,
  mean, std, min, max and quantiles on a common time grid, folded chunk by chunk.

For "final" and callables a variant that fails (its run stops early, a sampled parameter
outside its domain, ``f`` raising) is marked failed with its message; the others go on.
"""

from __future__ import annotations

import bisect
import warnings

import numpy as np

from .._files import atomic_open
from ..i18n import _, ngettext
from ..solvers.step_control import SolverWarning
from .summary import Summary, SummaryFold, summary_part

__all__ = ["EnsembleFinal", "EnsembleValues", "PartsFold", "check_output", "chunk_output",
           "merge_outputs", "output_fold"]


def check_output(output):
    """``sweep(output=)``: "full", "final", a callable or a Summary ("summary": the
    default one), or one line naming output."""
    if isinstance(output, str) and output == "summary":
        return Summary()
    if isinstance(output, Summary) or callable(output) or (
            isinstance(output, str) and output in ("full", "final")):
        return output
    raise ValueError(_("output must be \"full\", \"final\" or a function f(result) returning "
                       "numbers, or \"summary\" (a dynalab.ensembles.Summary), got {got!r}")
                     .format(got=output))


class _Rows:
    """What the "final" and callable outputs share: success, messages, seed, samples, CSV."""

    def __init__(self, success, messages, seed, samples, params):
        self.success = success
        self.messages = messages
        self.seed = seed
        self.samples = samples
        self.params = params
        self.lang = None  # sweep(..., lang=)

    def __len__(self) -> int:
        return len(self.success)

    def _columns(self):  # (names, 2-D array), a subclass's
        raise NotImplementedError  # i18n: not translated (a subclass's duty)

    def to_csv(self, path) -> None:
        """Write one row per variant: index, the swept parameters, the sampled initial
        states and inputs (columns ``x0[i]``, ``u[i]``), the output, success.

        Numbers with full (``repr``) precision and a decimal point whatever the language;
        ``success`` is 1 or 0; a missing value (a failed variant) is ``nan``. The file is
        written atomically (:func:`dynalab._files.atomic_open`)."""
        names, values = self._columns()
        drawn = [name for name in (self.samples or {}) if not name.startswith("params.")]
        header = ["index", *self.params, *drawn, *names, "success"]
        with atomic_open(path, "w", newline="", encoding="utf-8") as fh:
            fh.write(",".join(header) + "\n")
            for i in range(len(self)):
                row = [str(i)]
                row += [repr(float(self.params[p][i])) for p in self.params]
                row += [repr(float(self.samples[name][i])) for name in drawn]
                row += [repr(float(v)) for v in values[i]]
                row.append("1" if self.success[i] else "0")
                fh.write(",".join(row) + "\n")


class EnsembleFinal(_Rows):
    """The end of each variant's run (``sweep(..., output="final")``).

    Attributes
    ----------
    t_final : ndarray, shape (n,)
        The time each run ended (``batch[i].t[-1]``; nan where it did not run).
    x_final : ndarray, shape (n, n_states)
        The state at that time (``batch[i].x[-1]``; nan where it did not run).
    success : ndarray of bool, shape (n,)
    messages : ndarray of str, shape (n,)
        Why a variant failed ("" where it did not).
    state_names : list of str
    seed, samples, params
        As in :class:`dynalab.SweepResult`.
    """

    def __init__(self, t_final, x_final, success, messages, seed, samples, params,
                 state_names):
        super().__init__(success, messages, seed, samples, params)
        self.t_final = t_final
        self.x_final = x_final
        self.state_names = list(state_names)

    def _columns(self):
        return [*self.state_names, "t_final"], np.column_stack([self.x_final, self.t_final])

    def __repr__(self) -> str:
        return f"EnsembleFinal(size={len(self)}, failed={int(np.sum(~self.success))})"


class EnsembleValues(_Rows):
    """What ``f(res_i)`` returned for each variant (``sweep(..., output=f)``).

    Attributes
    ----------
    values : ndarray, shape (n,) or (n, k)
        Float; nan where the variant failed (its run, or ``f``).
    success : ndarray of bool, shape (n,)
    messages : ndarray of str, shape (n,)
    seed, samples, params
        As in :class:`dynalab.SweepResult`.
    """

    def __init__(self, values, success, messages, seed, samples, params):
        super().__init__(success, messages, seed, samples, params)
        self.values = values

    def _columns(self):
        values = self.values.reshape(len(self), -1)
        return [f"value{j}" for j in range(values.shape[1])], values

    def __repr__(self) -> str:
        return f"EnsembleValues(size={len(self)}, failed={int(np.sum(~self.success))})"


def _call(f, res, i):
    """``f(res)`` as a 1-D float array (0-D kept), or an error message naming variant i."""
    try:
        value = np.asarray(f(res), dtype=float)
    except Exception as exc:  # the user's function: its failure is its variant's
        return None, _("variant {i}: the output function raised {error}: {message}").format(
            i=i, error=type(exc).__name__, message=str(exc).splitlines()[0] if str(exc) else "")
    if value.ndim > 1:
        return None, _("variant {i}: the output function must return a number or a 1-D "
                       "sequence of numbers, got shape {shape}").format(i=i, shape=value.shape)
    return value, ""


def chunk_output(spec, start, stop, batch, good, problems, X0, U, P, samples) -> dict:
    """The part of variants [start, stop): ``batch`` ran the ``good`` ones (in order)."""
    if isinstance(spec.output, Summary):  # nothing per variant: the chunk's statistics
        return summary_part(spec, start, stop, batch, good, problems)
    part = {"start": start, "stop": stop, "P": P, "samples": samples}
    if isinstance(spec.output, str) and spec.output == "full":
        part.update(batch=batch, X0=X0, U=U)
        return part
    # Only each variant's row of the output is kept (memory flat in the number of variants)
    m, n = stop - start, spec.model.n_states
    success = np.zeros(m, dtype=bool)
    messages = [problems.get(j, "") for j in range(m)]
    final = isinstance(spec.output, str)
    values = [None] * m
    rows = np.flatnonzero(good)
    if final:  # from the sweep's arrays: no run is built
        part["t_final"], part["x_final"] = np.full(m, np.nan), np.full((m, n), np.nan)
        if len(rows):
            part["t_final"][rows], part["x_final"][rows] = batch.ends()
    for k, j in enumerate(rows.tolist()):
        success[j] = bool(batch.success[k])
        if not success[j]:
            messages[j] = _("variant {i}: {message}").format(i=start + j,
                                                             message=batch.message(k))
        elif not final:
            values[j], messages[j] = _call(spec.output, batch[k], start + j)
            success[j] = values[j] is not None
    part.update(success=success, messages=messages)
    if not final:
        part["values"] = _packed(values)
    return part


def _packed(values):
    """A chunk's values as (array (m, *shape) with nan rows, the shape), when they share a
    shape; else the list as it is (the merge then fails the odd ones)."""
    shapes = {v.shape for v in values if v is not None}
    if len(shapes) != 1:
        return values
    shape = shapes.pop()
    out = np.full((len(values), *shape), np.nan)
    for j, v in enumerate(values):
        if v is not None:
            out[j] = v
    return out, shape


def _concat(parts, key):
    if parts[0][key] is None:
        return None
    if isinstance(parts[0][key], dict):
        return {name: np.concatenate([p[key][name] for p in parts]) for name in parts[0][key]}
    return np.concatenate([p[key] for p in parts])


def _merge_full(parts):
    """One SweepResult from the chunks' SweepResults (``batch[i]`` from its chunk)."""
    batches = [p["batch"] for p in parts]
    starts = [p["start"] for p in parts]

    def build(i):
        c = bisect.bisect_right(starts, i) - 1
        return batches[c][i - starts[c]]

    def stats():
        return [s for b in batches for s in b.stats]
    final = np.concatenate([b.final_states() for b in batches])
    return type(batches[0])(batches[0].model, parts[-1]["stop"], _concat(parts, "X0"),
                            _concat(parts, "U"), _concat(parts, "P"), build, stats,
                            np.concatenate([b.success for b in batches]),
                            all(b.vectorised for b in batches), final_states=final)


def _values(parts, success, messages):
    """The callable's values as one float array; a variant of another length fails."""
    shape = None
    for p in parts:  # the first variant that returned something sets the shape
        v = p["values"]
        shape = v[1] if isinstance(v, tuple) else next(
            (x.shape for x in v if x is not None), None)
        if shape is not None:
            break
    shape = () if shape is None else shape
    out = np.full((len(success), *shape), np.nan)
    for p in parts:
        v, start = p["values"], p["start"]
        if isinstance(v, tuple) and v[1] == shape:
            out[start:p["stop"]] = v[0]
            continue
        rows = list(v[0]) if isinstance(v, tuple) else v
        ok = success[start:p["stop"]] if isinstance(v, tuple) else [x is not None for x in v]
        for j, x in enumerate(rows):
            i = start + j
            if not ok[j]:
                continue
            if x.shape != shape:
                success[i] = False
                messages[i] = _("variant {i}: the output function returned {got} values, the "
                                "other variants {k}").format(i=i, got=x.size,
                                                             k=int(np.prod(shape)))
            else:
                out[i] = x
    return out


def merge_outputs(spec, parts):
    """The chunks' parts (in variant order) as the sweep's result."""
    samples = _concat(parts, "samples")
    if isinstance(spec.output, str) and spec.output == "full":
        result = _merge_full(parts)
        result.seed, result.samples = spec.seed, samples
        return result
    success = np.concatenate([p["success"] for p in parts])
    messages = np.array([msg for p in parts for msg in p["messages"]], dtype=object)
    params = _concat(parts, "P")
    if spec.output == "final":
        result = EnsembleFinal(_concat(parts, "t_final"), _concat(parts, "x_final"), success,
                               messages, spec.seed, samples, params, spec.model.state_names)
    else:
        values = _values(parts, success, messages)
        result = EnsembleValues(values, success, messages, spec.seed, samples, params)
    failed = int(np.sum(~success))
    if failed:
        warnings.warn(ngettext("sweep: {failed} variant of {size} failed (see res.success "
                               "and res.messages)",
                               "sweep: {failed} variants of {size} failed (see res.success "
                               "and res.messages)", failed)
                      .format(failed=failed, size=len(success)), SolverWarning, stacklevel=7)
    return result


class PartsFold:
    """The parts of "full", "final" and callable outputs: kept, merged at the end."""

    def __init__(self, spec):
        self.spec = spec
        self.parts: list = []

    def add(self, part: dict) -> None:
        self.parts.append(part)

    def result(self):
        return merge_outputs(self.spec, self.parts)


def output_fold(spec):
    """The fold of ``spec.output``: ``add(part)`` in variant order, then ``result()``."""
    if isinstance(spec.output, Summary):
        return SummaryFold(spec)
    return PartsFold(spec)
