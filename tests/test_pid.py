"""Issue 13: the continuous PID, its integral a controller state integrated with the plant.

References: the matrix exponential of the hand-written augmented linear system
``[th, w, i, xi]`` of the DC motor under PID (closed form of an affine linear
ODE), scipy's DOP853 at rtol 1e-12 on the same hand-written system (also with
the output limits and the anti-windup laws written out by hand from Åström and
Hägglund 2006, sec. 3.5), and the steady state solved by hand.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

import dynalab
from dynalab import control
from dynalab.control import PID, Sampled, Saturation, StatePD, Switched, simulate_closed_loop
from dynalab.models import DCMotor, DrivenPendulum

# DC motor (University of Michigan parameters, the model's defaults)
J, B, K, R, L = 0.01, 0.1, 0.01, 1.0, 0.5
KP, KI, KD = 100.0, 100.0, 20.0  # V/rad, V/(rad s), V s/rad: closed-loop poles -6.9, -1.8 +- 4.0j, -1.5
REF, LOAD = 1.0, 0.005  # rad, N m (a constant load torque: the disturbance)
TIGHT = dict(reltol=1e-10, abstol=1e-12)


def _pid(**kw):
    return PID(KP, kw.pop("ki", KI), KD, "th", "w", setpoint=REF, u0=[0.0, LOAD], input="V",
               state_names=DCMotor(), **kw)


def _affine(kp=KP, ki=KI, kd=KD):
    """dz/dt = A z + c for z = [th, w, i, xi], written from the motor's equations by hand."""
    A = np.array([[0.0, 1.0, 0.0, 0.0],
                  [0.0, -B / J, K / J, 0.0],
                  [-kp / L, -(K + kd) / L, -R / L, ki / L],
                  [-1.0, 0.0, 0.0, 0.0]])
    c = np.array([0.0, -LOAD / J, kp * REF / L, REF])
    return A, c


def _voltage(z, kp=KP, ki=KI, kd=KD):
    return kp * (REF - z[..., 0]) - kd * z[..., 1] + ki * z[..., 3]


def test_pid_on_dc_motor_equals_matrix_exponential_and_dop853():
    res = dynalab.simulate(DCMotor(), (0, 10), [0.0, 0.0, 0.0], u=_pid(), **TIGHT)
    assert res.success
    assert res.state_names == ("th", "w", "i", "int_e_th")
    assert res.model.state_units[-1] == "rad s"
    A, c = _affine()
    assert np.all(np.linalg.eigvals(A).real < -1.0)  # the gains are stabilizing
    z_ss = -np.linalg.solve(A, c)
    exact = np.array([z_ss + expm(A * t) @ (np.zeros(4) - z_ss) for t in res.t])
    np.testing.assert_allclose(res.x, exact, rtol=0, atol=2e-8)
    ref = solve_ivp(lambda t, z: A @ z + c, (0, 10), np.zeros(4), method="DOP853",
                    rtol=1e-12, atol=1e-14, dense_output=True)
    np.testing.assert_allclose(res.x, ref.sol(res.t).T, rtol=0, atol=2e-8)
    # the input history: the PID's voltage and the load held at u0
    np.testing.assert_allclose(res["V"], _voltage(exact), rtol=0, atol=1e-5)
    assert np.all(res["tau_load"] == LOAD)
    assert res["V"][0] == KP * REF  # from rest: only the proportional term


def test_integral_removes_the_load_error_and_ends_at_its_closed_form():
    m = DCMotor()
    res = dynalab.simulate(m, (0, 20), u=_pid(), **TIGHT)  # x0: the motor's default, at rest
    th, w, i, xi = res.x[-1]
    # steady state by hand: w = 0, K i = LOAD, V = R i, e = 0  =>  ki xi = R LOAD / K
    assert th == pytest.approx(REF, abs=1e-9)
    assert w == pytest.approx(0.0, abs=1e-9)
    assert i == pytest.approx(LOAD / K, abs=1e-9)
    assert xi == pytest.approx(R * LOAD / (K * KI), abs=1e-10)
    assert res["int_e_th"][-1] == xi
    # the same loop without the integral keeps the error R LOAD / (K kp)
    pd = StatePD(KP, KD, "th", "w", setpoint=REF, state_names=m)
    res_pd = dynalab.simulate(m, (0, 20), u=lambda t, x: [pd(t, x)[0], LOAD], **TIGHT)
    assert REF - res_pd["th"][-1] == pytest.approx(R * LOAD / (K * KP), abs=1e-9)


def test_x0_may_give_the_integral_and_both_runners_agree(tmp_path):
    m = DCMotor()
    pid = _pid()
    a = dynalab.simulate(m, (0, 2), [0.2, 0.0, 0.0, 0.01], u=pid, **TIGHT)
    b = simulate_closed_loop(m, (0, 2), [0.2, 0.0, 0.0, 0.01], pid, options=dynalab.odeset(RelTol=1e-10, AbsTol=1e-12))
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.u, b.u)
    A, c = _affine()
    z0 = np.array([0.2, 0.0, 0.0, 0.01])
    z_ss = -np.linalg.solve(A, c)
    np.testing.assert_allclose(a.x[-1], z_ss + expm(2 * A) @ (z0 - z_ss), rtol=0, atol=2e-8)
    header = open(a.to_csv(tmp_path / "pid.csv")).readline().strip()
    assert header == "t,th,w,i,int_e_th,V,tau_load"
    # a PI on the speed (no rate needed): w settles at the set point despite the load
    pi = PID(2.0, 20.0, 0.0, "w", setpoint=3.0, u0=[0.0, LOAD], input="V", state_names=m)
    res = dynalab.simulate(m, (0, 30), u=pi, **TIGHT)
    assert res.state_names[-1] == "int_e_w" and res.model.state_units[-1] == "rad/s s"
    assert res["w"][-1] == pytest.approx(3.0, abs=1e-8)
    # steady state: V = R i + K w with K i = b w + LOAD, and V = ki xi (e = 0)
    V = R * (B * 3.0 + LOAD) / K + K * 3.0
    assert res["int_e_w"][-1] == pytest.approx(V / 20.0, abs=1e-8)


def _saturated_reference(antiwindup, umax, Tt=None):
    """DOP853 on the motor with V = sat(v) and the integral law of Åström-Hägglund, by hand."""
    A, c = _affine()

    def f(t, z):
        v = _voltage(z)
        u = min(max(v, -umax), umax)
        dz = A @ z + c + np.array([0.0, 0.0, (u - v) / L, 0.0])  # the motor sees u, not v
        e = REF - z[0]
        if antiwindup == "clamp" and u != v and KI * e * (v - u) > 0:
            dz[3] = 0.0
        elif antiwindup == "back-calculation":
            dz[3] = e + (u - v) / (KI * Tt)
        return dz

    return solve_ivp(f, (0, 8), np.zeros(4), method="DOP853", rtol=1e-12, atol=1e-14, dense_output=True)


@pytest.mark.parametrize("antiwindup", ["none", "clamp", "back-calculation"])
def test_output_limits_and_anti_windup_equal_the_hand_written_loop(antiwindup):
    m = DCMotor()
    pid = _pid(umin=-20.0, umax=20.0, antiwindup=antiwindup)
    res = dynalab.simulate(m, (0, 8), u=pid, **TIGHT)
    assert np.all(np.abs(res["V"]) <= 20.0) and np.any(res["V"] == 20.0)
    Tt = math.sqrt((KP / KI) * (KD / KP))  # Åström-Hägglund's rule sqrt(Ti Td)
    if antiwindup == "back-calculation":
        assert pid.Tt == pytest.approx(Tt, rel=1e-15)
    ref = _saturated_reference(antiwindup, 20.0, Tt)
    np.testing.assert_allclose(res.x, ref.sol(res.t).T, rtol=0, atol=1e-6)


def test_anti_windup_cuts_the_overshoot_and_saturation_keeps_the_state():
    m = DCMotor()
    over = {}
    for aw in ("none", "clamp", "back-calculation"):
        res = dynalab.simulate(m, (0, 20), u=_pid(umin=-20.0, umax=20.0, antiwindup=aw), **TIGHT)
        over[aw] = res["th"].max() - REF
        assert res["th"][-1] == pytest.approx(REF, abs=1e-8)  # the integral still removes the error
    assert over["none"] > 0.5 and over["clamp"] < 0.3 * over["none"]
    assert over["back-calculation"] < 0.3 * over["none"]
    # Saturation of a continuous PID: the PID's states, clipped output, no anti-windup
    sat = Saturation(_pid(), [-20.0, -math.inf], [20.0, math.inf])
    assert control.is_dynamic(sat) and sat.controller_state_names == ("int_e_th",)
    a = dynalab.simulate(m, (0, 8), u=sat, **TIGHT)
    b = dynalab.simulate(m, (0, 8), u=_pid(umin=-20.0, umax=20.0, antiwindup="none"), **TIGHT)
    np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-12)


def test_sweep_runs_the_pid_variant_by_variant():
    m = DCMotor()
    batch = dynalab.sweep(m, (0, 3), u=_pid(), params={"J": [0.01, 0.02]}, **TIGHT)
    assert batch.success.all()
    for k, Jk in enumerate((0.01, 0.02)):
        alone = dynalab.simulate(m.with_params(J=Jk), (0, 3), u=_pid(), **TIGHT)
        assert batch[k].state_names == ("th", "w", "i", "int_e_th")
        np.testing.assert_array_equal(batch[k].x, alone.x)


def test_simulate_routes_switched_and_sampled_controllers():
    m = DrivenPendulum()
    pd = StatePD(20.0, 5.0, "th", "dth", setpoint=0.5, state_names=m)
    sampled = Sampled(pd, 0.05)
    a, b = dynalab.simulate(m, (0, 1), [0.0, 0.0], u=sampled), simulate_closed_loop(m, (0, 1), [0.0, 0.0], sampled)
    np.testing.assert_array_equal(a.x, b.x)
    assert len(a.samples[0]) == 20
    sw = Switched(pd, lambda t, x: [0.0], control.Region(m, {"th": 0.1}, center={"th": 0.3}))
    c = dynalab.simulate(m, (0, 2), [0.0, 0.0], u=sw, reltol=1e-8)
    d = simulate_closed_loop(m, (0, 2), [0.0, 0.0], sw, options=dynalab.odeset(RelTol=1e-8))
    assert c.switches == d.switches and len(c.switches) == 1
    # the sampled PID: a Sampled controller, unchanged (integral once per sample)
    spid = PID(40.0, 40.0, 5.0, "th", "dth", setpoint=1.0, Ts=0.01, state_names=m)
    assert isinstance(spid, Sampled) and isinstance(spid, PID) and spid.controller_state_names == ()
    e = dynalab.simulate(m, (0, 1), [0.0, 0.0], u=spid)
    tk, xk, uk = e.samples
    integral = 0.0
    for k in range(len(tk)):
        err = 1.0 - xk[k, 0]
        v = 40.0 * err - 5.0 * xk[k, 1] + 0.0 + 40.0 * integral
        assert uk[k, 0] == v
        integral += 0.01 * err


@pytest.mark.parametrize("call, exc, match", [
    (lambda: PID(1, 1, 1, "th", state_names=DCMotor()), ValueError, "rate"),
    (lambda: PID(1, 1, 0, "th", antiwindup="reset", state_names=DCMotor()), ValueError, "antiwindup"),
    (lambda: PID(1, 1, 0, "th", umin=1, umax=0, state_names=DCMotor()), ValueError, "umin"),
    (lambda: PID(1, 1, 0, "th", u0=[0, 0, 0], state_names=DCMotor()), ValueError, "u0"),
    (lambda: PID(1, 1, 0, "th", u0=[0, 0], input="I", state_names=DCMotor()), ValueError, "input"),
    (lambda: PID(1, 1, 0, "nope", state_names=DCMotor()), ValueError, "state"),
    (lambda: PID(1, float("nan"), 0, 0), ValueError, "ki"),
    (lambda: PID(0, 1, 0, 0, umax=1, antiwindup="back-calculation"), ValueError, "Tt"),
    (lambda: PID(1, 1, 0, 0, Ts=0.1, antiwindup="back-calculation"), ValueError, "antiwindup"),
    (lambda: PID(1, 1, 0, 0, Ts=0), ValueError, "Ts"),
    (lambda: PID(1, 1, 0, 0)(0.0, [0.0]), TypeError, "states of its own"),
    (lambda: Sampled(PID(1, 1, 0, 0), 0.1), TypeError, "controller"),
    (lambda: Switched(PID(1, 1, 0, 0), lambda t, x: [0.0], lambda t, x: 1.0), TypeError, "first"),
    (lambda: dynalab.simulate(DCMotor(), (0, 1), [0, 0], u=_pid()), ValueError, "x0"),
    (lambda: dynalab.simulate(DrivenPendulum(), (0, 1), [0, 0], u=PID(1, 1, 0, 0, Ts=0.1), solver="ode23"),
     ValueError, "ode45"),
    (lambda: dynalab.simulate(DrivenPendulum(), (0, 1), [0, 0], u=PID(1, 1, 0, 0, Ts=0.1), check=True),
     ValueError, "check"),
    (lambda: dynalab.simulate(DrivenPendulum(), (0, 1), [0, 0], u=PID(1, 1, 0, 0, u0=[0, 0])), ValueError,
     "input"),
])
def test_bad_input_is_one_line(call, exc, match):
    with pytest.raises(exc, match=match) as info:
        call()
    assert "\n" not in str(info.value)


def test_check_plot_and_docstring_examples(tmp_path):
    import doctest
    import importlib

    res = dynalab.simulate(DCMotor(), (0, 3), u=_pid(), check=True)
    assert res.check is not None and res.check.converged
    fig = res.plot(tmp_path / "pid.png")
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert any("int_e_th" in s and "rad s" in s for s in labels)
    assert res.energy()[-1] == pytest.approx(DCMotor().energy(res.x[-1, :3]), rel=1e-15)
    for module in ("dynalab.control.pid", "dynalab.control.closed_loop", "dynalab.control.controllers",
                   "dynalab.control.swing_up"):
        result = doctest.testmod(importlib.import_module(module), optionflags=doctest.NORMALIZE_WHITESPACE)
        assert result.attempted >= 1 and result.failed == 0, module
