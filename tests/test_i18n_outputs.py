"""Spanish in the outputs (issue 17): figures, the comparison's report, export and signal
errors; the exported ``.m`` files and compare's JSON the same in both languages.

The Spanish comes from the compiled catalog (``locale/es/LC_MESSAGES/dynalab.mo``).
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from dynalab import signals, simulate
from dynalab.compare import CompareError, compare_result, compare_with_file
from dynalab.export_m import ExportError, export_m
from dynalab.i18n import language
from dynalab.models import Scara

#: English words of dynalab's figure texts that must not be left in a Spanish figure.
ENGLISH = re.compile(r"\b(steps?|input|wrapped|against|start|end|reference|target|limit|"
                     r"phase portrait|tighter|not converged|difference)\b")


def _texts(fig):
    """Every text of ours a figure shows: suptitle, panel titles, axis labels, legends."""
    texts = [fig._suptitle.get_text()] if fig._suptitle is not None else []
    for ax in fig.axes:
        texts += [ax.get_title(loc="left"), ax.get_title(), ax.get_xlabel(), ax.get_ylabel()]
        legend = ax.get_legend()
        if legend is not None:
            texts += [t.get_text() for t in legend.get_texts()]
    for legend in fig.legends:
        texts += [t.get_text() for t in legend.get_texts()]
    return [t for t in texts if t]


def _legend(fig):
    """The labels of the figure's shared legend (in a free cell, or on the first panel)."""
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    return [t.get_text() for legend in legends for t in legend.get_texts()]


@pytest.fixture(scope="module")
def scara_run():
    return simulate("scara", (0.0, 1.0))


def test_time_plot_in_spanish(scara_run):
    with language("es"):
        fig = scara_run.plot(references=np.zeros(8), input_limits=(-5.0, 5.0),
                             marks=[(0.5, "t = 0.5 s")])
    texts = _texts(fig)
    assert fig._suptitle.get_text().startswith(f"scara: ode45, {scara_run.stats.nsteps} pasos")
    titles = [ax.get_title(loc="left") for ax in fig.axes]
    assert "entrada tau1" in titles and "q1" in titles
    assert {ax.get_xlabel() for ax in fig.axes} - {""} == {"t [s]"}
    assert "q1 [rad]" in [ax.get_ylabel() for ax in fig.axes]  # names and units kept
    legend = _legend(fig)
    assert "objetivo" in legend and "límite" in legend and "t = 0.5 s" in legend
    assert not [t for t in texts if ENGLISH.search(t)], texts


def test_time_plot_in_english_by_default(scara_run):
    fig = scara_run.plot(references=np.zeros(8), input_limits=(-5.0, 5.0))
    assert fig._suptitle.get_text().startswith(f"scara: ode45, {scara_run.stats.nsteps} steps")
    assert "input tau1" in [ax.get_title(loc="left") for ax in fig.axes]
    legend = _legend(fig)
    assert "target" in legend and "limit" in legend


def test_plot_lang_argument_and_context_left_as_it_was(scara_run):
    with language("es"):
        pass
    assert "steps" in scara_run.plot()._suptitle.get_text()
    with language("es"):
        assert "pasos" in scara_run.plot()._suptitle.get_text()
    assert "steps" in scara_run.plot()._suptitle.get_text()


def test_phase_portrait_in_spanish():
    res = simulate("pendulum", (0.0, 2.0))
    with language("es"):
        fig = res.plot(phase=("th", "dth"), wrap=True)
    ax = fig.axes[0]
    assert ax.get_title(loc="left") == "dth en función de th"
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "inicio (t = 0 s)" in labels and "fin (t = 2 s)" in labels
    assert "retrato de fase" in fig._suptitle.get_text()
    assert not [t for t in _texts(fig) if ENGLISH.search(t)], _texts(fig)
    english = res.plot(phase=("th", "dth"))
    assert english.axes[0].get_title(loc="left") == "dth against th"


def test_check_reference_label_in_spanish():
    res = simulate("pendulum", (0.0, 1.0), check=True)
    with language("es"):
        fig = res.plot()
    legend = _legend(fig)
    assert any(label.startswith("referencia (tolerancia ") for label in legend), legend


def test_plot_errors_in_spanish(scara_run):
    with language("es"):
        with pytest.raises(ValueError, match="no es un estado de scara; válidos: q1, q2"):
            scara_run.plot(states=["nope"])
        with pytest.raises(ValueError, match="no es una entrada de scara"):
            scara_run.plot(inputs=["nope"])
    with pytest.raises(ValueError, match="is not a state of scara"):
        scara_run.plot(states=["nope"])


def test_exported_m_files_identical_in_both_languages(tmp_path):
    kw = dict(tspan=(0.0, 2.0), u=signals.pulse(0.1, 0.2, [1.0, 0.5, 0.0, 0.0]))
    english = export_m(Scara(), tmp_path / "en", **kw)
    with language("es"):
        spanish = export_m(Scara(), tmp_path / "es", **kw)
    for a, b in ((english.rhs, spanish.rhs), (english.run, spanish.run)):
        with open(a, "rb") as fa, open(b, "rb") as fb:
            assert fa.read() == fb.read()


def test_export_errors_in_spanish(tmp_path):
    with language("es"):
        with pytest.raises(ExportError, match=r"u necesita 4 valores \(tau1, tau2, tau3, tau4\); "
                                              r"se recibieron 2"):
            export_m(Scara(), tmp_path, u=[1.0, 2.0])
        with pytest.raises(ExportError, match="el integrador 'rk4' no se puede exportar: "
                                              "use ode45 o ode23"):
            export_m(Scara(), tmp_path, solver="rk4")
    with pytest.raises(ExportError, match="u needs 4 values"):
        export_m(Scara(), tmp_path, u=[1.0, 2.0])


def test_compare_report_in_spanish(scara_run, tmp_path):
    cmp = compare_result(scara_run, scara_run.t[::2], scara_run.x[::2], "ref.csv")
    with language("es"):
        table = cmp.table()
    assert table.splitlines()[0].startswith("scara: dynalab ode45 frente a ref.csv, ")
    assert "en los tiempos de la referencia" in table.splitlines()[0]
    assert table.splitlines()[1].split() == ["estado", "unidad", "máx", "|diferencia|", "rango",
                                             "del", "rango", "máx", "|estado|", "relativa"]
    assert "  por estado: la mayor diferencia es " in table
    assert "(mayor diferencia / mayor |estado|, entre todos los estados)" in table
    english = cmp.table()
    assert "at the reference's times" in english and "max |difference|" in english
    # the columns still line up under their headings in Spanish
    head, row = table.splitlines()[1], table.splitlines()[2]
    assert len(head) == len(row)


def test_compare_with_file_in_spanish_json_in_english(scara_run, tmp_path):
    csv = tmp_path / "ref.csv"
    rows = np.column_stack((scara_run.t, scara_run.x))
    np.savetxt(csv, rows, delimiter=",", header="t," + ",".join(Scara().state_names),
               comments="")
    with language("es"):
        cmp = compare_with_file(Scara(), csv, tmp_path / "es", tspan=(0.0, 1.0))
        fig = cmp.plot()
        with pytest.raises(CompareError, match="no existe el archivo: "):
            compare_with_file(Scara(), tmp_path / "missing.csv", tmp_path / "es")
    assert fig.axes[1].get_ylabel() == "diferencia"
    assert "frente a ref.csv" in fig._suptitle.get_text()
    english = compare_with_file(Scara(), csv, tmp_path / "en", tspan=(0.0, 1.0))
    spanish_json = json.loads((tmp_path / "es" / "compare.json").read_text())
    english_json = json.loads((tmp_path / "en" / "compare.json").read_text())
    assert spanish_json["alignment"] == english_json["alignment"] == english.alignment
    assert "evaluated at the reference's" in spanish_json["alignment"]


def test_compare_bad_file_in_spanish(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,q1,q2,dq1,dq2\n0,1,2,3,4\n")
    with language("es"):
        with pytest.raises(CompareError, match="no hay columna para el estado o los estados "
                                               r"q3, q4, dq3, dq4 \(se esperaba t,q1,"):
            compare_with_file(Scara(), bad, tmp_path)


def test_compare_cli_table_with_spanish_locale(scara_run, tmp_path):
    csv = tmp_path / "ref.csv"
    np.savetxt(csv, np.column_stack((scara_run.t, scara_run.x)), delimiter=",",
               header="t," + ",".join(Scara().state_names), comments="")
    env = {k: v for k, v in os.environ.items() if k not in ("LANGUAGE", "LC_ALL", "LC_MESSAGES")}
    env.update(LANG="es_MX.UTF-8", MPLBACKEND="Agg")
    proc = subprocess.run([sys.executable, "-m", "dynalab", "compare", "scara", "--with",
                           str(csv), "--out", str(tmp_path / "out")],
                          capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "frente a ref.csv" in proc.stdout and "máx |diferencia|" in proc.stdout


def test_signal_errors_in_spanish():
    with language("es"):
        with pytest.raises(TypeError, match=r"`t0` debe ser un número real; se recibió 'a'\."):
            signals.step("a")
        with pytest.raises(ValueError, match=r"`u` debe tener 2 valores \(uno por entrada\); "
                                             r"se recibieron 3\."):
            signals.as_input([1.0, 2.0, 3.0], 2)
        with pytest.raises(ValueError, match=r"`u` debe tener 1 valor \(uno por entrada\)"):
            signals.as_input([1.0, 2.0], 1)
        with pytest.raises(ValueError, match=r"`u` da 3 valores, pero el modelo tiene 1 entrada"):
            signals.as_input(signals.constant([1.0, 2.0, 3.0]), 1)
        with pytest.raises(ValueError, match="los canales de la señal no coinciden: "
                                             "`amplitude` tiene 2, `offset` tiene 3 valores"):
            signals.step(0.0, [1.0, 2.0], offset=[0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"`u` must have 1 value \(one per input\)"):
        signals.as_input([1.0, 2.0], 1)
