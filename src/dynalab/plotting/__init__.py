"""Figures a student can read on a projector: every axis labelled, with units.

Figures are made with ``matplotlib.figure.Figure`` (no pyplot state), so they
render headless on a Raspberry Pi or in CI and show inline in Jupyter. Save
with ``fig.savefig("run.png")`` (or ``.svg``, ``.pdf``).

Two kinds of figure:

* time plots (the default): the states against time (the paper's layout for
  mechanical models: one row per joint, position left, velocity right), then
  one panel per input;
* phase portraits (``phase=("th", "dth")``): one state against another.

One run is one colour in every panel (``RUN_COLOR``), its convergence-check
reference another (``REFERENCE_COLOR``), so the legend holds for every panel.
matplotlib is imported inside the functions: :func:`unit_suffix` and
:func:`parse_plot_spec` serve the command line, which must start without it.

The package: `style` (style, colours, units, wrapped angles), `views` (which
panels), `layout` (title, margins), `extras` (closed-loop additions), `figures`
(the time plot and the phase portrait); this module is `plot_simulation`.
"""


from __future__ import annotations

import numpy as np

from ..i18n import _

from .extras import ClosedLoopExtras
from .figures import phase_figure, time_figure
from .style import (PROJECTOR_STYLE, REFERENCE_COLOR, RUN_COLOR, axis_label, is_angle_unit,
                    unit_suffix, wrap_angle)
from .views import PLOT_VIEWS, parse_plot_spec, phase_pairs

__all__ = ["plot_simulation", "PROJECTOR_STYLE", "RUN_COLOR", "REFERENCE_COLOR",
           "unit_suffix", "axis_label", "wrap_angle", "is_angle_unit", "parse_plot_spec",
           "PLOT_VIEWS"]


def plot_simulation(result, states=None, title=None, figsize=None, dpi=None, *,
                    wrap=False, phase=None, inputs=None, input_label=None, references=None,
                    input_limits=None, marks=None):
    """Plot a :class:`~dynalab.simulate.SimulationResult`.

    Time plots (default): mechanical models get the paper's layout, one row
    per joint, its position on the left and its velocity on the right; other
    models get one panel per state. Then one panel per input ``u(t)``, in the
    input's unit. Time is in seconds on every x axis. Every value is drawn at
    the solver's output rows, joined by straight lines (what Octave's
    ``plot(t, y)`` shows): a step or pulse of the input changes between two
    rows, which lie close together there because the solver shortens its step.

    With a convergence check (``simulate(..., check=True)``) the reference
    run is drawn thin in black in every panel, the time from which the run
    is not converged is shaded, and the check's verdict ends the title.

    Parameters
    ----------
    result : SimulationResult
    states : list of str, optional
        Only these states (names), one panel each.
    title : str, optional
        Figure title. Default: model name, solver, number of steps and, when
        known, the input in short form. The check's verdict line follows
        either one.
    figsize : (float, float), optional
        Inches; the default grows with the number of panels.
    dpi : float, optional
        Dots per inch of the figure (default 100).
    wrap : bool, optional
        Show the angles (states in ``"rad"``) in (-pi, pi], the line broken
        where the angle wraps. Angular velocities (``"rad/s"``) are never
        wrapped. Default False: angles as integrated (they may reach tens of rad).
    phase : (str, str) or list of (str, str), optional
        Draw phase portraits instead: for each pair ``(X, Y)`` state Y against
        state X, with the start (t0) and end (tf) marked.
    inputs : bool or list of str, optional
        Input panels: all (True), none (False) or these inputs by name.
        Default: all inputs when `states` is None, none otherwise.
    input_label : str or Signal, optional
        The input as the user gave it (e.g. the command line's ``--u`` text),
        shown in the default title when the input is not constant (a
        constant input is read from ``result.u``).
    references : callable or array_like, optional
        Time plots: what each state aims at, drawn dashed in its panel. A
        callable ``r(t) -> (n_states,)`` (a trajectory's ``[q, dq]``: label
        "reference") or a constant state (a target, e.g. upright: label
        "target"); NaN entries are not drawn.
    input_limits : (umin, umax), optional
        Time plots: the actuator limits (scalars or one value per input, in the
        input units), drawn as horizontal lines labelled "limit" in the input
        panels; infinite limits are not drawn.
    marks : sequence of (float, str), optional
        Time plots: ``(t, label)`` drawn as a vertical line in every panel, the
        label on the first panel's line (e.g. ``(4.37, "hand-over t = 4.37 s")``).

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ValueError
        An unknown state or input name, a malformed `phase`, `references`,
        `input_limits` or `marks`, or these with `phase`.
    """
    import matplotlib as mpl

    # no overflow warnings of matplotlib's axis arithmetic near 1e308 (save_figure says it)
    with mpl.rc_context(PROJECTOR_STYLE), np.errstate(over="ignore", invalid="ignore"):
        extras = ClosedLoopExtras(result, references, input_limits, marks)
        if phase is not None:
            if extras.given:
                raise ValueError(_("references, input_limits and marks are for time plots, "
                                   "not with phase"))
            return phase_figure(result, phase_pairs(result.model, phase), title, figsize,
                                dpi, wrap, input_label)
        return time_figure(result, states, title, figsize, dpi, wrap, inputs, input_label,
                           extras)
