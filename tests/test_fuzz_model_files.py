"""Fuzz model files (issue 11): whatever a file holds, dynalab answers in one line.

Model files are put together from plausible pieces (the keys and tables of
``examples/models/damped_pendulum.toml``) and hostile ones (expressions that are
code, huge powers, deep nesting, control characters, keys in the wrong place, wrong
types, binary bytes). Each file goes through ``dynalab show`` and a short
``dynalab run`` in-process. Every example must end with exit code 0, 1 (a run
stopped early, with its warning) or 2 (one error line), never a traceback, within a
time bound, and must never run what it holds (a sentinel file is never created).

Hypothesis runs derandomized with a bounded number of examples, so CI is reproducible.
"""

from __future__ import annotations

import contextlib
import io
import os
import time

import pytest
from helpers import seconds

hypothesis = pytest.importorskip("hypothesis")
pytest.importorskip("sympy")
from hypothesis import HealthCheck, event, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from dynalab.cli import main  # noqa: E402

SECONDS_PER_EXAMPLE = seconds(15.0)
SENTINEL = "PWNED_BY_MODEL_FILE"

# Expressions: good ones, near misses, and ones that must never be code.
expression = st.one_of(
    st.sampled_from([
        "m*l^2*dth^2/2", "m*g*l*(1 - cos(th))", "b*dth^2/2", "tau", "0", "th^8",
        "exp(th)", "sqrt(th^2 + 1)", "sin(th)*dth", "t*th",
        # hostile
        f"__import__('os').system('touch {SENTINEL}')", f"open('{SENTINEL}', 'w')",
        "10^10^10", "(th+1)^3000", "th^-200", "(" * 300 + "th" + ")" * 300, "1e999",
        "th # comment", "th\nsystem('x')", "lambda: 0", "[th]", "th.real", "th[0]",
        "sin(th", "th +", "'text'", "\x00", "\u2028th", "nope*th", "dth(t)", "1/0",
    ]),
    st.text(alphabet="thdmlgb0123456789+-*/^(). ", max_size=30),
)
text = st.one_of(
    st.sampled_from(["rad", "N m", "kg", "", "1", "mass\nsystem('touch x'); %",
                     "a\rb", "%{", "'", '"', "\u202e", "x" * 300]),
    st.text(max_size=10),
)
# Parameter values: ordinary ones and the special ones. (Not a friction of 1e16: that
# file is valid and stiff, and ode45 takes its million steps, as Octave would; the step
# cap is tested where the solvers are.)
number = st.one_of(st.floats(-1e3, 1e3), st.integers(-1000, 1000),
                   st.sampled_from([float("nan"), float("inf"), -float("inf"), 0.0, -1.0,
                                    1e308, 5e-324, 10**30]))


def _toml_string(value: str) -> str:
    """A TOML basic string holding ``value`` (the file must say what we mean it to)."""
    out = []
    for ch in value:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        elif 0xD800 <= ord(ch) <= 0xDFFF:
            out.append("?")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _toml_number(value) -> str:
    if isinstance(value, float):
        if value != value:
            return "nan"
        if value in (float("inf"), float("-inf")):
            return "inf" if value > 0 else "-inf"
    return repr(value)


@st.composite
def model_file(draw) -> bytes:
    lines = [f"name = {_toml_string(draw(st.sampled_from(['fuzz', 'f', 'end', 'x y', 'ok_1'])))}"]
    if draw(st.booleans()):
        lines.append(f"description = {_toml_string(draw(text))}")
    for key in ("kinetic", "potential", "dissipation"):
        if draw(st.integers(0, 3)):
            lines.append(f"{key} = {_toml_string(draw(expression))}")
    if draw(st.booleans()):
        values = draw(st.lists(number, max_size=3))
        lines.append("x0 = [" + ", ".join(_toml_number(v) for v in values) + "]")
    tables = []
    coords = draw(st.lists(st.sampled_from(["th", "x", "q1", "t", "dth", "sin", "f"]),
                           min_size=0, max_size=3))
    tables.append("[coordinates]")
    for c in coords:
        tables.append(f"{c} = {{ unit = {_toml_string(draw(text))} }}")
    if draw(st.booleans()):
        tables.append("[inputs]")
        tables.append(f"tau = {{ unit = {_toml_string(draw(text))}, "
                      f"default = {_toml_number(draw(number))} }}")
    tables.append("[parameters]")
    for p in draw(st.lists(st.sampled_from(["m", "l", "g", "b", "f", "rhs", "pi"]), max_size=4)):
        tables.append(f"{p} = {{ value = {_toml_number(draw(number))}, "
                      f"unit = {_toml_string(draw(text))} }}")
    if draw(st.booleans()):
        tables.append("[forces]")
        tables.append(f"{draw(st.sampled_from(coords or ['th']))} = {_toml_string(draw(expression))}")
    if draw(st.booleans()):  # a top-level key after a table: it lands inside the table
        tables.append(f"x0 = [{_toml_number(draw(number))}, 0.0]")
    blob = "\n".join(lines + tables).encode("utf-8", "surrogatepass")
    if draw(st.integers(0, 9)) == 0:  # now and then, raw bytes in the middle
        cut = draw(st.integers(0, len(blob)))
        blob = blob[:cut] + draw(st.binary(max_size=8)) + blob[cut:]
    return blob


_BASE = {  # the pieces of a good file (the damped pendulum of examples/models)
    "kinetic": "m*l^2*dth^2/2", "potential": "m*g*l*(1 - cos(th))",
    "dissipation": "b*dth^2/2", "force": "tau", "unit": "rad", "input_unit": "N m",
    "description": "a pendulum", "m": 1.0, "l": 1.0, "g": 9.81, "b": 0.2,
}


@st.composite
def mutated_example(draw) -> bytes:
    """The good file with one or two of its pieces replaced: most of these load and run."""
    pieces = dict(_BASE)
    for key in draw(st.lists(st.sampled_from(sorted(pieces)), min_size=1, max_size=2)):
        if key in ("m", "l", "g", "b"):
            pieces[key] = draw(number)
        elif key in ("unit", "input_unit", "description"):
            pieces[key] = draw(text)
        else:
            pieces[key] = draw(expression)
    p = pieces
    return "\n".join([
        'name = "fuzz"', f"description = {_toml_string(p['description'])}",
        f"kinetic = {_toml_string(p['kinetic'])}", f"potential = {_toml_string(p['potential'])}",
        f"dissipation = {_toml_string(p['dissipation'])}", "x0 = [1.0, 0.0]",
        "[coordinates]", f"th = {{ unit = {_toml_string(p['unit'])} }}",
        "[inputs]", f"tau = {{ unit = {_toml_string(p['input_unit'])}, default = 0.0 }}",
        "[parameters]",
        *(f"{k} = {{ value = {_toml_number(p[k])} }}" for k in ("m", "l", "g", "b")),
        "[forces]", f"th = {_toml_string(p['force'])}",
    ]).encode("utf-8", "surrogatepass")


def _main(*argv) -> tuple[int, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(argv))
    return code, err.getvalue()


def _assert_answered(code: int, err: str, seconds: float) -> None:
    assert code in (0, 1, 2), (code, err)
    assert "Traceback" not in err and "internal error" not in err, err
    if code == 2:
        errors = [line for line in err.splitlines() if line.startswith("dynalab: error:")]
        assert len(errors) == 1, err
    assert seconds < SECONDS_PER_EXAMPLE


@settings(max_examples=60, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(blob=st.one_of(model_file(), mutated_example()))
def test_any_model_file_is_answered_in_one_line(tmp_path_factory, blob):
    folder = tmp_path_factory.mktemp("fuzz")
    path = folder / "model.toml"
    path.write_bytes(blob)
    cwd = os.getcwd()
    os.chdir(folder)  # (a sentinel written by an escaped expression would land here)
    try:
        start = time.perf_counter()
        code, err = _main("show", str(path))
        _assert_answered(code, err, time.perf_counter() - start)
        event(f"show: exit {code}")
        start = time.perf_counter()
        code, err = _main("run", str(path), "--t", "0,0.2", "--format", "csv",
                          "--out", str(folder / "out"))
        _assert_answered(code, err, time.perf_counter() - start)
        event(f"run: exit {code}")
    finally:
        os.chdir(cwd)
    assert not (folder / SENTINEL).exists()
    assert not (folder / "x").exists()
