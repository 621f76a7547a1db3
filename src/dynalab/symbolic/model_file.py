"""Model files: a mechanical or first-order system described as data (TOML), no Python needed.

A model file has one of two forms. The Lagrangian form names the generalized coordinates, the parameters (values and
units), the inputs, and gives the kinetic energy, the potential energy, the
Rayleigh dissipation and the generalized forces as expressions::

    name = "damped_pendulum"
    description = "pendulum with viscous friction and a torque at the pivot"
    kinetic = "m*l^2*dth^2/2"
    potential = "m*g*l*(1 - cos(th))"
    dissipation = "b*dth^2/2"
    x0 = [1.0, 0.0]                 # optional: th, dth

    [coordinates]
    th = { unit = "rad", description = "angle from the downward vertical" }

    [inputs]
    tau = { unit = "N m", default = 0.0 }

    [parameters]
    m = { value = 1.0, unit = "kg", domain = "positive" }
    l = { value = 1.0, unit = "m", domain = "positive" }
    g = { value = 9.81, unit = "m/s^2" }
    b = { value = 0.2, unit = "N m s/rad", domain = "nonnegative" }

    [forces]                         # optional: generalized force on each coordinate
    th = "tau"

The velocity of a coordinate ``th`` is written ``dth`` (the name of its
state). Top-level keys must come before the first ``[table]``, as TOML
wants. A coordinate, input or parameter may also be given in short form:
``th = "rad"`` (its unit), ``m = 1.0`` (a parameter value). The lists
``coordinates = ["x", "y"]`` and ``inputs = ["F"]`` are accepted as well.

The first-order form (circuits, tanks, reactors, epidemics) has a ``[states]``
table instead, each state with its derivative ``d<state>/dt``, and optional
``[outputs]``, named expressions computed after a run (`FirstOrderModel.outputs`);
it is built by `dynalab.symbolic.from_equations`::

    name = "rlc"
    description = "series RLC circuit driven by a voltage"
    x0 = [0.0, 0.0]                  # optional: i, q

    [states]
    i = { unit = "A", derivative = "(v - R*i - q/C)/L", description = "loop current" }
    q = { unit = "C", derivative = "i", description = "capacitor charge" }

    [inputs]
    v = { unit = "V", default = 1.0, description = "source voltage" }

    [parameters]
    R = { value = 10.0, unit = "ohm" }
    L = { value = 0.5, unit = "H" }
    C = { value = 0.01, unit = "F" }

    [outputs]                        # optional; short form: vC = "q/C"
    vC = { unit = "V", expression = "q/C", description = "capacitor voltage" }

Derivatives and outputs may use the states, inputs, parameters and the time
``t``.

Either form may end with a ``[draw]`` table, what the model looks like for
animations (see `dynalab.symbolic.drawing`)::

    [draw]
    points = { pivot = ["0", "0"], bob = ["l*sin(th)", "-l*cos(th)"] }
    links = [["pivot", "bob"]]
    trace = "bob"

Its points are expressions of the states (coordinates and velocities) and the
parameters; the model then has ``geometry(x)``. A file with ``[states]`` and ``kinetic``/``potential``/``[coordinates]``
is refused (one form or the other). A top-level key written after a table
(TOML reads it as a key of that table) is reported as such.

The file is data: each expression is parsed by `ast` and checked against a
whitelist (numbers, ``+ - * / ^ **``, parentheses, the declared names,
``pi``, ``e`` and the functions in `FUNCTIONS`); the sympy expression is then
built from the checked tree node by node (no text is ever evaluated);
anything else (attribute access, ``__import__``, strings, indexing,
lambdas, comments, line breaks...) is refused. Every error names the file,
the line and the key.

Small inputs must not cost much: the file is read up to `MAX_FILE_BYTES`,
at most `MAX_DECLARED` names are declared per table (`MAX_COORDINATES`
coordinates), and an expression is refused before sympy sees it when it is
too long, has too many parts, is nested too deeply, or has a power whose
literal exponent exceeds `MAX_EXPONENT` (``(th + 1)^3000`` would be expanded,
``10^10^10`` computed exactly). Text fields (description, units) are one
line without control characters: they end up in comments of generated code.
"""

from __future__ import annotations

import os
import re

import sympy as sp
from sympy.physics.mechanics import dynamicsymbols

from ..i18n import _, current_language, ngettext
from ..models.base import Parameter
from . import drawing
from .arguments import check_name
from .first_order import FirstOrderModel
from .lagrangian import LagrangianModel, from_lagrangian
from .model_expressions import (CONSTANTS, FUNCTIONS, MAX_DEPTH, MAX_EXPONENT, MAX_EXPRESSION,
                                MAX_NODES, MAX_NUMBER, one_line, parse_expression)
from .model_file_states import MAX_STATES, first_order_model, state_entries
from .model_source import (HEADER, MAX_COORDINATES, MAX_DECLARED, MAX_FILE_BYTES, MAX_TEXT,
                           ModelFileError, Source, draw_error, entries, number, read_draw,
                           string, with_overrides)

try:  # Python 3.11+
    import tomllib as _toml
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as _toml  # type: ignore[no-redef]

__all__ = ["load_model", "parse_model_text", "parse_expression", "ModelFileError", "FUNCTIONS",
           "CONSTANTS", "MAX_EXPRESSION", "MAX_FILE_BYTES", "MAX_DECLARED", "MAX_COORDINATES",
           "MAX_STATES", "MAX_NODES", "MAX_EXPONENT", "MAX_DEPTH", "MAX_NUMBER", "MAX_TEXT",
           "read_model_text"]

_TOP_KEYS = ("name", "description", "coordinates", "states", "parameters", "inputs", "outputs",
             "kinetic", "potential", "dissipation", "forces", "x0", "draw")
#: Keys of a Lagrangian model file only (with [coordinates]).
_LAGRANGIAN_KEYS = ("coordinates", "kinetic", "potential", "dissipation", "forces")
#: Keys of a first-order model file only (with [states]).
_FIRST_ORDER_KEYS = ("states", "outputs")
#: Top-level keys whose value is one line of TOML (not a table), with the type it has:
#: found inside a table they were written after that table's header.
_TOP_VALUE_TYPES = {"name": str, "description": str, "x0": list, "kinetic": str,
                    "potential": str, "dissipation": str, "coordinates": list, "inputs": list}
_DOMAINS = ("real", "positive", "nonnegative")


def parse_model_text(text: str, path: str = "<model file>", **params: float
                     ) -> LagrangianModel | FirstOrderModel:
    """Build a model from the text of a model file.

    Parameters
    ----------
    text : str
        TOML text (see the module docstring for the format).
    path : str, optional
        File name for the messages; its stem is the default model name.
    **params : float
        Parameter overrides.

    Returns
    -------
    LagrangianModel or FirstOrderModel
        The second for a file with a ``[states]`` table.

    Raises
    ------
    ModelFileError
        (a `ValueError`) with the file, line and key of the problem.
    """
    src, data, first_order = _read_toml(text, path)
    name, description = _name_and_description(src, data)
    if first_order:
        coords = []
    else:
        coords = entries(src, data, "coordinates", ("unit", "description"), "unit")
    if not coords and not first_order:
        raise src.error(None, "coordinates", _("declare at least one coordinate")) \
            if "coordinates" in data else ModelFileError(
                _("{path}: no [coordinates] or [states] table: declare the generalized "
                  "coordinates (Lagrangian form) or the states with their derivatives "
                  "(first-order form)").format(path=src.path))
    inputs = entries(src, data, "inputs", ("unit", "description", "default"), "unit")
    param_entries = entries(src, data, "parameters", ("value", "unit", "description", "domain"),
                            "value")
    decl = _Declarations(src, FirstOrderModel if first_order else LagrangianModel)
    q, units = _declare_coordinates(src, coords, decl)
    states = state_entries(src, data) if first_order else []
    for key, _spec in states:
        decl.declare("states", key, sp.Symbol(key, real=True), "state")
    u_syms, u_units, u_default = _declare_inputs(src, inputs, decl)
    pvalues = _declare_parameters(src, param_entries, decl)
    if first_order:
        return first_order_model(src, data, params, name, description, states,
                                 decl.names, decl.declare, u_syms, u_units, u_default, inputs,
                                 pvalues)
    qnames = [str(k) for k, _spec in coords]
    # Translators: an empty list of names (no inputs, no parameters).
    none = _("(none)")
    base_allow = _("coordinates: {coordinates}; velocities: {velocities}; parameters: "
                   "{parameters}").format(coordinates=", ".join(qnames),
                                          velocities=", ".join("d" + k for k in qnames),
                                          parameters=", ".join(k for k, _s in param_entries)
                                          or none)
    input_allow = _("; inputs: {inputs}").format(inputs=", ".join(k for k, _s in inputs) or none)
    T, V, R, forces = _lagrangian_expressions(src, data, decl, qnames, base_allow, input_allow)
    x0 = data.get("x0")
    if x0 is not None:
        if not isinstance(x0, list) or len(x0) != 2 * len(q):
            states = [*qnames, *("d" + k for k in qnames)]
            raise src.error(None, "x0", ngettext("expected {n} number ({states})",
                                                 "expected {n} numbers ({states})", 2 * len(q))
                            .format(n=2 * len(q), states=", ".join(states)))
        x0 = [number(src, None, "x0", v, "x0") for v in x0]
    draw = read_draw(src, data, decl.without_inputs(), base_allow)
    try:
        model = from_lagrangian(
            T - V, q, params=pvalues, inputs=u_syms, forces=forces, dissipation=R, name=name,
            description=description, coordinate_units=units, input_units=u_units, x0=x0,
            u0=u_default or None, draw=draw)
    except drawing.DrawError as exc:
        raise draw_error(src, exc) from None
    except ValueError as exc:
        raise src.error(None, "kinetic", str(exc)) from None
    return with_overrides(src, model, params)


def _read_toml(text, path) -> tuple[Source, dict, bool]:
    """``(source, data, first_order)``: the text within its cap, read as TOML, its top-level
    keys known and of one form (``[states]``: first order; else Lagrangian)."""
    if not isinstance(text, str):
        raise TypeError(_("text: expected the model file's text as str, got {type}")
                        .format(type=type(text).__name__))
    if len(text) > MAX_FILE_BYTES:
        raise ModelFileError(_("{path}: too large ({n} characters, a model file has at most "
                               "{limit} bytes)").format(path=one_line(path), n=len(text),
                                                        limit=MAX_FILE_BYTES))
    path = one_line(path)
    src = Source(text, path)
    try:
        data = _toml.loads(text)
    except _toml.TOMLDecodeError as exc:
        raise ModelFileError(one_line(_("{path}: not valid TOML: {error}")
                                      .format(path=path, error=exc))) from None
    for key in data:
        if key not in _TOP_KEYS:
            raise src.error(None, key, _("unknown key (keys: {keys})")
                            .format(keys=", ".join(_TOP_KEYS)))
    first_order = "states" in data
    _check_misplaced(src, data, first_order)
    if first_order:
        mixed = [k for k in _LAGRANGIAN_KEYS if k in data]
        if mixed:
            raise _top_error(src, data, mixed[0], _(
                "a model file with [states] gives dx/dt of each state; kinetic, potential, "
                "dissipation, [coordinates] and [forces] belong to a Lagrangian model file: "
                "write one form or the other"))
    else:
        stray = [k for k in _FIRST_ORDER_KEYS if k in data]
        if stray:
            raise _top_error(src, data, stray[0], _(
                "[outputs] belong to a first-order model file, one with a [states] table of "
                "derivatives"))
    return src, data, first_order


def _name_and_description(src: Source, data: dict) -> tuple[str, str]:
    """The model's name (default: the file's stem) and its one-line description."""
    stem = os.path.splitext(os.path.basename(src.path))[0]
    name = data.get("name", stem)
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z][A-Za-z0-9_\-]*", name):
        raise src.error(None, "name", _("must be letters, digits, '_' or '-', starting with a "
                                        "letter, got {got!r}").format(got=name))
    description = data["description"] if "description" in data else \
        _("model file {file}").format(file=os.path.basename(src.path))
    string(src, None, "description", description, "description")
    if "\n" in description.strip() or not description.strip():
        raise src.error(None, "description", _("must be one non-empty line"))
    return name, description


class _Declarations:
    """The names a model file declares, each to its sympy object, checked as declared."""

    def __init__(self, src: Source, model_class: type):
        self.src = src
        self.model_class = model_class
        self.names: dict = {}
        self.declared: dict = {}

    def declare(self, table, key, obj, kind, of=None) -> None:
        """Declare `key` of ``[table]`` as `obj`, a `kind` (``"parameter"``; ``"velocity"``
        `of` a coordinate), named so in the messages (`_what`)."""
        src = self.src
        if not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", key):
            # Translators: {what} is "a parameter", "a state", "the velocity of th"...
            raise src.error(table, key, _("{what} names are letters, digits and '_', starting "
                                          "with a letter").format(what=_what(kind, of)))
        if key in self.declared:
            raise src.error(table, key, _("the name {name!r} is already used ({what})")
                            .format(name=key, what=_what(*self.declared[key])))
        if key in FUNCTIONS:
            raise src.error(table, key, _("{name!r} is a function name").format(name=key))
        if key == "t":
            raise src.error(table, key, _("'t' is the time; choose another name"))
        try:
            check_name(key, kind, self.model_class)
        except ValueError as exc:
            raise src.error(table, key, str(exc)) from None
        self.declared[key] = (kind, of)
        self.names[key] = obj

    def without_inputs(self) -> dict:
        """The declared names but the inputs (the scope of energies and drawings)."""
        return {k: v for k, v in self.names.items() if self.declared[k][0] != "input"}


def _what(kind: str, of=None) -> str:
    """A declared name's kind for the messages: "a parameter", "the velocity of th"."""
    if kind == "velocity":
        return _("the velocity of {coordinate}").format(coordinate=of)
    texts = {"state": _("a state"), "coordinate": _("a coordinate"), "input": _("an input"),
             "parameter": _("a parameter"), "output": _("an output")}
    return texts[kind]


def _declare_coordinates(src: Source, coords, decl: _Declarations):
    """``(q, units)``: each coordinate a dynamicsymbol, declared with its velocity."""
    t = dynamicsymbols._t
    q, units = [], []
    for key, spec in coords:
        qi = dynamicsymbols(key)
        decl.declare("coordinates", key, qi, "coordinate")
        decl.declare("coordinates", "d" + key, qi.diff(t), "velocity", key)
        q.append(qi)
        units.append(string(src, "coordinates", key, spec.get("unit", ""), "unit"))
        string(src, "coordinates", key, spec.get("description", ""), "description")
    return q, units


def _declare_inputs(src: Source, inputs, decl: _Declarations):
    """``(symbols, units, defaults)`` of the ``[inputs]``."""
    u_syms, u_units, u_default = [], [], []
    for key, spec in inputs:
        ui = sp.Symbol(key, real=True)
        decl.declare("inputs", key, ui, "input")
        u_syms.append(ui)
        u_units.append(string(src, "inputs", key, spec.get("unit", ""), "unit"))
        string(src, "inputs", key, spec.get("description", ""), "description")
        u_default.append(number(src, "inputs", key, spec.get("default", 0.0), "default"))
    return u_syms, u_units, u_default


def _declare_parameters(src: Source, param_entries, decl: _Declarations) -> dict:
    """``{symbol: Parameter}`` of the ``[parameters]``, each value in its domain."""
    pvalues = {}
    for key, spec in param_entries:
        if "value" not in spec:
            raise src.error("parameters", key, _('give its value, e.g. {{ value = 1.0, unit = '
                                                 '"kg" }}').format())
        domain = spec.get("domain", "real")
        if domain not in _DOMAINS:
            raise src.error("parameters", key, _("domain must be one of {domains}")
                            .format(domains=", ".join(_DOMAINS)))
        sym = sp.Symbol(key, real=True)
        decl.declare("parameters", key, sym, "parameter")
        value = number(src, "parameters", key, spec["value"], "value")
        unit = string(src, "parameters", key, spec.get("unit", ""), "unit")
        text_d = string(src, "parameters", key, spec["description"] if "description" in spec
                        else _("parameter {name}").format(name=key), "description")
        param = Parameter(key, value, unit, text_d, domain)
        _value, problem = param.check(value)
        if problem:
            raise src.error("parameters", key, problem)
        pvalues[sym] = param
    return pvalues


def _lagrangian_expressions(src: Source, data: dict, decl: _Declarations, qnames, base_allow,
                            input_allow):
    """``(T, V, R, forces)``: the energies and dissipation (no inputs, no time) and the
    generalized force of each coordinate (inputs and time allowed)."""
    t = dynamicsymbols._t
    energy_names = decl.without_inputs()

    def expr(table, key, value, allow_inputs):
        scope = dict(decl.names) if allow_inputs else energy_names
        allow = base_allow + (input_allow + "; time: t" if allow_inputs else "")
        if allow_inputs and "t" not in decl.declared:
            scope["t"] = t
        try:
            return parse_expression(value, scope, allow)
        except ValueError as exc:
            raise src.error(table, key, str(exc)) from None

    if "kinetic" not in data:
        raise ModelFileError(_('{path}: no kinetic energy: add kinetic = "..." (before any '
                               '[table])').format(path=src.path))
    T = expr(None, "kinetic", data["kinetic"], False)
    V = expr(None, "potential", data["potential"], False) if "potential" in data else sp.S.Zero
    R = expr(None, "dissipation", data["dissipation"], False) if "dissipation" in data else sp.S.Zero
    forces = [sp.S.Zero] * len(qnames)
    table = data.get("forces", {})
    if not isinstance(table, dict):
        raise src.error(None, "forces", _('expected a table [forces] of coordinate = '
                                          '"expression"'))
    for key, value in table.items():
        if key not in qnames:
            raise src.error("forces", key, _("not a coordinate ({coordinates})")
                            .format(coordinates=", ".join(qnames)))
        forces[qnames.index(key)] = expr("forces", key, value, True)
    return T, V, R, forces


def _top_error(src: Source, data: dict, key: str, message: str) -> ModelFileError:
    """An error at a top-level key, or at its ``[table]`` header line when it is a table."""
    return src.error(key, None, message) if isinstance(data.get(key), dict) \
        else src.error(None, key, message)


def _check_misplaced(src: Source, data: dict, first_order: bool) -> None:
    """A top-level key written after a ``[table]`` line is, for TOML, a key of that table:
    say so instead of "not a coordinate" (``[forces]`` then ``x0 = [...]``)."""
    own = _FIRST_ORDER_KEYS if first_order else _LAGRANGIAN_KEYS
    expected = {k: v for k, v in _TOP_VALUE_TYPES.items()
                if k in own or k not in _LAGRANGIAN_KEYS + _FIRST_ORDER_KEYS}
    first = next((m.group(1).strip().strip("\"'") for m in map(HEADER.match, src.text.splitlines())
                  if m), None)
    for table, value in data.items():
        if not isinstance(value, dict):
            continue
        for key, item in value.items():
            if key in expected and isinstance(item, expected[key]):
                where = f"[{first}]" if first else _("the first [table]")
                raise src.error(table, key, _("{key!r} is a top-level key: move it above {where} "
                                              "(TOML reads a key written after a [table] line "
                                              "as part of that table)")
                                .format(key=key, where=where))


_CACHE: dict = {}


def read_model_text(path) -> str:
    """The text of a model file, read with a size cap and decoded as UTF-8.

    At most ``MAX_FILE_BYTES + 1`` bytes are read, so an endless or huge file
    (``/dev/zero``) is refused at once instead of filling the memory.

    Raises
    ------
    ModelFileError
        The file is larger than `MAX_FILE_BYTES` or not UTF-8 text (the
        message names the file).
    OSError
        The file cannot be read.
    """
    path = os.fspath(path)
    shown = one_line(path)
    with open(path, "rb") as handle:
        data = handle.read(MAX_FILE_BYTES + 1)
    if len(data) > MAX_FILE_BYTES:
        raise ModelFileError(_("{path}: too large (more than {limit} bytes; a model file is a "
                               "page of text)").format(path=shown, limit=MAX_FILE_BYTES))
    try:
        return data.decode("utf-8-sig")  # a byte-order mark (Windows editors) is dropped
    except UnicodeDecodeError as exc:
        raise ModelFileError(_("{path}: not UTF-8 text (byte {position} is 0x{byte:02x}); save "
                               "the model file as UTF-8").format(
                                   path=shown, position=exc.start + 1,
                                   byte=data[exc.start])) from None


def load_model(path, **params: float) -> LagrangianModel | FirstOrderModel:
    """Read a model file and return its model.

    The derivation is done once per file content (later calls with the same
    text only apply the parameter overrides).

    Parameters
    ----------
    path : str or os.PathLike
        The ``.toml`` file.
    **params : float
        Parameter overrides (``--set m=2`` on the command line).

    Returns
    -------
    LagrangianModel or FirstOrderModel
        The second for a file with a ``[states]`` table.

    Raises
    ------
    ModelFileError
        (a `ValueError`) naming the line and key of the problem.
    OSError
        The file cannot be read.
    TypeError
        An unknown parameter override.

    Examples
    --------
    >>> from dynalab.models import get_model
    >>> model = get_model("examples/models/damped_pendulum.toml")  # doctest: +SKIP
    """
    path = os.fspath(path)
    text = read_model_text(path)
    key = (os.path.abspath(path), text, current_language())  # its default texts translated
    cls = _CACHE.get(key)
    if cls is None:
        cls = type(parse_model_text(text, path))
        if len(_CACHE) > 32:
            _CACHE.clear()
        _CACHE[key] = cls
    try:
        return cls(**params)
    except ValueError as exc:
        raise ModelFileError(f"{path}: {exc}") from None
