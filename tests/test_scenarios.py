"""`dynalab.control.scenario` and the figure additions (references, input limits, marks).

References: the issue's settings (initial states, spans, limits), the state order of
`models/furuta.py`, a Riccati solution by scipy on the model's own linearization for the
gain the scenario carries, the trajectory's via points through forward kinematics by
hand, a hand-made result for `settle_time`, and the plotted artists' data against the
values they must show.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from dynalab import control
from dynalab.control import (ComputedTorque, EnergySwingUp, PD, Region, Sampled, Saturation,
                             StateFeedback, Switched, scenario, settle_time)
from dynalab.models import FurutaPendulum, Scara


def test_furuta_lqr_carries_its_design():
    from scipy.linalg import solve_continuous_are

    scn = scenario("furuta", "lqr")
    assert FurutaPendulum().state_names == ("th0", "th1", "dth0", "dth1")
    np.testing.assert_array_equal(scn.x0, [0.0, 0.2, 0.0, 0.0])  # the pendulum tilted 0.2 rad
    assert scn.tspan == (0.0, 5.0) and scn.input_limits is None and scn.reference is None
    np.testing.assert_array_equal(scn.target, np.zeros(4))  # upright at rest
    assert isinstance(scn.controller, StateFeedback)
    A, B = scn.linear.A, scn.linear.B
    Q, R = np.diag([1.0, 10.0, 1.0, 1.0]), np.array([[1.0]])
    np.testing.assert_array_equal(scn.gains["Q"], Q)
    np.testing.assert_array_equal(scn.gains["R"], R)
    K = np.linalg.solve(R, B.T @ solve_continuous_are(A, B, Q, R))
    np.testing.assert_allclose(scn.gains["K"], K, rtol=1e-9)
    np.testing.assert_array_equal(scn.controller.K, scn.gains["K"])
    assert scn.options is None and scn.model.name == "furuta"


def test_furuta_lqr_saturated_and_sampled():
    scn = scenario("furuta", "lqr", umax=0.8, Ts=0.02, x0=[0, 0.1, 0, 0])
    assert isinstance(scn.controller, Sampled) and scn.controller.Ts == 0.02
    assert isinstance(scn.controller.controller, Saturation)
    lo, hi = scn.input_limits
    assert lo.tolist() == [-0.8] and hi.tolist() == [0.8]
    # the saturated law: clip(-K (x - x_eq)) for a state far from upright
    x = np.array([0.0, 0.5, 0.0, 0.0])
    assert scn.controller.controller(0.0, x)[0] == pytest.approx(
        float(np.clip(-scn.gains["K"] @ x, -0.8, 0.8)[0]))


def test_swing_up_scenario_settings():
    scn = scenario("furuta", "swing-up")
    np.testing.assert_array_equal(scn.x0, [0.0, math.pi - 0.1, 0.0, 0.0])  # hanging, at rest
    assert scn.tspan == (0.0, 15.0)
    assert isinstance(scn.controller, Switched) and scn.controller.names == ("swing-up", "lqr")
    swing, catch = scn.controller.controllers
    assert isinstance(swing, EnergySwingUp) and swing.umax == 0.5
    assert isinstance(catch, Saturation) and catch.umax.tolist() == [0.5]
    assert isinstance(scn.controller.when, Region)
    assert scn.input_limits[1].tolist() == [0.5]
    assert scenario("furuta", "swing-up", umax=0.7).controller.controllers[0].umax == 0.7


def test_scara_scenarios_follow_pick_place():
    ct, pd = scenario("scara", "computed-torque"), scenario("scara", "pd", track="pick-place")
    assert isinstance(ct.controller, ComputedTorque) and isinstance(pd.controller, PD)
    assert ct.tspan == (0.0, 4.0)  # three via points in 4 s
    l1, l2 = Scara().params["l1"], Scara().params["l2"]
    q = ct.reference(4.0)[:2]
    np.testing.assert_allclose([l1 * math.cos(q[0]) + l2 * math.cos(q[0] + q[1]),
                                l1 * math.sin(q[0]) + l2 * math.sin(q[0] + q[1])],
                               [0.3, -0.5], atol=1e-12)
    np.testing.assert_array_equal(ct.x0, ct.reference(0.0))  # starts on the reference
    assert ct.gains["Kp"] == 400.0 and ct.gains["Kd"] == 40.0
    np.testing.assert_array_equal(ct.controller.Kp, 400.0 * np.eye(4))
    assert ct.target is None and ct.trajectory is not None


def test_params_reach_model_and_design():
    heavy = scenario("furuta", "lqr", params={"m1": 0.5})
    assert heavy.model.params["m1"] == 0.5
    assert not np.allclose(heavy.gains["K"], scenario("furuta", "lqr").gains["K"])


@pytest.mark.parametrize("args, kwargs, message", [
    (("pendulum", "lqr"), {}, "unknown model 'pendulum'; choose from furuta, scara"),
    (("furuta", "pid"), {}, "unknown control 'pid' for furuta; choose from lqr, swing-up"),
    (("scara", "lqr"), {}, "choose from computed-torque, pd"),
    (("scara", "pd"), {"track": "circle"}, "unknown reference 'circle'; choose from pick-place"),
    (("furuta", "lqr"), {"track": "pick-place"}, "`track` is for the SCARA"),
    (("furuta", "lqr"), {"umax": -1.0}, "`umax` must be a finite number > 0"),
    (("furuta", "lqr"), {"Ts": 0.0}, "`Ts` must be a finite number > 0"),
    (("furuta", "swing-up"), {"Ts": 0.01}, "`Ts`: the swing-up"),
    (("furuta", "lqr"), {"x0": [1, 2]}, "`x0` must be 4 finite values"),
    (("furuta", "lqr"), {"tspan": (1, 0)}, "`tspan` must be finite with tf > t0"),
])
def test_bad_scenarios_are_one_line(args, kwargs, message):
    with pytest.raises(ValueError) as info:
        scenario(*args, **kwargs)
    assert message in str(info.value) and "\n" not in str(info.value)


def _fake_result(t, th1):
    model = FurutaPendulum()
    x = np.zeros((len(t), 4))
    x[:, 1] = th1
    return SimpleNamespace(model=model, t=np.asarray(t, dtype=float), x=x)


def test_settle_time_by_hand():
    t = [0.0, 1.0, 2.0, 3.0, 4.0]
    assert settle_time(_fake_result(t, [1.0, 0.01, 0.2, 0.01, 0.0]), "th1", 0.05) == 3.0
    assert settle_time(_fake_result(t, [0.0] * 5), "th1", 0.05) == 0.0
    assert settle_time(_fake_result(t, [0.0, 0, 0, 0, 0.1]), "th1", 0.05) is None
    # angles compare wrapped: 2 pi is upright
    assert settle_time(_fake_result(t, [3.0, 2.0, 2 * math.pi, 2 * math.pi, 2 * math.pi]),
                       "th1", 0.05) == 2.0


@pytest.fixture(scope="module")
def swing_up_figure():
    scn = scenario("furuta", "swing-up")
    res = scn.run()
    (ts, _, _), = res.switches
    fig = res.plot(references=scn.target, input_limits=scn.input_limits,
                   marks=[(ts, f"hand-over t = {ts:.3f} s")])
    return scn, res, ts, fig


def _lines(ax, label=None, style=None):
    return [ln for ln in ax.get_lines() if (label is None or ln.get_label() == label)
            and (style is None or ln.get_linestyle() == style)]


def test_figure_marks_the_hand_over_and_limits(swing_up_figure):
    scn, res, ts, fig = swing_up_figure
    axes = {ax.get_ylabel(): ax for ax in fig.axes}
    for ax in fig.axes:  # the hand-over line in every panel
        (mark,) = [ln for ln in ax.get_lines() if ln.get_linestyle() == "-."]
        assert list(mark.get_xdata()) == [ts, ts]
    assert _lines(axes["th0 [rad]"], f"hand-over t = {ts:.3f} s")
    limits = _lines(axes["tau [N m]"], style=":")
    assert sorted(float(ln.get_ydata()[0]) for ln in limits) == [-0.5, 0.5]
    assert all(len(set(ln.get_ydata())) == 1 for ln in limits)
    legend_texts = [t.get_text() for t in fig.legends[0].get_texts()]
    assert legend_texts.count("limit") == 1 and "target" in legend_texts
    # the target upright, drawn at the turn the pendulum ends on (2 pi k is upright too)
    (target,) = _lines(axes["th1 [rad]"], "target")
    k = round(res.x[-1, 1] / (2 * math.pi))
    np.testing.assert_allclose(target.get_ydata(), 2 * math.pi * k, atol=1e-12)
    (rate,) = _lines(axes["dth1 [rad/s]"], "target")
    assert np.all(rate.get_ydata() == 0)


def test_figure_draws_the_reference_dashed():
    scn = scenario("scara", "computed-torque", tspan=(0.0, 1.0))
    res = scn.run()
    fig = res.plot(references=scn.reference)
    axes = {ax.get_ylabel(): ax for ax in fig.axes}
    for name, index in (("q1 [rad]", 0), ("q4 [m]", 3), ("dq2 [rad/s]", 5)):
        (ref,) = _lines(axes[name], "reference", "--")
        np.testing.assert_array_equal(ref.get_xdata(), res.t)
        np.testing.assert_allclose(ref.get_ydata(), scn.trajectory.state(res.t)[:, index],
                                   rtol=0, atol=1e-15)
    assert not _lines(axes["tau1 [N m]"], "reference")


def test_columns_add_reference_and_errors():
    scn = scenario("scara", "pd", tspan=(0.0, 0.5))
    res = scn.run()
    names, data = scn.columns(res)
    assert names[:13] == ["t", *res.state_names, *res.input_names]
    q_ref = scn.trajectory.position(res.t)
    np.testing.assert_array_equal(data[:, names.index("e_q2")], q_ref[:, 1] - res.x[:, 1])
    names, data = scenario("furuta", "lqr", tspan=(0, 0.1)).columns(res)  # no reference: as is
    assert names == ["t", *res.state_names, *res.input_names]


def test_plot_extras_refuse_bad_values():
    res = scenario("furuta", "lqr", tspan=(0, 0.1)).run()
    with pytest.raises(ValueError, match="references: expected a callable"):
        res.plot(references=[0, 0])
    with pytest.raises(ValueError, match="marks: expected"):
        res.plot(marks=[5.0])
    with pytest.raises(ValueError, match="input_limits"):
        res.plot(input_limits=(0, 1, 2))
    with pytest.raises(ValueError, match="for time plots"):
        res.plot(phase=("th1", "dth1"), marks=[(0.05, "x")])


def test_scenario_is_frozen_and_exportable():
    scn = scenario("furuta", "swing-up")
    with pytest.raises(AttributeError):
        scn.tspan = (0, 1)
    # what an exporter reads: model, controller parts with gains, span, start, options
    swing, catch = scn.controller.controllers
    assert (swing.k, swing.amax, swing.E0) == (scn.gains["k"], scn.gains["amax"], scn.gains["E0"])
    np.testing.assert_array_equal(catch.controller.K, scn.gains["K"])
    assert scn.gains["catch"] == {"th1": 0.3, "dth1": 3.0}
    assert control.Scenario is type(scn)
