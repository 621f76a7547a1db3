"""The closed-loop additions of a time plot: references (dashed), input limits
(dotted) and hand-over marks, checked before anything is drawn."""

from __future__ import annotations

import numpy as np

from ..i18n import _

from .style import LIMIT_COLOR, MARK_COLOR, TARGET_COLOR, broken_lines, is_angle_unit

__all__ = ["ClosedLoopExtras"]

#: matplotlib's label for an artist the legend leaves out (not a text for the user).
NO_LEGEND = "_nolegend_"  # i18n: not translated (matplotlib's sentinel, never shown)

class ClosedLoopExtras:
    """The closed-loop additions of a time plot, checked before anything is drawn."""

    def __init__(self, result, references, input_limits, marks):
        model = result.model
        n, m, t = model.n_states, model.n_inputs, np.asarray(result.t, dtype=float)
        self.given = any(v is not None for v in (references, input_limits, marks))
        self.angles = [is_angle_unit(u) for u in model.state_units]
        self.final = np.asarray(result.x, dtype=float)[-1] if len(t) else np.zeros(n)
        self.ref, self.ref_kind = None, "reference"  # or "target"
        if callable(references):
            from ..control.scenarios import reference_rows

            self.ref = reference_rows(references, t, n)
        elif references is not None:
            target = np.asarray(references, dtype=float)
            if target.shape != (n,):
                raise ValueError(_("references: expected a callable r(t) or {n} values (a "
                                   "target state), got shape {shape}")
                                 .format(n=n, shape=target.shape))
            self.ref, self.ref_kind = np.broadcast_to(target, (len(t), n)), "target"
        self.limits = None
        if input_limits is not None:
            try:
                lo, hi = (np.broadcast_to(np.asarray(v, dtype=float), (m,)) for v in input_limits)
            except (TypeError, ValueError):
                raise ValueError(_("input_limits: expected (umin, umax), scalars or {m} values "
                                   "each, got {got!r}").format(m=m, got=input_limits)) from None
            self.limits = (lo, hi)
        self.marks = []
        for item in marks or ():
            try:
                tm, label = float(item[0]), str(item[1])
            except (TypeError, ValueError, IndexError):
                raise ValueError(_("marks: expected (t, label) pairs, got {got!r}")
                                 .format(got=item)) from None
            self.marks.append((tm, label))

    def draw(self, ax, kind, k, first, angle, t):
        """Reference, limits and marks of one panel (state or input `k`)."""
        if kind == "x" and self.ref is not None and np.any(np.isfinite(self.ref[:, k])):
            ref = self.ref[:, k]
            if self.ref_kind == "target" and self.angles[k] and not angle:
                # a target angle is a class mod 2 pi: draw the copy the run ends near
                turns = np.round((self.final[k] - ref[0]) / (2 * np.pi))
                ref = ref + 2 * np.pi * (turns if np.isfinite(turns) else 0.0)
            tr, yr = broken_lines([ref], [angle], time=t)
            label = _("target") if self.ref_kind == "target" else _("reference")
            ax.plot(tr, yr, color=TARGET_COLOR, linestyle="--", linewidth=1.4, label=label)
        if kind == "u" and self.limits is not None:
            bounds = sorted({float(b[k]) for b in self.limits if np.isfinite(b[k])})
            for j, bound in enumerate(bounds):
                ax.axhline(bound, color=LIMIT_COLOR, linestyle=":", linewidth=1.4,
                           label=_("limit") if j == 0 else NO_LEGEND)
        for tm, label in self.marks:
            ax.axvline(tm, color=MARK_COLOR, linestyle="-.", linewidth=1.2,
                       label=label if first else NO_LEGEND)
