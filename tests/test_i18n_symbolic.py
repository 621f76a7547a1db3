"""Symbolic modelling in Spanish: model-file errors, from_lagrangian / from_equations
messages, drawings and the default texts of a generated model.

The Spanish comes from the compiled catalog (``locale/es/LC_MESSAGES/dynalab.mo``);
English is the default of the test processes (``tests/conftest.py``).
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
import sympy as sp
from sympy.physics.mechanics import dynamicsymbols

from dynalab.i18n import language
from dynalab.symbolic import from_equations, from_lagrangian
from dynalab.symbolic.model_file import ModelFileError, load_model, parse_model_text

GOOD = """\
name = "pend"
kinetic = "m*l^2*dth^2/2"
potential = "m*g*l*(1 - cos(th))"

[coordinates]
th = { unit = "rad" }

[parameters]
m = { value = 1.0, unit = "kg" }
l = 1.0
g = 9.81
"""

RLC = """\
name = "rlc"
description = "series RLC circuit"

[states]
i = { unit = "A", derivative = "(v - R*i - q/C)/L" }
q = { unit = "C", derivative = "i" }

[inputs]
v = { unit = "V", default = 1.0 }

[parameters]
R = 10.0
L = 0.5
C = 0.01
"""


def _message(text, path="pend.toml", lang=None):
    with language(lang):
        with pytest.raises(ModelFileError) as info:
            parse_model_text(text, path)
    message = str(info.value)
    assert "\n" not in message
    return message


def _line_of(text, fragment):
    return next(n for n, line in enumerate(text.splitlines(), 1) if fragment in line)


@pytest.mark.parametrize("change, fragment, key, english, spanish", [
    (("[coordinates]", 'colour = "red"\n[coordinates]'), "colour", "colour",
     "unknown key (keys: name,", "clave desconocida (claves: name,"),
    (('"m*g*l*(1 - cos(th))"', '"m*g*l*(1 - cos(th)"'), "potential", "potential",
     "invalid syntax at column", "sintaxis no válida en la columna"),
    (('"m*l^2*dth^2/2"', '"m*l^2*dth^2/2 + k"'), "kinetic", "kinetic",
     "unknown name 'k' (coordinates: th; velocities: dth; parameters: m, l, g)",
     "nombre desconocido 'k' (coordenadas: th; velocidades: dth; parámetros: m, l, g)"),
    (("l = 1.0", 'l = { value = 1.0, unit = "m", domain = "big" }'), "l = {", "parameters.l",
     "domain must be one of real, positive, nonnegative",
     "el dominio debe ser uno de real, positive, nonnegative"),
    (("g = 9.81", "g = 9.81\nth = 2.0"), "th = 2.0", "parameters.th",
     "the name 'th' is already used (a coordinate)",
     "el nombre 'th' ya está en uso (una coordenada)"),
    (("g = 9.81", "g = 9.81\ndth = 2.0"), "dth = 2.0", "parameters.dth",
     "already used (the velocity of th)", "ya está en uso (la velocidad de th)"),
])
def test_a_broken_model_file_is_explained_in_spanish(change, fragment, key, english, spanish):
    text = GOOD.replace(*change)
    line = _line_of(text, fragment)
    en = _message(text)
    es = _message(text, lang="es")
    assert en.startswith(f"pend.toml, line {line}: {key}: ") and english in en
    assert es.startswith(f"pend.toml, línea {line}: {key}: ") and spanish in es
    assert english not in es


def test_a_missing_state_table_and_a_missing_state_in_spanish():
    text = GOOD.replace("[coordinates]\nth = { unit = \"rad\" }\n", "")
    assert "no [coordinates] or [states] table" in _message(text)
    es = _message(text, lang="es")
    assert es.startswith("pend.toml: no hay tabla [coordinates] ni [states]")
    rlc = RLC.replace('q = { unit = "C", derivative = "i" }', 'q = { unit = "C" }')
    line = _line_of(rlc, 'q = {')
    assert f"rlc.toml, line {line}: states.q: give its derivative dq/dt" in \
        _message(rlc, "rlc.toml")
    assert f"rlc.toml, línea {line}: states.q: falta su derivada dq/dt, por ejemplo " \
           '{ derivative = "-a*q", unit = "..." }' in _message(rlc, "rlc.toml", lang="es")


def test_not_toml_and_a_bad_character_in_spanish():
    es = _message('name = "pend\n', lang="es")
    assert es.startswith("pend.toml: no es TOML válido: ")
    text = GOOD.replace('"m*l^2*dth^2/2"', '"m*l^2*dth^2/2 # T"')
    assert "character '#' at column 15 is not allowed (no comments)" in _message(text)
    assert "el carácter '#' en la columna 15 no está permitido (no se admiten comentarios)" \
        in _message(text, lang="es")


def test_a_drawing_error_in_spanish():
    text = GOOD + '\n[draw]\npoints = { bob = ["l*sin(th)", "-l*cos(th)", "0"], o = ["0", "0"] }\n'
    line = _line_of(text, "points =")
    assert f"line {line}: draw.points.o: has 2 coordinates" in _message(text)
    es = _message(text, lang="es")
    assert f"pend.toml, línea {line}: draw.points.o: tiene 2 coordenadas y el primer punto " \
           "'bob' tiene 3: todos los puntos deben ser 2-D o todos 3-D" in es


def test_the_users_texts_are_shown_as_written_and_ours_are_translated(tmp_path):
    path = tmp_path / "pend.toml"
    path.write_text(GOOD.replace('l = 1.0', 'l = { value = 1.0, description = "the {rod}" }'),
                    encoding="utf-8")
    with language("es"):
        model = load_model(path)
    assert model.description == "archivo de modelo pend.toml"
    texts = {p.name: p.description for p in model.parameters}
    assert texts == {"m": "parámetro m", "l": "the {rod}", "g": "parámetro g"}
    assert model.equations.startswith("Derivado con LagrangesMethod de sympy")
    english = load_model(path)  # the cache keeps one class per language
    assert english.description == "model file pend.toml"
    assert {p.name: p.description for p in english.parameters}["m"] == "parameter m"
    assert english.equations.startswith("Derived with sympy's LagrangesMethod")
    with language("es"):
        rlc = parse_model_text(RLC, "rlc.toml")
    assert rlc.description == "series RLC circuit"  # the user's text, as written
    assert rlc.equations.startswith("Sistema de primer orden dx/dt = f(t, x, u)")


def test_from_lagrangian_and_from_equations_speak_spanish():
    q = dynamicsymbols("q")
    m, k = sp.symbols("m k")
    T = m * q.diff() ** 2 / 2
    with pytest.raises(ValueError, match="symbol 'k' is neither a coordinate"):
        from_lagrangian(T - k * q**2, [q], params={m: 1.0})
    with language("es"), pytest.raises(ValueError, match="el símbolo 'k' no es una coordenada, "
                                                         "una velocidad, una entrada ni un "
                                                         "parámetro"):
        from_lagrangian(T - k * q**2, [q], params={m: 1.0})
    with language("es"), pytest.raises(ValueError, match=r"forces: se esperaba 1 fuerza "
                                                         r"generalizada \(q\), se recibieron 2"):
        from_lagrangian(T, [q], params={m: 1.0}, forces=[0, 0])
    with language("es"):
        model = from_lagrangian(T - m * q**2, [q], params={m: 1.0})
    assert model.description == "modelo derivado de un lagrangiano (q)"
    x, a = sp.symbols("x a")
    with language("es"), pytest.raises(ValueError, match="el nombre de parámetro 'rhs' está "
                                                         "reservado"):
        from_equations({x: -a * x}, params={sp.Symbol("rhs"): 1.0})
    with language("es"), pytest.raises(ValueError, match=r"x0: se esperaba 1 valor, "
                                                         r"se recibieron 2"):
        from_equations({x: -a * x}, params={a: 1.0}, x0=[1.0, 2.0])
    with language("es"):
        first = from_equations({x: -a * x}, params={a: 1.0})
    assert first.description == "sistema de primer orden (x)"
    assert first.parameters[0].description == "parámetro a"


def test_the_cli_names_the_line_in_spanish_from_the_environment(tmp_path):
    bad = tmp_path / "pend.toml"
    bad.write_text(GOOD.replace('"m*l^2*dth^2/2"', '"m*l^2*dth^2/2 + k"'), encoding="utf-8")
    env = {k: v for k, v in os.environ.items() if k not in ("LANGUAGE", "LC_ALL", "LC_MESSAGES")}
    env["LANG"] = "es_MX.UTF-8"
    out = subprocess.run([sys.executable, "-m", "dynalab", "show", str(bad)], env=env,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    err = out.stderr.strip()
    assert len(err.splitlines()) == 1
    assert f"{bad}, línea 2: kinetic: nombre desconocido 'k' (coordenadas: th;" in err

