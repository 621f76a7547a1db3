"""The input ``u`` of an exported model as Octave statements: constants, dynalab's
signals and input expressions (the text typed after ``--u``)."""

from __future__ import annotations

import ast
import math
from typing import Any, Sequence

import numpy as np

from .. import mathfunctions
from .. import signals as _signals
from ..i18n import _, ngettext
from ..models import Model
from .octave_text import ExportError, octave_atom, octave_comment_text, octave_number, octave_vector

__all__ = ["octave_input"]


#: Input-expression functions spelled the same in Octave/MATLAB (from the one table).
_DIRECT_FUNCTIONS = frozenset(name for name in mathfunctions.names("input")
                              if mathfunctions.octave_name(name) == name)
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
            return octave_atom(float(n.value))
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
        raise ExportError(_("cannot translate {node} to Octave").format(node=ast.dump(n)[:40]))

    return emit(node)


def _expression_input(text: str, model: Model) -> tuple[list[str], str]:
    from .. import expressions
    from ..expression_text import parse

    try:
        expressions.compile_input(text, model.input_names, model.state_names)  # validates
        tree = parse(text)  # the same parse, with MATLAB spellings read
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
        return [f"u = {octave_vector(sig.value)};"], "constant"

    def plus_offset(off: float, term: str) -> str:
        return term if off == 0 else f"{octave_atom(off)} + {term}"

    if kind == "Step":
        items = [plus_offset(_channel(sig.offset, j),
                             f"{octave_atom(_channel(sig.amplitude, j))}*(t >= {octave_atom(sig.t0)})")
                 for j in range(n)]
        return [f"u = [{'; '.join(items)}];"], f"a step at t = {sig.t0:g} s"
    if kind == "Pulse":
        start = "t" if sig.t0 == 0 else f"t - {octave_atom(sig.t0)}"
        lines = [f"tp = {start};  % time since the (first) pulse started (s)"]
        if sig.period is not None:
            lines.append(f"if tp >= 0, tp = mod(tp, {octave_number(sig.period)}); end"
                         "  % a pulse train: time since the last pulse started")
        lines.append(f"on = (tp >= 0) && (tp < {octave_number(sig.width)});"
                     "  % 1 during the pulse, else 0")
        items = [plus_offset(_channel(sig.offset, j), f"{octave_atom(_channel(sig.amplitude, j))}*on")
                 for j in range(n)]
        lines.append(f"u = [{'; '.join(items)}];")
        what = f"a pulse of {sig.width:g} s from t = {sig.t0:g} s"
        return lines, what + (f", every {sig.period:g} s" if sig.period is not None else "")
    if kind == "Ramp":
        items = [plus_offset(_channel(sig.offset, j),
                             f"{octave_atom(_channel(sig.slope, j))}*max(t - {octave_atom(sig.t0)}, 0)")
                 for j in range(n)]
        return [f"u = [{'; '.join(items)}];"], f"a ramp from t = {sig.t0:g} s"
    if kind == "Sine":
        items = []
        for j in range(n):
            # dynalab evaluates amplitude*sin(omega*t + phase), omega = 2*pi*frequency
            omega, phase = _channel(sig.omega, j), _channel(sig.phase, j)
            arg = f"{octave_atom(omega)}*t" + (f" + {octave_atom(phase)}" if phase != 0 else "")
            items.append(plus_offset(_channel(sig.offset, j),
                                     f"{octave_atom(_channel(sig.amplitude, j))}*sin({arg})"))
        freq = ", ".join(f"{f:g}" for f in sig.frequency)
        return [f"u = [{'; '.join(items)}];  % omega = 2*pi*frequency (rad/s)"], \
            f"a sine of {freq} Hz"
    if kind == "Chirp":
        f0, f1, t1 = sig.f0, sig.f1, sig.t1
        if sig.method == "linear":
            phi = f"2*pi*({octave_atom(f0)}*t + 0.5*{octave_atom(f1 - f0)}*t*t/{octave_atom(t1)})"
        elif f0 == f1:
            phi = f"2*pi*{octave_atom(f0)}*t"
        else:
            r = f1 / f0
            coef = 2.0 * math.pi * f0 * t1 / math.log(r)
            phi = f"{octave_atom(coef)}*({octave_atom(r)}^(t/{octave_atom(t1)}) - 1)"
        lines = [f"phi = {phi};  % 2*pi times the integral of the frequency (rad)"]
        items = []
        for j in range(n):
            phase = _channel(sig.phase, j)
            arg = "phi" + (f" + {octave_atom(phase)}" if phase != 0 else "")
            items.append(plus_offset(_channel(sig.offset, j),
                                     f"{octave_atom(_channel(sig.amplitude, j))}*sin({arg})"))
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
    raise ExportError(_("cannot export the input signal {kind}: it has no Octave form")
                      .format(kind=kind))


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
        raise ExportError(_("{model} has no inputs, got u = {got!r}").format(model=model.name, got=u))
    if hasattr(u, "text") and callable(u):  # made by dynalab.expressions.compile_input
        return _expression_input(u.text, model)
    if isinstance(u, _signals.Signal):
        if u.size not in (1, n) or (u.size == 1 and n != 1):
            raise ExportError(ngettext("the input signal has {size} channels, {model} has {n} input",
                                       "the input signal has {size} channels, {model} has {n} inputs",
                                       n).format(size=u.size, model=model.name, n=n))
        return _signal_input(u, n)
    if callable(u):
        raise ExportError(_("a Python function input cannot be exported to Octave; use numbers, "
                            "a dynalab signal or an input expression such as '0.02*sin(2*pi*t)'"))
    try:
        value = np.array(u, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ExportError(_("cannot export the input {got!r}").format(got=u)) from None
    if value.size != n:
        raise ExportError(ngettext("u needs {n} value ({inputs}), got {got}",
                                   "u needs {n} values ({inputs}), got {got}", n)
                          .format(n=n, inputs=", ".join(model.input_names), got=value.size))
    if not np.all(np.isfinite(value)):
        raise ExportError(_("u must be finite, got {got!r}").format(got=u))
    return [f"u = {octave_vector(value)};"], "constant"
