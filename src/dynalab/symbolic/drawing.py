"""Drawings declared with a derived model: named points as expressions of the state.

A model made by `from_lagrangian`, `from_equations` or a model file may say what it
looks like, as the built-in models do with their ``geometry(x)`` (see
`dynalab.models.geometry`)::

    draw = {"points": {"pivot": [0, 0], "bob": [l*sin(th), -l*cos(th)]},
            "links": [["pivot", "bob"]], "trace": "bob"}

or, in a model file, the same as a ``[draw]`` table::

    [draw]
    points = { pivot = ["0", "0"], bob = ["l*sin(th)", "-l*cos(th)"] }
    links = [["pivot", "bob"]]       # each a chain of two or more points
    joints = ["pivot", "bob"]        # markers (default: every point)
    trace = "bob"                    # the point whose path is drawn
    view = "2d"                      # or [elevation, azimuth] (degrees) for 3-D points

Every point has 2 (x right, y up) or 3 (z up) coordinates, in metres for a mechanism,
as expressions of the states and parameters (no inputs, no time: a drawing is a function
of the state). `read_draw` checks the table's shape, `plain_drawing` puts the expressions
in the generated code's symbols and refuses anything but arithmetic and the functions of
`DRAWABLE` (so an expression handed in from Python is held to the model file's grammar),
`compile_drawing` generates one vectorised function of the state columns through the
printer of `dynalab.symbolic.printing` (our own text, compiled once per model class, run on
NumPy's ufuncs), and `geometry` is the model method that returns a `Geometry` for one state
or for rows of states.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace
from typing import Callable, Mapping

import numpy as np
import sympy as sp

from ..models.geometry import Geometry, finish, state_rows
from ..i18n import _
from . import printing

__all__ = ["DrawSpec", "DrawError", "Drawing", "read_draw", "expression_parser", "plain_drawing",
           "compile_drawing", "geometry", "DRAW_KEYS", "DRAWABLE", "MAX_POINTS", "MAX_LINKS"]

#: Keys of a ``[draw]`` table (and of the ``draw=`` mapping).
DRAW_KEYS = ("points", "links", "joints", "trace", "view")
#: Most points of one drawing.
MAX_POINTS = 200
#: Most links (point pairs, after chains are split) of one drawing.
MAX_LINKS = 1000
#: The functions a drawn coordinate may use (sympy class -> NumPy ufunc of the printed name).
DRAWABLE = {
    sp.sin: ("sin", np.sin), sp.cos: ("cos", np.cos), sp.tan: ("tan", np.tan),
    sp.asin: ("asin", np.arcsin), sp.acos: ("acos", np.arccos), sp.atan: ("atan", np.arctan),
    sp.atan2: ("atan2", np.arctan2), sp.sinh: ("sinh", np.sinh), sp.cosh: ("cosh", np.cosh),
    sp.tanh: ("tanh", np.tanh), sp.exp: ("exp", np.exp), sp.log: ("log", np.log),
    sp.Abs: ("abs", np.abs),
}
#: What the generated code may call: the printer writes ``x**0.5`` as ``sqrt(x)``.
_NAMESPACE = {**{name: fn for name, fn in DRAWABLE.values()}, "sqrt": np.sqrt}
_POINT_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,63}")


class DrawError(ValueError):
    """A ``draw`` table that is not valid; `key` is where (``"points.bob"``, ``"view"``)."""

    def __init__(self, key: str, message: str):
        super().__init__(f"draw: {key}: {message}")
        self.key = key
        self.detail = message


@dataclass(frozen=True)
class DrawSpec:
    """A checked drawing: point names, their coordinates (sympy), links, markers, view.

    Attributes
    ----------
    names : tuple of str
        The points, in declaration order.
    coords : tuple of tuple of sympy.Expr
        ``coords[k]`` are the `dim` coordinates of point ``names[k]`` (m).
    links, joints, trace, view, dim
        As in `dynalab.models.geometry.Geometry`.
    """

    names: tuple
    coords: tuple
    links: tuple = ()
    joints: tuple = ()
    trace: str | None = None
    view: tuple | None = None
    dim: int = 2


def _point_name(key, value) -> str:
    if not isinstance(value, str):
        raise DrawError(key, _("expected a point name in quotes, got {got!r}").format(got=value))
    return value


def _known(key, name, names) -> str:
    if name not in names:
        raise DrawError(key, _("no point {name!r} (points: {points})")
                        .format(name=name, points=", ".join(names)))
    return name


def _read_points(points, parse: Callable) -> tuple[tuple, tuple, int]:
    if not isinstance(points, Mapping) or not points:
        raise DrawError(key="points", message=_(
            'expected a table of named points, e.g. points = {{ pivot = ["0", "0"], '
            'bob = ["l*sin(th)", "-l*cos(th)"] }}').format())
    if len(points) > MAX_POINTS:
        raise DrawError(key="points", message=_("{n} points, at most {limit}")
                        .format(n=len(points), limit=MAX_POINTS))
    names, coords, dim = [], [], None
    for name, value in points.items():
        key = f"points.{name}"
        if not isinstance(name, str) or not _POINT_NAME.fullmatch(name):
            raise DrawError(key="points", message=_(
                "point names are letters, digits and '_', starting with a letter (at most 64), "
                "got {got!r}").format(got=name))
        if isinstance(value, (np.ndarray, sp.MatrixBase)) and (
                len(np.shape(value)) == 1 or 1 in np.shape(value)):
            value = list(np.ravel(np.array(value, dtype=object)))  # a column of sympy
        if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)) \
                or len(value) not in (2, 3):
            raise DrawError(key, _("expected 2 coordinates [x, y] or 3 [x, y, z] (expressions "
                                   "in quotes), got {got!r}").format(got=value)[:200])
        if dim is None:
            dim = len(value)
        elif len(value) != dim:
            raise DrawError(key, _("has {n} coordinates, the first point {first!r} has {dim}: "
                                   "all points are 2-D or all are 3-D")
                            .format(n=len(value), first=names[0], dim=dim))
        row = []
        for axis, item in zip("xyz", value):
            if isinstance(item, bool):
                raise DrawError(f"{key}.{axis}", _("expected an expression, got {got!r}")
                                .format(got=item))
            try:
                row.append(parse(item))
            except ValueError as exc:
                raise DrawError(f"{key}.{axis}", str(exc)) from None
        names.append(name)
        coords.append(tuple(row))
    return tuple(names), tuple(coords), dim


def _read_links(links, names) -> tuple:
    if isinstance(links, (str, bytes)) or not isinstance(links, (list, tuple)):
        raise DrawError(key="links", message=_('expected a list of chains of points, e.g. '
                                               'links = [["pivot", "bob"]]'))
    out = []
    for item in links:
        if isinstance(item, (str, bytes)) or not isinstance(item, (list, tuple)) or len(item) < 2:
            raise DrawError(key="links", message=_(
                'each link is a list of two or more points, e.g. ["pivot", "bob"], '
                'got {got!r}').format(got=item)[:200])
        chain = [_known("links", _point_name("links", end), names) for end in item]
        out.extend(zip(chain[:-1], chain[1:]))
        if len(out) > MAX_LINKS:
            raise DrawError(key="links", message=_("more than {limit} links")
                            .format(limit=MAX_LINKS))
    return tuple(out)


def _read_view(view, dim):
    if view is None:
        return None
    if dim == 2:
        if isinstance(view, str) and view.lower() == "2d":
            return None
        raise DrawError(key="view", message=_('expected "2d" for 2-D points (or no view), '
                                              'got {got!r}').format(got=view)[:200])
    ok = isinstance(view, (list, tuple)) and len(view) == 2 and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) for v in view)
    if not ok:
        raise DrawError(key="view", message=_(
            "expected [elevation, azimuth] in degrees for 3-D points, e.g. [30, -60], "
            "got {got!r}").format(got=view)[:200])
    return float(view[0]), float(view[1])


def read_draw(table, parse: Callable) -> DrawSpec:
    """Check a ``[draw]`` table (or a ``draw=`` mapping) and parse its coordinates.

    Parameters
    ----------
    table : mapping
        ``points`` (required), ``links``, ``joints``, ``trace``, ``view``.
    parse : callable
        ``parse(value) -> sympy.Expr`` for one coordinate; a ValueError it raises is
        reported at that coordinate (``points.bob.y``).

    Returns
    -------
    DrawSpec

    Raises
    ------
    DrawError
        (a ValueError) naming the key and what was expected.
    """
    if isinstance(table, DrawSpec):
        return table
    if not isinstance(table, Mapping):
        raise DrawError(key="draw", message=_("expected a table with points (and links, "
                                              "joints, trace, view)"))
    for key in table:
        if key not in DRAW_KEYS:
            raise DrawError(str(key), _("unknown key (keys: {keys})")
                            .format(keys=", ".join(DRAW_KEYS)))
    if "points" not in table:
        raise DrawError(key="points", message=_(
            'give the points to draw, e.g. points = {{ pivot = ["0", "0"], '
            'bob = ["l*sin(th)", "-l*cos(th)"] }}').format())
    names, coords, dim = _read_points(table["points"], parse)
    links = _read_links(table.get("links", ()), names)
    joints = table.get("joints", names)
    if isinstance(joints, (str, bytes)) or not isinstance(joints, (list, tuple)):
        raise DrawError(key="joints", message=_("expected a list of point names, got {got!r}")
                        .format(got=joints)[:200])
    joints = tuple(_known("joints", _point_name("joints", j), names) for j in joints)
    trace = table.get("trace")
    if trace is not None:
        trace = _known("trace", _point_name("trace", trace), names)
    view = _read_view(table.get("view"), dim)
    return DrawSpec(names, coords, links, joints, trace, view, dim)


def expression_parser(scope: Mapping, allow: str) -> Callable:
    """``parse(value)`` for `read_draw`: text through the model file's checked parser
    (`dynalab.symbolic.model_expressions.parse_expression`, with `scope` and its caps), a number or
    a sympy expression as it is.

    Parameters
    ----------
    scope : mapping
        Name -> sympy object a text may use.
    allow : str
        Those names, for the message on an unknown one.
    """

    def parse(value):
        if isinstance(value, (str, int, float)) and not isinstance(value, bool):
            from .model_expressions import parse_expression

            return parse_expression(value, dict(scope), allow)
        try:
            expr = sp.sympify(value, strict=True)
        except (sp.SympifyError, TypeError, ValueError):
            raise ValueError(_("expected an expression, got {type}")
                             .format(type=type(value).__name__)) from None
        if not isinstance(expr, sp.Expr):
            raise ValueError(_("expected a scalar expression, got {type}")
                             .format(type=type(expr).__name__))
        return expr

    return parse


def _check_drawable(key: str, expr) -> None:
    """Refuse anything but numbers, the given symbols, arithmetic and `DRAWABLE` calls."""
    for node in sp.preorder_traversal(expr):
        if isinstance(node, (sp.Symbol, sp.Add, sp.Mul, sp.Pow)) or node in (sp.pi, sp.E):
            continue
        if node.is_Number:
            if not (node.is_real and node.is_finite):
                raise DrawError(key, _("{expression} is not a finite real expression")
                                .format(expression=expr))
            continue
        if type(node) in DRAWABLE:
            continue
        names = ", ".join(name for name, _fn in DRAWABLE.values())
        raise DrawError(key, _("{part} cannot be drawn: use arithmetic and {functions}, sqrt")
                        .format(part=node, functions=names))


def plain_drawing(spec: DrawSpec, replace_map: dict, allowed: Mapping[str, sp.Symbol],
                  what: str) -> DrawSpec:
    """`spec` in the plain symbols of the generated code; anything else refused by name.

    Parameters
    ----------
    spec : DrawSpec
    replace_map : dict
        Applied first (`xreplace`): the dynamic symbols of the coordinates and their
        velocities to plain symbols.
    allowed : mapping
        Name -> plain symbol: the states and parameters a point may use.
    what : str
        What may be used, for the message (``"states th, dth; parameters l"``).
    """
    coords = []
    for name, row in zip(spec.names, spec.coords):
        out = []
        for axis, expr in zip("xyz", row):
            key = f"points.{name}.{axis}"
            expr = sp.sympify(expr, strict=True).xreplace(replace_map)
            for fn in expr.atoms(sp.Derivative, sp.core.function.AppliedUndef):
                raise DrawError(key, _("{function} is not a state ({allowed})")
                                .format(function=fn, allowed=what))
            mapping = {}
            for s in expr.free_symbols:
                target = allowed.get(s.name)
                if target is None:
                    raise DrawError(key, _("{name!r} cannot be drawn: points are functions of "
                                           "the state ({allowed})").format(name=s.name,
                                                                           allowed=what))
                mapping[s] = target
            expr = expr.xreplace(mapping)
            _check_drawable(key, expr)
            out.append(expr)
        coords.append(tuple(out))
    return replace(spec, coords=tuple(coords))


class Drawing:
    """A model's drawing, compiled once per model class.

    Attributes
    ----------
    spec : DrawSpec
        The points in plain symbols, links, joints, trace, view.
    source : str
        The generated Python source (``make(*params) -> points(*state_columns)``).
    """

    def __init__(self, spec: DrawSpec, source: str, make: Callable):
        self.spec = spec
        self.source = source
        self.make = make

    def geometry(self, model, x) -> Geometry:
        """The `Geometry` of `model` (an instance of the drawn class) at state(s) `x`."""
        rows, single = state_rows(model, x)
        spec, n = self.spec, rows.shape[0]
        with np.errstate(all="ignore"):  # log(-1) is a point not drawn (nan), not a warning
            flat = model.__dict__["_gen_points"](*rows.T)
        cols = [np.broadcast_to(np.asarray(v, dtype=float), (n,)) for v in flat]
        d = spec.dim
        points = {name: np.stack(cols[k * d:(k + 1) * d], axis=1)
                  for k, name in enumerate(spec.names)}
        return finish(single, points, links=spec.links, joints=spec.joints, trace=spec.trace,
                      dim=d, view=spec.view)


def _global_names(code) -> set:
    names, stack = set(), [code]
    while stack:
        c = stack.pop()
        names |= set(c.co_names)
        stack += [k for k in c.co_consts if hasattr(k, "co_names")]
    return names


def compile_drawing(spec: DrawSpec, states, params, title: str = "model") -> Drawing:
    """Generate and compile the points of `spec` (plain symbols) as one NumPy function.

    The generated factory ``make(*param_values)`` computes the parameter-only parts once
    and returns ``points(*state_columns)``, the flat tuple of every point's coordinates
    (numbers or arrays of the columns' length), shared subexpressions by `sympy.cse`.

    Parameters
    ----------
    spec : DrawSpec
        Checked by `plain_drawing`.
    states, params : sequence of sympy.Symbol
        The model's states and parameters, in order.
    title : str
        The model's name, for the header comment.
    """
    rename, changes, known = printing.rename_unsafe(
        {"params": tuple(params), "x": tuple(states)}, sp.Symbol("t"), _("states, parameters"))
    flat = [printing.checked_expression("draw", e, known, rename)
            for row in spec.coords for e in row]
    consts = printing.Constants(changes["params"])
    assignments, reduced = printing.cse_assignments(flat, consts, "_s")
    codes = [printing.code(e) for e in reduced]
    comment = printing.python_comment_text(title)
    head = [f"# Generated by dynalab.symbolic: the drawing of {comment}; do not edit.",
            f"def make({', '.join(p.name for p in changes['params'])}):"]
    head += [f"    {sym.name} = {printing.code(value)}" for sym, value in consts.lines]
    body = [f"    def _points({', '.join(s.name for s in changes['x'])}):",
            '        """Every coordinate of every point (generated)."""']
    body += ["        " + line for line in printing.assignment_lines(assignments)]
    body += [f"        return {printing.tuple_code(codes)}", "    return _points", ""]
    source = "\n".join(head + body)
    code = compile(source, f"<dynalab drawing: {comment}>", "exec")
    unknown = _global_names(code) - set(_NAMESPACE) - {"make"}
    if unknown:  # a printer gap, never user text: the expressions were checked
        raise ValueError(f"draw: cannot generate {', '.join(sorted(unknown))}")  # i18n: not translated (a printer gap)
    namespace = dict(_NAMESPACE)
    exec(code, namespace)  # our own generated text, checked above
    return Drawing(spec, source, namespace["make"])


def geometry(self, x) -> Geometry:
    """The model's drawing at state(s) `x`: the points declared with it (``draw=``).

    Parameters
    ----------
    x : array_like, shape (n_states,) or (n, n_states)
        One state or rows of states.

    Returns
    -------
    Geometry
        Each point of shape ``(dim,)``, or ``(n, dim)`` for rows (m for a mechanism).
    """
    return type(self)._drawing.geometry(self, x)
