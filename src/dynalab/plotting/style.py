"""What every figure shares: the projector style and colours, units in labels, and angles
wrapped to (-pi, pi] with the line broken at each wrap."""

from __future__ import annotations

import numpy as np

__all__ = ["PROJECTOR_STYLE", "RUN_COLOR", "REFERENCE_COLOR", "unit_suffix", "axis_label",
           "is_angle_unit", "wrap_angle", "angle_branch", "broken_lines", "angle_axis"]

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


def angle_branch(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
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
    return angle_branch(theta)[0]


def broken_lines(columns, angles, time=None):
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
        wrapped, k = angle_branch(col) if angle else (col, None)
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


def angle_axis(ax, axis="y"):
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
