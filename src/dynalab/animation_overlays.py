"""What controlled runs add to an animation: reference, target, hand-over, plots beside.

`dynalab.animation.Animation` takes

* ``reference``: a callable ``t -> state`` (the joint-space reference of a tracking
  controller, e.g. ``Trajectory.state``); the animation draws the model's traced point
  of ``geometry(reference(t))`` over the whole run as a dashed path and a faint ghost
  of the mechanism at the current reference;
* ``target``: one state (e.g. the Furuta pendulum upright), drawn as a faint ghost;
* the run's ``switches`` (``(t, from, to)``, `dynalab.control.simulate_closed_loop`):
  from each switch on, the text ``hand-over t = 2.31 s``; a vertical line at the
  switch on every time plot.

A mechanical model's reference or target may give the positions only (``n_dof``
values): the velocities are then not drawn. This module checks those arguments and
draws the time plots beside the mechanism; matplotlib is imported by the caller.
"""

from __future__ import annotations

import numpy as np

from .i18n import _, ngettext
from .plotting import axis_label, is_angle_unit

__all__ = ["reference_states", "target_state", "switch_times", "handover_text",
           "plot_channels", "draw_side_plots", "mark_time_axes", "HANDOVER_COLOR",
           "REFERENCE_COLOR", "TARGET_COLOR", "GHOST_ALPHA"]

#: The reference (path, ghost, curves) green, the target purple, the hand-over red-brown.
REFERENCE_COLOR, TARGET_COLOR, HANDOVER_COLOR = "C2", "C4", "C5"
#: How faint a ghost mechanism is (alpha over the background).
GHOST_ALPHA = 0.35
#: Most plots beside the mechanism by default (the positions of a mechanical model).
DEFAULT_PLOTS = 4


def _widths(model):
    """Accepted lengths of a state: all states, or the positions of a mechanical model."""
    n, n_dof = model.n_states, getattr(model, "n_dof", None)
    return (n, n_dof) if n_dof and n_dof != n else (n,)


def _what(model, widths):
    names = ", ".join(model.state_names)
    if len(widths) == 2:  # n = 2 k: the plural whatever k
        return _("{n} values: {names}; or its {k} positions").format(
            n=model.n_states, names=names, k=widths[1])
    return ngettext("{n} value: {names}", "{n} values: {names}", model.n_states).format(
        n=model.n_states, names=names)


def _full(model, rows):
    """Rows of states from rows of full states or of positions (velocities set to 0)."""
    if rows.shape[-1] == model.n_states:
        return rows
    out = np.zeros(rows.shape[:-1] + (model.n_states,))
    out[..., :rows.shape[-1]] = rows
    return out


def target_state(model, target):
    """`target` as one full state, and how many of its values were given.

    Raises
    ------
    ValueError
        `target` is not one state (or the positions) of `model`.
    """
    widths = _widths(model)
    try:
        arr = np.asarray(target, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(_("target must be one state of {model} ({what}), got {got!r}")
                         .format(model=model.name, what=_what(model, widths),
                                 got=target)) from None
    if arr.ndim != 1 or arr.size not in widths:
        raise ValueError(_("target must be one state of {model} ({what}), got shape {shape}")
                         .format(model=model.name, what=_what(model, widths), shape=arr.shape))
    if not np.all(np.isfinite(arr)):
        raise ValueError(_("target must be finite, got {got}").format(got=arr.tolist()))
    return _full(model, arr[None, :])[0], arr.size


def _call(reference, t):
    try:
        return np.asarray(reference(t), dtype=float)
    except (TypeError, ValueError, ArithmeticError, IndexError) as exc:
        raise ValueError(_("reference: calling it at t = {t:g} s failed: {reason}")
                         .format(t=float(np.min(t)), reason=exc)) from None


def reference_states(model, reference, times):
    """The reference at `times` as rows of full states, and how many values it gives.

    `reference` is called once with the array of times; if that does not give one row
    per time matching the scalar calls at both ends, it is called per time.

    Raises
    ------
    TypeError
        `reference` is not callable.
    ValueError
        It fails, or returns something other than one state (or the positions) of `model`.
    """
    if not callable(reference):
        raise TypeError(_("reference must be a callable t -> state of {model}, got {got}")
                        .format(model=model.name, got=type(reference).__name__))
    widths = _widths(model)
    times = np.asarray(times, dtype=float)
    first = _call(reference, float(times[0]))
    if first.ndim != 1 or first.size not in widths:
        raise ValueError(_("reference(t) must return one state of {model} ({what}), got "
                           "shape {shape}").format(model=model.name, what=_what(model, widths),
                                                   shape=first.shape))
    rows = None
    try:
        together = np.asarray(reference(times), dtype=float)
        last = _call(reference, float(times[-1]))
        if (together.shape == (times.size, first.size)
                and np.allclose(together[0], first, rtol=1e-12, atol=1e-12, equal_nan=True)
                and np.allclose(together[-1], last, rtol=1e-12, atol=1e-12, equal_nan=True)):
            rows = together
    except (TypeError, ValueError, ArithmeticError, IndexError):
        pass  # a callable for scalar times only
    if rows is None:
        rows = np.empty((times.size, first.size))
        for i, t in enumerate(times):
            value = _call(reference, float(t))
            if value.shape != first.shape:
                raise ValueError(ngettext(
                    "reference(t) must always return {n} value; at t = {t:g} s it returned "
                    "shape {shape}",
                    "reference(t) must always return {n} values; at t = {t:g} s it returned "
                    "shape {shape}", first.size).format(n=first.size, t=t, shape=value.shape))
            rows[i] = value
    bad = ~np.all(np.isfinite(rows), axis=1)
    if bad.any():
        raise ValueError(_("reference(t) is not finite at t = {t:g} s")
                         .format(t=times[bad][0]))
    return _full(model, rows), first.size


def switch_times(result) -> np.ndarray:
    """Times (s) of the run's hand-overs (``result.switches``), sorted; empty if none."""
    switches = getattr(result, "switches", None) or ()
    return np.sort(np.array([float(s[0]) for s in switches], dtype=float))


def handover_text(switches: np.ndarray, t: float) -> str:
    """``"hand-over t = 2.31 s"`` for the latest switch at or before `t`; "" before the first.

    In the current language (one lookup per frame: a dictionary's).
    """
    done = switches[switches <= t]
    return _("hand-over t = {t:.2f} s").format(t=done[-1]) if done.size else ""


def plot_channels(model, plots):
    """The time plots beside the mechanism: a list of ``(kind, index, name, unit)``.

    `plots` is True (the positions of a mechanical model, else the states, at most
    `DEFAULT_PLOTS`) or names of states and inputs.

    Raises
    ------
    ValueError
        A name that is not a state or input of `model`.
    """
    states, inputs = list(model.state_names), list(model.input_names)
    if plots is True:
        n_dof = getattr(model, "n_dof", None)
        names = states[:n_dof] if n_dof else states
        names = names[:DEFAULT_PLOTS]
    else:
        names = [plots] if isinstance(plots, str) else list(plots)
        if not names:
            raise ValueError(_("plots: expected True, False or names of states and inputs"))
    out = []
    for name in names:
        if name in states:
            k = states.index(name)
            out.append(("x", k, name, model.state_units[k]))
        elif name in inputs:
            k = inputs.index(name)
            out.append(("u", k, name, model.input_units[k]))
        else:
            raise ValueError(_("plots: {name!r} is not a state or input of {model}; valid: "
                               "{valid}").format(name=name, model=model.name,
                                                 valid=", ".join(states + inputs)))
    return out


def mark_time_axes(ax, channel, switches, reference=None, target=None, end=None):
    """Draw on one time plot: the reference (dashed), the target (dotted), the hand-overs.

    Parameters
    ----------
    ax : matplotlib Axes
    channel : (kind, index, name, unit), as `plot_channels` gives
    switches : ndarray
        Hand-over times (s).
    reference : (times, states, n_given), optional
        The reference at `times`; drawn for the states it gives.
    target : (state, n_given), optional
        An angle's target is drawn at the turn (``+ 2 pi k``) nearest to `end`.
    end : float, optional
        The run's last value of this channel.
    """
    kind, k = channel[0], channel[1]
    if reference is not None and kind == "x" and k < reference[2]:
        ax.plot(reference[0], reference[1][:, k], "--", color=REFERENCE_COLOR, lw=1.2,
                label=_("reference"))
    if target is not None and kind == "x" and k < target[1]:
        goal = float(target[0][k])
        if end is not None and is_angle_unit(channel[3]) and np.isfinite(end):
            # upright is upright after any number of turns
            goal += 2.0 * np.pi * np.round((end - goal) / (2.0 * np.pi))
        ax.axhline(goal, ls=":", color=TARGET_COLOR, lw=1.4, label=_("target"))
    for ts in switches:
        ax.axvline(ts, ls="-.", color=HANDOVER_COLOR, lw=1.2)


def draw_side_plots(figure, slot, result, channels, switches, reference=None, target=None):
    """Time plots stacked in `slot` (a GridSpec cell): the run, its marks; return the axes."""
    grid = slot.subgridspec(len(channels), 1, hspace=0.15)
    axes = []
    for i, channel in enumerate(channels):
        kind, k, name, unit = channel
        ax = figure.add_subplot(grid[i, 0], sharex=axes[0] if axes else None)
        y = result.x[:, k] if kind == "x" else result.u[:, k]
        ax.plot(result.t, y, color="C0", lw=1.5)
        mark_time_axes(ax, channel, switches, reference, target, end=float(y[-1]))
        ax.set_ylabel(axis_label(name, unit), fontsize=9)
        ax.tick_params(labelsize=8)
        ax.grid(True, alpha=0.3)
        if i < len(channels) - 1:
            ax.tick_params(labelbottom=False)
        axes.append(ax)
    axes[-1].set_xlabel("t [s]", fontsize=9)
    axes[0].set_xlim(result.t[0], result.t[-1])
    return axes
