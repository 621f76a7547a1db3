"""Issue 17 (Spanish throughout), the control part: `dynalab.control` and `dynalab.export_control`.

The messages of a bad call are Spanish under ``language("es")`` and English otherwise (the
Spanish is read from the compiled catalog); a scenario's description and summary follow the
language; an exported closed loop (Octave ``.m`` files) is byte for byte the same in both
languages.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from dynalab import control
from dynalab.export_control import export_closed_loop
from dynalab.export_m import ExportError
from dynalab.i18n import language
from dynalab.models import DCMotor, FurutaPendulum

FURUTA = FurutaPendulum()


@pytest.fixture(scope="module")
def furuta_sys():
    return control.linearize(FURUTA, np.zeros(4))


def _message(call, lang):
    with language(lang):
        with pytest.raises((ValueError, TypeError, ExportError)) as info:
            call()
    return str(info.value)


def test_lqr_with_a_wrong_size_q(furuta_sys):
    call = lambda: control.lqr(furuta_sys, np.eye(3), 1.0)  # noqa: E731
    assert _message(call, "en") == "`Q` must have shape 4 x 4, got 3 x 3."
    assert _message(call, "es") == "`Q` debe tener forma 4 x 4; se recibió 3 x 3."


def test_lqr_without_a_stabilizing_solution_and_place_repeated(furuta_sys):
    # a weight R that is not positive definite; a pole repeated more than rank(B)
    call = lambda: control.lqr(furuta_sys, np.eye(4), -1.0)  # noqa: E731
    assert _message(call, "en") == "lqr: `R` must be positive definite."
    assert _message(call, "es") == "lqr: `R` debe ser definida positiva."
    call = lambda: control.place(furuta_sys, [-1, -1, -2, -3])  # noqa: E731
    assert "is repeated more than rank(B) = 1 times" in _message(call, "en")
    assert "se repite más de rank(B) = 1 vez" in _message(call, "es")


def test_pid_bad_gain_and_antiwindup():
    motor = DCMotor()
    gain = lambda: control.PID(1.0, float("nan"), 0.0, "th", state_names=motor)  # noqa: E731
    assert _message(gain, "en") == "`ki` must be a finite number, got nan."
    assert _message(gain, "es") == "`ki` debe ser un número finito; se recibió nan."
    windup = lambda: control.PID(1.0, 1.0, 0.0, "th", state_names=motor,  # noqa: E731
                                 antiwindup="reset")
    assert "must be one of clamp, back-calculation, none, got 'reset'" in _message(windup, "en")
    assert ("`antiwindup` debe ser uno de clamp, back-calculation, none; se recibió 'reset'."
            == _message(windup, "es"))


def test_names_and_plurals_of_the_checks():
    # the names the user types stay as they are; Spanish picks the singular for one value
    call = lambda: control.linearize(FURUTA, np.zeros(4), [1, 2])  # noqa: E731
    assert _message(call, "en") == "`u0` must have 1 values, got shape (2,)."
    assert _message(call, "es") == "`u0` debe tener 1 valor; se recibió la forma (2,)."
    call = lambda: control.linearize(FURUTA, [0, 0])  # noqa: E731
    assert _message(call, "es") == "`x0` debe tener 4 valores; se recibió la forma (2,)."
    call = lambda: control.equilibrium(FURUTA, np.zeros(4), free_inputs=["F"])  # noqa: E731
    assert "'F' is not an input name; valid: tau." in _message(call, "en")
    assert "`free_inputs`: 'F' no es un nombre de entrada; válidos: tau." == _message(call, "es")


def test_unknown_scenario():
    model = lambda: control.scenario("pendulum", "lqr")  # noqa: E731
    assert _message(model, "en") == "scenario: unknown model 'pendulum'; choose from furuta, scara."
    assert _message(model, "es") == ("scenario: modelo desconocido 'pendulum'; elija entre "
                                     "furuta, scara.")
    ctrl = lambda: control.scenario("furuta", "pid")  # noqa: E731
    assert "unknown control 'pid' for furuta" in _message(ctrl, "en")
    assert "control desconocido 'pid' para furuta; elija entre lqr, swing-up" in _message(ctrl, "es")


def test_scenario_description_and_summary_follow_the_language():
    with language("en"):
        en = control.scenario("furuta", "lqr", umax=1.0, Ts=0.01, tspan=(0, 0.5))
    with language("es"):
        es = control.scenario("furuta", "lqr", umax=1.0, Ts=0.01, tspan=(0, 0.5))
    assert en.description == ("Furuta pendulum balanced upright by LQR, |tau| <= 1 N m, "
                              "sampled every 0.01 s (zero-order hold)")
    assert es.description == ("Péndulo de Furuta en equilibrio vertical hacia arriba con LQR, "
                              "|tau| <= 1 N m, muestreado cada 0.01 s (retenedor de orden cero)")
    res = en.run()
    with language("en"):
        lines_en = en.summary(res)
    with language("es"):
        lines_es = es.summary(res)
    assert lines_en[0].startswith("  settle time (th1 within ")
    assert lines_es[0].startswith("  tiempo de asentamiento (th1 dentro de ")
    assert lines_en[1].startswith("  max |u| = ") and "(limits tau -1..1 N m)" in lines_en[1]
    assert lines_es[1].startswith("  máx |u| = ") and "(límites tau -1..1 N m)" in lines_es[1]


def test_controlled_model_description_follows_the_language():
    motor = DCMotor()
    pid = control.PID(20.0, 10.0, 1.0, "th", "w", setpoint=1.0, u0=[0.0, 0.0], input="V",
                      state_names=motor)
    cm = control.ControlledModel(motor, pid)
    with language("en"):
        assert cm.description.endswith(", in closed loop with " + repr(pid))
    with language("es"):
        assert cm.description.endswith(", en lazo cerrado con " + repr(pid))


def test_export_error_in_spanish(tmp_path):
    pid = control.PID(1.0, 1.0, 0.0, "th1", state_names=FURUTA)
    call = lambda: export_closed_loop(FURUTA, pid, (0, 1), None, tmp_path)  # noqa: E731
    assert _message(call, "en").startswith(
        "cannot export the controller PID (its integral is a controller state) to Octave: "
        "supported are StateFeedback, ")
    assert _message(call, "es").startswith(
        "no se puede exportar el controlador PID (su integral es un estado del controlador) a "
        "Octave: se admiten StateFeedback, ")
    assert _message(call, "es").endswith("Sampled (de uno de estos)")


@pytest.mark.parametrize("which", ["furuta lqr", "scara computed-torque"])
def test_exported_closed_loop_is_the_same_in_both_languages(tmp_path, which):
    model_name, control_name = which.split()
    files = {}
    for lang in ("en", "es"):
        with language(lang):
            scn = control.scenario(model_name, control_name, umax=None if model_name == "scara"
                                   else 1.0, Ts=0.01 if model_name == "furuta" else None)
            paths = export_closed_loop(scn.model, scn.controller, scn.tspan, scn.x0,
                                       tmp_path / lang, options=scn.options)
        files[lang] = {p.rsplit("/", 1)[-1]: open(p, "rb").read() for p in paths}
    assert files["en"].keys() == files["es"].keys() and len(files["en"]) == 3
    for name, text in files["en"].items():
        assert files["es"][name] == text, name
    assert "ó".encode() not in b"".join(files["es"].values())


def test_cli_export_in_spanish_writes_the_same_files(tmp_path):
    """``LANG=es_MX.UTF-8 dynalab export-m furuta --control lqr``: Spanish description, same files."""
    src = os.path.join(os.path.dirname(__file__), os.pardir, "src")
    written = {}
    for lang in ("en", "es"):
        env = {k: v for k, v in os.environ.items() if k not in ("LANGUAGE", "LC_ALL", "LC_MESSAGES")}
        env["PYTHONPATH"] = os.path.abspath(src) + os.pathsep + env.get("PYTHONPATH", "")
        env["LANG"] = "es_MX.UTF-8" if lang == "es" else "en_US.UTF-8"
        out = tmp_path / lang
        proc = subprocess.run([sys.executable, "-m", "dynalab", "export-m", "furuta", "--control",
                               "lqr", "--Ts", "0.01", "--out", str(out)], env=env,
                              capture_output=True, text=True, encoding="utf-8", timeout=300)
        assert proc.returncode == 0, proc.stderr
        description = {"en": "Furuta pendulum balanced upright by LQR, sampled every 0.01 s",
                       "es": "Péndulo de Furuta en equilibrio vertical hacia arriba con LQR, "
                             "muestreado cada 0.01 s"}[lang]
        assert description in proc.stdout
        written[lang] = {p.name: p.read_bytes() for p in sorted(out.glob("*.m"))}
    assert len(written["en"]) == 3 and written["en"] == written["es"]
