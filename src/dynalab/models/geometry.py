"""What a model looks like: points, links and a traced point, for animations.

A built-in model's ``geometry(x)`` returns a :class:`Geometry` for one state
(each point an array of shape ``(dim,)``) or for many states at once (rows of
``x``; each point of shape ``(n, dim)``). Coordinates are in metres for the
mechanisms (the model's own link lengths); abstract systems (Duffing, Van der
Pol, Lorenz) use their state space as the drawing space. Nothing here imports
matplotlib: `dynalab.animation` draws it.

Examples
--------
>>> import numpy as np
>>> from dynalab.models import DrivenPendulum
>>> geo = DrivenPendulum().geometry(np.array([0.0, 0.0]))
>>> geo.points["bob"].tolist(), geo.links, geo.trace
([0.0, -1.0], (('pivot', 'bob'),), 'bob')
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..i18n import _, ngettext

__all__ = ["Geometry", "state_rows", "zigzag"]


@dataclass(frozen=True)
class Geometry:
    """The bodies of a model in one state (or one per row of states).

    Attributes
    ----------
    points : dict of str to ndarray
        Named points, each of shape ``(dim,)`` (one state) or ``(n, dim)`` (n states), m.
    links : tuple of (str, str)
        Straight segments between two named points (rods, arms, box edges, springs).
    joints : tuple of str
        Points drawn as markers (pivots, joints, bobs).
    trace : str or None
        The point whose path is drawn (end effector, bob, phase point).
    dim : {2, 3}
        2-D (x right, y up) or 3-D (z up).
    limits : tuple of (float, float), optional
        Axis ranges, one pair per axis; None lets the animation fit the points.
    view : (float, float), optional
        Elevation and azimuth (degrees) of a 3-D view.
    labels : tuple of str
        Axis labels, with units.
    equal : bool
        All axes at one scale (True); False gives ``z`` its own scale (x and y keep one).
    """

    points: dict
    links: tuple = ()
    joints: tuple = ()
    trace: str | None = None
    dim: int = 2
    limits: tuple | None = None
    view: tuple | None = None
    labels: tuple = field(default=("x [m]", "y [m]", "z [m]"))
    equal: bool = True

    def __post_init__(self):
        if self.dim not in (2, 3):
            raise ValueError(_("Geometry: dim must be 2 or 3, got {dim!r}").format(dim=self.dim))
        for name, value in self.points.items():
            if np.shape(value)[-1] != self.dim:
                raise ValueError(_("Geometry: point {name!r} must have {dim} coordinates, "
                                   "got shape {shape}").format(
                                       name=name, dim=self.dim, shape=np.shape(value)))
        for a, b in self.links:
            for end in (a, b):
                if end not in self.points:
                    raise ValueError(_("Geometry: link ({a!r}, {b!r}) names no point {end!r}")
                                     .format(a=a, b=b, end=end))
        for end in (*self.joints, *(() if self.trace is None else (self.trace,))):
            if end not in self.points:
                raise ValueError(_("Geometry: no point {end!r} to mark or trace").format(end=end))

    def projected(self, axes: tuple) -> "Geometry":
        """This 3-D drawing seen flat along one axis: the 2-D `Geometry` of coordinates `axes`.

        ``(0, 1)`` is the view from above (x, y), ``(0, 2)`` the view from the side
        looking along +y (x, z). Heights keep their own scale when `equal` is False.
        """
        if self.dim != 3:
            raise ValueError(_("Geometry.projected: the drawing is {dim}-D, not 3-D")
                             .format(dim=self.dim))
        axes = tuple(int(a) for a in axes)
        if len(axes) != 2 or len(set(axes)) != 2 or not set(axes) <= {0, 1, 2}:
            raise ValueError(_("Geometry.projected: axes must be two of 0, 1, 2, got {axes!r}")
                             .format(axes=axes))
        keep = list(axes)
        return Geometry(points={k: np.asarray(v)[..., keep] for k, v in self.points.items()},
                        links=self.links, joints=self.joints, trace=self.trace, dim=2,
                        limits=None if self.limits is None else tuple(self.limits[a] for a in axes),
                        labels=tuple(self.labels[a] for a in axes),
                        equal=self.equal or 2 not in axes)

    def segments(self) -> np.ndarray:
        """All links as one polyline broken by NaN rows, shape ``(..., 3 * n_links, dim)``.

        One line artist then draws every link of a frame (a NaN row breaks the line).
        """
        first = next(iter(self.points.values()))
        lead = np.shape(first)[:-1]
        out = np.full(lead + (3 * len(self.links), self.dim), np.nan)
        for i, (a, b) in enumerate(self.links):
            out[..., 3 * i, :] = self.points[a]
            out[..., 3 * i + 1, :] = self.points[b]
        return out

    def joint_array(self) -> np.ndarray:
        """The joint points stacked, shape ``(..., n_joints, dim)``."""
        first = next(iter(self.points.values()))
        if not self.joints:
            return np.empty(np.shape(first)[:-1] + (0, self.dim))
        return np.stack([np.asarray(self.points[j], dtype=float) for j in self.joints], axis=-2)


def state_rows(model, x) -> tuple[np.ndarray, bool]:
    """`x` as rows of states, and whether a single state was given.

    Raises
    ------
    ValueError
        `x` is not one state or rows of states of `model` (the message says which shape).
    """
    arr = np.asarray(x, dtype=float)
    n = model.n_states
    if arr.ndim == 1 and arr.size == n:
        return arr[None, :], True
    if arr.ndim == 2 and arr.shape[1] == n:
        return arr, False
    raise ValueError(ngettext("x must be one state of {model} ({n} value: {names}) or rows "
                              "of them, got shape {shape}",
                              "x must be one state of {model} ({n} values: {names}) or rows "
                              "of them, got shape {shape}", n).format(
                                  model=model.name, n=n, names=", ".join(model.state_names),
                                  shape=arr.shape))


def finish(single: bool, points: dict, **kwargs) -> Geometry:
    """A `Geometry` from per-row point arrays ``(n, dim)``; squeezed for a single state."""
    if single:
        points = {k: v[0] for k, v in points.items()}
    return Geometry(points=points, **kwargs)


def zigzag(start: np.ndarray, end: np.ndarray, coils: int, width: float, prefix: str):
    """Points and links of a spring zig-zag from `start` to `end` (rows, shape (n, 2)).

    Straight leads of a tenth of the length at each end, `coils` teeth of
    half-height ``width / 2`` between, across the axis of the spring.

    Returns
    -------
    points : dict of str to ndarray
    links : list of (str, str)
    """
    axis = end - start
    length = np.linalg.norm(axis, axis=-1, keepdims=True)
    unit = np.divide(axis, length, out=np.zeros_like(axis), where=length > 0)
    normal = np.stack([-unit[..., 1], unit[..., 0]], axis=-1)
    fractions = np.concatenate([[0.0], np.linspace(0.1, 0.9, 2 * coils + 1), [1.0]])
    offsets = np.zeros(fractions.size)
    offsets[2:-2] = 0.5 * width * np.where(np.arange(2 * coils - 1) % 2 == 0, 1.0, -1.0)
    names = [f"{prefix}{i}" for i in range(fractions.size)]
    points = {name: start + f * axis + o * normal for name, f, o in zip(names, fractions, offsets)}
    return points, list(zip(names[:-1], names[1:]))
