"""The math-function table: each entry's Python, NumPy, sympy and Octave forms agree.

References: sympy evaluated with ``evalf`` at 30 digits (independent of libm), and GNU
Octave run at test time (one batch for every entry).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp

from dynalab import mathfunctions
from dynalab.mathfunctions import TABLE

#: Sample points per domain (one tuple of arguments each), chosen by hand, away from the
#: ends of each domain and from 0 for sign-like functions.
_ONE_ARG = {
    "real": [-6.5, -2.25, -0.7, -0.125, 0.3, 1.0, 1.75, 4.5],
    "positive": [0.01, 0.3, 1.0, 2.5, 10.0, 123.456],
    "open unit": [-0.95, -0.5, -0.125, 0.2, 0.75, 0.99],
    "from one": [1.0, 1.5, 3.0, 10.0, 77.7],
    "above minus one": [-0.9, -0.3, 1e-8, 0.5, 6.0],
}
_PAIRS = [(1.0, 2.0), (-1.5, 0.25), (-0.3, -4.0), (2.5, -0.75), (0.1, 1e-3)]
_POWERS = [(2.0, 3.0), (0.5, -2.0), (3.7, 0.5), (10.0, -1.5), (1.25, 7.0)]
_THREE = [(-2.0, -1.0, 1.0), (0.5, -1.0, 1.0), (3.0, -1.0, 1.0), (-0.25, 0.0, 2.0)]


def _arguments(record):
    """Sample arguments for `record`, each a tuple of floats."""
    if record.domain == "pair" or (record.name == "mod" or record.arity == (2, None)):
        return _PAIRS
    if record.domain == "power":
        return _POWERS
    if record.arity == (3, 3):
        return _THREE
    return [(x,) for x in _ONE_ARG[record.domain]]


#: sympy forms of the entries sympy has no function of its own for (its definitions)
_SYMPY_DEFINITIONS = {
    "log10": lambda x: sp.log(x, 10),
    "log2": lambda x: sp.log(x, 2),
    "expm1": lambda x: sp.exp(x) - 1,
    "log1p": lambda x: sp.log(1 + x),
    "hypot": lambda x, y: sp.sqrt(x ** 2 + y ** 2),
    "copysign": lambda x, y: sp.Abs(x) * sp.sign(y),
    "sat": lambda x, lo, hi: sp.Min(sp.Max(x, lo), hi),
    "clip": lambda x, lo, hi: sp.Min(sp.Max(x, lo), hi),
}


def _sympy_value(record, args):
    if record.sympy is not None:
        fn = getattr(sp, record.sympy)
    else:
        fn = _SYMPY_DEFINITIONS[record.name]
    exact = fn(*[sp.Rational(a) for a in args])  # the float's exact value
    return float(sp.N(exact, 30))


def _close(a, b, ulps=2.0):
    return abs(a - b) <= ulps * np.finfo(float).eps * max(1.0, abs(b))


@pytest.mark.parametrize("record", TABLE, ids=[f.name for f in TABLE])
def test_python_numpy_and_sympy_agree_on_the_domain(record):
    for args in _arguments(record):
        reference = _sympy_value(record, args)
        on_floats = float(record.python(*args))
        on_numpy = float(record.numpy(*[np.float64(a) for a in args]))
        on_array = record.numpy(*[np.array([a, a]) for a in args]) if record.name not in (
            "sign", "heaviside", "step", "mod", "min", "max", "sat", "clip") else None
        assert _close(on_floats, reference), (record.name, args, on_floats, reference)
        assert _close(on_numpy, reference), (record.name, args, on_numpy, reference)
        if on_array is not None:
            assert np.all([_close(float(v), reference) for v in on_array]), record.name


def test_lab_definitions_at_their_special_points():
    """MATLAB's meanings where Python's or NumPy's differ (hand-derived values)."""
    for space in (mathfunctions.python_namespace(), mathfunctions.numpy_namespace("input")):
        assert space["mod"](5.5, 0.0) == 5.5  # mod(x, 0) = x
        assert space["mod"](-1.0, 3.0) == 2.0
        assert space["heaviside"](0.0) == 1.0 and space["step"](-0.0) == 1.0
        assert math.isnan(space["sign"](math.nan)) and space["sign"](0.0) == 0.0
        assert space["min"](math.nan, 2.0, 1.0) == 1.0 and space["max"](3.0, math.nan) == 3.0
        assert math.isnan(space["min"](math.nan, math.nan))
        assert space["sat"](5.0, -1.0, 2.0) == 2.0 and space["clip"](-5.0, -1.0, 2.0) == -1.0


#: The lists the table replaced (issue #15), as they were before: the same names must be
#: accepted and refused, in the same order in messages.
_BEFORE = {
    "input": ("sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh",
              "exp", "log", "log10", "sqrt", "abs", "sign", "floor", "ceil", "min", "max",
              "mod", "heaviside", "step", "sat", "clip"),
    "model": ("sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh",
              "exp", "log", "sqrt"),
}
_BEFORE_SETS = {
    "code": {"sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh",
             "asinh", "acosh", "atanh", "exp", "log", "sqrt", "floor", "ceil", "copysign",
             "hypot", "log10", "log2", "expm1", "log1p"},
    "kernel": {"sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh",
               "asinh", "acosh", "atanh", "exp", "log", "sqrt", "copysign", "hypot", "log10",
               "log2", "expm1", "log1p"},
}


def test_the_views_accept_the_names_the_lists_did():
    for use, names in _BEFORE.items():
        assert mathfunctions.names(use) == names, use
    for use, names in _BEFORE_SETS.items():
        assert set(mathfunctions.names(use)) == names, use
    assert mathfunctions.names() == tuple(f.name for f in TABLE)
    arities = {"atan2": (2, 2), "min": (2, None), "max": (2, None), "mod": (2, 2),
               "sat": (3, 3), "clip": (3, 3)}
    for name in _BEFORE["input"]:
        assert mathfunctions.get(name).arity == arities.get(name, (1, 1)), name
    assert mathfunctions.octave_name("ceil") == "ceil"
    assert mathfunctions.octave_name("min") is None  # n-ary: the export writes its own
    assert mathfunctions.octave_name("no_such_function") is None
    assert mathfunctions.get("no_such_function") is None
    assert mathfunctions.sympy_namespace("model")["atan2"] is sp.atan2
    classes = mathfunctions.sympy_class_names()
    assert {"Abs", "ceiling", "Heaviside", "Mod"} <= classes and "sqrt" not in classes
    for name in classes:
        assert isinstance(getattr(sp, name), type), name  # a class: type(expr.func).__name__


def test_an_unknown_use_is_named():
    with pytest.raises(ValueError, match=r"^use: expected one of input, model, code, kernel, "
                                         r"got 'inputs'$"):
        mathfunctions.names("inputs")


def test_every_input_function_runs_in_an_expression():
    from dynalab.expressions import compile_expression

    for record in TABLE:
        if "input" not in record.uses:
            continue
        args = _arguments(record)[0]
        text = f"{record.name}({', '.join(repr(a) for a in args)})"
        value = compile_expression(text, ())()
        assert _close(float(value), _sympy_value(record, args)), text


def test_every_model_function_builds_its_sympy_function():
    from dynalab.symbolic.model_file import parse_expression

    for record in TABLE:
        if "model" not in record.uses:
            continue
        args = _arguments(record)[0]
        symbols = {f"a{i}": sp.Symbol(f"a{i}") for i in range(len(args))}
        built = parse_expression(f"{record.name}({', '.join(symbols)})", symbols, "a0, a1")
        value = built.subs({s: sp.Rational(a) for s, a in zip(symbols.values(), args)})
        assert _close(float(sp.N(value, 30)), float(record.python(*args))), record.name


@pytest.mark.requires_octave
def test_octave_spellings_give_the_same_values(requires_octave):
    cases = [(f, args) for f in TABLE if f.octave is not None for args in _arguments(f)]
    lines = []
    for f, args in cases:
        call = f"{f.octave}({', '.join('%.17g' % a for a in args)})"
        lines.append(f"printf('%.17g\\n', {call});")
    output = requires_octave.run_octave("\n".join(lines) + "\n")
    values = [float(v) for v in output.split()]
    assert len(values) == len(cases)
    for (f, args), got in zip(cases, values):
        expected = float(f.python(*args))
        assert abs(got - expected) <= 1e-14 * max(1.0, abs(expected)), (f.name, args, got)


def test_the_sweep_library_rounds_every_kernel_function_as_math_does():
    """`dynalab.sweep`'s ``lib`` on arrays equals ``math`` element by element, bit for bit,
    for every function a kernel may call (its NumPy function where that rounds alike)."""
    from dynalab.solvers.libm_arrays import array_lib

    lib = array_lib()
    for name in mathfunctions.names("kernel") + ("pow",):
        record = mathfunctions.get(name)
        columns = [np.array(column) for column in zip(*_arguments(record))]
        got = getattr(lib, name)(*columns)
        expected = [getattr(math, name)(*args) for args in _arguments(record)]
        assert np.array_equal(got, np.array(expected)), name
