"""Issue 11, hardening: no text a user types or a file holds ever becomes code.

* Octave: hostile descriptions, units, parameter descriptions and names are exported, the
  files are run by the real octave-cli, and a sentinel file that the hostile text tries to
  create (``system('touch PWNED')``) never appears, while the run gives dynalab's numbers;
* Python: hostile names and titles given to the code generator of derived models are
  renamed or written as comments (a sentinel is never created); text given to
  `from_lagrangian` is refused (sympify would evaluate it);
* input expressions accept no comment, line break nor control character (``1 # 2*t``
  would silently run as u = 1);
* model files: inputs that are small but would cost minutes or gigabytes (``10^10^10``,
  ``(th+1)^3000``, ``/dev/zero``, 200,000 parameters, binary data) are answered within
  seconds with one line naming the file.
"""

from __future__ import annotations

import dataclasses
import os
import re
import subprocess
import time

import numpy as np
import pytest
from helpers import seconds, simulation_input

from dynalab.cli import main
from dynalab.compare import compare_result, read_results
from dynalab.export_m import (ExportError, export_m, octave_comment_text, octave_name,
                              octave_string)
from dynalab.models import DrivenPendulum, MassSpringDamper
from dynalab.simulate import simulate

sp = pytest.importorskip("sympy")
from sympy.physics.mechanics import dynamicsymbols  # noqa: E402

from dynalab.symbolic import codegen, from_lagrangian, load_model, parse_model_text  # noqa: E402
from dynalab.symbolic.model_file import MAX_FILE_BYTES, ModelFileError  # noqa: E402

import octave  # noqa: E402  (tests/octave.py)

T = dynamicsymbols._t
SENTINEL = "PWNED"
TOUCH = f"system('touch {SENTINEL}')"

#: Texts that try to leave a comment or a string in the exported files.
HOSTILE = [
    f"mass\n{TOUCH}; %",
    f"mass\r{TOUCH}; %",
    f"mass\r\n{TOUCH}; %",
    f"a\u2028{TOUCH}; %",
    f"a\u2029{TOUCH};",
    f"a\x85{TOUCH};",
    f"a\x0b{TOUCH};\x0c{TOUCH};",
    f"\n%{{\n{TOUCH};\n%}}\n",
    f"%}}\n{TOUCH};\n%{{",
    f"#{{\n{TOUCH};\n#}}",
    f"it's'); {TOUCH}; disp('",
    f'say "hi"); {TOUCH}; disp("',
    f"kg ... \n{TOUCH}",
    f"# {TOUCH}\n{TOUCH}",
    f"end\n{TOUCH}\nfunction y = z()",
    f"\\\n{TOUCH}",
    f"\u202e{TOUCH}\u202c",
]


def _hostile_pendulum(text: str) -> DrivenPendulum:
    """The driven pendulum with `text` in every free-text field the export writes."""
    model = DrivenPendulum(b=0.5)
    model.description = text
    model.state_units = (text, "rad/s" + text)
    model.input_units = (text,)
    model.parameters = tuple(dataclasses.replace(p, description=text, unit=text)
                             for p in model.parameters)
    return model


def _run_all(folder, names):
    calls = "\n".join(f"try\n  {n}_run;\ncatch err\n  fprintf('FAILED {n}: %s\\n', err.message);\nend"
                      for n in names)
    return subprocess.run([octave.OCTAVE, "--no-gui", "--norc", "--quiet", "--eval",
                           "dynalab_no_plot = true;\n" + calls],
                          cwd=folder, capture_output=True, text=True, timeout=300)


# ----------------------------------------------------------------------------- the printers


@pytest.mark.parametrize("text", HOSTILE)
def test_printers_emit_one_token(text):
    comment = octave_comment_text(text)
    string = octave_string(text)
    for out in (comment, string):
        assert len(out.splitlines()) == 1 and "\n" not in out and "\r" not in out
        assert not any(ch in out for ch in "\x85\u2028\u2029\x0b\x0c\u202e")
    assert "%{" not in comment and "%}" not in comment and "#{" not in comment
    # a string is one literal: quotes doubled inside, one at each end
    assert string.startswith("'") and string.endswith("'")
    assert "'" not in string[1:-1].replace("''", "")


@pytest.mark.parametrize("name", ["end", "9a", "_x", "a b", "a\nb", "x;y", "θ", "", 3, "a" * 64])
def test_octave_name_refuses(name):
    with pytest.raises(ExportError) as info:
        octave_name(name, "state name")
    assert "state name" in str(info.value) and "\n" not in str(info.value)


# ----------------------------------------------------------------------------- Octave


@pytest.mark.requires_octave
def test_hostile_texts_never_run_in_octave(tmp_path):
    """Every hostile text is exported and run: the sentinel never appears, numbers match."""
    names = [f"hostile{k}" for k in range(len(HOSTILE))]
    for name, text in zip(names, HOSTILE):
        files = export_m(_hostile_pendulum(text), tmp_path, tspan=(0, 2), name=name,
                         u="0.5*sin(2*t)")
        for path in (files.rhs, files.run):
            with open(path, encoding="utf-8") as fh:
                content = fh.read()
            # the text survives only in comments and quoted strings
            for line in content.split("\n"):
                assert not any(ch in line for ch in "\r\x0b\x0c\x85\u2028\u2029\u202e")
                code = re.sub(r"'(?:[^']|'')*'", "''", line).split("%", 1)[0]
                assert "system" not in code, line
                assert line.strip() not in ("%{", "%}", "#{", "#}"), line
    proc = _run_all(tmp_path, names)
    assert proc.returncode == 0, proc.stderr
    assert "FAILED" not in proc.stdout, proc.stdout
    assert not (tmp_path / SENTINEL).exists()
    plain = DrivenPendulum(b=0.5)
    reference = simulate(plain, (0, 2), u=simulation_input(plain, "0.5*sin(2*t)"))
    for name in names:
        t, x = read_results(tmp_path / f"{name}_octave.csv", DrivenPendulum())
        assert len(t) == reference.stats.nsteps + 1
        assert compare_result(reference, t, x, "octave").max_rel_diff < 1e-12


@pytest.mark.requires_octave
def test_hostile_texts_of_a_derived_model_never_run_in_octave(tmp_path):
    """A derived model (Lagrangian path of export-m) with hostile text in its class fields."""
    th = dynamicsymbols("th")
    m, k = sp.symbols("m k", positive=True)
    model = from_lagrangian(m * th.diff(T) ** 2 / 2 - k * th ** 2 / 2, [th],
                            params={m: (1.0, "kg"), k: (4.0, "N/m")}, name="osc", x0=[1.0, 0.0])
    cls = type(model)
    cls.description = HOSTILE[0] + HOSTILE[7]
    cls.coordinate_units = (HOSTILE[3],)
    cls.state_units = (HOSTILE[1], HOSTILE[10])
    cls.parameters = tuple(dataclasses.replace(p, description=HOSTILE[8], unit=HOSTILE[11])
                           for p in cls.parameters)
    export_m(model, tmp_path, tspan=(0, 3), name="osc")
    proc = _run_all(tmp_path, ["osc"])
    assert proc.returncode == 0 and "FAILED" not in proc.stdout, proc.stdout + proc.stderr
    assert not (tmp_path / SENTINEL).exists()
    t, x = read_results(tmp_path / "osc_octave.csv", model)
    np.testing.assert_allclose(x[:, 0], np.cos(2.0 * t), atol=1e-2)  # omega = sqrt(k/m) = 2


@pytest.mark.parametrize("u", ["1 # 2*t", "1\nsystem('touch PWNED')", "1 %{", "t; 1",
                               "1\r2", "0.5*sin(t)\u2028"])
def test_hostile_input_expressions_refused_by_export(tmp_path, u):
    with pytest.raises(ExportError) as info:
        export_m(MassSpringDamper(), tmp_path, u=u)
    message = str(info.value)
    assert "\n" not in message and "\r" not in message and "column" in message
    assert not os.listdir(tmp_path)  # nothing half-written


def test_hostile_state_name_refused_by_export(tmp_path):
    model = MassSpringDamper()
    model.state_names = ("x", "v');system('touch PWNED');%")
    with pytest.raises(ExportError, match="state name") as info:
        export_m(model, tmp_path)
    assert "\n" not in str(info.value)
    assert not os.listdir(tmp_path)


def test_cli_refuses_a_comment_in_u(tmp_path, capsys):
    assert main(["run", "pendulum", "--u", "1 # 2*t", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "'#'" in err and "column 3" in err
    assert not os.listdir(tmp_path)


# ----------------------------------------------------------------------------- Python


def _sentinel_payload(folder) -> str:
    return f"__import__('pathlib').Path({str(folder / SENTINEL)!r}).touch()"


def test_from_lagrangian_refuses_text(tmp_path):
    th = dynamicsymbols("th")
    m = sp.Symbol("m")
    payload = _sentinel_payload(tmp_path)
    for kwargs in ({"L": payload}, {"L": m * th.diff(T) ** 2 / 2, "dissipation": payload},
                   {"L": m * th.diff(T) ** 2 / 2, "forces": [payload]},
                   {"L": m * th.diff(T) ** 2 / 2, "forces": payload},
                   {"L": m * th.diff(T) ** 2 / 2, "forces": {th: payload}}):
        with pytest.raises(TypeError, match="got a string") as info:
            from_lagrangian(q=[th], params={m: 1.0}, **kwargs)
        assert "\n" not in str(info.value)
    assert not (tmp_path / SENTINEL).exists()


@pytest.mark.parametrize("text", [HOSTILE[0], HOSTILE[3], "a\tb", "a\x00"])
def test_from_lagrangian_refuses_control_characters_in_text(text):
    th = dynamicsymbols("th")
    m = sp.Symbol("m")
    L = m * th.diff(T) ** 2 / 2
    for kwargs in ({"description": text}, {"coordinate_units": [text]},
                   {"params": {m: (1.0, text)}}, {"params": {m: (1.0, "kg", text)}}):
        kwargs = {"params": {m: 1.0}, **kwargs}
        with pytest.raises(ValueError, match="control character U\\+") as info:
            from_lagrangian(L, [th], **kwargs)
        assert "\n" not in str(info.value)


@pytest.mark.parametrize("name", ["f", "dtype", "lambda_",
                                  "match", "make_"])
def test_parameter_named_like_generated_code_works(name):
    """A parameter named ``f`` (the generated scalar rhs) used to give a traceback."""
    q = dynamicsymbols("q")
    m, p = sp.Symbol("m", positive=True), sp.Symbol(name)
    L = m * q.diff(T) ** 2 / 2 + p * sp.cos(q)  # p*sin(q) in the forcing, p not hoisted
    model = from_lagrangian(L, [q], params={m: 2.0, p: 3.0})
    np.testing.assert_allclose(model.rhs(0.0, [1.0, 0.5], []), [0.5, -1.5 * np.sin(1.0)],
                               rtol=1e-15)
    res = simulate(model, (0, 2), x0=[1.0, 0.0])
    ref = simulate(from_lagrangian(L.subs(p, sp.Symbol("k")), [q],
                                   params={m: 2.0, sp.Symbol("k"): 3.0}), (0, 2), x0=[1.0, 0.0])
    np.testing.assert_array_equal(res.x, ref.x)


@pytest.mark.parametrize("name", ["rhs", "scalar_rhs", "kernel", "kernel_constants", "make",
                                  "t", "sin", "_x", "lambda"])
def test_parameter_named_like_generated_code_refused_cleanly(name):
    q = dynamicsymbols("q")
    m, p = sp.Symbol("m", positive=True), sp.Symbol(name)
    with pytest.raises(ValueError, match=f"parameter name '{name}'") as info:
        from_lagrangian(m * q.diff(T) ** 2 / 2 + p * sp.cos(q), [q], params={m: 2.0, p: 3.0})
    assert "\n" not in str(info.value)


def _spec(q, dq, m, k, t):
    return codegen.Spec(params=(m, k), q=(q,), dq=(dq,), u=(), t=t,
                        M=sp.Matrix([[m]]), F=sp.Matrix([-k * sp.sin(q)]),
                        energy=m * dq ** 2 / 2 - k * sp.cos(q), potential=-k * sp.cos(q),
                        gravity=sp.Matrix([k * sp.sin(q)]))


def test_codegen_renames_hostile_symbol_names(tmp_path):
    """Symbols whose names are Python code, and a title with line breaks, stay harmless."""
    payload = _sentinel_payload(tmp_path)
    q = sp.Symbol(f"x); {payload} #")
    dq = sp.Symbol(f"\n{payload}\n")
    m, k = sp.Symbol("lambda"), sp.Symbol("f")
    title = f"model\n{payload}\r{payload}\u2028{payload}"
    source, make, kernel = codegen.generate(_spec(q, dq, m, k, sp.Symbol("t")), title=title)
    lines = source.splitlines()
    assert lines[0].startswith("# Generated by dynalab.symbolic for model?")
    assert all(payload not in line for line in lines[1:])  # only in the title comment
    funcs = make(2.0, 3.0)
    np.testing.assert_allclose(funcs["rhs"](0.0, [1.0, 0.5], ()), [0.5, -1.5 * np.sin(1.0)],
                               rtol=1e-15)
    assert kernel is not None
    assert not (tmp_path / SENTINEL).exists()


def test_codegen_refuses_stray_symbols_and_undefined_functions(tmp_path):
    q, dq, m, k, t = sp.symbols("q dq m k t")
    spec = _spec(q, dq, m, k, t)
    spec.F = sp.Matrix([sp.Symbol(_sentinel_payload(tmp_path))])
    with pytest.raises(ValueError, match="neither states"):
        codegen.generate(spec)
    spec.F = sp.Matrix([sp.Function("__import__")(q)])
    with pytest.raises(ValueError, match="undefined functions"):
        codegen.generate(spec)
    assert not (tmp_path / SENTINEL).exists()


def test_large_powers_are_not_expanded():
    """``(q + 1)^3000`` in a Lagrangian given as sympy: no expansion (it took minutes)."""
    q = dynamicsymbols("q")
    m = sp.Symbol("m", positive=True)
    start = time.perf_counter()
    model = from_lagrangian(m * q.diff(T) ** 2 / 2 - (q + 1) ** 3000 / 3000, [q],
                            params={m: 1.0})
    assert time.perf_counter() - start < seconds(10)
    np.testing.assert_allclose(model.rhs(0.0, [0.0, 0.0], [])[1], -1.0, rtol=1e-12)


# ----------------------------------------------------------------------------- model files

BASE = """\
kinetic = "m*dth^2/2"
potential = "{potential}"
[coordinates]
th = "rad"
[parameters]
m = 1.0
"""


def _timed_error(path):
    start = time.perf_counter()
    with pytest.raises(ModelFileError) as info:
        load_model(path)
    assert time.perf_counter() - start < seconds(10)
    message = str(info.value)
    assert "\n" not in message and "\r" not in message
    return message


@pytest.mark.parametrize("potential, words", [
    ("10^10^10", ["line 2", "potential", "exponent 1e+10 is too large"]),
    ("(th+1)^3000", ["line 2", "potential", "exponent 3000 is too large"]),
    ("th^-101", ["potential", "exponent -101"]),
    ("((th+1)^20)^20", ["potential", "nested powers"]),
    ("2^(5*40)", ["potential", "exponent 200"]),
    ("1e999*th", ["potential", "number too large"]),
    ("9" * 400 + "*th", ["potential", "number too large"]),
    ("(10^99)^99", ["potential", "nested powers"]),
    ("+".join(["th"] * 1200), ["potential", "too large", "parts"]),
    ("th^2 # + m", ["line 2", "potential", "'#' at column 6", "no comments"]),
    ("th^2; m", ["potential", "';' at column 5"]),
    ("th^2\\n + m", ["potential", "U+000A at column 5"]),
    ("th^2\\u2028", ["potential", "U+2028"]),
])
def test_costly_or_foreign_expressions_refused_quickly(tmp_path, potential, words):
    path = tmp_path / "model.toml"
    path.write_text(BASE.format(potential=potential), encoding="utf-8")
    message = _timed_error(path)
    assert "model.toml" in message
    for word in words:
        assert word in message, message


@pytest.mark.parametrize("field, value, key", [
    ('description = "{}"\n', "a\\nsystem('touch x'); %", "description"),
    ('description = "{}"\n', "a\\rb", "description"),
    ('description = "{}"\n', "a\\u2028b", "description"),
    ('description = "{}"\n', "a\\u0085b", "description"),
    ('description = "{}"\n', "a\\tb", "description"),
    ("", "kg\\nx", "parameters.k"),
    ("[inputs]", "N\\u2029m", "inputs.F"),
])
def test_control_characters_in_text_fields_refused(tmp_path, field, value, key):
    text = (field.format(value) + BASE.format(potential="th^2")) if field.startswith("desc") \
        else BASE.format(potential="th^2") + f'k = {{ value = 1.0, unit = "{value}" }}\n'
    if field == "[inputs]":
        text = BASE.format(potential="th^2") + f'[inputs]\nF = {{ description = "{value}" }}\n'
    path = tmp_path / "model.toml"
    path.write_text(text, encoding="utf-8")
    message = _timed_error(path)
    assert f"{key}:" in message and "control character U+" in message and "line " in message


def test_huge_files_refused_before_reading(tmp_path):
    big = tmp_path / "big.toml"
    big.write_text(BASE.format(potential="th^2") + "# " + "x" * (2 << 20) + "\n")
    assert "big.toml: too large" in _timed_error(big)
    if os.path.exists("/dev/zero"):
        assert "/dev/zero: too large" in _timed_error("/dev/zero")
    with pytest.raises(ModelFileError, match="too large"):
        parse_model_text("#" * (MAX_FILE_BYTES + 1), "text.toml")


def test_binary_file_named_in_the_message(tmp_path):
    path = tmp_path / "data.toml"
    path.write_bytes(bytes(range(256)) * 8)
    message = _timed_error(path)
    assert "data.toml" in message and "not UTF-8" in message
    nul = tmp_path / "nul.toml"
    nul.write_bytes(b"\x00" * 1000)
    message = _timed_error(nul)
    assert "nul.toml" in message and "not valid TOML" in message


def test_many_parameters_answered_quickly(tmp_path):
    many = tmp_path / "many.toml"
    many.write_text(BASE.format(potential="th^2")
                    + "".join(f"p{i} = 1.0\n" for i in range(200_000)))
    assert "many.toml: too large" in _timed_error(many)
    fewer = tmp_path / "fewer.toml"
    fewer.write_text(BASE.format(potential="th^2") + "".join(f"p{i} = 1.0\n" for i in range(5000)))
    message = _timed_error(fewer)
    assert "fewer.toml, line 5: parameters:" in message and "at most 1000 parameters" in message
    coords = tmp_path / "coords.toml"
    coords.write_text('kinetic = "1"\n[coordinates]\n'
                      + "".join(f'q{i} = "m"\n' for i in range(200)))
    assert "at most 50 coordinates" in _timed_error(coords)


def test_parameter_named_f_in_a_model_file(tmp_path):
    path = tmp_path / "f.toml"
    path.write_text(BASE.format(potential="f*cos(th)") + "f = 2.0\n")
    model = load_model(path)
    np.testing.assert_allclose(model.rhs(0.0, [1.0, 0.0], []), [0.0, 2.0 * np.sin(1.0)],
                               rtol=1e-15)


def test_numbers_as_sympy_reads_them(tmp_path):
    """The expression built from the checked tree is the one sympy's parser made."""
    from sympy.parsing.sympy_parser import parse_expr

    from dynalab.symbolic.model_file import parse_expression

    th, m = sp.Symbol("th"), sp.Symbol("m")
    for text in ["m*th^2/2 + 0.1*th - 1e-3", "-2^2*th + 3/4", "sin(th)^2 + 1.5e2*exp(-th)",
                 "atan2(th, 2) - +th + pi*e", "(th + 1)^3*0.123456789012345678"]:
        ours = parse_expression(text, {"th": th, "m": m}, "")
        theirs = parse_expr(text.replace("^", "**"), local_dict={"th": th, "m": m, "e": sp.E})
        assert ours == theirs, text
