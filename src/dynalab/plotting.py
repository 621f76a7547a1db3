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
"""

from __future__ import annotations

import textwrap

import numpy as np

__all__ = ["plot_simulation", "PROJECTOR_STYLE", "RUN_COLOR", "REFERENCE_COLOR",
           "unit_suffix", "axis_label", "wrap_angle", "is_angle_unit", "parse_plot_spec"]

#: Sizes chosen to stay legible on a classroom projector.
PROJECTOR_STYLE = {
    "font.size": 12, "axes.titlesize": 13, "axes.labelsize": 12, "legend.fontsize": 11,
    "xtick.labelsize": 11, "ytick.labelsize": 11, "lines.linewidth": 1.8,
    "axes.grid": True, "grid.alpha": 0.35,
}
#: The run's colour in every panel; the check's reference run; the non-converged span.
RUN_COLOR = "C0"
REFERENCE_COLOR = "k"
NOT_CONVERGED_COLOR = "C3"
#: Closed-loop additions: the reference (dashed), the input limits, switch marks.
TARGET_COLOR = "C1"
LIMIT_COLOR = "C3"
MARK_COLOR = "0.35"
#: Units that mean "dimensionless": printed as nothing, not as "1".
DIMENSIONLESS = ("", "1", "-")
#: Time-plot view and phase-portrait view names of :func:`parse_plot_spec`.
PLOT_VIEWS = ("time", "phase")


def unit_suffix(unit: str) -> str:
    """Text to print after a value: ``" rad"``, or ``""`` for a dimensionless unit.

    >>> "x=-4.9" + unit_suffix("1"), "th=0.1" + unit_suffix("rad")
    ('x=-4.9', 'th=0.1 rad')
    """
    return "" if unit in DIMENSIONLESS else f" {unit}"


def axis_label(name: str, unit: str) -> str:
    """``"th1 [rad]"``, or just ``"x"`` for a dimensionless quantity (never ``"[1]"``)."""
    return f"{name} [{unit}]" if unit not in DIMENSIONLESS else name


def is_angle_unit(unit: str) -> bool:
    """True for an angle (unit ``"rad"``); an angular velocity (``"rad/s"``) is not one."""
    return unit.strip() == "rad"


def _branch(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``theta`` wrapped to (-pi, pi] and the integer ``k`` with ``theta = wrapped + 2 pi k``."""
    theta = np.asarray(theta, dtype=float)
    with np.errstate(invalid="ignore"):
        k = np.ceil((theta - np.pi) / (2 * np.pi))
        wrapped = theta - 2 * np.pi * k
        # theta - 2 pi k rounds: put the few values that land just outside back inside
        high, low = wrapped > np.pi, wrapped <= -np.pi
    wrapped[high] -= 2 * np.pi
    k[high] += 1
    wrapped[low] += 2 * np.pi
    k[low] -= 1
    return wrapped, k


def wrap_angle(theta):
    """Angles (rad) wrapped to (-pi, pi], as ``np.angle(np.exp(1j * theta))``.

    Parameters
    ----------
    theta : array_like
        Angles in rad.

    Returns
    -------
    ndarray
        Same shape, values in (-pi, pi] (NaN and inf give NaN).
    """
    return _branch(theta)[0]


def _broken(columns, angles, time=None):
    """Columns ready to plot: angles wrapped, the line broken by NaN at each wrap.

    Where a wrapped angle crosses an odd multiple of pi between two rows, the
    line is drawn on to the crossing (linear between the rows, as the unwrapped
    line is drawn), broken by a NaN row, and resumed from the crossing on the
    other side: pi and the largest double above -pi, so every finite value
    stays in (-pi, pi]. A row pair where several angles wrap, or one wraps by
    more than one turn, only gets the NaN row.

    Parameters
    ----------
    columns : list of ndarray, shape (n,)
        The plotted coordinates (one per axis).
    angles : list of bool
        Which columns to wrap.
    time : ndarray, shape (n,), optional
        For a time plot: the times (s), which get the crossing time instead of
        NaN so that the x data stays increasing.

    Returns
    -------
    list of ndarray
        ``time`` first when given, then the columns.
    """
    raw = [np.asarray(c, dtype=float) for c in columns]
    if time is not None:
        raw.insert(0, np.asarray(time, dtype=float))
        angles = [False] + list(angles)
    shown, branches = [], []
    for col, angle in zip(raw, angles):
        wrapped, k = _branch(col) if angle else (col, None)
        shown.append(wrapped)
        branches.append(k)
    n = len(raw[0])
    steps = [np.diff(k) for k in branches if k is not None]
    if not steps or n < 2:
        return shown
    gaps = np.flatnonzero(np.any(np.stack(steps) != 0, axis=0))
    if not gaps.size:
        return shown
    lowest = np.nextafter(-np.pi, 0.0)
    pieces = [[] for _ in shown]
    last = 0
    for i in gaps:
        for piece, col in zip(pieces, shown):
            piece.append(col[last:i + 1])
        last = i + 1
        moved = [m for m, k in enumerate(branches) if k is not None and k[i + 1] != k[i]]
        m = moved[0]
        dk = branches[m][i + 1] - branches[m][i]
        a, b = raw[m][i], raw[m][i + 1]
        extra = np.full((3, len(shown)), np.nan)
        if len(moved) == 1 and abs(dk) == 1 and b != a:
            crossing = (2 * branches[m][i] + dk) * np.pi  # the odd multiple of pi crossed
            frac = (crossing - a) / (b - a)
            for col_index, (col, k) in enumerate(zip(shown, branches)):
                if col_index == m:
                    continue
                extra[[0, 2], col_index] = col[i] + frac * (col[i + 1] - col[i])
            extra[0, m] = np.pi if dk > 0 else lowest
            extra[2, m] = lowest if dk > 0 else np.pi
        if time is not None:  # the break keeps a time, so the x data stays increasing
            extra[1, 0] = extra[0, 0] if np.isfinite(extra[0, 0]) else 0.5 * (raw[0][i]
                                                                           + raw[0][i + 1])
            if not np.isfinite(extra[0, 0]):
                extra = extra[1:2]
        elif not np.isfinite(extra[0, m]):
            extra = extra[1:2]
        for piece, column in zip(pieces, extra.T):
            piece.append(column)
    for piece, col in zip(pieces, shown):
        piece.append(col[last:])
    return [np.concatenate(piece) for piece in pieces]


def parse_plot_spec(text: str, state_names) -> list[tuple[str, list]]:
    """Read the command line's ``--plot`` text into figure views.

    Parameters
    ----------
    text : str
        Comma-separated: ``time`` (states and inputs against time) and/or
        ``phase:X,Y`` (state Y against state X); more pairs follow the first:
        ``phase:th0,dth0,th1,dth1``. Example: ``time,phase:th,dth``.
    state_names : sequence of str
        The model's states (the names a pair may use).

    Returns
    -------
    list of (str, list)
        ``("time", [])`` and/or ``("phase", [(X, Y), ...])``, in the order given.

    Raises
    ------
    ValueError
        One line naming what is wrong and what was expected.
    """
    names = list(state_names)
    expected = "expected time, phase:X,Y (states X and Y) or both, e.g. time,phase:th,dth"
    tokens = [item.strip() for item in str(text).split(",")]
    if not text or not text.strip() or any(not item for item in tokens):
        raise ValueError(f"{expected}; got {text!r}")
    views: list[tuple[str, list]] = []
    pending: list[str] | None = None  # the states of the phase view being read
    for token in tokens + [None]:
        if token is not None and pending is not None and token != "time" \
                and not token.startswith("phase:"):
            pending.append(token)
            continue
        if pending is not None:  # the phase view ends here: check its pairs
            if len(pending) % 2:
                raise ValueError(f"phase: expected pairs of states X,Y, got "
                                 f"{','.join(pending)!r} (an odd number of names)")
            for name in pending:
                if name not in names:
                    raise ValueError(f"phase: {name!r} is not a state; valid: {', '.join(names)}")
            views.append(("phase", list(zip(pending[::2], pending[1::2]))))
            pending = None
        if token is None:
            break
        if token == "time":
            views.append(("time", []))
        elif token.startswith("phase:") and token[len("phase:"):].strip():
            pending = [token[len("phase:"):].strip()]
        else:
            raise ValueError(f"unknown view {token!r}; {expected}")
    kinds = [kind for kind, _ in views]
    if len(set(kinds)) != len(kinds):
        raise ValueError(f"each view once (put all phase pairs after one phase:); got {text!r}")
    return views


# -- figure pieces ----------------------------------------------------------------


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
    from .signals import Signal

    if isinstance(input_label, Signal):
        input_label = repr(input_label)  # e.g. Pulse(t0=0.0, width=0.1, amplitude=0.01, ...)
    if not isinstance(input_label, str):  # a function or array says nothing short
        return ""
    text = " ".join(input_label.split())
    if len(text) > 80:
        text = text[:77] + "..."
    return f"{', '.join(names)} = {text}"


def _title(result, title, width_in, kind, input_label) -> str:
    """The generic title (model, solver, steps, input) or `title`, then the check's verdict."""
    if title is None:
        what = "phase portrait, " if kind == "phase" else ""
        title = f"{result.model.name}: {what}{result.solver}, {result.stats.nsteps} steps"
        inputs = _input_text(result, input_label)
        if inputs:
            title += f"; {inputs}"
        title = "\n".join(textwrap.wrap(title, width=int(9 * width_in)))
    check = getattr(result, "check", None)
    if check is not None:
        title += "\n" + check.verdict()
    return title


def _angle_axis(ax, axis="y"):
    """Ticks at multiples of pi/2 and the range (-pi, pi] for a wrapped angle."""
    ticks = np.pi * np.array([-1.0, -0.5, 0.0, 0.5, 1.0])
    labels = [r"$-\pi$", r"$-\pi/2$", "0", r"$\pi/2$", r"$\pi$"]
    lim = (-1.08 * np.pi, 1.08 * np.pi)
    if axis == "y":
        ax.set_ylim(*lim)
        ax.set_yticks(ticks, labels)
    else:
        ax.set_xlim(*lim)
        ax.set_xticks(ticks, labels)


def _margins(fig, width, height, cols, rows, top):
    """A GridSpec with fixed margins in inches (no layout engine: see `plot_simulation`)."""
    left, right, bottom, gap_w, gap_h = 1.0, 0.25, 0.65, 1.0, 0.55
    axis_w = (width - left - right - gap_w * (cols - 1)) / cols
    axis_h = (height - bottom - top - gap_h * (rows - 1)) / rows
    return fig.add_gridspec(rows, cols, left=left / width, right=1 - right / width,
                            bottom=bottom / height, top=1 - top / height,
                            wspace=gap_w / axis_w, hspace=gap_h / axis_h)


def _top_margin(n_lines: int) -> float:
    return 0.55 + 0.3 * n_lines


def _chosen_inputs(model, states, inputs) -> list[int]:
    names = list(model.input_names)
    if inputs is None:
        inputs = states is None
    if inputs is True:
        return list(range(len(names)))
    if inputs is False:
        return []
    chosen = [inputs] if isinstance(inputs, str) else list(inputs)
    for name in chosen:
        if name not in names:
            valid = ", ".join(names) if names else "none (the model has no inputs)"
            raise ValueError(f"inputs: {name!r} is not an input of {model.name}; valid: {valid}")
    return [names.index(name) for name in chosen]


def _phase_pairs(model, phase) -> list[tuple[int, int]]:
    names = list(model.state_names)
    if isinstance(phase, str) or (len(phase) == 2 and all(isinstance(p, str) for p in phase)):
        pairs = [phase]
    else:
        pairs = list(phase)
    out = []
    for pair in pairs:
        if isinstance(pair, str) or len(pair) != 2:
            raise ValueError(f"phase: expected a pair of state names (X, Y) or a list of "
                             f"pairs, got {pair!r}")
        for name in pair:
            if name not in names:
                raise ValueError(f"phase: {name!r} is not a state of {model.name}; "
                                 f"valid: {', '.join(names)}")
        out.append((names.index(pair[0]), names.index(pair[1])))
    if not out:
        raise ValueError("phase: expected at least one pair of state names (X, Y)")
    return out


# -- the figures ------------------------------------------------------------------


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

    # overflow warnings of matplotlib's axis arithmetic (values near 1e308) would be
    # lines of noise: saving such a figure fails with one clear error (save_figure)
    with mpl.rc_context(PROJECTOR_STYLE), np.errstate(over="ignore", invalid="ignore"):
        extras = _Extras(result, references, input_limits, marks)
        if phase is not None:
            if extras.given:
                raise ValueError("references, input_limits and marks are for time plots, "
                                 "not with phase")
            return _phase_figure(result, _phase_pairs(result.model, phase), title, figsize,
                                 dpi, wrap, input_label)
        return _time_figure(result, states, title, figsize, dpi, wrap, inputs, input_label,
                            extras)


class _Extras:
    """The closed-loop additions of a time plot, checked before anything is drawn."""

    def __init__(self, result, references, input_limits, marks):
        model = result.model
        n, m, t = model.n_states, model.n_inputs, np.asarray(result.t, dtype=float)
        self.given = any(v is not None for v in (references, input_limits, marks))
        self.angles = [is_angle_unit(u) for u in model.state_units]
        self.final = np.asarray(result.x, dtype=float)[-1] if len(t) else np.zeros(n)
        self.ref, self.ref_label = None, "reference"
        if callable(references):
            from .control.scenarios import reference_rows

            self.ref = reference_rows(references, t, n)
        elif references is not None:
            target = np.asarray(references, dtype=float)
            if target.shape != (n,):
                raise ValueError(f"references: expected a callable r(t) or {n} values (a "
                                 f"target state), got shape {target.shape}")
            self.ref, self.ref_label = np.broadcast_to(target, (len(t), n)), "target"
        self.limits = None
        if input_limits is not None:
            try:
                lo, hi = (np.broadcast_to(np.asarray(v, dtype=float), (m,)) for v in input_limits)
            except (TypeError, ValueError):
                raise ValueError(f"input_limits: expected (umin, umax), scalars or {m} values "
                                 f"each, got {input_limits!r}") from None
            self.limits = (lo, hi)
        self.marks = []
        for item in marks or ():
            try:
                tm, label = float(item[0]), str(item[1])
            except (TypeError, ValueError, IndexError):
                raise ValueError(f"marks: expected (t, label) pairs, got {item!r}") from None
            self.marks.append((tm, label))

    def draw(self, ax, kind, k, first, angle, t):
        """Reference, limits and marks of one panel (state or input `k`)."""
        if kind == "x" and self.ref is not None and np.any(np.isfinite(self.ref[:, k])):
            ref = self.ref[:, k]
            if self.ref_label == "target" and self.angles[k] and not angle:
                # a target angle is a class mod 2 pi: draw the copy the run ends near
                turns = np.round((self.final[k] - ref[0]) / (2 * np.pi))
                ref = ref + 2 * np.pi * (turns if np.isfinite(turns) else 0.0)
            tr, yr = _broken([ref], [angle], time=t)
            ax.plot(tr, yr, color=TARGET_COLOR, linestyle="--", linewidth=1.4,
                    label=self.ref_label)
        if kind == "u" and self.limits is not None:
            bounds = sorted({float(b[k]) for b in self.limits if np.isfinite(b[k])})
            for j, bound in enumerate(bounds):
                ax.axhline(bound, color=LIMIT_COLOR, linestyle=":", linewidth=1.4,
                           label="limit" if j == 0 else "_nolegend_")
        for tm, label in self.marks:
            ax.axvline(tm, color=MARK_COLOR, linestyle="-.", linewidth=1.2,
                       label=label if first else "_nolegend_")


def _time_figure(result, states, title, figsize, dpi, wrap, inputs, input_label, extras=None):
    from matplotlib.figure import Figure

    model = result.model
    names, units = list(model.state_names), list(model.state_units)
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
                raise ValueError(f"states: {name!r} is not a state of {model.name}; "
                                 f"valid: {', '.join(names)}")
        if not chosen:
            raise ValueError("states: expected at least one state name")
        order = [names.index(name) for name in chosen]
        cols = 1 if len(order) <= 3 else 2
        panels = [("x", k, i // cols, i % cols, 1) for i, k in enumerate(order)]
    first_input_row = max(p[2] for p in panels) + 1
    chosen_inputs = _chosen_inputs(model, states, inputs)
    for j, k in enumerate(chosen_inputs):
        row, col = first_input_row + j // cols, j % cols
        # no panel spans two columns: every panel keeps the same time scale
        panels.append(("u", k, row, col, 1))
    rows = max(p[2] for p in panels) + 1

    check = getattr(result, "check", None)
    reference = check.reference if check is not None else None
    figsize = figsize or (max(6.0 * cols, 8.0), 2.3 * rows + 1.2)
    width, height = figsize
    heading = _title(result, title, width, "time", input_label)
    fig = Figure(figsize=figsize, dpi=dpi or 100)
    # Fixed margins in inches instead of a layout engine: a constrained layout
    # draws every figure twice, which doubles the time of `dynalab paper`.
    grid = _margins(fig, width, height, cols, rows, _top_margin(heading.count("\n") + 1))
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
        angle = angle and any(np.any(_branch(y)[1] != 0) for y in (run_y, ref_y)
                              if y is not None)
        t_run, y_run = _broken([run_y], [angle], time=result.t)
        ax.plot(t_run, y_run, color=RUN_COLOR, label=result.solver)
        if ref_y is not None:
            t_ref, y_ref = _broken([ref_y], [angle], time=reference.t)
            ax.plot(t_ref, y_ref, color=REFERENCE_COLOR, linewidth=0.8, alpha=0.8,
                    label=f"reference ({check.tighten:g}x tighter)")
            if check.diverges_at is not None:
                ax.axvspan(check.diverges_at, result.t[-1], color=NOT_CONVERGED_COLOR,
                           alpha=0.12, label="not converged")
        if extras is not None and extras.given:
            extras.draw(ax, kind, k, ax is first, angle, result.t)
        if angle:
            _angle_axis(ax, "y")
        ax.set_ylabel(axis_label(name, unit))
        what = "input " if kind == "u" else ""
        ax.set_title(f"{what}{name}" + (" (wrapped)" if angle else ""), loc="left",
                     fontsize=PROJECTOR_STYLE["axes.titlesize"])
        cells.append((ax, row, col, span))
    for ax, row, col, span in cells:
        if all(lowest[c] == row for c in range(col, col + span)):  # lowest in its columns
            ax.set_xlabel("t [s]")
        else:
            ax.xaxis.set_tick_params(labelbottom=False)
    if reference is not None or (extras is not None and extras.given):
        handles, labels = [], []
        for ax, _, _, _ in cells:  # every label once (limits live in the input panels only)
            for handle, label in zip(*ax.get_legend_handles_labels()):
                if label not in labels:
                    handles.append(handle)
                    labels.append(label)
        used = {(row, c) for _, row, col, span in cells for c in range(col, col + span)}
        free = [(r, c) for r in range(rows) for c in range(cols) if (r, c) not in used]
        if free:  # an empty cell of the grid holds the legend, off the curves
            box = grid[free[-1]].get_position(fig)
            fig.legend(handles, labels, loc="center", bbox_to_anchor=box.bounds,
                       bbox_transform=fig.transFigure, framealpha=0.8)
        else:
            fig.axes[0].legend(handles, labels, loc="best", framealpha=0.8)
    fig.suptitle(heading)
    return fig


def _phase_figure(result, pairs, title, figsize, dpi, wrap, input_label):
    from matplotlib.figure import Figure

    model = result.model
    names, units = list(model.state_names), list(model.state_units)
    cols = 1 if len(pairs) == 1 else 2
    rows = int(np.ceil(len(pairs) / cols))
    figsize = figsize or ((7.5, 6.8) if cols == 1 else (12.5, 5.6 * rows + 1.2))
    width, height = figsize
    heading = _title(result, title, width, "phase", input_label)
    fig = Figure(figsize=figsize, dpi=dpi or 100)
    grid = _margins(fig, width, height, cols, rows, _top_margin(heading.count("\n") + 1))
    check = getattr(result, "check", None)
    reference = check.reference if check is not None else None
    t0, tf = result.t[0], result.t[-1]
    for index, (i, j) in enumerate(pairs):
        ax = fig.add_subplot(grid[index // cols, index % cols])
        # as in the time plots: only an angle that leaves (-pi, pi] gets the wrapped axis
        runs = [result] + ([reference] if reference is not None else [])
        angles = [wrap and is_angle_unit(units[m])
                  and any(np.any(_branch(r.x[:, m])[1] != 0) for r in runs) for m in (i, j)]
        x, y = _broken([result.x[:, i], result.x[:, j]], angles)
        ax.plot(x, y, color=RUN_COLOR, label=result.solver)
        if reference is not None:
            xr, yr = _broken([reference.x[:, i], reference.x[:, j]], angles)
            ax.plot(xr, yr, color=REFERENCE_COLOR, linewidth=0.8, alpha=0.8,
                    label=f"reference ({check.tighten:g}x tighter)")
        # start and end points in the run's colour, told apart by their marker
        ends = _broken([result.x[[0, -1], i], result.x[[0, -1], j]], angles)
        ax.plot([ends[0][0]], [ends[1][0]], linestyle="none", marker="o", markersize=9,
                color=RUN_COLOR, label=f"start (t = {t0:g} s)")
        ax.plot([ends[0][-1]], [ends[1][-1]], linestyle="none", marker="s", markersize=8,
                markerfacecolor="white", markeredgewidth=2, color=RUN_COLOR,
                label=f"end (t = {tf:g} s)")
        if angles[0]:
            _angle_axis(ax, "x")
        if angles[1]:
            _angle_axis(ax, "y")
        ax.set_xlabel(axis_label(names[i], units[i]))
        ax.set_ylabel(axis_label(names[j], units[j]))
        ax.set_title(f"{names[j]} against {names[i]}", loc="left",
                     fontsize=PROJECTOR_STYLE["axes.titlesize"])
        if index == 0:
            ax.legend(loc="best", framealpha=0.8)
    fig.suptitle(heading)
    return fig
