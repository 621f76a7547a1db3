"""Tests of the safe input expressions (dynalab.expressions)."""

import math
import threading

import numpy as np
import pytest

from dynalab.expressions import (FUNCTIONS, MAX_LENGTH, Expression, compile_expression,
                                 compile_input)

TIMES = [0.0, 0.1, 0.25, 1.0, 2.7, 10.0]


def matlab_mod(x, y):
    """MATLAB's definition: mod(x, y) = x - floor(x./y).*y, mod(x, 0) = x."""
    return x if y == 0 else x - math.floor(x / y) * y


# --------------------------------------------------------------------------
# Values
# --------------------------------------------------------------------------

@pytest.mark.parametrize("text, reference", [
    ("0.02*sin(2*pi*t)", lambda t: 0.02 * np.sin(2 * np.pi * t)),
    ("30*exp(-t)", lambda t: 30 * np.exp(-t)),
    ("3 + 2*t - t/4", lambda t: 3 + 2 * t - t / 4),
    ("1e-3*t**2", lambda t: 1e-3 * t**2),
    ("cos(t)^2 + sin(t)^2", lambda t: 1.0),
    ("e^(-t) * cosh(t) + tanh(t)", lambda t: np.exp(-t) * np.cosh(t) + np.tanh(t)),
    ("atan2(sin(t), cos(t) + 2)", lambda t: np.arctan2(np.sin(t), np.cos(t) + 2)),
    ("sqrt(t) + log(t + 1) + log10(t + 1)",
     lambda t: np.sqrt(t) + np.log(t + 1) + np.log10(t + 1)),
    ("asin(t/20) + acos(t/20) + atan(t) + tan(t/10) + sinh(t/5)",
     lambda t: np.arcsin(t / 20) + np.arccos(t / 20) + np.arctan(t) + np.tan(t / 10)
     + np.sinh(t / 5)),
    ("abs(1 - t) + sign(1 - t) + floor(t) + ceil(t)",
     lambda t: abs(1 - t) + np.sign(1 - t) + np.floor(t) + np.ceil(t)),
    ("min(t, 1) + max(t, 2, 0.5)", lambda t: min(t, 1) + max(t, 2, 0.5)),
    ("-(-t) + +t", lambda t: 2 * t),
    ("2*(t + 1)*(t - 1)", lambda t: 2 * (t * t - 1)),
    ("-2^2", lambda t: -4.0),
    ("2^-1", lambda t: 0.5),
])
def test_values_match_numpy(text, reference):
    expr = compile_expression(text)
    for t in TIMES:
        assert expr(t=t) == pytest.approx(reference(t), rel=1e-12, abs=1e-14)
        assert expr.evaluate(t=t) == expr(t=t)


def test_result_is_a_python_float():
    assert type(compile_expression("t > 1")(t=2.0)) is float
    assert type(compile_expression("3")(t=2.0)) is float
    assert type(compile_expression("t")(t=2)) is float


@pytest.mark.parametrize("a, b", [("t^2", "t**2"), ("2*t^3 + 1", "2*t**3 + 1"),
                                  ("(t + 1)^(1/2)", "(t + 1)**(1/2)"),
                                  ("2^t^2", "2**t**2"), ("-t^2", "-t**2"),
                                  ("e^-t", "e**-t")])
def test_caret_is_power(a, b):
    fa, fb = compile_expression(a), compile_expression(b)
    for t in TIMES:
        assert fa(t=t) == fb(t=t)


def test_caret_binds_tighter_than_product():
    # MATLAB: 2*t^2 is 2*(t^2), not (2*t)^2
    assert compile_expression("2*t^2")(t=3.0) == 18.0


def test_matlab_elementwise_spellings():
    assert compile_expression("t.^2 ./ 2 .* 3")(t=2.0) == 6.0
    assert compile_expression("t ~= 1")(t=2.0) == 1.0
    assert compile_expression("t ~= 1")(t=1.0) == 0.0


@pytest.mark.parametrize("x, y", [(7, 3), (-7, 3), (7, -3), (-7, -3), (-7.5, 2),
                                  (5.5, -2), (-0.25, 1), (6, 3), (-6, 3), (3, 0),
                                  (-3, 0), (0, 5), (-1e-3, 2 * math.pi)])
def test_mod_is_matlab_mod(x, y):
    expr = compile_expression("mod(a, b)", ("a", "b"))
    assert expr(a=x, b=y) == pytest.approx(matlab_mod(x, y), abs=1e-15)
    if y != 0:
        # result has the sign of the divisor (or is zero)
        assert expr(a=x, b=y) * y >= 0


def test_mod_sawtooth():
    saw = compile_expression("mod(t, 2)")
    assert [saw(t=t) for t in (-3.0, -0.5, 0.0, 1.5, 2.0, 5.25)] == [1.0, 1.5, 0.0, 1.5, 0.0,
                                                                      1.25]


@pytest.mark.parametrize("text, t, expected", [
    ("t > 1", 0.5, 0.0), ("t > 1", 1.0, 0.0), ("t > 1", 1.5, 1.0),
    ("t >= 1", 1.0, 1.0), ("t < 1", 0.5, 1.0), ("t <= 1", 1.0, 1.0),
    ("t == 1", 1.0, 1.0), ("t != 1", 1.0, 0.0),
    ("1 < t < 2", 1.5, 1.0), ("1 < t < 2", 2.5, 0.0), ("1 < t < 2", 0.5, 0.0),
    ("5*(t > 1) - 5*(t > 2)", 1.5, 5.0), ("5*(t > 1) - 5*(t > 2)", 2.5, 0.0),
    ("step(t - 1)", 0.5, 0.0), ("step(t - 1)", 1.0, 1.0), ("heaviside(t - 1)", 3.0, 1.0),
    ("heaviside(-t)", 0.0, 1.0),
    ("sat(10*t, -1, 1)", 0.05, 0.5), ("sat(10*t, -1, 1)", 3.0, 1.0),
    ("clip(-10*t, -1, 1)", 3.0, -1.0),
])
def test_comparisons_and_steps(text, t, expected):
    assert compile_expression(text)(t=t) == expected


def test_sign_floor_ceil_on_negatives():
    sign = compile_expression("sign(x)", ("x",))
    assert [sign(x=v) for v in (-2.5, 0.0, 3.0)] == [-1.0, 0.0, 1.0]
    assert compile_expression("floor(x)", ("x",))(x=-2.5) == -3.0
    assert compile_expression("ceil(x)", ("x",))(x=-2.5) == -2.0


def test_min_max_ignore_nan_like_matlab():
    f = compile_expression("min(a, b) + max(b, a)", ("a", "b"))
    assert f(a=float("nan"), b=1.0) == 2.0
    assert f(a=1.0, b=float("nan")) == 2.0


def test_nonfinite_results_instead_of_exceptions():
    assert compile_expression("1/(t - 1)")(t=1.0) == math.inf
    assert compile_expression("-1/t")(t=0.0) == -math.inf
    assert math.isnan(compile_expression("0/t")(t=0.0))
    assert math.isnan(compile_expression("sqrt(t - 2)")(t=1.0))
    assert compile_expression("log(t - 1)")(t=1.0) == -math.inf
    assert math.isnan(compile_expression("(-8)^(1/3)")(t=0.0))  # real, not complex
    assert compile_expression("exp(t)")(t=1000.0) == math.inf
    assert compile_expression("t^2")(t=1e200) == math.inf
    assert math.isnan(compile_expression("sin(t)")(t=math.inf))
    assert compile_expression("floor(t)")(t=math.inf) == math.inf
    assert compile_expression("0^-1")(t=0.0) == math.inf


def _returns_promptly(func, seconds=10.0):
    result = {}
    thread = threading.Thread(target=lambda: result.setdefault("value", func()), daemon=True)
    thread.start()
    thread.join(seconds)
    assert not thread.is_alive(), "did not return"
    return result["value"]


@pytest.mark.parametrize("text", ["9**9**9", "9^9^9^9", "10**10**10 - 10**10**10",
                                  "(1 + (t > 0) + (t > 0))^(2^(2^(2^9)))"])
def test_huge_powers_return_promptly(text):
    value = _returns_promptly(lambda: compile_expression(text)(t=1.0))
    assert math.isinf(value) or math.isnan(value)


def test_huge_integer_literal_refused():
    with pytest.raises(ValueError, match="too large"):
        compile_expression("9" * 400)


# --------------------------------------------------------------------------
# Variables
# --------------------------------------------------------------------------

def test_state_feedback_expression():
    law = compile_expression("-2*th1 - 0.5*dth1", ("t", "th1", "dth1"))
    assert law.names == ("th1", "dth1")
    assert law(t=0.0, th1=0.3, dth1=-1.0) == pytest.approx(-2 * 0.3 + 0.5)
    # unused variables may be left out
    assert law(th1=1.0, dth1=0.0) == -2.0


def test_names_in_declaration_order():
    expr = compile_expression("z*sin(t) + x", ("t", "x", "y", "z"))
    assert expr.names == ("t", "x", "z")
    assert compile_expression("2*pi").names == ()
    assert isinstance(expr, Expression)


def test_variables_hide_constants():
    assert compile_expression("e", ("t", "e"))(t=0.0, e=3.0) == 3.0
    assert compile_expression("e")(t=0.0) == math.e


def test_missing_and_unknown_values():
    expr = compile_expression("x + t", ("t", "x"))
    with pytest.raises(TypeError, match="x"):
        expr(t=1.0)
    with pytest.raises(TypeError, match="y"):
        expr(t=1.0, x=1.0, y=2.0)


def test_numpy_scalars_accepted():
    expr = compile_expression("1/(t - 1) + sin(x)", ("t", "x"))
    assert expr(t=np.float64(2.0), x=np.float64(0.0)) == 1.0


@pytest.mark.parametrize("bad", ["1x", "for", "__dl_x", ""])
def test_invalid_variable_names(bad):
    with pytest.raises(ValueError, match="variable name"):
        compile_expression("1", ("t", bad))


# --------------------------------------------------------------------------
# compile_input
# --------------------------------------------------------------------------

SCARA_INPUTS = ("tau1", "tau2", "tau3", "tau4")
SCARA_STATES = ("th1", "th2", "d3", "th4", "dth1", "dth2", "dd3", "dth4")


def test_compile_input_list():
    u = compile_input("3, 2*t, 0, 30*exp(-t)", SCARA_INPUTS, SCARA_STATES)
    x = np.zeros(8)
    for t in TIMES:
        value = u(t, x)
        assert value.shape == (4,)
        assert value.dtype == float
        np.testing.assert_allclose(value, [3, 2 * t, 0, 30 * np.exp(-t)], rtol=1e-14)


def test_compile_input_commas_inside_calls_do_not_split():
    u = compile_input("atan2(t, 1), max(t, 1, 2)", ("a", "b"), ())
    np.testing.assert_allclose(u(3.0, np.zeros(0)), [np.arctan2(3, 1), 3.0])
    u = compile_input("(1, 2)", ("a", "b"), ())  # parentheses around the list are fine
    np.testing.assert_array_equal(u(0.0, ()), [1.0, 2.0])


def test_compile_input_state_feedback():
    u = compile_input("-2*th1 - 0.5*dth1, sin(t)*th2", ("tau1", "tau2"),
                      ("th1", "th2", "dth1", "dth2"))
    x = np.array([0.3, 2.0, -1.0, 4.0])
    np.testing.assert_allclose(u(0.5, x), [-2 * 0.3 + 0.5, np.sin(0.5) * 2.0])
    np.testing.assert_allclose(u(0.5, list(x)), u(0.5, x))
    assert u.names == ("t", "th1", "th2", "dth1")


def test_compile_input_constant():
    u = compile_input("1.5", ("tau",), ("th", "dth"))
    a = u(0.0, np.zeros(2))
    np.testing.assert_array_equal(a, [1.5])
    a[0] = 99.0  # caller may modify the result
    np.testing.assert_array_equal(u(5.0, np.zeros(2)), [1.5])
    np.testing.assert_array_equal(compile_input("2*pi, 1/0", 2, ())(0.0, ()),
                                  [2 * np.pi, np.inf])


def test_compile_input_single_input_and_nonfinite():
    u = compile_input("1/(t - 1)", ["F"], ["x", "dx"])
    np.testing.assert_array_equal(u(1.0, np.zeros(2)), [np.inf])
    np.testing.assert_array_equal(u(np.float64(2.0), np.zeros(2)), [1.0])


def test_compile_input_wrong_count():
    with pytest.raises(ValueError) as info:
        compile_input("0.02*sin(2*pi*t)", SCARA_INPUTS, SCARA_STATES)
    assert str(info.value) == "--u needs 4 values (tau1, tau2, tau3, tau4), got 1"
    with pytest.raises(ValueError, match=r"needs 1 value \(tau\), got 2"):
        compile_input("1, 2", ("tau",), ())
    with pytest.raises(ValueError, match="no inputs"):
        compile_input("1", (), ("x", "y", "z"))


def test_compile_input_wrong_state_count():
    u = compile_input("x", ("F",), ("x", "dx"))
    with pytest.raises(ValueError, match="2 state values"):
        u(0.0, np.zeros(3))


def test_compile_input_refuses_like_expressions():
    with pytest.raises(ValueError, match="'__import__'"):
        compile_input("1, __import__('os')", ("a", "b"), ())
    with pytest.raises(ValueError, match="'y' is not allowed"):
        compile_input("y", ("F",), ("x", "dx"))
    with pytest.raises(ValueError, match="tuples"):
        compile_input("(1, 2), 3", ("a", "b"), ())


# --------------------------------------------------------------------------
# Refusals
# --------------------------------------------------------------------------

@pytest.mark.parametrize("text, fragment", [
    ("__import__('os')", "name '__import__' is not allowed"),
    ("open('x')", "name 'open' is not allowed"),
    ("x + 1", "name 'x' is not allowed"),
    ("().__class__", "attribute access '.__class__'"),
    ("t.real", "attribute access '.real'"),
    ("os.system('ls')", "attribute access '.system'"),
    ("t[0]", "indexing"),
    ("lambda: 1", "lambda"),
    ("[x for x in t]", "comprehensions"),
    ("(x for x in t)", "comprehensions"),
    ("{x: 1 for x in t}", "comprehensions"),
    ("'abc'", "strings"),
    ("f'{t}'", "strings"),
    ("b'x'", "strings"),
    ("sin(t, x=1)", "keyword arguments"),
    ("sin(**t)", "'**' arguments"),
    ("max(*t)", "starred arguments"),
    ("t(2)", "'t' is not a function"),
    ("pi(2)", "'pi' is not a function"),
    ("sin(1)(2)", "only named functions"),
    ("sin(1, 2)", "sin() takes 1 argument, got 2"),
    ("atan2(t)", "atan2() takes 2 arguments, got 1"),
    ("sat(t, 1)", "sat() takes 3 arguments, got 2"),
    ("min(t)", "min() takes at least 2 arguments, got 1"),
    ("sin()", "sin() takes 1 argument, got 0"),
    ("sin", "'sin' is a function"),
    ("[1, 2]", "lists"),
    ("{1, 2}", "sets"),
    ("{1: 2}", "dictionaries"),
    ("1, 2", "tuples"),
    ("1 if t else 2", "'if ... else'"),
    ("t and 1", "'and' / 'or'"),
    ("not t", "'not'"),
    ("~t", "'~'"),
    ("t % 2", "'%'"),
    ("t // 2", "'//'"),
    ("t & 1", "'&'"),
    ("t @ t", "'@'"),
    ("t << 1", "'<<'"),
    ("t is 1", "'is'"),
    ("t in t", "'in'"),
    ("(y := 1)", "':='"),
    ("True", "'True'"),
    ("None", "'None'"),
    ("...", "'Ellipsis'"),
    ("1j", "complex"),
])
def test_refusals(text, fragment):
    with pytest.raises(ValueError) as info:
        compile_expression(text)
    message = str(info.value)
    assert message.startswith("input expression: ")
    assert fragment in message
    assert "\n" not in message


def test_unknown_name_message_lists_what_is_allowed():
    with pytest.raises(ValueError) as info:
        compile_expression("__import__('os')", ("t", "th0", "th1"))
    message = str(info.value)
    assert message.startswith("input expression: name '__import__' is not allowed "
                              "(allowed: t, th0, th1, pi, e, functions sin, cos, ")
    for name in FUNCTIONS:
        assert name in message


@pytest.mark.parametrize("text", ["2*(t", "2 +* 3", "sin(t", "t t", "3,,2", "=1", "1 +",
                                  "t.*", "2**", "import os", "t; 1"])
def test_syntax_errors(text):
    with pytest.raises(ValueError, match=r"^input expression: invalid syntax at ") as info:
        compile_expression(text)
    assert "Traceback" not in str(info.value)
    assert "\n" not in str(info.value)


def test_syntax_error_column_refers_to_typed_text():
    # "^" becomes "**" internally: the column must still match what was typed
    with pytest.raises(ValueError, match="column 7"):
        compile_expression("t^2 + )")


@pytest.mark.parametrize("text, column, what", [
    ("1 # 2*t", 3, "'#' (comments are not allowed)"),
    ("1 +\n 2", 4, "U+000A"),
    ("1 +\r 2", 4, "U+000D"),
    ("t\t+ 1", 2, "U+0009"),
    ("t + 1\u2028", 6, "U+2028"),
    ("t\x85", 2, "U+0085"),
    ("t; 1", 2, "';'"),
    ("t \\ 2", 3, "'\\\\'"),
    ("th\u00e9", 3, "U+00E9"),
])
def test_characters_outside_the_grammar_refused(text, column, what):
    """A comment or a line break would survive as code where the text is shown
    (Python's parser drops ``# ...``: ``1 # 2*t`` would run as u = 1)."""
    with pytest.raises(ValueError) as info:
        compile_expression(text)
    message = str(info.value)
    assert message.startswith(f"input expression: invalid syntax at column {column} ")
    assert what in message and "\n" not in message and "\r" not in message
    with pytest.raises(ValueError, match=f"column {column} "):
        compile_input(text, ("tau",), ("th", "dth"))


def test_too_long_refused():
    text = "+".join(["t"] * (MAX_LENGTH // 2 + 1))
    assert len(text) > MAX_LENGTH
    with pytest.raises(ValueError, match="too long"):
        compile_expression(text)


def test_deep_nesting_refused_cleanly():
    with pytest.raises(ValueError, match="input expression: "):
        compile_expression("-" * 900 + "1")
    with pytest.raises(ValueError, match="input expression: "):
        compile_expression("(" * 300 + "1" + ")" * 300)
    # long but flat enough is fine
    assert compile_expression("+".join(["1"] * 150))(t=0.0) == 150.0


@pytest.mark.parametrize("text", ["", "   ", "\n"])
def test_empty_refused(text):
    with pytest.raises(ValueError, match="empty"):
        compile_expression(text)


def test_not_a_string():
    with pytest.raises(TypeError):
        compile_expression(3.0)


def test_no_builtins_reachable():
    expr = compile_expression("sin(t)")
    assert expr._fast.__globals__["__builtins__"] == {}
    for key in expr._fast.__globals__:
        assert key == "__builtins__" or key.startswith("__dl_")
