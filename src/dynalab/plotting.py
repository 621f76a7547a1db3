"""Figures a student can read on a projector: every axis labelled, with units.

Figures are made with ``matplotlib.figure.Figure`` (no pyplot state), so they
render headless on a Raspberry Pi or in CI and show inline in Jupyter. Save
with ``fig.savefig("run.png")`` (or ``.svg``, ``.pdf``).
"""

from __future__ import annotations

import textwrap

import numpy as np
from matplotlib.figure import Figure

__all__ = ["plot_simulation", "PROJECTOR_STYLE"]

#: Sizes chosen to stay legible on a classroom projector.
PROJECTOR_STYLE = {
    "font.size": 12, "axes.titlesize": 13, "axes.labelsize": 12, "legend.fontsize": 11,
    "xtick.labelsize": 11, "ytick.labelsize": 11, "lines.linewidth": 1.8,
    "axes.grid": True, "grid.alpha": 0.35,
}


def _label(name: str, unit: str) -> str:
    # Dimensionless states ("1" or "-") get no unit brackets.
    return f"{name} [{unit}]" if unit and unit not in ("1", "-") else name


def plot_simulation(result, states=None, title=None, figsize=None, dpi=None):
    """Plot a :class:`~dynalab.simulate.SimulationResult`.

    Mechanical models get the paper's layout: one row per joint, its
    position on the left and its velocity on the right. Other models get
    one panel per state. Time is in seconds on every x axis.

    Parameters
    ----------
    result : SimulationResult
    states : list of str, optional
        Only these states (names), one panel each.
    title : str, optional
        Figure title (default: the model's description and the solver).
    figsize : (float, float), optional
        Inches; the default grows with the number of panels.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib as mpl

    model = result.model
    names = list(model.state_names)
    units = list(model.state_units)
    n_dof = getattr(model, "n_dof", None)
    with mpl.rc_context(PROJECTOR_STYLE):
        if states is None and n_dof and 2 * n_dof == len(names):
            rows, cols = n_dof, 2
            panels = [(i, j) for i in range(n_dof) for j in (0, 1)]
            order = [i + j * n_dof for i, j in panels]
        else:
            chosen = names if states is None else list(states)
            for name in chosen:
                if name not in names:
                    raise ValueError(f"states: {name!r} is not a state of {model.name}; "
                                     f"valid: {', '.join(names)}")
            order = [names.index(name) for name in chosen]
            cols = 1 if len(order) <= 3 else 2
            rows = int(np.ceil(len(order) / cols))
        figsize = figsize or (max(6.0 * cols, 8.0), 2.3 * rows + 1.2)
        fig = Figure(figsize=figsize, dpi=dpi or 100)
        # Fixed margins in inches instead of a layout engine: a constrained layout
        # draws every figure twice, which doubles the time of `dynalab paper`.
        width, height = figsize
        left, right, bottom, top, gap_w, gap_h = 0.95, 0.25, 0.65, 0.95, 1.0, 0.55
        axis_w = (width - left - right - gap_w * (cols - 1)) / cols
        axis_h = (height - bottom - top - gap_h * (rows - 1)) / rows
        fig.subplots_adjust(left=left / width, right=1 - right / width,
                            bottom=bottom / height, top=1 - top / height,
                            wspace=gap_w / axis_w, hspace=gap_h / axis_h)
        axes = np.atleast_1d(fig.subplots(rows, cols, sharex=True, squeeze=False)).reshape(-1)
        check = getattr(result, "check", None)
        for ax, k in zip(axes, order):
            ax.plot(result.t, result.x[:, k], color="C0" if k < (n_dof or len(names)) else "C1",
                    label=f"{result.solver}")
            if check is not None and check.reference is not None:
                ref = check.reference
                ax.plot(ref.t, ref.x[:, k], color="k", linewidth=0.8, alpha=0.8,
                        label=f"reference ({check.tighten:g}x tighter)")
                if check.diverges_at is not None:
                    ax.axvspan(check.diverges_at, result.t[-1], color="C3", alpha=0.12,
                               label="not converged")
            ax.set_ylabel(_label(names[k], units[k]))
            ax.set_title(names[k], loc="left", fontsize=PROJECTOR_STYLE["axes.titlesize"])
        for ax in axes[len(order):]:
            ax.set_visible(False)
        for index, ax in enumerate(axes[:len(order)]):
            if index + cols >= len(order):  # the lowest panel of each column
                ax.set_xlabel("t [s]")
                ax.xaxis.set_tick_params(labelbottom=True)
        if check is not None and check.reference is not None:
            axes[0].legend(loc="best", framealpha=0.8)
        if title is None:
            title = f"{model.description or model.name} ({result.solver}, " \
                    f"{result.stats.nsteps} steps)"
            title = "\n".join(textwrap.wrap(title, width=int(9 * width)))
            if check is not None:
                title += "\n" + check.verdict()
        fig.suptitle(title)
    return fig
