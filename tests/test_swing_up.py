"""Issue 13 (second part): energy swing-up with hand-over by events, sampled control, PD/PID."""

import math
import time

import numpy as np
import pytest
from helpers import seconds
from scipy.optimize import brentq

import dynalab
from dynalab import control
from dynalab.control import (PID, StatePD, EnergySwingUp, Region, Sampled, Saturation, StateFeedback,
                             Switched, simulate_closed_loop)
from dynalab.models import DrivenPendulum, FurutaPendulum

UMAX = 0.5  # N m


def _lqr(model):
    sys = control.linearize(model, [0, 0, 0, 0], [0])
    K, _, _ = control.lqr(sys, np.diag([1.0, 10.0, 1.0, 1.0]), 1.0)
    return K


def _swing_up_run():
    m = FurutaPendulum()
    catch = Saturation(StateFeedback(_lqr(m), wrap=["th0", "th1"], state_names=m.state_names), -UMAX, UMAX)
    when = Region(m, {"th1": 0.3, "dth1": 3.0}, wrap=["th1"])
    ctrl = Switched(EnergySwingUp(m, UMAX, E0=0.03), catch, when, names=("swing-up", "lqr"))
    start = time.process_time()
    res = simulate_closed_loop(m, (0, 15), [0, math.pi - 0.1, 0, 0], ctrl)
    return res, when, time.process_time() - start


def test_furuta_swing_up_and_hand_over():
    simulate_closed_loop(FurutaPendulum(), (0, 0.1), [0, 3.0, 0, 0], lambda t, x: [0.0])  # warm caches
    res, when, cpu = _swing_up_run()
    assert res.success
    assert np.all(np.abs(res.u) <= UMAX)
    up = np.abs(control.wrap_angle(res["th1"])) < 0.05
    late = res.t >= 10.0
    assert np.all(up[late]), "upright by 10 s and held to 15 s"
    assert res.t[-1] == 15.0
    # one hand-over, at an event time located on the interpolant
    assert len(res.switches) == 1
    ts, frm, to = res.switches[0]
    assert (frm, to) == ("swing-up", "lqr") and 0 < ts < 10
    first = res.segments[0]
    assert first.terminated_by_event and first.te[-1] == ts and first.t[-1] == ts
    assert abs(when(ts, first.ye[-1])) < 1e-6  # on the boundary of the catch region
    assert res.segments[1].t[0] == ts
    np.testing.assert_array_equal(res.segments[1].y[0], first.ye[-1])
    # dense output over the whole span, right-continuous at the switch
    np.testing.assert_allclose(res(ts), first.ye[-1], rtol=0, atol=1e-12)
    assert res(np.array([1.0, 12.0])).shape == (2, 4)
    print(f"swing-up run: {cpu:.3f} s CPU, switch at {ts:.4f} s")
    assert cpu < seconds(1.0)  # issue 13 target: the Furuta swing-up in under 1 s of CPU


def test_hysteresis_switches_back():
    m = DrivenPendulum(b=0.0)
    # hanging pendulum driven by constant torques: mode a pushes up, mode b down
    ctrl = Switched(lambda t, x: [5.0], lambda t, x: [-5.0],
                    Region(m, {"th": 0.5}, center={"th": 1.0}),
                    back=Region(m, {"th": 0.8}, center={"th": 1.0}), names=("a", "b"))
    res = simulate_closed_loop(m, (0, 5), [0.0, 0.0], ctrl)
    assert len(res.switches) >= 2
    assert [s[1] for s in res.switches[:2]] == ["a", "b"]
    times = [s[0] for s in res.switches]
    assert times == sorted(times)
    for seg, (ts, _, _) in zip(res.segments, res.switches):
        assert seg.te[-1] == ts


def test_sampled_lqr_equals_hand_written_loop():
    m = FurutaPendulum()
    fb = StateFeedback(_lqr(m), wrap=["th1"], state_names=m.state_names)
    Ts, tf, x0 = 0.01, 2.0, np.array([0.0, 0.2, 0.0, 0.0])
    res = simulate_closed_loop(m, (0, tf), x0, Sampled(fb, Ts))
    tk, xk, uk = res.samples
    assert len(tk) == 200
    # the same loop by hand: one ode45 call per sample interval, input held
    x = x0.copy()
    for k in range(200):
        ta, tb = k * Ts, min((k + 1) * Ts, tf)
        u = fb(ta, x)
        assert tk[k] == ta
        np.testing.assert_array_equal(xk[k], x)
        np.testing.assert_array_equal(uk[k], u)
        sol = dynalab.ode45(lambda t, y: m.rhs(t, y, u), (ta, tb), x)
        x = sol.y[-1].copy()
    np.testing.assert_array_equal(res.x[-1], x)
    assert abs(res.x[-1, 1]) < 1e-2 and abs(res.x[-1, 3]) < 1e-2  # the pendulum is held up
    # held input: constant inside each interval, one value per row
    assert res.u.shape == (len(res.t), 1)


def _pendulum_steady_state(kp, r, mgl):
    """kp (r - th) = m g l sin th: the PD's steady state (no velocity), root near r."""
    return brentq(lambda th: kp * (r - th) - mgl * math.sin(th), 0.0, r)


def test_pd_on_pendulum_reaches_closed_form_steady_state():
    m = DrivenPendulum()
    mgl = m.params["m"] * m.params["g"] * m.params["l"]
    kp, kd, r = 40.0, 5.0, 1.0
    pd = StatePD(kp, kd, "th", "dth", setpoint=r, state_names=m.state_names)
    res = simulate_closed_loop(m, (0, 20), [0.0, 0.0], pd, options=dynalab.odeset(RelTol=1e-10, AbsTol=1e-12))
    th_ss = _pendulum_steady_state(kp, r, mgl)
    assert abs(res["th"][-1] - th_ss) < 1e-8
    assert th_ss < r - 0.1  # gravity leaves a steady-state error
    # with gravity compensation at the set point the error vanishes
    pd0 = StatePD(kp, kd, "th", "dth", setpoint=r, u0=mgl * math.sin(r), state_names=m.state_names)
    res0 = simulate_closed_loop(m, (0, 20), [0.0, 0.0], pd0, options=dynalab.odeset(RelTol=1e-10, AbsTol=1e-12))
    assert abs(res0["th"][-1] - r) < 1e-8


def test_sampled_pid_removes_the_error():
    m = DrivenPendulum()
    pid = PID(40.0, 40.0, 5.0, "th", "dth", setpoint=1.0, Ts=0.01, state_names=m.state_names)
    res = simulate_closed_loop(m, (0, 20), [0.0, 0.0], pid)
    assert abs(res["th"][-1] - 1.0) < 1e-3
    # the integral is updated once per sample: u_k from the samples by hand
    tk, xk, uk = res.samples
    integral = 0.0
    for k in range(5):
        e = 1.0 - xk[k, 0]
        assert uk[k, 0] == pytest.approx(40.0 * e + 40.0 * integral - 5.0 * xk[k, 1], abs=1e-12)
        integral += 0.01 * e


def test_bad_input():
    m = FurutaPendulum()
    with pytest.raises(ValueError, match="umax"):
        EnergySwingUp(m, -1)
    with pytest.raises(TypeError, match="model"):
        EnergySwingUp(DrivenPendulum(), 1.0)
    with pytest.raises(ValueError, match="Ts"):
        Sampled(lambda t, x: [0.0], 0)
    with pytest.raises(ValueError, match="bounds"):
        Region(m, {"nope": 1.0})
    with pytest.raises(ValueError, match="tspan"):
        simulate_closed_loop(m, (1, 0), [0, 0, 0, 0], lambda t, x: [0.0])
    with pytest.raises(ValueError, match="Events"):
        simulate_closed_loop(m, (0, 1), [0, 0, 0, 0], lambda t, x: [0.0],
                             options=dynalab.odeset(Events=lambda t, y: (y[0], True, 0)))
    with pytest.raises(TypeError, match="controller"):
        simulate_closed_loop(m, (0, 1), [0, 0, 0, 0], 3)
