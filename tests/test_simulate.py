"""simulate(): named results, exports read back, figures with content."""

import csv

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import dynalab
from dynalab.models import FurutaPendulum, Scara
from dynalab.simulate import simulate
from dynalab import signals

PAPER_U = np.array([3.0, 2.0, 0.0, 30.0])


@pytest.fixture(scope="module")
def scara_run():
    return simulate(Scara(), (0, 10), u=PAPER_U)


def test_paper_run_is_ode45_on_the_model(scara_run):
    # The same steps, rows and stats as ode45 on the NumPy rhs; values to round-off
    # (simulate uses the model's scalar form through the generated fast loop).
    model = Scara()
    sol = dynalab.ode45(lambda t, x: model.rhs(t, x, PAPER_U), [0, 10], np.zeros(8))
    assert scara_run.stats == sol.stats
    assert scara_run.x.shape == sol.y.shape
    np.testing.assert_allclose(scara_run.t, sol.t, rtol=1e-11)
    scale = np.max(np.abs(sol.y), axis=0)
    assert np.max(np.abs(scara_run.x - sol.y) / scale) < 1e-10
    np.testing.assert_array_equal(scara_run.u, np.tile(PAPER_U, (len(sol.t), 1)))


def test_paper_run_against_dop853(scara_run):
    model = Scara()
    opts = dynalab.odeset(RelTol=1e-8, AbsTol=1e-10)
    tight = simulate(model, (0, 10), u=PAPER_U, options=opts)
    ref = solve_ivp(lambda t, x: model.rhs(t, x, PAPER_U), (0, 10), np.zeros(8),
                    method="DOP853", rtol=1e-12, atol=1e-12, t_eval=tight.t)
    scale = np.max(np.abs(ref.y), axis=1)
    assert np.max(np.abs(tight.x - ref.y.T) / scale) < 30 * 1e-8
    # The default tolerances too, at their own order:
    ref0 = solve_ivp(lambda t, x: model.rhs(t, x, PAPER_U), (0, 10), np.zeros(8),
                     method="DOP853", rtol=1e-12, atol=1e-12, t_eval=scara_run.t)
    assert np.max(np.abs(scara_run.x - ref0.y.T) / scale) < 30 * 1e-3


def test_states_and_inputs_by_name(scara_run):
    np.testing.assert_array_equal(scara_run["q1"], scara_run.x[:, 0])
    np.testing.assert_array_equal(scara_run["dq4"], scara_run.x[:, 7])
    np.testing.assert_array_equal(scara_run["tau4"], 30.0)
    np.testing.assert_array_equal(scara_run["t"], scara_run.t)
    with pytest.raises(KeyError, match="valid: t, q1"):
        scara_run["q9"]


def test_csv_round_trip(tmp_path, scara_run):
    path = scara_run.to_csv(tmp_path / "scara.csv")
    with open(path) as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == ["t", "q1", "q2", "q3", "q4", "dq1", "dq2", "dq3", "dq4",
                       "tau1", "tau2", "tau3", "tau4"]
    data = np.array(rows[1:], dtype=float)
    np.testing.assert_array_equal(data[:, 0], scara_run.t)  # 17 digits: exact round trip
    np.testing.assert_array_equal(data[:, 1:9], scara_run.x)
    np.testing.assert_array_equal(data[:, 9:], scara_run.u)


def test_mat_round_trip(tmp_path, scara_run):
    from scipy.io import loadmat

    path = scara_run.to_mat(tmp_path / "scara.mat")
    data = loadmat(path)
    np.testing.assert_array_equal(data["t"][:, 0], scara_run.t)
    np.testing.assert_array_equal(data["x"], scara_run.x)
    np.testing.assert_array_equal(data["q2"][:, 0], scara_run["q2"])
    assert data["params"]["m1"][0, 0][0, 0] == Scara().params["m1"]
    assert int(data["stats"]["nsteps"][0, 0][0, 0]) == scara_run.stats.nsteps


def test_time_signal_and_feedback_inputs():
    model = FurutaPendulum()
    u = signals.sine(amplitude=0.01, frequency=0.5)
    res = simulate(model, (0, 2), u=u, options=dynalab.odeset(RelTol=1e-8, AbsTol=1e-10))
    np.testing.assert_allclose(res["tau"], 0.01 * np.sin(2 * np.pi * 0.5 * res.t), atol=1e-15)
    # Feedback u(t, x): the recorded input is the law applied to the recorded states.
    law = lambda t, x: [-0.1 * x[2]]  # noqa: E731
    res = simulate(model, (0, 2), x0=[0, 0.1, 0, 0], u=law)
    np.testing.assert_allclose(res["tau"], -0.1 * res["dth0"])


def test_fixed_step_solver_and_bad_arguments():
    res = simulate("vanderpol", (0, 1), solver="rk4", h=0.01)
    assert res.stats.nsteps == 100 and res.solver == "rk4"
    with pytest.raises(ValueError, match="give the step size h"):
        simulate("vanderpol", (0, 1), solver="rk4")
    with pytest.raises(ValueError, match="solver must be one of"):
        simulate("vanderpol", (0, 1), solver="ode113")
    with pytest.raises(ValueError, match="x0 must have 8 values"):
        simulate(Scara(), (0, 1), x0=[0, 0])
    with pytest.raises(ValueError, match="u"):
        simulate(Scara(), (0, 1), u=[1, 2])


def test_plot_has_the_paper_layout_and_content(tmp_path, scara_run):
    fig = scara_run.plot(tmp_path / "scara.png")
    axes = [ax for ax in fig.axes if ax.get_visible()]
    assert len(axes) == 12  # position and velocity of each of the 4 joints, 4 inputs
    labels = [ax.get_ylabel() for ax in axes]
    assert labels == ["q1 [rad]", "dq1 [rad/s]", "q2 [rad]", "dq2 [rad/s]",
                      "q3 [rad]", "dq3 [rad/s]", "q4 [m]", "dq4 [m/s]",
                      "tau1 [N m]", "tau2 [N m]", "tau3 [N m]", "tau4 [N]"]
    assert axes[-1].get_xlabel() == "t [s]"
    line = axes[0].get_lines()[0]
    np.testing.assert_array_equal(line.get_ydata(), scara_run["q1"])
    # The file is a real picture, not a blank canvas.
    from matplotlib.image import imread

    image = imread(tmp_path / "scara.png")
    assert image.shape[0] > 500 and image.shape[1] > 800
    assert np.std(image[..., :3]) > 0.05
    for ext in ("svg", "pdf"):
        scara_run.plot(tmp_path / f"scara.{ext}")
        assert (tmp_path / f"scara.{ext}").stat().st_size > 5000
