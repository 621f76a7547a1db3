"""Spanish messages of the core and the solvers (issue 17): argument checks, odeset, the
solvers' warnings and stop messages, expressions, ``simulate(..., lang=)``, ``res.lang``,
``res.plot(lang=)`` and ``sweep(..., lang=)``. The Spanish comes from the compiled catalog."""

from __future__ import annotations

import warnings

import pytest

import dynalab
from dynalab import odeset, simulate
from dynalab.expressions import compile_expression, compile_input
from dynalab.i18n import current_language, language
from dynalab.solvers.step_control import SolverWarning


def _message(call, *args, **kwargs):
    with pytest.raises((ValueError, TypeError)) as info:
        call(*args, **kwargs)
    return str(info.value)


def test_a_bad_tspan_is_spanish_under_language_es():
    with language("es"):
        spanish = _message(dynalab.ode45, lambda t, y: -y, [0], [1.0])
    english = _message(dynalab.ode45, lambda t, y: -y, [0], [1.0])
    assert spanish == "tspan debe tener al menos 2 elementos [t0, tf]; se recibió [0]"
    assert english == "tspan must have at least 2 elements [t0, tf], got [0]"


def test_a_bad_x0_is_spanish_with_simulate_lang_es():
    spanish = _message(simulate, "pendulum", (0, 1), x0=[1, 2, 3], lang="es")
    assert spanish == "x0 debe tener 2 valores (th, dth); se recibieron 3"
    assert _message(simulate, "pendulum", (0, 1), x0=[1, 2, 3]) == \
        "x0 must have 2 values (th, dth), got 3"
    # the language ends with the call
    assert current_language() == "en"


def test_odeset_names_a_bad_option_in_spanish():
    with language("es"):
        unknown = _message(odeset, "RelTools", 1e-6)
        value = _message(odeset, RelTol=-1)
        odd = _message(odeset, "RelTol")
    assert unknown.startswith("opción desconocida 'RelTools'; las opciones válidas son: RelTol")
    assert value == "RelTol debe ser un número positivo y finito; se recibió -1"
    assert odd == "odeset espera pares nombre/valor; se recibió un número impar de argumentos"
    assert _message(odeset, "RelTools", 1e-6).startswith("unknown option 'RelTools'")


def test_an_option_keyword_refused_by_a_fixed_step_solver_in_spanish():
    message = _message(simulate, "pendulum", (0, 1), solver="rk4", h=0.01, reltol=1e-6,
                       lang="es")
    assert message == ("el integrador de paso fijo 'rk4' no usa reltol=; solo recibe el "
                       "tamaño de paso h")


def test_an_unknown_lang_is_one_line_naming_lang():
    for call in (lambda: simulate("pendulum", (0, 1), lang="fr"),
                 lambda: dynalab.sweep("pendulum", (0, 1), lang="fr")):
        with pytest.raises(ValueError) as info:
            call()
        message = str(info.value)
        assert "\n" not in message and message.startswith("lang ") and "'fr'" in message
    res = simulate("pendulum", (0, 0.1))
    with pytest.raises(ValueError, match=r"^lang .*'fr'"):
        res.plot(lang="fr")


def test_the_numbers_do_not_depend_on_the_language():
    runs = {lang: simulate("pendulum", (0, 5), x0=[1, 0], lang=lang) for lang in ("en", "es")}
    en, es = runs["en"], runs["es"]
    assert en.t.tobytes() == es.t.tobytes() and en.x.tobytes() == es.x.tobytes()
    assert en.stats == es.stats
    loops = {lang: simulate("pendulum", (0, 5), x0=[1, 0], loop="numpy", lang=lang)
             for lang in ("en", "es")}
    assert loops["en"].x.tobytes() == loops["es"].x.tobytes()


def test_the_result_keeps_its_language():
    assert simulate("pendulum", (0, 0.1)).lang is None
    assert simulate("pendulum", (0, 0.1), lang="es").lang == "es"
    assert simulate("pendulum", (0, 0.1), lang="es_MX").lang == "es"
    assert simulate("pendulum", (0, 0.1), lang="en").lang == "en"


def test_plot_draws_in_the_language_of_the_run(monkeypatch):
    import dynalab.plotting

    seen = []

    def fake_plot(res, **kwargs):
        seen.append(current_language())
        return None

    monkeypatch.setattr(dynalab.plotting, "plot_simulation", fake_plot)
    res = simulate("pendulum", (0, 0.1), lang="es")
    res.plot()
    res.plot(lang="en")
    simulate("pendulum", (0, 0.1)).plot(lang="es")
    simulate("pendulum", (0, 0.1)).plot()
    assert seen == ["es", "en", "es", "en"]


def test_the_stop_message_and_its_warning_are_spanish():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = simulate("pendulum", (0, 50), max_steps=20, lang="es")
        english = simulate("pendulum", (0, 50), max_steps=20)
    assert not res.success
    assert res.message.startswith("la integración se detuvo antes de tf = 50: se alcanzaron "
                                  "20 intentos de paso (MaxSteps)")
    assert english.message.startswith("integration stopped before tf = 50: 20 step attempts")
    texts = [str(w.message) for w in caught if issubclass(w.category, SolverWarning)]
    assert texts[0].startswith("ode45: la integración se detuvo")
    assert texts[1].startswith("ode45: integration stopped")
    done = simulate("pendulum", (0, 1), loop="numpy", lang="es")
    assert done.message == "la integración llegó a tf"


def test_a_sweep_speaks_its_language_in_each_variant():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        batch = dynalab.sweep("scara", (0, 50), u=[[1, 0, 0, 0], [2, 0, 0, 0]], max_steps=20,
                              lang="es")
        alone = dynalab.sweep("pendulum", (0, 50), x0=[[1, 0], [2, 0]], max_steps=20,
                              lang="es")
    assert batch.vectorised and not alone.vectorised
    assert batch.lang == alone.lang == "es"
    assert alone[0].message.startswith("la integración se detuvo") and alone[1].lang == "es"
    assert any("variantes se detuvieron" in str(w.message) for w in caught)
    assert batch[0].message.startswith("la integración se detuvo")  # made after the call
    assert batch[1].lang == "es"
    with pytest.raises(IndexError, match="fuera de rango"):
        with language("es"):
            batch[5]


def test_expression_errors_are_spanish():
    with language("es"):
        syntax = _message(compile_expression, "sin(t")
        name = _message(compile_expression, "__import__('os')")
        count = _message(compile_input, "1, 2", ["tau"], ["th", "dth"])
    assert syntax.startswith("expresión de entrada: sintaxis no válida al final de 'sin(t'")
    assert "nunca se cierra: agregue ')'" in syntax
    assert name.startswith("expresión de entrada: el nombre '__import__' no está permitido")
    assert count == "--u necesita 1 valor (tau); se recibieron 2"
    assert _message(compile_input, "1, 2", ["tau"], ["th", "dth"]) == \
        "--u needs 1 value (tau), got 2"


def test_solver_argument_messages_are_spanish():
    with language("es"):
        h = _message(dynalab.rk4, lambda t, y: -y, [0, 1], [1.0], -1)
        loop = _message(dynalab.ode45, lambda t, y: -y, [0, 1], [1.0], loop="fast")
        length = _message(dynalab.ode45, lambda t, y: [1.0, 2.0], [0, 1], [1.0])
        stats = dynalab.result.OdeStats(nsteps=3, nfailed=1, nfevals=25).report()
    assert h == "h debe ser un tamaño de paso positivo y finito; se recibió -1"
    assert loop == "loop debe ser uno de 'auto', 'numpy', 'scalar'; se recibió 'fast'"
    assert length.startswith("f(t, y) debe devolver 1 valor (uno por componente de y0)")
    assert stats.splitlines()[0].startswith("Número de pasos exitosos:")
    assert dynalab.result.OdeStats(nsteps=3).report().startswith("Number of successful steps: 3")


def test_trajectory_errors_are_spanish():
    from dynalab.trajectories import quintic

    with language("es"):
        message = _message(quintic, [0, 0], [1, 1], -2.0)
    assert message == "`T` debe ser una duración positiva y finita (s); se recibió -2.0."
    assert _message(quintic, [0, 0], [1, 1], -2.0) == \
        "`T` must be a positive finite duration (s), got -2.0."


def test_the_environment_language_reaches_the_messages():
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k not in ("LANGUAGE", "LC_ALL", "LC_MESSAGES")}
    env["LANG"] = "es_MX.UTF-8"
    code = ("import dynalab\n"
            "try:\n    dynalab.odeset(AbsTol='x')\n"
            "except ValueError as exc:\n    print(exc)\n")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True).stdout
    assert out.strip() == ("AbsTol debe ser un número positivo o un vector de números "
                           "positivos; se recibió 'x'")
