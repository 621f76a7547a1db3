"""`Comparison`: dynalab's run against a reference at the reference's times, its
numbers, table, JSON and figure; `compare_result` makes one from a run."""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._files import atomic_open
from ..i18n import _, ngettext
from ..models import Model
from .errors import CompareError

__all__ = ["Comparison", "compare_result", "write_comparison"]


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
        n = len(self.t)
        lines = [ngettext("{model}: dynalab {solver} vs {reference}, {n} point, at the "
                          "reference's times",
                          "{model}: dynalab {solver} vs {reference}, {n} points, at the "
                          "reference's times", n)
                 .format(model=self.model.name, solver=self.result.solver,
                         reference=self.reference_name, n=n)]
        state, unit_head = _("state"), _("unit")
        width = max(len(name) for name in self.model.state_names + (state,))
        uwidth = max(len(u) for u in self.model.state_units + (unit_head,))
        # the numeric columns: heading, and the width it needs at least (English's widths)
        heads = [(_("max |difference|"), 16), (_("range"), 12), (_("of range"), 9),
                 (_("max |state|"), 12), (_("relative"), 9)]
        w = [max(least, len(head)) for head, least in heads]
        lines.append(f"  {state:<{width}}  {unit_head:<{uwidth}}  "
                     + "  ".join(f"{head:>{wk}}" for (head, _least), wk in zip(heads, w)))
        scale, span, per_state = self.max_abs_state, self.state_range, self.per_state_rel_diff
        for name, unit in zip(self.model.state_names, self.model.state_units):
            d, s = self.max_abs_diff[name], scale[name]
            rel = f"{d / s:{w[4]}.2e}" if s > 0 else f"{'-':>{w[4]}}"
            lines.append(f"  {name:<{width}}  {unit:<{uwidth}}  {d:{w[0]}.3e}  "
                         f"{span[name]:{w[1]}.5g}  {per_state[name]:{w[2]}.2e}  {s:{w[3]}.5g}  {rel}")
        if per_state:
            worst = max(per_state, key=per_state.get)
            lines.append(_("  per state: largest difference {value:.2e} of that state's range "
                           "({state}; range in the reference run)")
                         .format(value=per_state[worst], state=worst))
        lines.append(_("  max_rel_diff = {value:.3e} (largest difference / largest |state|, "
                       "over all states)").format(value=self.max_rel_diff))
        samples = self.info.get("samples")
        if samples:
            lines.append(_("  samples: {n}, max |t_k difference| {dt:.3e} s, x_k {dx:.3e}, "
                           "u_k {du:.3e} (of the largest |value|)")
                         .format(n=samples["n"], dt=samples["max_abs_diff_t"],
                                 dx=samples["max_rel_diff_x"], du=samples["max_rel_diff_u"]))
        return "\n".join(lines)

    def plot(self, path: str | os.PathLike | None = None, dpi: int = 120):
        """Both solutions overlaid per state, their difference below; save it if `path`."""
        import matplotlib as mpl
        from matplotlib.figure import Figure

        from ..plotting import PROJECTOR_STYLE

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
                top.plot(res.t, res.x[:, k], color="C0", label="dynalab")  # i18n: not translated (the program's name)
                top.plot(self.t, self.reference[:, k], color="C3", linestyle="none",
                         marker=".", markersize=4, label=self.reference_name)
                top.set_ylabel(label)
                top.set_title(names[k], loc="left")
                top.tick_params(labelbottom=False)
                if k == 0:
                    top.legend(loc="best")
                bottom.plot(self.t, self.diff[:, k], color="C2")
                bottom.set_ylabel(_("difference"), fontsize=8)
                bottom.ticklabel_format(axis="y", style="sci", scilimits=(-2, 3))
                if k + cols >= m:
                    bottom.set_xlabel("t [s]")
            fig.suptitle(_("{model}: dynalab vs {reference} (max_rel_diff {value:.2e})")
                         .format(model=self.model.name, reference=self.reference_name,
                                 value=self.max_rel_diff))
        if path is not None:
            from ..simulate import save_figure

            save_figure(fig, path, np.concatenate((self.reference.ravel(), self.dynalab.ravel())),
                        dpi=dpi)
        return fig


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
        raise CompareError(_("{reference}: time {t:g} s is outside the simulated span "
                             "[{lo:g}, {hi:g}] s (set it with --t)")
                           .format(reference=reference_name, t=bad, lo=lo, hi=hi))
    tq = np.clip(t_ref, lo, hi)
    try:
        x_dyn = np.asarray(result(tq), dtype=float).reshape(len(tq), -1)
    except ValueError as exc:
        raise CompareError(_("cannot evaluate dynalab's solution at the reference times: {error}")
                           .format(error=exc)) from None
    if alignment is None:
        alignment = (f"dynalab's dense output ({result.solver} interpolant) evaluated at the "
                     f"reference's {len(tq)} times; dynalab returned {len(result.t)} rows")
    return Comparison(result.model, t_ref, x_ref, x_dyn, result, reference_name, alignment,
                      dict(info or {}))


def write_comparison(cmp: Comparison, out_dir: str) -> Comparison:
    """Write ``compare.json``, then ``compare.png``; a figure that fails leaves the JSON.

    The figure's failure is kept in ``cmp.figure_error`` (and in the JSON), not raised:
    the numbers of the comparison are the result, the figure only shows them.
    """
    from ..simulate import FigureError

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
