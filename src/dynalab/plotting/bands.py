"""The band figure of an ensemble summary: quantile bands, median and mean against time.

One panel per state (in its unit, from the model), time in seconds: the outer quantile
band shaded (5-95 % by default), each inner pair of levels a lighter band on top, the
middle level (the median) a line, the mean dashed; one legend; a title with the model,
the number of variants and how many failed.
"""

from __future__ import annotations

import textwrap

import numpy as np

from ..i18n import _, ngettext

from .layout import margin_grid, top_margin
from .style import PROJECTOR_STYLE, RUN_COLOR, axis_label

__all__ = ["band_figure", "band_pairs"]

#: The share of the run's colour (on white) in the outer band and in the inner ones:
#: opaque, so each band shows (and its legend swatch is) exactly its colour.
OUTER_SHADE = 0.35
INNER_SHADE = 0.18
MEAN_COLOR = "C1"


def _shade(share: float):
    """The run's colour mixed with white: ``share`` of the colour."""
    from matplotlib.colors import to_rgb

    return tuple(share * c + (1 - share) for c in to_rgb(RUN_COLOR))


def _percent(q: float) -> str:
    return f"{100 * q:.6g}"


def band_pairs(levels) -> tuple[list, int | None]:
    """The bands ``(low index, high index)`` from the outside in, and the middle level's
    index (an odd number of levels) or None: levels (0.05, 0.5, 0.95) -> ([(0, 2)], 1)."""
    q = len(levels)
    pairs = [(i, q - 1 - i) for i in range(q // 2)]
    return pairs, (q // 2 if q % 2 else None)


def _chosen(summary, states) -> list:
    names = summary.state_names
    chosen = names if states is None else ([states] if isinstance(states, str)
                                           else list(states))
    for name in chosen:
        if name not in names:
            raise ValueError(_("states: {name!r} is not a state of {model}; valid: {valid}")
                             .format(name=name, model=summary.model_name,
                                     valid=", ".join(names)))
    if not chosen:
        raise ValueError(_("states: expected at least one state name"))
    return [names.index(name) for name in chosen]


def _heading(summary, width) -> str:
    text = ngettext("{model}: summary of {n} variant ({failed} failed)",
                    "{model}: summary of {n} variants ({failed} failed)", summary.size)
    text = text.format(model=summary.model_name, n=summary.size, failed=summary.failed)
    if not summary.exact:
        text += "; " + _("quantiles within a rank error of {bound:.2g}").format(
            bound=summary.rank_error)
    return "\n".join(textwrap.wrap(text, width=int(9 * width)))


def _panel(ax, summary, k, pairs, middle) -> None:
    t, levels, quantiles = summary.t, summary.quantile_levels, summary.quantiles
    for rank, (lo, hi) in enumerate(pairs):
        label = _("{low}-{high} % band").format(low=_percent(levels[lo]),
                                                high=_percent(levels[hi]))
        ax.fill_between(t, quantiles[lo, :, k], quantiles[hi, :, k], linewidth=0,
                        color=_shade(OUTER_SHADE if rank == 0 else INNER_SHADE), label=label)
    if middle is not None:
        q = levels[middle]
        label = _("median") if q == 0.5 else _("{level} % quantile").format(level=_percent(q))
        ax.plot(t, quantiles[middle, :, k], color=RUN_COLOR, label=label)
    ax.plot(t, summary.mean[:, k], color=MEAN_COLOR, linestyle="--", label=_("mean"))


def band_figure(summary, states=None, title=None, figsize=None, dpi=None):
    """The figure of :meth:`dynalab.ensembles.EnsembleSummary.plot`.

    Parameters
    ----------
    summary : EnsembleSummary
    states : list of str, optional
        Only these states, one panel each (default: all).
    title : str, optional
        Default: the model, the number of variants and of failed ones.
    figsize : (float, float), optional
        Inches; the default grows with the number of panels.
    dpi : float, optional

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ValueError
        An unknown state name, or none.
    """
    import matplotlib as mpl
    from matplotlib.figure import Figure

    order = _chosen(summary, states)
    cols = 1 if len(order) <= 3 else 2
    rows = -(-len(order) // cols)
    figsize = figsize or (max(6.0 * cols, 8.0), 2.3 * rows + 1.2)
    width, height = figsize
    pairs, middle = band_pairs(summary.quantile_levels)
    with mpl.rc_context(PROJECTOR_STYLE), np.errstate(invalid="ignore", over="ignore"):
        heading = title if title is not None else _heading(summary, width)
        fig = Figure(figsize=figsize, dpi=dpi or 100)
        grid = margin_grid(fig, width, height, cols, rows, top_margin(heading.count("\n") + 1))
        first = None
        for i, k in enumerate(order):
            row, col = divmod(i, cols)
            ax = fig.add_subplot(grid[row, col], sharex=first)
            first = first or ax
            _panel(ax, summary, k, pairs, middle)
            ax.set_ylabel(axis_label(summary.state_names[k], summary.units[k]))
            ax.set_title(summary.state_names[k], loc="left",
                         fontsize=PROJECTOR_STYLE["axes.titlesize"])
            if row == rows - 1 or i + cols >= len(order):  # the lowest in its column
                ax.set_xlabel("t [s]")
            else:
                ax.xaxis.set_tick_params(labelbottom=False)
        first.legend(loc="best", framealpha=0.8)
        fig.suptitle(heading)
    return fig
