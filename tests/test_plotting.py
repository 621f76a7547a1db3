"""Figures (issue 12): input panels, wrapped angles, phase portraits, titles, colours, units.

Checked through the public interfaces: ``SimulationResult.plot`` (matplotlib Figure
objects: axes, labels, line data, colours, title) and ``dynalab.cli.main``.
"""

from __future__ import annotations

import numpy as np
import pytest


def _handles(legend):
    """A legend's handles (``legendHandles`` before matplotlib 3.7, Debian 12's 3.6)."""
    return getattr(legend, "legend_handles", None) or legend.legendHandles
from matplotlib.colors import to_rgba

from dynalab import simulate
from dynalab.cli import main
from dynalab.plotting import unit_suffix, wrap_angle


@pytest.fixture(scope="module")
def furuta_run():
    return simulate("furuta", (0, 10))  # the default pulse: th1 falls over and spins


def _ax(fig, title):
    """The panel whose left title is `title`."""
    found = [ax for ax in fig.axes if ax.get_title(loc="left") == title]
    assert len(found) == 1, [ax.get_title(loc="left") for ax in fig.axes]
    return found[0]


def test_input_panel_shows_u_in_its_unit(furuta_run):
    fig = furuta_run.plot()
    ax = _ax(fig, "input tau")
    assert ax.get_ylabel() == "tau [N m]"
    assert ax.get_xlabel() == "t [s]"
    line = ax.get_lines()[0]
    # drawn at the output rows, values as simulated: the pulse 0.01 N m, then 0
    np.testing.assert_array_equal(line.get_xdata(), furuta_run.t)
    np.testing.assert_array_equal(line.get_ydata(), furuta_run.u[:, 0])
    assert line.get_drawstyle() == "default"
    assert set(np.unique(line.get_ydata())) == {0.0, 0.01}
    # a model without inputs has no input panel
    assert not any("input" in a.get_title(loc="left") for a in simulate("lorenz", (0, 1)).plot().axes)


def test_wrap_keeps_angles_in_range_and_breaks_the_line_at_each_wrap(furuta_run):
    fig = furuta_run.plot(wrap=True)
    th1 = furuta_run["th1"]
    assert th1.min() < -60  # the unwrapped angle really spins
    line = _ax(fig, "th1 (wrapped)").get_lines()[0]
    t, y = np.asarray(line.get_xdata(), float), np.asarray(line.get_ydata(), float)
    finite = np.isfinite(y)
    assert np.all(y[finite] > -np.pi) and np.all(y[finite] <= np.pi)
    assert np.all(np.diff(t) >= 0)  # times increase: no line drawn back across the panel
    # the original rows are there, wrapped as np.angle does it
    rows = np.isin(t, furuta_run.t) & finite
    np.testing.assert_allclose(y[rows], np.angle(np.exp(1j * th1)), atol=1e-12)
    # one NaN break per crossing of an odd multiple of pi, between those two rows
    turns = np.round((th1 - np.angle(np.exp(1j * th1))) / (2 * np.pi))
    crossings = np.flatnonzero(np.diff(turns) != 0)
    breaks = np.flatnonzero(~finite)
    assert len(breaks) == len(crossings) >= 9
    for i, b in zip(crossings, breaks):
        assert furuta_run.t[i] <= t[b] <= furuta_run.t[i + 1]
    # no segment jumps: consecutive finite points are close (less than pi apart)
    assert np.all(np.abs(np.diff(y))[np.isfinite(np.diff(y))] < np.pi)
    # velocities and the small arm angle are unchanged
    for name in ("dth1", "dth0", "th0"):
        line = _ax(fig, name).get_lines()[0]
        np.testing.assert_array_equal(line.get_ydata(), furuta_run[name])


def test_wrap_angle_matches_numpy_on_the_boundaries():
    theta = np.array([0.0, np.pi, -np.pi, 3 * np.pi, -3 * np.pi, 7.0, -61.08814973, 1e3])
    wrapped = wrap_angle(theta)
    assert np.all(wrapped > -np.pi) and np.all(wrapped <= np.pi)
    assert wrapped[1] == wrapped[2] == np.pi  # (-pi, pi]: -pi is shown as pi
    np.testing.assert_allclose(np.exp(1j * wrapped), np.exp(1j * theta), atol=1e-12)


def test_phase_portrait_axes_and_start_point(furuta_run):
    fig = furuta_run.plot(phase=("th1", "dth1"))
    assert len(fig.axes) == 1
    ax = fig.axes[0]
    assert ax.get_xlabel() == "th1 [rad]" and ax.get_ylabel() == "dth1 [rad/s]"
    run, start, end = ax.get_lines()[:3]
    np.testing.assert_array_equal(run.get_xdata(), furuta_run["th1"])
    np.testing.assert_array_equal(run.get_ydata(), furuta_run["dth1"])
    assert (start.get_xdata()[0], start.get_ydata()[0]) == (furuta_run["th1"][0],
                                                            furuta_run["dth1"][0])
    assert "start" in start.get_label() and start.get_marker() == "o"
    # several pairs: one panel each; bad names: one clear error
    assert len(furuta_run.plot(phase=[("th0", "dth0"), ("th1", "dth1")]).axes) == 2
    with pytest.raises(ValueError, match="phase: 'tau' is not a state of furuta"):
        furuta_run.plot(phase=("th1", "tau"))


def test_titles_name_the_paper_only_for_the_paper(tmp_path, furuta_run):
    title = furuta_run.plot()._suptitle.get_text()
    assert "paper" not in title
    assert title.startswith("furuta: ode45, 157 steps")
    lqr = simulate("furuta", (0, 5), x0=[0, 0.1, 0, 0],
                   u=lambda t, x: [-(-0.5 * x[0] - 12 * x[1] - 0.6 * x[2] - 1.5 * x[3])])
    assert "paper" not in lqr.plot()._suptitle.get_text()
    scara = simulate("scara", (0, 1), u=[3, 2, 0, 30])
    assert "tau1 = 3 N m" in scara.plot()._suptitle.get_text()  # a constant input, short
    from matplotlib.figure import Figure

    titles = []
    original = Figure.suptitle
    try:  # the paper command passes its own title: read it off the figures it makes
        Figure.suptitle = lambda self, text, **kw: (titles.append(text), original(self, text, **kw))[1]
        assert main(["paper", "--out", str(tmp_path)]) == 0
    finally:
        Figure.suptitle = original
    assert any("the paper's case 2" in t for t in titles)
    assert any("the paper's case 1" in t for t in titles)


def test_the_run_has_one_colour_in_every_panel_and_in_the_legend():
    res = simulate("furuta", (0, 10), x0=[0, 0.1, 0, 0], u=[0.0], check=True)
    fig = res.plot()
    colours = {to_rgba(ax.get_lines()[0].get_color()) for ax in fig.axes}
    references = {to_rgba(ax.get_lines()[1].get_color()) for ax in fig.axes}
    assert len(colours) == 1 and len(references) == 1 and colours != references
    legends = fig.legends + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    assert len(legends) == 1
    entries = {text.get_text(): handle for text, handle in
               zip(legends[0].get_texts(), _handles(legends[0]))}
    assert to_rgba(entries["ode45"].get_color()) in colours
    assert to_rgba(entries["reference (1000x tighter)"].get_color()) in references
    # the phase portrait too
    phase = res.plot(phase=("th1", "dth1"))
    assert to_rgba(phase.axes[0].get_lines()[0].get_color()) in colours


@pytest.mark.filterwarnings("ignore:RelTol")
def test_check_without_reference_only_adds_the_verdict():
    from dynalab import odeset

    res = simulate("pendulum", (0, 1), options=odeset(RelTol=1e-14, AbsTol=1e-16), check=True)
    assert res.check.reference is None
    fig = res.plot()
    assert fig._suptitle.get_text().endswith(res.check.verdict())
    assert all(len(ax.get_lines()) == 1 and not ax.patches for ax in fig.axes)


def test_dimensionless_units_print_without_1(tmp_path, capsys):
    fig = simulate("lorenz", (0, 1)).plot()
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert labels == ["x", "y", "z"]
    assert not any("[1]" in label for label in labels)
    assert unit_suffix("1") == "" and unit_suffix("rad") == " rad"
    assert main(["run", "lorenz", "--format", "csv", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "final state: x=-4.90888, y=" in out and " 1," not in out


def test_cli_plot_phase_and_wrap_end_to_end(tmp_path, capsys):
    code = main(["run", "pendulum", "--plot", "phase:th,dth", "--wrap", "--out", str(tmp_path)])
    assert code == 0
    out = capsys.readouterr().out
    assert f"wrote {tmp_path / 'pendulum_phase.png'}" in out
    assert (tmp_path / "pendulum_phase.png").stat().st_size > 20000
    assert not (tmp_path / "pendulum.png").exists()  # only the figure asked for
    code = main(["run", "pendulum", "--plot", "time,phase:th,dth", "--format", "png,svg",
                 "--out", str(tmp_path / "both")])
    assert code == 0
    names = sorted(p.name for p in (tmp_path / "both").iterdir())
    assert names == ["pendulum.png", "pendulum.svg", "pendulum_phase.png", "pendulum_phase.svg"]


@pytest.mark.parametrize("spec, words", [
    ("phase:th,tau", "'tau' is not a state"),
    ("phase:th", "expected pairs of states"),
    ("phasex", "unknown view 'phasex'"),
    ("time,,phase:th,dth", "expected time, phase:X,Y"),
    ("", "expected time, phase:X,Y"),
])
def test_cli_bad_plot_spec_is_one_line_exit_2(tmp_path, capsys, spec, words):
    code = main(["run", "pendulum", "--plot", spec, "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert err[0].startswith("dynalab: error: --plot") and words in err[0]
    assert not list(tmp_path.iterdir())  # refused before the run: nothing written


def test_cli_figure_flags_without_a_figure_format(tmp_path, capsys):
    assert main(["run", "pendulum", "--wrap", "--format", "csv", "--out", str(tmp_path)]) == 2
    assert "--wrap is for figures" in capsys.readouterr().err
