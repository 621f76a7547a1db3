"""Export a model and a scenario to GNU Octave / MATLAB ``.m`` files.

`export_m` writes two readable, commented files in the shape of the source
paper's annex:

* ``<name>_rhs.m``: a function ``dx = <name>_rhs(t, x)`` holding the model's
  parameters (with units), the input ``u(t, x)`` and the equations (for the
  mechanical models the matrices ``M(q)``, ``C(q, dq)``, the gravity and
  friction forces, solved with Octave's backslash), returning ``dx/dt``;
* ``<name>_run.m``: a script with the initial state, the time span, the
  ``odeset`` options, the ``ode45`` (or ``ode23``) call, a plot laid out as
  dynalab draws it, and ``<name>_octave.csv`` written next to it: a header
  ``t,<state names>`` and one row per output time at full precision
  (``%.17g``).

Both files use only syntax that GNU Octave and MATLAB share (``%`` comments,
``fprintf``, ``~=``, ``end``), so they run unchanged in either.

No text becomes code: whatever a user typed or a model file holds reaches the
files only through a printer that can emit nothing but the token it means.
Names pass `octave_name` (an ASCII identifier, no keyword), numbers
`octave_number` (printed from floats), free text (descriptions, units, the
input expression shown in a comment) `octave_comment_text` (one line: control
characters and line separators become spaces, no block-comment marker) and
`octave_string` (the same, in quotes, ``'`` doubled). The finished files are
checked once more for any line-breaking character before they are written.

The Octave form of each built-in model is written by hand in this module
(table `GENERATORS`, keyed by model class) from the model's documented
equations, with the parameter values of the model instance. Inputs export
when they are constant vectors, the signals of `dynalab.signals` or an
input expression (the text typed after ``--u``); a Python function cannot be
translated and is refused with a message, as is a model class that has no
Octave form here.

A model derived by `dynalab.symbolic.from_lagrangian` (also from a TOML model
file, `dynalab.symbolic.load_model`) exports from its sympy derivation: the
mass matrix ``M(q)`` and the forcing ``F(q, dq, u, t)`` are printed with
sympy's Octave printer (common subexpressions named ``w1, w2, ...``), the
states and inputs are bound by name, and ``dx = [dq; M \\ F]``. A first-order
model (`dynalab.symbolic.from_equations`, a model file with ``[states]``) exports
its derivatives the same way, one statement ``dx(k) = ...`` per state.

Examples
--------
>>> from dynalab.models import Scara
>>> files = export_m(Scara(), "octave_scara", tspan=(0, 10))   # doctest: +SKIP
>>> files.run                                                   # doctest: +SKIP
'octave_scara/scara_run.m'
"""

from __future__ import annotations

import ast
import math
import os
import re
import textwrap
import unicodedata
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from . import signals as _signals
from ._text import count
from .models import (CartPole, DCMotor, DoublePendulum, DrivenPendulum, Duffing, FurutaPendulum,
                     Lorenz, MassSpringDamper, Model, Scara, VanDerPol)
from .solvers.step_control import ABSTOL_DEFAULT, RELTOL_DEFAULT

__all__ = ["export_m", "ExportError", "ExportedFiles", "GENERATORS", "EXPORT_SOLVERS",
           "octave_input", "octave_number", "octave_name", "octave_comment_text", "octave_string"]

#: Solvers with an Octave/MATLAB counterpart that takes the same steps.
EXPORT_SOLVERS = ("ode45", "ode23")

#: Options the run script passes to ``odeset`` (others cannot be written as data).
_EXPORT_OPTIONS = ("RelTol", "AbsTol", "NormControl", "InitialStep", "MaxStep", "Refine",
                   "NonNegative")

#: Default tolerances of dynalab, GNU Octave and MATLAB alike.
DEFAULT_TOLERANCES = {"RelTol": RELTOL_DEFAULT, "AbsTol": ABSTOL_DEFAULT}


class ExportError(ValueError):
    """The model, its input or an option cannot be written as Octave code."""


@dataclass(frozen=True)
class ExportedFiles:
    """Paths written by `export_m`.

    Attributes
    ----------
    rhs : str
        ``<name>_rhs.m``, the model function.
    run : str
        ``<name>_run.m``, the script to run.
    csv : str
        ``<name>_octave.csv``, written by the script when it runs.
    name : str
        The stem used in the file and function names.
    """

    rhs: str
    run: str
    csv: str
    name: str


# ----------------------------------------------------------------------------- literals


def octave_number(value: float) -> str:
    """Format a float as an Octave/MATLAB literal that reads back as the same double.

    Examples
    --------
    >>> octave_number(15.0), octave_number(0.1 * 3), octave_number(-1e-6)
    ('15', '0.30000000000000004', '-1e-06')
    """
    x = float(value)
    if math.isnan(x):
        return "NaN"
    if math.isinf(x):
        return "Inf" if x > 0 else "-Inf"
    if x == int(x) and abs(x) < 1e15:
        return str(int(x)) if x != 0 or math.copysign(1.0, x) > 0 else "-0"
    return repr(x)


def _vector(values: Sequence[float], column: bool = True) -> str:
    sep = "; " if column else " "
    return "[" + sep.join(octave_number(v) for v in values) + "]"


#: Unicode categories that never reach a generated line: control characters (``\n``,
#: ``\r``, U+0085...), format characters, line and paragraph separators (U+2028,
#: U+2029), surrogates. Each could end a comment or a string, or not encode.
_UNSAFE_CATEGORIES = frozenset({"Cc", "Cf", "Zl", "Zp", "Cs"})

#: Octave/MATLAB identifiers (MATLAB's length limit is 63).
_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,62}")


def _one_line(text: Any) -> str:
    """`text` with every unsafe character (see `_UNSAFE_CATEGORIES`) replaced by a space."""
    text = str(text)
    return "".join(" " if unicodedata.category(ch) in _UNSAFE_CATEGORIES else ch for ch in text)


def octave_comment_text(text: Any) -> str:
    r"""`text` made safe to follow ``%`` on one line of an Octave/MATLAB file.

    Line breaks (``\n``, ``\r``, U+0085, U+2028...), other control and format
    characters become spaces, so nothing can end the comment; the block-comment
    markers ``%{ %} #{ #}`` get a space inside, so no line can open or close one.

    Examples
    --------
    >>> octave_comment_text("kg\nsystem('touch x'); %{")
    "kg system('touch x'); % {"
    """
    text = _one_line(text)
    for marker in ("%{", "%}", "#{", "#}"):
        text = text.replace(marker, marker[0] + " " + marker[1])
    return text


def octave_string(text: Any) -> str:
    r"""`text` as a single-quoted Octave/MATLAB string literal on one line (``'`` doubled).

    Examples
    --------
    >>> octave_string("it's\r%")
    "'it''s %'"
    """
    return "'" + _one_line(text).replace("'", "''") + "'"


_quote = octave_string


def octave_name(name: Any, what: str = "name") -> str:
    """`name` when it is an Octave/MATLAB variable name, else `ExportError`.

    An ASCII letter, then letters, digits or ``_`` (63 at most), and no keyword.
    """
    if not isinstance(name, str) or not _NAME.fullmatch(name) or name in _OCTAVE_KEYWORDS:
        raise ExportError(f"{what} {_one_line(name)!r} is not an Octave identifier (ASCII "
                          "letters, digits and '_', starting with a letter, no keyword)")
    return name


def _check_generated(text: str, file: str) -> None:
    """The last line of defence: no character of a generated file may break a line."""
    for number, line in enumerate(text.split("\n"), start=1):
        for ch in line:
            if unicodedata.category(ch) in _UNSAFE_CATEGORIES:
                raise ExportError(f"{file}, line {number}: unexpected character U+{ord(ch):04X} "
                                  "(a dynalab bug: please report it)")


def _atom(value: float) -> str:
    """A number usable inside an expression (negative numbers in parentheses)."""
    text = octave_number(value)
    return f"({text})" if text.startswith("-") else text


# ----------------------------------------------------------------------------- inputs


_DIRECT_FUNCTIONS = {"sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh",
                     "tanh", "exp", "log", "log10", "sqrt", "abs", "sign", "floor", "ceil",
                     "mod"}
_OPS = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Pow: "^"}
_CMPS = {ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">=", ast.Eq: "==", ast.NotEq: "~="}


def _expression_to_octave(node: ast.AST, state_names: Sequence[str]) -> str:
    """Translate a checked input-expression tree (see `dynalab.expressions`) to Octave.

    Every operation is parenthesized, so Python's precedence and associativity
    (``a^b^c`` is ``a^(b^c)``, ``-2^2`` is -4) are kept in Octave, whose ``^`` is
    left-associative.
    """
    def emit(n: ast.AST) -> str:
        if isinstance(n, ast.Constant):
            return _atom(float(n.value))
        if isinstance(n, ast.Name):
            if n.id == "t":
                return "t"
            if n.id in state_names:
                return f"x({list(state_names).index(n.id) + 1})"
            if n.id == "pi":
                return "pi"
            if n.id == "e":
                return "exp(1)"
        if isinstance(n, ast.BinOp) and type(n.op) in _OPS:
            return f"({emit(n.left)} {_OPS[type(n.op)]} {emit(n.right)})"
        if isinstance(n, ast.UnaryOp) and isinstance(n.op, (ast.USub, ast.UAdd)):
            return f"(-{emit(n.operand)})" if isinstance(n.op, ast.USub) else emit(n.operand)
        if isinstance(n, ast.Compare):
            terms, left = [], emit(n.left)
            for op, right_node in zip(n.ops, n.comparators):
                right = emit(right_node)
                terms.append(f"({left} {_CMPS[type(op)]} {right})")
                left = right
            return "double(" + " & ".join(terms) + ")"
        if isinstance(n, ast.Call) and isinstance(n.func, ast.Name):
            name, args = n.func.id, [emit(a) for a in n.args]
            if name in _DIRECT_FUNCTIONS:
                return f"{name}({', '.join(args)})"
            if name in ("min", "max"):
                out = args[0]
                for a in args[1:]:
                    out = f"{name}({out}, {a})"
                return out
            if name in ("heaviside", "step"):
                return f"double({args[0]} >= 0)"
            if name in ("sat", "clip"):
                return f"min(max({args[0]}, {args[1]}), {args[2]})"
        raise ExportError(f"cannot translate {ast.dump(n)[:40]} to Octave")

    return emit(node)


def _expression_input(text: str, model: Model) -> tuple[list[str], str]:
    from . import expressions

    try:
        expressions.compile_input(text, model.input_names, model.state_names)  # validates
        tree = expressions._parse(text)  # the same parse, with MATLAB spellings read
    except ValueError as exc:
        raise ExportError(str(exc)) from None
    body = tree.body
    nodes = list(body.elts) if isinstance(body, ast.Tuple) else [body]
    items = [_expression_to_octave(n, model.state_names) for n in nodes]
    return [f"u = [{'; '.join(items)}];"], f"the expression u = [{octave_comment_text(text.strip())}]"


def _channel(value: np.ndarray, j: int) -> float:
    return float(value[j] if value.size > 1 else value[0])


def _signal_input(sig: _signals.Signal, n: int) -> tuple[list[str], str]:
    """Octave statements assigning the column ``u`` for a dynalab signal."""
    kind = type(sig).__name__
    if kind == "Constant":
        return [f"u = {_vector(sig.value)};"], "constant"

    def plus_offset(off: float, term: str) -> str:
        return term if off == 0 else f"{_atom(off)} + {term}"

    if kind == "Step":
        items = [plus_offset(_channel(sig.offset, j),
                             f"{_atom(_channel(sig.amplitude, j))}*(t >= {_atom(sig.t0)})")
                 for j in range(n)]
        return [f"u = [{'; '.join(items)}];"], f"a step at t = {sig.t0:g} s"
    if kind == "Pulse":
        start = "t" if sig.t0 == 0 else f"t - {_atom(sig.t0)}"
        lines = [f"tp = {start};  % time since the (first) pulse started (s)"]
        if sig.period is not None:
            lines.append(f"if tp >= 0, tp = mod(tp, {octave_number(sig.period)}); end"
                         "  % a pulse train: time since the last pulse started")
        lines.append(f"on = (tp >= 0) && (tp < {octave_number(sig.width)});"
                     "  % 1 during the pulse, else 0")
        items = [plus_offset(_channel(sig.offset, j), f"{_atom(_channel(sig.amplitude, j))}*on")
                 for j in range(n)]
        lines.append(f"u = [{'; '.join(items)}];")
        what = f"a pulse of {sig.width:g} s from t = {sig.t0:g} s"
        return lines, what + (f", every {sig.period:g} s" if sig.period is not None else "")
    if kind == "Ramp":
        items = [plus_offset(_channel(sig.offset, j),
                             f"{_atom(_channel(sig.slope, j))}*max(t - {_atom(sig.t0)}, 0)")
                 for j in range(n)]
        return [f"u = [{'; '.join(items)}];"], f"a ramp from t = {sig.t0:g} s"
    if kind == "Sine":
        items = []
        for j in range(n):
            # dynalab evaluates amplitude*sin(omega*t + phase), omega = 2*pi*frequency
            omega, phase = _channel(sig._omega, j), _channel(sig.phase, j)
            arg = f"{_atom(omega)}*t" + (f" + {_atom(phase)}" if phase != 0 else "")
            items.append(plus_offset(_channel(sig.offset, j),
                                     f"{_atom(_channel(sig.amplitude, j))}*sin({arg})"))
        freq = ", ".join(f"{f:g}" for f in sig.frequency)
        return [f"u = [{'; '.join(items)}];  % omega = 2*pi*frequency (rad/s)"], \
            f"a sine of {freq} Hz"
    if kind == "Chirp":
        f0, f1, t1 = sig.f0, sig.f1, sig.t1
        if sig.method == "linear":
            phi = f"2*pi*({_atom(f0)}*t + 0.5*{_atom(f1 - f0)}*t*t/{_atom(t1)})"
        elif f0 == f1:
            phi = f"2*pi*{_atom(f0)}*t"
        else:
            r = f1 / f0
            coef = 2.0 * math.pi * f0 * t1 / math.log(r)
            phi = f"{_atom(coef)}*({_atom(r)}^(t/{_atom(t1)}) - 1)"
        lines = [f"phi = {phi};  % 2*pi times the integral of the frequency (rad)"]
        items = []
        for j in range(n):
            phase = _channel(sig.phase, j)
            arg = "phi" + (f" + {_atom(phase)}" if phase != 0 else "")
            items.append(plus_offset(_channel(sig.offset, j),
                                     f"{_atom(_channel(sig.amplitude, j))}*sin({arg})"))
        lines.append(f"u = [{'; '.join(items)}];")
        return lines, f"a {sig.method} chirp from {f0:g} Hz to {f1:g} Hz at t = {t1:g} s"
    if kind == "Sampled":
        times = "[" + " ".join(octave_number(v) for v in sig.times) + "]"
        rows = "; ".join(" ".join(octave_number(v) for v in row) for row in sig.values)
        method = "'previous'" if sig.hold else "'linear'"
        lines = [f"ts = {times};  % sample times (s)",
                 f"us = [{rows}];  % one row per sample time",
                 "tc = min(max(t, ts(1)), ts(end));  % the first/last sample holds outside",
                 f"u = interp1(ts, us, tc, {method}).';"]
        if sig.values.shape[0] == 1:
            lines[-1] = "u = us(1, :).';"
        return lines, "sampled values, " + ("held" if sig.hold else "linearly interpolated")
    raise ExportError(f"cannot export the input signal {kind}: it has no Octave form")


def octave_input(model: Model, u: Any = None) -> tuple[list[str], str]:
    """Octave statements that set the column vector ``u`` of `model`'s inputs.

    Parameters
    ----------
    model : Model
    u : None, array_like, Signal or str, optional
        The input as `dynalab.simulate.simulate` takes it (None: the model's
        default), or an input expression of ``t`` and the state names, as typed
        after ``--u``, e.g. ``"0.02*sin(2*pi*t)"``.

    Returns
    -------
    lines : list of str
        Statements using ``t`` and ``x``; empty for a model without inputs.
    description : str
        What the input is, in a few words, for the comments.

    Raises
    ------
    ExportError
        A Python function, or an input of the wrong size.
    """
    n = model.n_inputs
    if u is None:
        u = model.default_u
    if isinstance(u, str):
        return _expression_input(u, model)
    if n == 0:
        if u is None or np.size(u) == 0:
            return [], "none"
        raise ExportError(f"{model.name} has no inputs, got u = {u!r}")
    if hasattr(u, "text") and callable(u):  # made by dynalab.expressions.compile_input
        return _expression_input(u.text, model)
    if isinstance(u, _signals.Signal):
        if u.size not in (1, n) or (u.size == 1 and n != 1):
            raise ExportError(f"the input signal has {u.size} channels, {model.name} has {n} inputs")
        return _signal_input(u, n)
    if callable(u):
        raise ExportError("a Python function input cannot be exported to Octave; use numbers, "
                          "a dynalab signal or an input expression such as '0.02*sin(2*pi*t)'")
    try:
        value = np.array(u, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ExportError(f"cannot export the input {u!r}") from None
    if value.size != n:
        raise ExportError(f"u needs {count(n, 'value')} ({', '.join(model.input_names)}), got {value.size}")
    if not np.all(np.isfinite(value)):
        raise ExportError(f"u must be finite, got {u!r}")
    return [f"u = {_vector(value)};"], "constant"


# ----------------------------------------------------------------------------- models
#
# Each generator returns the Octave statements of a model's equations, after the
# parameters (one variable per parameter, named as in dynalab) and the input ``u``
# are set. The statements use ``t``, ``x``, ``u`` and must assign the column ``dx``.
# Mechanical models use ``q``, ``dq``, the mass matrix ``M``, the Coriolis matrix
# ``C``, the potential forces ``G``, the friction ``Fr`` and the generalized forces
# ``tau`` (names chosen not to clash with any parameter name).


def _mechanical(n: int, body: list[str], tau: str = "u", comment: str = "") -> list[str]:
    first, second = f"q = x(1:{n});", f"dq = x({n + 1}:{2 * n});"
    width = max(len(first), len(second))
    head = [f"{first:<{width}}  % generalized coordinates",
            f"{second:<{width}}  % their velocities", ""]
    tail = ["",
            f"% Generalized forces of the inputs{comment}",
            f"tau = {tau};",
            "",
            "% M(q) ddq + C(q, dq) dq + G(q) + Fr(dq) = tau, solved for ddq with backslash",
            "ddq = M \\ (tau - C*dq - G - Fr);",
            "dx = [dq; ddq];"]
    return head + body + tail


def _scara_terms(model: Scara) -> list[str]:
    return [
        "% Mass matrix M(q) (paper eq. 2, symmetric)",
        "M11 = I1 + I2 + I3 + I4 + m1*lc1^2 + m2*l1^2 + m2*(lc2^2 + 2*l1*lc2*cos(q(2))) ...",
        "      + (m3 + m4)*(l1^2 + l2^2 + 2*l1*l2*cos(q(2)));",
        "M12 = I2 + I3 + I4 + m2*(lc2^2 + l1*lc2*cos(q(2))) + (m3 + m4)*(l2^2 + l1*l2*cos(q(2)));",
        "M22 = I2 + I3 + I4 + m2*lc2^2 + (m3 + m4)*l2^2;",
        "M33 = I3 + I4;",
        "M = [M11, M12, M33, 0;",
        "     M12, M22, M33, 0;",
        "     M33, M33, M33, 0;",
        "     0,   0,   0,   m4];",
        "",
        "% Coriolis and centrifugal matrix C(q, dq) (Christoffel symbols)",
        "h = (m2*lc2 + (m3 + m4)*l2)*l1*sin(q(2));",
        "C = [-h*dq(2), -h*(dq(1) + dq(2)), 0, 0;",
        "     h*dq(1),  0,                  0, 0;",
        "     0,        0,                  0, 0;",
        "     0,        0,                  0, 0];",
        "",
        "% Gravity acts on the vertical joint q4 only; viscous friction B dq",
        "G = [0; 0; 0; m4*g];",
        "Fr = [B1; B2; B3; B4].*dq;",
    ]


def _scara(model: Scara) -> list[str]:
    return _mechanical(4, _scara_terms(model), tau="u",
                       comment=": the joint torques and force themselves")


def _furuta_terms(model: FurutaPendulum) -> list[str]:
    k = ("m1*l1^2 + I1;  % full=True: with the pendulum inertia about its other axes"
         if model.full else "m1*l1^2;  % the paper's model (full=False)")
    return [
        "s = sin(q(2));",
        "c = cos(q(2));",
        f"k = {k}",
        "",
        "% Mass matrix M(q) (paper eqs. 8-9)",
        "M = [I0 + L0^2*m1 + k*s^2, L0*l1*m1*c;",
        "     L0*l1*m1*c,           I1 + l1^2*m1];",
        "",
        "% Coriolis and centrifugal matrix C(q, dq) (Christoffel symbols)",
        "C = [k*s*c*dq(2),  k*s*c*dq(1) - L0*l1*m1*s*dq(2);",
        "     -k*s*c*dq(1), 0];",
        "",
        "% Gravity (th1 = 0 upright) and viscous friction",
        "G = [0; -m1*g*l1*s];",
        "Fr = [b0*dq(1); b1*dq(2)];",
    ]


def _furuta(model: FurutaPendulum) -> list[str]:
    return _mechanical(2, _furuta_terms(model), tau="[u(1); 0]",
                       comment=": the motor torque acts on the arm")


def _pendulum(model: DrivenPendulum) -> list[str]:
    return [
        "th = x(1);   % angle from the downward vertical (rad)",
        "dth = x(2);  % angular velocity (rad/s)",
        "",
        "% m l^2 ddth + b dth + m g l sin(th) = tau",
        "ddth = (u(1) - b*dth - m*g*l*sin(th)) / (m*l^2);",
        "dx = [dth; ddth];",
    ]


def _double_pendulum_terms(model: DoublePendulum) -> list[str]:
    return [
        "d = q(1) - q(2);",
        "",
        "% Mass matrix M(q)",
        "M = [(m1 + m2)*l1^2,    m2*l1*l2*cos(d);",
        "     m2*l1*l2*cos(d),   m2*l2^2];",
        "",
        "% Coriolis and centrifugal matrix C(q, dq) (Christoffel symbols)",
        "C = m2*l1*l2*sin(d)*[0, dq(2); -dq(1), 0];",
        "",
        "% Gravity, and viscous friction at the pivot and at the elbow (relative angle)",
        "G = [(m1 + m2)*g*l1*sin(q(1)); m2*g*l2*sin(q(2))];",
        "w = b2*(dq(2) - dq(1));",
        "Fr = [b1*dq(1) - w; w];",
    ]


def _double_pendulum(model: DoublePendulum) -> list[str]:
    return _mechanical(2, _double_pendulum_terms(model), tau="[u(1) - u(2); u(2)]",
                       comment=": tau2 acts on rod 2, its reaction on rod 1")


def _cartpole_terms(model: CartPole) -> list[str]:
    return [
        "% Mass matrix M(q)",
        "M = [mc + mp,           mp*l*cos(q(2));",
        "     mp*l*cos(q(2)),    J + mp*l^2];",
        "",
        "% Coriolis and centrifugal matrix C(q, dq)",
        "C = [0, -mp*l*sin(q(2))*dq(2);",
        "     0, 0];",
        "",
        "% Gravity (th = 0 upright) and viscous friction",
        "G = [0; -mp*g*l*sin(q(2))];",
        "Fr = [bc*dq(1); bp*dq(2)];",
    ]


def _cartpole(model: CartPole) -> list[str]:
    return _mechanical(2, _cartpole_terms(model), tau="[u(1); 0]",
                       comment=": the force acts on the cart")


def _mass_spring_damper(model: MassSpringDamper) -> list[str]:
    return [
        "% x(1): displacement (m), x(2): velocity (m/s)",
        "% m ddx + c dx + k x = F",
        "dx = [x(2); (u(1) - c*x(2) - k*x(1)) / m];",
    ]


def _duffing(model: Duffing) -> list[str]:
    return [
        "% x(1): position (m), x(2): velocity (m/s)",
        "% ddx + delta dx + alpha x + beta x^3 = F",
        "dx = [x(2); u(1) - delta*x(2) - alpha*x(1) - beta*x(1)^3];",
    ]


def _vanderpol(model: VanDerPol) -> list[str]:
    return [
        "% x(1): x, x(2): y = dx/dt (dimensionless)",
        "% ddx - mu (1 - x^2) dx + x = 0",
        "dx = [x(2); mu*(1 - x(1)*x(1))*x(2) - x(1)];",
    ]


def _lorenz(model: Lorenz) -> list[str]:
    return [
        "% x(1), x(2), x(3): the states x, y, z (dimensionless)",
        "dx = [sigma*(x(2) - x(1));",
        "      x(1)*(rho - x(3)) - x(2);",
        "      x(1)*x(2) - beta*x(3)];",
    ]


def _dc_motor(model: DCMotor) -> list[str]:
    return [
        "w = x(2);    % speed (rad/s)",
        "ia = x(3);   % armature current (A)",
        "V = u(1);    % armature voltage (V)",
        "tl = u(2);   % load torque (N m)",
        "",
        "% dth/dt = w;  J dw/dt = K i - b w - tau_load;  L di/dt = V - R i - K w",
        "dx = [w; (K*ia - b*w - tl) / J; (V - R*ia - K*w) / L];",
    ]


#: The mechanical models' terms M, C, G, Fr as Octave statements of ``q``, ``dq`` and the
#: parameters (the bodies `_mechanical` wraps), by model class: the controllers of
#: `dynalab.export_control` that need the model (gravity compensation, computed torque).
MECHANICAL_TERMS: dict[type, Callable[[Any], list[str]]] = {
    Scara: _scara_terms, FurutaPendulum: _furuta_terms, DoublePendulum: _double_pendulum_terms,
    CartPole: _cartpole_terms,
}

#: Octave code generators of the built-in models, by model class.
GENERATORS: dict[type, Callable[[Any], list[str]]] = {
    Scara: _scara, FurutaPendulum: _furuta, DrivenPendulum: _pendulum,
    DoublePendulum: _double_pendulum, CartPole: _cartpole,
    MassSpringDamper: _mass_spring_damper, Duffing: _duffing, VanDerPol: _vanderpol,
    Lorenz: _lorenz, DCMotor: _dc_motor,
}


# ----------------------------------------------------------------------------- Lagrangian models
#
# A model made by `dynalab.symbolic.from_lagrangian` (or read from a TOML model file)
# keeps its sympy derivation M(q) ddq = F(q, dq, u, t). Its Octave form is printed from
# those expressions with sympy's Octave printer: the states and inputs are bound by
# name, common subexpressions become w1, w2, ..., and ddq = M \ F.

#: Words of the Octave and MATLAB languages, never usable as variable names.
_OCTAVE_KEYWORDS = frozenset("""
    break case catch classdef continue do else elseif end end_try_catch end_unwind_protect
    endclassdef endenumeration endevents endfor endfunction endif endmethods endparfor
    endproperties endspmd endswitch endwhile enumeration events for function global if
    methods otherwise parfor persistent properties return spmd switch try until
    unwind_protect unwind_protect_cleanup while""".split())

#: Built-in names the exported code may use; a model symbol of these names is renamed.
_OCTAVE_BUILTINS = frozenset("""
    pi e i j Inf inf NaN nan eps true false double sin cos tan asin acos atan atan2 sinh cosh
    tanh asinh acosh atanh exp log sqrt abs sign floor ceil mod min max interp1 zeros""".split())

#: The arguments of the rhs function and its result: a model symbol of these names is renamed.
_FIXED_NAMES = frozenset({"t", "x", "u", "dx"})

#: sympy functions whose Octave spelling (by sympy's printer) is core MATLAB too.
_SYMPY_FUNCTIONS = frozenset({
    "sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh", "asinh",
    "acosh", "atanh", "exp", "log", "Abs", "sign", "floor", "ceiling", "Max", "Min", "Mod",
    "Heaviside", "Piecewise"})

_IDENTIFIER = r"[A-Za-z][A-Za-z0-9_]{0,62}"


def _is_lagrangian(model: Model) -> bool:
    """True for a model made by `dynalab.symbolic.from_lagrangian` (sympy not imported here)."""
    import sys

    module = sys.modules.get("dynalab.symbolic.lagrangian")
    return (module is not None and isinstance(model, module.LagrangianModel)
            and "derivation" in type(model).__dict__)  # a further subclass may change rhs


def _octave_printer():
    """sympy's Octave printer, with the few spellings MATLAB does not share replaced."""
    from sympy.printing.octave import OctaveCodePrinter

    class Printer(OctaveCodePrinter):
        def _print_Relational(self, expr):  # ~= (MATLAB), not != (Octave only)
            op = {"!=": "~=", "==": "=="}.get(expr.rel_op, expr.rel_op)
            return f"{self.parenthesize(expr.lhs, 40)} {op} {self.parenthesize(expr.rhs, 40)}"

        def _print_Heaviside(self, expr):  # heaviside() is not core MATLAB/Octave
            arg = self._print(expr.args[0])
            h0 = expr.args[1] if len(expr.args) > 1 else 0.5
            return f"(double({arg} > 0) + {self._print(h0)}*double({arg} == 0))"

    return Printer({"precision": 17, "human": True})


def _octave_expression(printer, expr) -> str:
    """One scalar expression in Octave; scalar operators (``*``, ``/``, ``^``) for readability."""
    import sympy as sp

    for fn in expr.atoms(sp.Function):
        if type(fn).__name__ not in _SYMPY_FUNCTIONS:
            raise ExportError(f"the function {type(fn).__name__} has no MATLAB/Octave form here")
    text = printer.doprint(expr)
    if getattr(printer, "_not_supported", None):
        raise ExportError(f"cannot print {sorted(map(str, printer._not_supported))[0]} in Octave")
    # every operand is a scalar, so the element-wise operators are the scalar ones
    return text.replace(".*", "*").replace("./", "/").replace(".^", "^")


def _rename_for_octave(names: Sequence[str], reserved: set[str]) -> dict[str, str]:
    """Octave variable name of each model symbol: itself, or with ``_`` appended on a clash."""
    out: dict[str, str] = {}
    taken = set(reserved) | set(names)
    for name in names:
        if not re.fullmatch(_IDENTIFIER, name):
            raise ExportError(f"the name {name!r} is not an Octave identifier (ASCII letters, "
                              "digits and '_', starting with a letter); rename it to export")
        new = name
        if name in reserved:
            while new in taken:
                new += "_"
            taken.add(new)
        out[name] = new
    return out


def _fresh(base: str, taken: set[str]) -> str:
    name = base
    while name in taken:
        name += "_"
    taken.add(name)
    return name


def _named_subexpressions(entries, taken: set[str]):
    """Common subexpressions of `entries` worth a name (a function call or a few
    operations), named ``w1, w2, ...`` (a prefix no model name uses); the rest inlined.

    Returns ``(subs, reduced)``: the ``(symbol, expression)`` pairs in order and the
    entries in terms of them.
    """
    import sympy as sp

    prefix = "w"
    while any(re.fullmatch(rf"{prefix}\d+", s) for s in taken):
        prefix += "w"
    subs, reduced = sp.cse(entries, symbols=sp.numbered_symbols("_cse", start=1),
                           optimizations=None, order="canonical")
    kept, inline = [], {}
    for s, e in subs:
        e = e.xreplace(inline)
        if e.has(sp.Function) or sp.count_ops(e) > 2:
            kept.append((s, e))
        else:
            inline[s] = e
    rename = {s: sp.Symbol(f"{prefix}{k + 1}") for k, (s, _) in enumerate(kept)}
    subs = [(rename[s], e.xreplace(rename)) for s, e in kept]
    reduced = [e.xreplace(inline).xreplace(rename) for e in reduced]
    return subs, reduced


def _lagrangian_equations(model: Model, u_lines: Sequence[str]) -> tuple[list[str], dict[str, str]]:
    """Octave statements of ``dx = [dq; M(q) \\ F(q, dq, u, t)]`` from the sympy derivation.

    Returns the statements and the Octave variable name of each parameter (its own
    name unless it would hide a name the exported code uses).
    """
    import sympy as sp
    from sympy.physics.mechanics import dynamicsymbols

    d = model.derivation
    n = len(d.coordinates)
    qn = list(model.coordinates)
    dqn = list(model.state_names[n:])
    un = list(model.input_names)
    pn = [p.name for p in model.parameters]
    # names the input block assigns or calls must not be hidden by a parameter
    used_by_input = set(re.findall(r"[A-Za-z]\w*", " ".join(line.split("%", 1)[0]
                                                         for line in u_lines)))
    reserved = (set(_FIXED_NAMES) | _OCTAVE_KEYWORDS | _OCTAVE_BUILTINS | used_by_input)
    oct_name = _rename_for_octave(qn + dqn + un + pn, reserved)

    # the derivation is in the dynamic symbols q(t), q(t)', the inputs and parameter symbols
    t = dynamicsymbols._t
    plain = {}
    for qi, a, b in zip(d.coordinates, qn, dqn):
        plain[qi.diff(t)] = sp.Symbol(oct_name[b])
        plain[qi] = sp.Symbol(oct_name[a])
    for ui, a in zip(d.inputs, un):
        plain[ui] = sp.Symbol(oct_name[a])
    for pi_, a in zip(d.parameters, pn):
        plain[pi_] = sp.Symbol(oct_name[a])
    plain[t] = sp.Symbol("t")
    M = sp.Matrix(d.mass_matrix).xreplace(plain)
    F = sp.Matrix(d.forcing).xreplace(plain)
    known = set(plain.values())
    stray = (M.free_symbols | F.free_symbols) - known
    if stray or M.has(sp.Derivative) or F.has(sp.Derivative):
        raise ExportError("the derivation has symbols that are neither states, inputs nor "
                          f"parameters: {', '.join(sorted(map(str, stray))) or 'derivatives'}")

    taken = reserved | set(oct_name.values())
    names = {key: _fresh(key, taken) for key in ("dq", "M", "F", "ddq")}
    # common subexpressions over M (both triangles) and F, named w1, w2, ...
    subs, reduced = _named_subexpressions(list(M) + list(F), taken)
    Mr = sp.Matrix(n, n, reduced[:n * n])
    Fr = reduced[n * n:]
    printer = _octave_printer()
    code = lambda e: _octave_expression(printer, e)  # noqa: E731

    def aligned(pairs):  # (statement, comment) with the comments in one column
        width = max(len(s) for s, _ in pairs)
        return [f"{s:<{width}}  % {octave_comment_text(c)}" if c else s for s, c in pairs]

    def unit(text):
        return f" [{text}]" if text else ""

    lines = ["% The states and inputs, by name"]
    pairs = []
    for k, (a, un_) in enumerate(zip(qn, model.coordinate_units)):
        pairs.append((f"{oct_name[a]} = x({k + 1});", f"coordinate {a}{unit(un_)}"))
    for k, (b, un_) in enumerate(zip(dqn, model.state_units[n:])):
        pairs.append((f"{oct_name[b]} = x({n + k + 1});", f"velocity of {qn[k]}{unit(un_)}"))
    for k, (a, un_) in enumerate(zip(un, model.input_units)):
        pairs.append((f"{oct_name[a]} = u({k + 1});", f"input {a}{unit(un_)}"))
    velocities = "; ".join(oct_name[b] for b in dqn)
    pairs.append((f"{names['dq']} = {velocities if n == 1 else '[' + velocities + ']'};",
                  "the velocities, a column"))
    lines += aligned(pairs)
    if subs:
        lines += ["", "% Common subexpressions"]
        lines += [f"{s} = {code(e)};" for s, e in subs]
    def matrix(name, rows):
        if len(rows) == 1 and ", " not in rows[0]:
            return [f"{name} = {rows[0]};"]
        pad = " " * (len(name) + 4)
        return [f"{name} = [" + (";\n" + pad).join(rows) + "];"]

    lines += ["", "% Mass matrix M(q), symmetric: M(q) ddq = F(q, dq, u, t) (sympy's LagrangesMethod)"]
    lines += matrix(names["M"], [", ".join(code(Mr[i, j]) for j in range(n)) for i in range(n)])
    lines += ["", "% Forcing F(q, dq, u, t): the forcing of the Lagrangian, the generalized forces",
              "% and the friction forces -dR/ddq of the Rayleigh dissipation R"]
    lines += matrix(names["F"], [code(e) for e in Fr])
    lines += ["", "% Solve M(q) ddq = F for the accelerations with backslash",
              f"{names['ddq']} = {names['M']} \\ {names['F']};",
              f"dx = [{names['dq']}; {names['ddq']}];"]
    return [piece for line in lines for piece in line.split("\n")], {p: oct_name[p] for p in pn}


# ----------------------------------------------------------------------------- first-order models
#
# A model made by `dynalab.symbolic.from_equations` (or read from a TOML model file with
# a [states] table) keeps its derivatives dx/dt = f(t, x, u) as sympy expressions: they
# are printed as the user wrote them (after sympy's parsing), one line per state.


def _is_first_order(model: Model) -> bool:
    """True for a model made by `dynalab.symbolic.from_equations` (sympy not imported here)."""
    import sys

    module = sys.modules.get("dynalab.symbolic.first_order")
    return (module is not None and isinstance(model, module.FirstOrderModel)
            and "system" in type(model).__dict__)  # a further subclass may change rhs


def _first_order_equations(model: Model, u_lines: Sequence[str]
                           ) -> tuple[list[str], dict[str, str]]:
    """Octave statements of ``dx = f(t, x, u)`` from the model's sympy derivatives.

    Returns the statements and the Octave variable name of each parameter.
    """
    import sympy as sp

    system = model.system
    xn = list(model.state_names)
    un = list(model.input_names)
    pn = [p.name for p in model.parameters]
    used_by_input = set(re.findall(r"[A-Za-z]\w*", " ".join(line.split("%", 1)[0]
                                                         for line in u_lines)))
    reserved = set(_FIXED_NAMES) | _OCTAVE_KEYWORDS | _OCTAVE_BUILTINS | used_by_input
    oct_name = _rename_for_octave(xn + un + pn, reserved)
    plain = {s: sp.Symbol(oct_name[s.name]) for s in (*system.states, *system.inputs,
                                                       *system.parameters)}
    plain[system.time] = sp.Symbol("t")
    f = [sp.sympify(e).xreplace(plain) for e in system.derivatives]
    stray = set().union(*(e.free_symbols for e in f)) - set(plain.values())
    if stray:
        raise ExportError("the derivatives have symbols that are neither states, inputs nor "
                          f"parameters: {', '.join(sorted(map(str, stray)))}")
    taken = reserved | set(oct_name.values())
    subs, reduced = _named_subexpressions(f, taken)
    printer = _octave_printer()
    code = lambda e: _octave_expression(printer, e)  # noqa: E731

    def aligned(pairs):  # (statement, comment) with the comments in one column
        width = max(len(s) for s, _ in pairs)
        return [f"{s:<{width}}  % {octave_comment_text(c)}" if c else s for s, c in pairs]

    def about(kind, name, unit, text):
        return f"{kind} {name}" + (f" [{unit}]" if unit else "") + (f": {text}" if text else "")

    sdesc = getattr(model, "state_descriptions", ()) or ("",) * len(xn)
    idesc = getattr(model, "input_descriptions", ()) or ("",) * len(un)
    lines = ["% The states and inputs, by name"]
    pairs = [(f"{oct_name[a]} = x({k + 1});", about("state", a, unit, text))
             for k, (a, unit, text) in enumerate(zip(xn, model.state_units, sdesc))]
    pairs += [(f"{oct_name[a]} = u({k + 1});", about("input", a, unit, text))
              for k, (a, unit, text) in enumerate(zip(un, model.input_units, idesc))]
    lines += aligned(pairs)
    if subs:
        lines += ["", "% Common subexpressions"]
        lines += [f"{s} = {code(e)};" for s, e in subs]
    lines += ["", "% The derivatives dx/dt = f(t, x, u), one per state",
              f"dx = zeros({len(xn)}, 1);"]
    rate = [f"d{a}/dt" + (f" [{unit}/s]" if unit else "") for a, unit in zip(xn, model.state_units)]
    lines += aligned([(f"dx({k + 1}) = {code(e)};", rate[k]) for k, e in enumerate(reduced)])
    return lines, {p: oct_name[p] for p in pn}


# ----------------------------------------------------------------------------- files


def _comment_block(text: str, width: int = 88, indent: str = "%   ") -> list[str]:
    """`text` as comment lines, wrapped; paragraphs (blank-line separated) kept."""
    lines = []
    for paragraph in str(text).strip().split("\n\n"):
        if lines:
            lines.append("")
        words = octave_comment_text(" ".join(paragraph.split()))
        lines += textwrap.wrap(" ".join(words.split()), width=width - len(indent),
                               break_on_hyphens=False) or [""]
    return [(indent + line) if line else indent.rstrip() for line in lines]


def _label(name: str, unit: str) -> str:
    return f"{name} [{unit}]" if unit else name


def _rhs_file(model: Model, name: str, u_lines: list[str], u_what: str,
              u_argument: bool = False) -> str:
    """The text of ``<name>_rhs.m``; with `u_argument` the input is its third argument
    (``dx = <name>_rhs(t, x, u)``, for a controller computed elsewhere) and `u_lines` unused."""
    fn = f"{name}_rhs"
    text = octave_comment_text
    args = "t, x, u" if u_argument else "t, x"
    states = ", ".join(_label(n, u) for n, u in zip(model.state_names, model.state_units))
    lines = [
        f"function dx = {fn}({args})",
        f"%{fn.upper()}  State derivative of the {text(model.name)} model: dx = {fn}({args}).",
        f"%   {text(model.description)}.",
    ]
    lines += _comment_block(f"State x = [{states}].")
    if model.n_inputs:
        inputs = ", ".join(_label(n, u) for n, u in zip(model.input_names, model.input_units))
        lines += _comment_block(f"Input u = [{inputs}]: {u_what}.")
    lines += ["%", "%   Equations (as dynalab documents them):"]
    lines += _comment_block(model.equations)
    lines += [
        "%",
        f"%   Written by dynalab export-m from {text(repr(model))}; runs in GNU Octave and MATLAB.",
        f"%   Solve it with {name}_run.m.",
        "",
        "% Parameters",
    ]
    if _is_lagrangian(model) or _is_first_order(model):  # printed from the sympy equations
        make = _lagrangian_equations if _is_lagrangian(model) else _first_order_equations
        equations, var = make(model, u_lines)
        if not model.parameters:
            lines.append("% (none)")
    else:
        equations = GENERATORS[type(model)](model)
        var = {p.name: octave_name(p.name, "parameter name") for p in model.parameters}
    width = max((len(f"{var[p.name]} = {octave_number(model.params[p.name])};")
                 for p in model.parameters), default=0)
    for p in model.parameters:
        stmt = f"{var[p.name]} = {octave_number(model.params[p.name])};"
        unit = f" [{p.unit}]" if p.unit and p.unit != "1" else ""
        renamed = f" (parameter {p.name})" if var[p.name] != p.name else ""
        lines.append(f"{stmt:<{width}}  % {text(p.description + unit + renamed)}")
    if u_lines and not u_argument:
        lines += ["", f"% Input: {text(u_what)}"] + u_lines
    lines += ["", "% Equations"]
    lines += equations
    lines.append("end")
    return "\n".join(lines) + "\n"


def _odeset_call(options, n_states: int) -> tuple[str, dict[str, Any]]:
    """``odeset(...)`` text for `options`, and the effective tolerances."""
    given = dict(options.items()) if options is not None else {}
    unsupported = [k for k in given if k not in _EXPORT_OPTIONS and k != "Stats"]
    if unsupported:
        raise ExportError(f"the option {unsupported[0]} cannot be exported to Octave "
                          f"(exportable: {', '.join(_EXPORT_OPTIONS)})")
    values = {**DEFAULT_TOLERANCES, **{k: v for k, v in given.items() if k != "Stats"}}
    args = []
    for key in _EXPORT_OPTIONS:
        if key not in values:
            continue
        value = values[key]
        if key == "NormControl":
            text = _quote("on" if value in (True, "on") else "off")
        elif key == "NonNegative":
            text = "[" + " ".join(str(int(i) + 1) for i in value) + "]"  # 1-based in Octave
        elif key == "AbsTol" and np.ndim(value) > 0:
            if np.size(value) != n_states:
                raise ExportError(f"AbsTol has {count(np.size(value), 'value')}, the model has {count(n_states, 'state')}")
            text = _vector(value)
        else:
            text = octave_number(value)
        args.append(f"{_quote(key)}, {text}")
    tolerances = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in values.items()
                  if k in ("RelTol", "AbsTol", "NormControl", "InitialStep", "MaxStep", "Refine")}
    return "odeset(" + ", ".join(args) + ")", tolerances


def _plot_layout(model: Model) -> tuple[int, int, list[int]]:
    """Rows, columns and the state shown in each panel, as `dynalab.plotting` lays them out."""
    names = list(model.state_names)
    n_dof = getattr(model, "n_dof", None)
    if n_dof and 2 * n_dof == len(names):
        return n_dof, 2, [i + j * n_dof for i in range(n_dof) for j in (0, 1)]
    cols = 1 if len(names) <= 3 else 2
    return int(math.ceil(len(names) / cols)), cols, list(range(len(names)))


def _run_file(model: Model, name: str, tspan: np.ndarray, x0: np.ndarray, odeset: str,
              solver: str, u_what: str, solve: Sequence[str] | None = None,
              extra_columns: Sequence[str] = (), extra: str = "") -> str:
    """The text of ``<name>_run.m``.

    `solve` replaces the solver call (statements that set the column ``t`` and the
    matrix ``x``); `extra_columns` name further CSV columns after the states, held in
    the matrix variable `extra` (one row per time).
    """
    n = model.n_states + len(extra_columns)
    states = ", ".join(_label(s, u) for s, u in zip(model.state_names, model.state_units))
    header = ",".join(("t",) + tuple(model.state_names) + tuple(extra_columns))
    if solve is None:
        solve = [f"[t, x] = {solver}(@(t, x) {name}_rhs(t, x), tspan, x0, opts);"]
    rows, cols, order = _plot_layout(model)
    names = "{" + ", ".join(_quote(s) for s in model.state_names) + "}"
    units = "{" + ", ".join(_quote(u) for u in model.state_units) + "}"
    tspan_text = "[" + " ".join(octave_number(v) for v in tspan) + "]"
    csv = f"{name}_octave.csv"
    text = octave_comment_text
    lines = [
        f"%{name.upper()}_RUN  Simulate the {text(model.name)} model with {solver} and write {csv}.",
        f"%   {text(model.description)}.",
        *_comment_block(f"The equations, the parameters and the input are in {name}_rhs.m"
                        + (f" (input: {u_what})." if model.n_inputs else ".")),
        *_comment_block(f"Run this script from its folder, in GNU Octave (octave-cli "
                        f"{name}_run.m) or MATLAB ({name}_run)."),
        f"%   It writes {csv} next to it: a header line t,<states> and one row per output",
        "%   time at full precision (17 significant digits), and plots the states. To skip",
        "%   the plot, set dynalab_no_plot = true before running it.",
        f"%   Written by dynalab export-m from {text(repr(model))}.",
        "",
        *_comment_block(f"Initial state: {states}", indent="% "),
        f"x0 = {_vector(x0)};",
        "",
        "% Time span (s): [t0 tf], or the output times",
        f"tspan = {tspan_text};",
        "",
        "% Solver options (RelTol and AbsTol are the defaults of dynalab, Octave and MATLAB",
        "% unless they were changed)",
        f"opts = {odeset};",
        "",
        "% Solve: t is a column of times, x has one column per state",
        *solve,
        "",
        "% Write t and the states next to this script",
        "here = fileparts(mfilename('fullpath'));",
        "if isempty(here)",
        "  here = pwd;",
        "end",
        f"csvfile = fullfile(here, {_quote(csv)});",
        "fid = fopen(csvfile, 'w');",
        "if fid < 0",
        f"  error('{name}_run: cannot write %s', csvfile);",
        "end",
        f"fprintf(fid, '%s\\n', {_quote(header)});",
        f"fprintf(fid, [repmat('%.17g,', 1, {n}), '%.17g\\n'], [t, x{', ' + extra if extra else ''}].');",
        "fclose(fid);",
        f"fprintf('{name}_run: %d rows written to %s\\n', numel(t), csvfile);",
        "",
        "% Plot, laid out as dynalab draws it"
        + (": one row per coordinate, position left, velocity right."
           if cols == 2 and getattr(model, "n_dof", None) else ": one panel per state."),
        "% Without a display (e.g. octave-cli in a terminal) the figure is drawn off screen",
        f"% and saved as {name}_octave.png; without any graphics it is skipped.",
        "if ~exist('dynalab_no_plot', 'var') || ~dynalab_no_plot",
        "  try",
        "    headless = isunix() && ~ismac() && isempty(getenv('DISPLAY'));",
        "    if headless",
        "      fig = figure('visible', 'off');",
        "    else",
        "      fig = figure();",
        "    end",
        f"    names = {names};",
        f"    units = {units};",
        f"    order = [{' '.join(str(k + 1) for k in order)}];  % the state shown in each panel",
        "    for k = 1:numel(order)",
        f"      subplot({rows}, {cols}, k);",
        "      plot(t, x(:, order(k)));",
        "      grid on;",
        "      if isempty(units{order(k)})",
        "        ylabel(names{order(k)});",
        "      else",
        "        ylabel(sprintf('%s [%s]', names{order(k)}, units{order(k)}));",
        "      end",
        f"      if k > numel(order) - {cols}",
        "        xlabel('t [s]');",
        "      end",
        "      if k == 1",
        f"        title({_quote(f'{model.name} ({solver})')});",
        "      end",
        "    end",
        "    if headless",
        f"      print(fig, fullfile(here, {_quote(name + '_octave.png')}), '-dpng');",
        "    end",
        "  catch err",
        f"    fprintf('{name}_run: no plot (%s)\\n', err.message);",
        "  end",
        "end",
    ]
    return "\n".join(lines) + "\n"


def check_exportable(model: Model, name: str | None) -> str:
    """`ExportError` unless `model` has an Octave form; the checked file stem (`name` or the default)."""
    if not isinstance(model, Model):
        raise ExportError(f"expected a dynalab model, got {type(model).__name__}")
    lagrangian = _is_lagrangian(model) or _is_first_order(model)
    if type(model) not in GENERATORS and not lagrangian:
        raise ExportError(
            f"cannot export the model {model.name or type(model).__name__!r} "
            f"(class {type(model).__name__}): dynalab has no Octave form of its equations; "
            f"the built-in models and those of dynalab.symbolic (from_lagrangian, from_equations, "
            f"TOML model files) export: {', '.join(cls.name for cls in GENERATORS)}")
    if name is None:
        name = model.name.replace("-", "_") if lagrangian else model.name
    if not (isinstance(name, str) and _NAME.fullmatch(name) and len(name) <= 50
            and name not in _OCTAVE_KEYWORDS):
        raise ExportError(f"name {_one_line(name)!r} is not a valid Octave identifier (ASCII "
                          "letters, digits and '_', starting with a letter, at most 50)")
    for state in model.state_names:  # the CSV header and the plot labels
        octave_name(state, "state name")
    return name


def check_scenario(model: Model, tspan: Any, x0: Any) -> tuple[np.ndarray, np.ndarray]:
    """`tspan` and `x0` (default ``model.default_x0``) as float arrays, or `ExportError`."""
    tspan = np.asarray((0.0, 10.0) if tspan is None else tspan, dtype=float).reshape(-1)
    if tspan.size < 2 or not np.all(np.isfinite(tspan)):
        raise ExportError(f"tspan must be at least two finite times, got {tspan.tolist()}")
    x0 = np.asarray(model.default_x0 if x0 is None else x0, dtype=float).reshape(-1)
    if x0.size != model.n_states or not np.all(np.isfinite(x0)):
        raise ExportError(f"x0 needs {count(model.n_states, 'finite value')} "
                          f"({', '.join(model.state_names)}), got {x0.size}")
    return tspan, x0


def export_m(model: Model, out_dir: str | os.PathLike, tspan: Sequence[float] = (0.0, 10.0),
             x0: Sequence[float] | None = None, u: Any = None, options=None,
             solver: str = "ode45", name: str | None = None) -> ExportedFiles:
    """Write ``<name>_rhs.m`` and ``<name>_run.m`` for `model` and a scenario.

    Parameters
    ----------
    model : Model
        A built-in model instance (see `GENERATORS`) or a model made by
        `dynalab.symbolic.from_lagrangian` / a TOML model file, with its
        parameter values.
    out_dir : str or path
        Folder to write into (created if needed).
    tspan : sequence of float, optional
        ``(t0, tf)`` or output times (s). Default ``(0, 10)``.
    x0 : sequence of float, optional
        Initial state (default ``model.default_x0``).
    u : None, array_like, Signal or str, optional
        The input (default ``model.default_u``); see `octave_input`.
    options : OdeOptions, optional
        Solver options from `dynalab.odeset`. RelTol, AbsTol, NormControl,
        InitialStep, MaxStep, Refine and NonNegative export (NonNegative
        becomes 1-based); Events, OutputFcn and Mass do not.
    solver : {"ode45", "ode23"}, optional
    name : str, optional
        Stem of the file and function names (default ``model.name``, ``-``
        read as ``_`` for a derived model); a valid Octave identifier.

    Returns
    -------
    ExportedFiles

    Raises
    ------
    ExportError
        The model, input, solver or an option cannot be exported, or a scenario
        value is malformed.
    """
    name = check_exportable(model, name)
    if solver not in EXPORT_SOLVERS:
        raise ExportError(f"solver {solver!r} cannot be exported: use {' or '.join(EXPORT_SOLVERS)}, "
                          "which Octave and MATLAB have with the same steps")
    tspan, x0 = check_scenario(model, tspan, x0)
    u_lines, u_what = octave_input(model, u)
    odeset_text, _ = _odeset_call(options, model.n_states)

    rhs_text = _rhs_file(model, name, u_lines, u_what)  # both texts first: no half-written files
    run_text = _run_file(model, name, tspan, x0, odeset_text, solver, u_what)
    _check_generated(rhs_text, f"{name}_rhs.m")
    _check_generated(run_text, f"{name}_run.m")

    os.makedirs(out_dir, exist_ok=True)
    rhs_path = os.path.join(os.fspath(out_dir), f"{name}_rhs.m")
    run_path = os.path.join(os.fspath(out_dir), f"{name}_run.m")
    from ._files import atomic_open  # (a failed write leaves the old file whole)

    with atomic_open(rhs_path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(rhs_text)
    with atomic_open(run_path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(run_text)
    return ExportedFiles(rhs=rhs_path, run=run_path,
                         csv=os.path.join(os.fspath(out_dir), f"{name}_octave.csv"), name=name)


def effective_tolerances(options) -> dict[str, Any]:
    """The tolerances a run uses: RelTol and AbsTol (defaults filled in) and the step options set."""
    values = {**DEFAULT_TOLERANCES, **(dict(options.items()) if options is not None else {})}
    return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in values.items()
            if k in ("RelTol", "AbsTol", "NormControl", "InitialStep", "MaxStep", "Refine")}
