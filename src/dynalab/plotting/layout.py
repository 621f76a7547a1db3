"""A figure's frame: its title (model, solver, steps, input, the check's verdict) and
the fixed margins in inches of its panel grid."""

from __future__ import annotations

import textwrap

import numpy as np

from ..i18n import ngettext

from .style import unit_suffix

__all__ = ["figure_title", "margin_grid", "top_margin"]

def _input_text(result, input_label) -> str:
    """The input in short form for the title, or "" when not known."""
    model = result.model
    names, units = list(model.input_names), list(model.input_units)
    u = np.asarray(getattr(result, "u", np.empty((0, 0))), dtype=float)
    if not names or u.ndim != 2 or u.shape[1] != len(names):
        return ""
    if len(u) and np.all(u == u[0]):  # constant: the values, with units
        parts = [f"{n} = {v:g}{unit_suffix(unit)}" for n, unit, v in zip(names, units, u[0])]
        text = ", ".join(parts)
        if len(text) > 70:
            text = f"{', '.join(names)} = [{', '.join(f'{v:g}' for v in u[0])}]"
        return text
    from ..signals import Signal

    if isinstance(input_label, Signal):
        input_label = repr(input_label)  # e.g. Pulse(t0=0.0, width=0.1, amplitude=0.01, ...)
    if not isinstance(input_label, str):  # a function or array says nothing short
        return ""
    text = " ".join(input_label.split())
    if len(text) > 80:
        text = text[:77] + "..."
    return f"{', '.join(names)} = {text}"


def figure_title(result, title, width_in, kind, input_label) -> str:
    """The generic title (model, solver, steps, input) or `title`, then the check's verdict."""
    if title is None:
        n = result.stats.nsteps
        if kind == "phase":
            title = ngettext("{model}: phase portrait, {solver}, {n} step",
                             "{model}: phase portrait, {solver}, {n} steps", n)
        else:
            title = ngettext("{model}: {solver}, {n} step", "{model}: {solver}, {n} steps", n)
        title = title.format(model=result.model.name, solver=result.solver, n=n)
        inputs = _input_text(result, input_label)
        if inputs:
            title += f"; {inputs}"
        title = "\n".join(textwrap.wrap(title, width=int(9 * width_in)))
    check = getattr(result, "check", None)
    if check is not None:
        title += "\n" + check.verdict()
    return title


def margin_grid(fig, width, height, cols, rows, top):
    """A GridSpec with fixed margins in inches (no layout engine: see `plot_simulation`)."""
    left, right, bottom, gap_w, gap_h = 1.0, 0.25, 0.65, 1.0, 0.55
    axis_w = (width - left - right - gap_w * (cols - 1)) / cols
    axis_h = (height - bottom - top - gap_h * (rows - 1)) / rows
    return fig.add_gridspec(rows, cols, left=left / width, right=1 - right / width,
                            bottom=bottom / height, top=1 - top / height,
                            wspace=gap_w / axis_w, hspace=gap_h / axis_h)


def top_margin(n_lines: int) -> float:
    """The top margin (inches) for a title of `n_lines` lines."""
    return 0.55 + 0.3 * n_lines
