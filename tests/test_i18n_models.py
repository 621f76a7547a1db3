"""Spanish for the models and the animations (issue 17): texts, messages, frames.

Every built-in model's description, equations notes and parameter descriptions have a
Spanish translation (``Model.describe``, ``Model.notes``, ``Parameter.describe``) and
stay English outside ``language("es")``; the models' and the animations' messages are
Spanish under it, one line each; an animation's frame texts (hand-over, legend labels,
the HTML player's buttons) are Spanish too. The Spanish is read from the compiled
catalog (``locale/es/LC_MESSAGES/dynalab.mo``).
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from dynalab import simulate
from dynalab.i18n import language
from dynalab.models import Scara, get_model, list_models
from dynalab.models.registry import MODELS
from dynalab.models.spd import not_spd_error
from dynalab.models.texts import translated

from helpers import switched_pendulum_run

SRC = Path(__file__).resolve().parent.parent / "src"


def _paragraphs(text: str) -> int:
    return len([p for p in text.strip().split("\n\n") if p.strip()])


@pytest.mark.parametrize("name", list(MODELS))
def test_every_model_text_has_a_spanish_translation(name):
    cls = MODELS[name]
    model = cls()
    with language("es"):
        description, notes = cls.describe(), model.notes()
        params = {p.name: p.describe() for p in cls.parameters}
        assert model.describe() == description  # the class and an instance agree
    assert description and "\n" not in description and description != cls.description
    assert notes.strip() and notes != cls.equations
    # the shown text is cut into paragraphs at blank lines: the same number in both
    assert _paragraphs(notes) == _paragraphs(cls.equations)
    for p in cls.parameters:
        assert params[p.name] and params[p.name] != p.description, p.name
    # outside language("es") (the tests run in English): the English source, unchanged
    assert cls.describe() == model.describe() == cls.description
    assert model.notes() == cls.equations
    assert [p.describe() for p in cls.parameters] == [p.description for p in cls.parameters]


def test_spanish_model_texts_read_as_spanish():
    with language("es"):
        assert Scara.describe().startswith("robot SCARA de 4 GDL")
        assert Scara.parameters[0].describe() == "masa del eslabón 1"
        assert "Por defecto:" in Scara.notes()
        assert dict(list_models())["pendulum"].startswith("péndulo amortiguado")
        assert get_model("furuta", full=True).notes().startswith("th0 ángulo del brazo")
    assert dict(list_models())["pendulum"].startswith("damped driven pendulum")


def test_texts_not_in_the_catalog_come_back_as_they_are():
    with language("es"):
        assert translated("a model file's own words") == "a model file's own words"
        assert translated("") == "" and translated(None) is None  # not the catalog's header


def test_a_bad_parameter_is_one_spanish_line():
    with language("es"), pytest.raises(ValueError) as bad:
        Scara(m1=-1, l1=0)
    assert str(bad.value) == ("Scara: m1 debe ser positivo, se recibió -1.0; "
                              "l1 debe ser positivo, se recibió 0.0.")
    with language("es"), pytest.raises(ValueError, match=r"^Scara: B1 debe ser cero o positivo"):
        Scara(B1=-0.5)
    with language("es"), pytest.raises(ValueError, match="g debe ser un número real"):
        Scara(g="9.81")
    with language("es"), pytest.raises(TypeError, match=r"^Scara: parámetro desconocido 'm9'\. "
                                                        r"Parámetros válidos: m1, m2"):
        Scara(m9=1)
    with language("es"), pytest.raises(TypeError, match="parámetros desconocidos 'a', 'b'"):
        Scara(a=1, b=2)
    with language("es"), pytest.raises(ValueError, match=r"^modelo desconocido 'scaraa'\. "
                                                         r"Modelos válidos: scara, furuta"):
        get_model("scaraa")
    with language("es"):
        assert str(not_spd_error()) == ("la matriz de masa no es definida positiva; "
                                        "revise los parámetros.")
    with pytest.raises(ValueError, match=r"^Scara: m1 must be positive, got -1\.0\.$"):
        Scara(m1=-1)


def test_a_bad_parameter_on_the_command_line_in_a_spanish_locale():
    env = {k: v for k, v in os.environ.items() if k not in ("LANGUAGE", "LC_ALL", "LC_MESSAGES")}
    env.update(LANG="es_MX.UTF-8", PYTHONPATH=str(SRC), MPLBACKEND="Agg")
    done = subprocess.run([sys.executable, "-m", "dynalab", "run", "scara", "--set", "m1=-1"],
                          env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert "Scara: m1 debe ser positivo, se recibió -1.0." in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1


@pytest.fixture(scope="module")
def switched_run():
    """A hanging pendulum pushed up, then (once |th - 1| < 0.5) pushed back: one hand-over."""
    return switched_pendulum_run()


def test_an_animation_frame_in_spanish(switched_run):
    pytest.importorskip("PIL")
    res = switched_run
    ts = res.switches[0][0]
    with language("es"):
        anim = res.animate(fps=5, trail=0, dpi=40, reference=lambda t: [1.0, 0.0],
                           target=[math.pi, 0.0])
        anim.update(anim.n_frames - 1)
        texts = [t.get_text() for t in anim.axes.texts]
        labels = {line.get_label() for ax in anim.plot_axes for line in ax.get_lines()}
        page = anim.to_jshtml()
    assert f"conmutación t = {ts:.2f} s" in texts
    assert {"referencia", "objetivo"} <= labels
    for words in ('title="primer cuadro"', 'title="reproducir / pausar"',
                  'aria-label="cuadro"', "> repetir</label>"):
        assert words in page
    anim.update(anim.n_frames - 1)  # outside the block: English again
    assert f"hand-over t = {ts:.2f} s" in [t.get_text() for t in anim.axes.texts]


def test_animation_messages_in_spanish():
    res = simulate("pendulum", (0, 1))
    cases = [
        (dict(fps=-1), ValueError, "fps debe ser un número positivo y finito; se recibió -1"),
        (dict(plots=["zz"]), ValueError,
         r"plots: 'zz' no es un estado ni una entrada de pendulum; válidos: th, dth, tau"),
        (dict(view="top"), ValueError, "view: 'top' es para dibujos 3-D; pendulum se dibuja"),
        (dict(target=[1, 2, 3]), ValueError,
         r"target debe ser un estado de pendulum \(2 valores: th, dth; o solo sus posiciones"),
        (dict(reference=3.0), TypeError, "reference debe ser una función t -> estado"),
    ]
    with language("es"):
        for kwargs, error, message in cases:
            with pytest.raises(error, match=message) as bad:
                res.animate(**kwargs)
            assert "\n" not in str(bad.value)
        from dynalab.simulate import FigureError

        with pytest.raises(FigureError, match=r"formato desconocido 'avi' \(use \.gif"):
            res.animate(fps=2, dpi=30).save("film.avi")
        with pytest.raises(ValueError, match="write_gif: no hay cuadros"):
            from dynalab.animation_writers import write_gif
            write_gif(iter(()), "none.gif", 10)
