"""The command line in Spanish (issue 17): ``--lang es|en``, ``LANG=es_MX.UTF-8``, argparse's
own texts, one-line errors, and numbers that never change with the language."""

import os
import subprocess
import sys

import pytest

import dynalab
from dynalab import signals
from dynalab.check import ConvergenceCheck, cannot_check
from dynalab.cli import main, translate_argparse_error
from dynalab.cli_text import describe_input
from dynalab.i18n import current_language, language

COMMANDS = ("list", "show", "run", "animate", "paper", "demo", "export-m", "compare", "serve")
#: argparse's English, which must not remain in a Spanish --help.
ARGPARSE_ENGLISH = ("usage:", "positional arguments", "options:", "show this help message")


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def spanish_env():
    """The environment of a Mexican computer: LANG only (no LANGUAGE, LC_ALL, LC_MESSAGES)."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("LANGUAGE", "LC_ALL", "LC_MESSAGES")}
    env["LANG"] = "es_MX.UTF-8"
    env["PYTHONPATH"] = os.path.dirname(os.path.dirname(os.path.abspath(dynalab.__file__)))
    return env


def dynalab_process(*argv, env=None):
    return subprocess.run([sys.executable, "-m", "dynalab", *argv], capture_output=True,
                          text=True, env=env, timeout=300)


def test_run_help_in_spanish_has_no_english_argparse_words(capsys):
    code, out, err = run(capsys, "--lang", "es", "run", "--help")
    assert code == 0 and err == ""
    for spanish in ("uso: dynalab run", "argumentos posicionales:", "opciones:",
                    "muestra esta ayuda y termina", "tolerancia relativa RelTol",
                    "carpeta de salida, por omisión ./out", "NOMBRE=VALOR"):
        assert spanish in out
    for english in ARGPARSE_ENGLISH + ("default", "output folder", "relative tolerance"):
        assert english not in out


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_help_is_spanish(capsys, command):
    code, out, _ = run(capsys, "--lang", "es", command, "--help")
    assert code == 0
    assert out.startswith("uso: dynalab ") and "muestra esta ayuda y termina" in out
    assert not any(english in out for english in ARGPARSE_ENGLISH)


def test_lang_after_the_command_and_in_english(capsys):
    code, out, _ = run(capsys, "show", "--lang", "es", "--help")
    assert code == 0 and out.startswith("uso: dynalab show")
    code, out, _ = run(capsys, "--lang=en", "show", "--help")
    assert out.startswith("usage: dynalab show") and "show this help message and exit" in out


def test_the_language_of_one_call_does_not_stay(capsys):
    run(capsys, "--lang", "es", "list")
    assert current_language() == "en"
    code, out, _ = run(capsys, "run", "--help")
    assert out.startswith("usage: dynalab run")


def test_lang_environment_gives_the_same_spanish_help(capsys):
    code, expected, _ = run(capsys, "--lang", "es", "run", "--help")
    proc = dynalab_process("run", "--help", env=spanish_env())
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == expected


def test_lang_en_overrides_a_spanish_environment():
    proc = dynalab_process("--lang", "en", "run", "--help", env=spanish_env())
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("usage: dynalab run")
    assert "show this help message and exit" in proc.stdout and "uso:" not in proc.stdout
    proc = dynalab_process("--lang", "en", "run", "scara", "--solver", "xx", env=spanish_env())
    assert proc.returncode == 2
    assert proc.stderr.startswith("dynalab: error: argument --solver: invalid choice: 'xx'")


def test_a_bad_argument_is_one_spanish_line(capsys):
    code, out, err = run(capsys, "--lang", "es", "run", "scara", "--solver", "xx")
    assert code == 2 and out == ""
    assert err.count("\n") == 1
    assert err.startswith("dynalab: error: argumento --solver: opción no válida: 'xx' (elija "
                          "entre 'ode45', ")
    assert err.rstrip().endswith("(véase: dynalab run --help)")
    code, _, err = run(capsys, "--lang", "es", "run")
    assert code == 2 and err == ("dynalab: error: faltan los siguientes argumentos obligatorios: "
                                 "model (véase: dynalab run --help)\n")
    code, _, err = run(capsys, "--lang", "es", "run", "scara", "--x0", "1,2")
    assert code == 2 and err == ("dynalab: error: --x0 requiere 8 valores (q1, q2, q3, q4, dq1, "
                                 "dq2, dq3, dq4); se recibió 2\n")
    code, _, err = run(capsys, "--lang", "es", "serve", "--port", "abc")
    assert code == 2 and "argumento --port: se esperaba un número entero; se recibió 'abc'" in err


def test_the_same_bad_argument_in_english_is_as_before(capsys):
    code, _, err = run(capsys, "run", "scara", "--solver", "xx")
    assert code == 2
    assert err == ("dynalab: error: argument --solver: invalid choice: 'xx' (choose from "
                   "'ode45', 'ode23', 'ode15s', 'ode23s', 'euler', 'heun', 'rk4') "
                   "(see: dynalab run --help)\n")
    code, _, err = run(capsys, "run", "scara", "--x0", "1,2")
    assert err == ("dynalab: error: --x0 needs 8 values (q1, q2, q3, q4, dq1, dq2, dq3, dq4), "
                   "got 2\n")


@pytest.mark.parametrize("argv", [("--lang", "fr", "list"), ("--lang=fr", "run", "--help"),
                                  ("list", "--lang"), ("--lang", "--help")])
def test_an_unknown_language_is_one_clear_line(capsys, argv):
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith("dynalab: error: --lang") and "en, es" in err


def test_an_unknown_language_from_a_process_exits_2():
    proc = dynalab_process("--lang", "fr", "run", "scara")
    assert proc.returncode == 2
    assert proc.stderr == "dynalab: error: --lang must be one of en, es, got 'fr'\n"


def test_csv_is_byte_identical_in_both_languages(capsys, tmp_path):
    printed = {}
    for lang in ("es", "en"):
        code, printed[lang], _ = run(capsys, "--lang", lang, "run", "scara", "--format", "csv",
                                     "--out", str(tmp_path / lang))
        assert code == 0
    assert "  se escribió " in printed["es"] and "  wrote " in printed["en"]
    es = (tmp_path / "es" / "scara.csv").read_bytes()
    assert es == (tmp_path / "en" / "scara.csv").read_bytes() and b"." in es


def test_run_summary_and_show_in_spanish(capsys, tmp_path):
    code, out, _ = run(capsys, "--lang", "es", "run", "pendulum", "--t", "0,1", "--format", "csv",
                       "--out", str(tmp_path), "--check")
    assert code == 0
    assert "u = entrada por omisión del modelo: tau = 14.715*cos(2.08806*t) [N m]" in out
    assert " pasos, " in out and "  estado final: th=" in out
    assert "  verificación: convergida: cada estado" in out
    assert "  se escribió " in out and "wrote" not in out and "steps" not in out
    code, out, _ = run(capsys, "--lang", "es", "show", "pendulum")
    assert "\nestados:\n" in out and "entradas:" in out and "parámetros:" in out
    assert "inicial 0" in out and "  por omisión: tau = " in out


def test_the_check_verdicts_in_spanish():
    ok = ConvergenceCheck(converged=True, diverges_at=None, first_state=None, max_deviation={},
                          band=0.01, band_abs={}, tighten=1000.0, reference=None)
    bad = ConvergenceCheck(converged=False, diverges_at=1.25, first_state="th2",
                           max_deviation={}, band=0.01, band_abs={}, tighten=1000.0,
                           reference=None)
    limit = cannot_check(None, dynalab.odeset(RelTol=1e-14))
    assert bad.verdict() == ("not converged after t = 1.25 s (th2 leaves the 1% band): "
                             "tighten RelTol")
    with language("es"):
        assert ok.verdict() == ("convergida: cada estado queda dentro del 1% (respecto a su "
                                "rango) de una ejecución 1000 veces más estricta")
        assert bad.verdict() == ("no convergida a partir de t = 1.25 s (th2 sale de la banda "
                                 "del 1%): reduzca RelTol")
        assert limit.verdict().startswith("no se puede verificar: las tolerancias ya están en "
                                          "el límite (RelTol = 1e-14; una referencia 1000 veces")
    assert limit.verdict().startswith("cannot check: tolerances already at the limit "
                                      "(RelTol = 1e-14; a reference 1000x tighter")


def test_input_texts_in_spanish_numbers_unchanged():
    with language("es"):
        assert describe_input(signals.step(1.0, 2.0), 1) == ["2 desde t = 1 s, 0 antes"]
        assert describe_input(lambda t: 0.0, 1) == "una función de Python"
    assert describe_input(signals.step(1.0, 2.0), 1) == ["2 from t = 1 s, 0 before"]


def test_argparse_error_lines_are_translated():
    with language("es"):
        assert translate_argparse_error("argument --h: expected one argument") == \
            "argumento --h: se esperaba un argumento"
        assert translate_argparse_error("unrecognized arguments: --zz 3") == \
            "argumentos no reconocidos: --zz 3"
        assert translate_argparse_error("argument --x: expected 2 arguments") == \
            "argumento --x: se esperaban 2 argumentos"
        assert translate_argparse_error("ambiguous option: --m could match --maxstep, "
                                        "--maxsteps") == \
            "opción ambigua: --m podría ser --maxstep, --maxsteps"
        assert translate_argparse_error("something else") == "something else"
    assert translate_argparse_error("argument --h: expected one argument") == \
        "argument --h: expected one argument"


def test_a_failed_evaluation_is_recognised_whatever_its_language():
    import math

    from dynalab.cli_run import _cannot_evaluate

    try:
        try:
            math.exp(1000)
        except OverflowError:
            raise ValueError("f(t0, y0) no se puede evaluar: no da un valor finito") from None
    except ValueError as exc:
        assert _cannot_evaluate(exc)
    assert not _cannot_evaluate(ValueError("x0 debe ser finito"))
