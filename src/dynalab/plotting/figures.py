"""The two figures: time plots (states, then inputs, against t) and phase portraits."""

from __future__ import annotations

import numpy as np

from ..i18n import _

from .layout import figure_title, margin_grid, top_margin
from .style import (NOT_CONVERGED_COLOR, PROJECTOR_STYLE, REFERENCE_COLOR, RUN_COLOR, angle_axis,
                    angle_branch, axis_label, broken_lines, is_angle_unit)
from .views import chosen_inputs

__all__ = ["time_figure", "phase_figure"]

def _time_panels(model, states, inputs):
    """``(cols, rows, panels)`` of a time plot; a panel is ``(kind, index, row, col, colspan)``,
    kind ``"x"`` (a state) or ``"u"`` (an input)."""
    names = list(model.state_names)
    n_dof = getattr(model, "n_dof", None)
    # panels: (kind, index, row, col, colspan); the inputs start on a row of their own
    if states is None and n_dof and 2 * n_dof == len(names):
        cols = 2
        panels = [("x", i + j * n_dof, i, j, 1) for i in range(n_dof) for j in (0, 1)]
    else:
        chosen = names if states is None else ([states] if isinstance(states, str)
                                               else list(states))
        for name in chosen:
            if name not in names:
                raise ValueError(_("states: {name!r} is not a state of {model}; valid: {valid}")
                                 .format(name=name, model=model.name, valid=", ".join(names)))
        if not chosen:
            raise ValueError(_("states: expected at least one state name"))
        order = [names.index(name) for name in chosen]
        cols = 1 if len(order) <= 3 else 2
        panels = [("x", k, i // cols, i % cols, 1) for i, k in enumerate(order)]
    first_input_row = max(p[2] for p in panels) + 1
    for j, k in enumerate(chosen_inputs(model, states, inputs)):
        row, col = first_input_row + j // cols, j % cols
        # no panel spans two columns: every panel keeps the same time scale
        panels.append(("u", k, row, col, 1))
    rows = max(p[2] for p in panels) + 1
    return cols, rows, panels


def _reference_label(check) -> str:
    """The legend label of the convergence check's reference run."""
    return _("reference ({tighten:g}x tighter)").format(tighten=check.tighten)


def _panel_title(kind, name, angle) -> str:
    """A time plot panel's title: the state (wrapped or not) or the input."""
    if kind == "u":
        return _("input {name}").format(name=name)
    return _("{name} (wrapped)").format(name=name) if angle else name


def _shared_legend(fig, grid, cells, rows, cols):
    """One legend for every panel, in an empty cell of the grid when there is one."""
    handles, labels = [], []
    for ax, *_place in cells:  # every label once (limits live in the input panels only)
        for handle, label in zip(*ax.get_legend_handles_labels()):
            if label not in labels:
                handles.append(handle)
                labels.append(label)
    used = {(row, c) for _ax, row, col, span in cells for c in range(col, col + span)}
    free = [(r, c) for r in range(rows) for c in range(cols) if (r, c) not in used]
    if free:  # an empty cell of the grid holds the legend, off the curves
        box = grid[free[-1]].get_position(fig)
        fig.legend(handles, labels, loc="center", bbox_to_anchor=box.bounds,
                   bbox_transform=fig.transFigure, framealpha=0.8)
    else:
        fig.axes[0].legend(handles, labels, loc="best", framealpha=0.8)


def time_figure(result, states, title, figsize, dpi, wrap, inputs, input_label, extras=None):
    """The time plot of `plot_simulation`: states, then inputs, against t."""
    from matplotlib.figure import Figure

    model = result.model
    names, units = list(model.state_names), list(model.state_units)
    cols, rows, panels = _time_panels(model, states, inputs)
    check = getattr(result, "check", None)
    reference = check.reference if check is not None else None
    figsize = figsize or (max(6.0 * cols, 8.0), 2.3 * rows + 1.2)
    width, height = figsize
    heading = figure_title(result, title, width, "time", input_label)
    fig = Figure(figsize=figsize, dpi=dpi or 100)
    # Fixed margins in inches instead of a layout engine: a constrained layout
    # draws every figure twice, which doubles the time of `dynalab paper`.
    grid = margin_grid(fig, width, height, cols, rows, top_margin(heading.count("\n") + 1))
    first, cells = None, []
    lowest = {}  # column -> lowest row used, for the time labels
    for kind, k, row, col, span in panels:
        ax = fig.add_subplot(grid[row, col:col + span], sharex=first)
        first = first or ax
        for c in range(col, col + span):
            lowest[c] = max(lowest.get(c, -1), row)
        if kind == "x":
            name, unit = names[k], units[k]
            run_y, ref_y = result.x[:, k], None if reference is None else reference.x[:, k]
        else:
            name, unit = model.input_names[k], model.input_units[k]
            run_y = result.u[:, k]
            ref_y = None if reference is None else reference.u[:, k]
        angle = wrap and kind == "x" and is_angle_unit(unit)
        # an angle that never leaves (-pi, pi] keeps its own scale
        angle = angle and any(np.any(angle_branch(y)[1] != 0) for y in (run_y, ref_y)
                              if y is not None)
        t_run, y_run = broken_lines([run_y], [angle], time=result.t)
        ax.plot(t_run, y_run, color=RUN_COLOR, label=result.solver)
        if ref_y is not None:
            t_ref, y_ref = broken_lines([ref_y], [angle], time=reference.t)
            ax.plot(t_ref, y_ref, color=REFERENCE_COLOR, linewidth=0.8, alpha=0.8,
                    label=_reference_label(check))
            if check.diverges_at is not None:
                ax.axvspan(check.diverges_at, result.t[-1], color=NOT_CONVERGED_COLOR,
                           alpha=0.12, label=_("not converged"))
        if extras is not None and extras.given:
            extras.draw(ax, kind, k, ax is first, angle, result.t)
        if angle:
            angle_axis(ax, "y")
        ax.set_ylabel(axis_label(name, unit))
        ax.set_title(_panel_title(kind, name, angle), loc="left",
                     fontsize=PROJECTOR_STYLE["axes.titlesize"])
        cells.append((ax, row, col, span))
    for ax, row, col, span in cells:
        if all(lowest[c] == row for c in range(col, col + span)):  # lowest in its columns
            ax.set_xlabel("t [s]")
        else:
            ax.xaxis.set_tick_params(labelbottom=False)
    if reference is not None or (extras is not None and extras.given):
        _shared_legend(fig, grid, cells, rows, cols)
    fig.suptitle(heading)
    return fig


def phase_figure(result, pairs, title, figsize, dpi, wrap, input_label):
    """The phase portraits of `plot_simulation`: state Y against state X per pair."""
    from matplotlib.figure import Figure

    model = result.model
    names, units = list(model.state_names), list(model.state_units)
    cols = 1 if len(pairs) == 1 else 2
    rows = int(np.ceil(len(pairs) / cols))
    figsize = figsize or ((7.5, 6.8) if cols == 1 else (12.5, 5.6 * rows + 1.2))
    width, height = figsize
    heading = figure_title(result, title, width, "phase", input_label)
    fig = Figure(figsize=figsize, dpi=dpi or 100)
    grid = margin_grid(fig, width, height, cols, rows, top_margin(heading.count("\n") + 1))
    check = getattr(result, "check", None)
    reference = check.reference if check is not None else None
    t0, tf = result.t[0], result.t[-1]
    for index, (i, j) in enumerate(pairs):
        ax = fig.add_subplot(grid[index // cols, index % cols])
        # as in the time plots: only an angle that leaves (-pi, pi] gets the wrapped axis
        runs = [result] + ([reference] if reference is not None else [])
        angles = [wrap and is_angle_unit(units[m])
                  and any(np.any(angle_branch(r.x[:, m])[1] != 0) for r in runs) for m in (i, j)]
        x, y = broken_lines([result.x[:, i], result.x[:, j]], angles)
        ax.plot(x, y, color=RUN_COLOR, label=result.solver)
        if reference is not None:
            xr, yr = broken_lines([reference.x[:, i], reference.x[:, j]], angles)
            ax.plot(xr, yr, color=REFERENCE_COLOR, linewidth=0.8, alpha=0.8,
                    label=_reference_label(check))
        # start and end points in the run's colour, told apart by their marker
        ends = broken_lines([result.x[[0, -1], i], result.x[[0, -1], j]], angles)
        ax.plot([ends[0][0]], [ends[1][0]], linestyle="none", marker="o", markersize=9,
                color=RUN_COLOR, label=_("start (t = {t0:g} s)").format(t0=t0))
        ax.plot([ends[0][-1]], [ends[1][-1]], linestyle="none", marker="s", markersize=8,
                markerfacecolor="white", markeredgewidth=2, color=RUN_COLOR,
                label=_("end (t = {tf:g} s)").format(tf=tf))
        if angles[0]:
            angle_axis(ax, "x")
        if angles[1]:
            angle_axis(ax, "y")
        ax.set_xlabel(axis_label(names[i], units[i]))
        ax.set_ylabel(axis_label(names[j], units[j]))
        ax.set_title(_("{y} against {x}").format(y=names[j], x=names[i]), loc="left",
                     fontsize=PROJECTOR_STYLE["axes.titlesize"])
        if index == 0:
            ax.legend(loc="best", framealpha=0.8)
    fig.suptitle(heading)
    return fig
