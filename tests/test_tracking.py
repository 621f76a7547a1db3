"""Issue 13 (SCARA): kinematics, trajectories, PD with gravity compensation, computed torque.

References are independent of the code under test: forward kinematics by hand
(and the model's own drawing, `Scara.geometry`), inverse kinematics through
forward kinematics, quintic/trapezoidal closed forms and finite differences,
and the closed-form error dynamics of computed torque.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dynalab import simulate, trajectories
from dynalab.control import (PD, ComputedTorque, forward_kinematics, inverse_kinematics,
                             tip_height, tracking_report)
from dynalab.models import FurutaPendulum, Scara

ROBOT = Scara()
L1, L2 = ROBOT.params["l1"], ROBOT.params["l2"]
KP, KD = 400.0, 40.0  # wn = 20 rad/s, critically damped


# -- kinematics -------------------------------------------------------------------------------

def test_forward_kinematics_by_hand():
    q = [math.pi / 2, -math.pi / 2, 0.3, -0.05]
    # link 1 along +y (0, 0.5), link 2 back along +x: tip (0.4, 0.5); tool angle 0.3
    np.testing.assert_allclose(forward_kinematics(ROBOT, q),
                               [L2, L1, tip_height(ROBOT) - 0.05, 0.3], atol=1e-15)
    q = np.array([[0.3, 0.4, 0.5, 0.1], [-1.0, 2.0, 0.0, 0.0]])
    fk = forward_kinematics(ROBOT, q)
    assert fk.shape == (2, 4)
    x = L1 * math.cos(-1.0) + L2 * math.cos(1.0)
    y = L1 * math.sin(-1.0) + L2 * math.sin(1.0)
    np.testing.assert_allclose(fk[1], [x, y, tip_height(ROBOT), 1.0], rtol=0, atol=1e-15)


def test_forward_kinematics_is_the_drawn_tip():
    rng = np.random.default_rng(1)
    x = np.hstack([rng.uniform(-3, 3, (20, 3)), rng.uniform(-0.3, 0.3, (20, 1)), np.zeros((20, 4))])
    tip = ROBOT.geometry(x).points["tip"]
    np.testing.assert_allclose(forward_kinematics(ROBOT, x)[:, :3], tip, rtol=0, atol=1e-15)


@pytest.mark.parametrize("elbow, sign", [("down", 1.0), ("up", -1.0)])
def test_inverse_of_forward_is_identity(elbow, sign):
    rng = np.random.default_rng(2)
    k = 500
    q = np.column_stack([rng.uniform(-3.1, 3.1, k), sign * rng.uniform(0.1, 3.0, k),
                         rng.uniform(-3.1, 3.1, k), rng.uniform(-0.3, 0.3, k)])
    pose = forward_kinematics(ROBOT, q)
    back = inverse_kinematics(ROBOT, pose[:, :3], pose[:, 3], elbow=elbow)
    assert np.max(np.abs(back - q)) < 1e-12
    one = inverse_kinematics(ROBOT, pose[0, :3], pose[0, 3], elbow=elbow)
    assert one.shape == (4,) and np.max(np.abs(one - q[0])) < 1e-12


def test_inverse_kinematics_refuses_bad_points():
    with pytest.raises(ValueError, match=r"out of reach.*0\.1 to 0\.9 m"):
        inverse_kinematics(ROBOT, [1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="out of reach"):
        inverse_kinematics(ROBOT, [0.05, 0.0, 0.0])  # inside the inner hole |l1 - l2|
    with pytest.raises(ValueError, match="`elbow`"):
        inverse_kinematics(ROBOT, [0.5, 0.0, 0.0], elbow="left")
    with pytest.raises(ValueError, match="`p`"):
        inverse_kinematics(ROBOT, [0.5, 0.0])
    with pytest.raises(TypeError, match="SCARA"):
        forward_kinematics(FurutaPendulum(), [0, 0, 0, 0])


# -- trajectories -----------------------------------------------------------------------------

def test_quintic_boundary_conditions_and_derivatives():
    q0, qf, T, t0 = np.array([0.0, 1.0, -0.2]), np.array([1.0, -1.0, 0.3]), 2.0, 0.5
    ref = trajectories.quintic(q0, qf, T, t0)
    for t, q in ((t0, q0), (t0 + T, qf)):
        np.testing.assert_array_equal(ref.position(t), q)
        np.testing.assert_array_equal(ref.velocity(t), 0.0)
        np.testing.assert_array_equal(ref.acceleration(t), 0.0)
    # held before the start and after the end
    np.testing.assert_array_equal(ref.position([0.0, 10.0]), [q0, qf])
    np.testing.assert_array_equal(ref.velocity([0.0, 10.0]), 0.0)
    # closed form at mid-time: s = 1/2, ds/dt = 15/(8 T)
    np.testing.assert_allclose(ref.position(t0 + T / 2), (q0 + qf) / 2, rtol=0, atol=1e-15)
    np.testing.assert_allclose(ref.velocity(t0 + T / 2), 15 / (8 * T) * (qf - q0), rtol=1e-14)
    t = np.linspace(t0 + 0.05, t0 + T - 0.05, 25)
    h = 1e-5
    fd_v = (ref.position(t + h) - ref.position(t - h)) / (2 * h)
    fd_a = (ref.velocity(t + h) - ref.velocity(t - h)) / (2 * h)
    np.testing.assert_allclose(ref.velocity(t), fd_v, rtol=0, atol=1e-8)
    np.testing.assert_allclose(ref.acceleration(t), fd_a, rtol=0, atol=1e-8)


@pytest.mark.parametrize("kw", [{}, {"accel_fraction": 0.5}, {"accel_fraction": 0.1}, {"vmax": 1.0}])
def test_trapezoidal_area_is_displacement(kw):
    q0, qf, T = np.array([0.0, 1.0]), np.array([2.0, 0.5]), 3.0
    ref = trajectories.trapezoidal(q0, qf, T, **kw)
    # velocity is piecewise linear: the trapezoidal rule on a grid through the breaks is exact
    t = np.unique(np.concatenate([np.linspace(0, T, 301), ref.breaks]))
    v = ref.velocity(t)
    area = np.sum(0.5 * (v[1:] + v[:-1]) * np.diff(t)[:, None], axis=0)
    np.testing.assert_allclose(area, qf - q0, rtol=1e-13)
    np.testing.assert_allclose(ref.position(T), qf, rtol=1e-15)
    np.testing.assert_array_equal(ref.velocity([0.0, T + 1]), 0.0)
    assert np.all(np.abs(np.diff(v, axis=0)) < 0.1)  # continuous velocity (no jumps)
    if "vmax" in kw:  # joint 1 needs the most speed: it cruises exactly at vmax
        assert math.isclose(np.max(np.abs(v[:, 0])), 1.0, rel_tol=1e-13)


def test_trapezoidal_bad_input():
    with pytest.raises(ValueError, match="`vmax`"):
        trajectories.trapezoidal(0.0, 1.0, 2.0, vmax=0.4)  # slower than 1 m / 2 s
    with pytest.raises(ValueError, match="`accel_fraction`"):
        trajectories.trapezoidal(0.0, 1.0, 2.0, accel_fraction=0.7)
    with pytest.raises(ValueError, match="`T`"):
        trajectories.quintic(0.0, 1.0, 0.0)
    with pytest.raises(ValueError, match="`qf`"):
        trajectories.quintic([0.0, 1.0], [1.0], 1.0)


@pytest.mark.parametrize("kind", ["quintic", "cubic"])
def test_via_points_pass_through_with_continuous_velocity(kind):
    pts = np.array([[0.0, 0.0], [1.0, 0.5], [0.5, 1.5], [2.0, 1.0]])
    times = np.array([0.0, 1.0, 1.5, 3.0])
    ref = trajectories.via_points(pts, times, kind)
    np.testing.assert_allclose(ref.position(times), pts, rtol=0, atol=1e-14)
    np.testing.assert_allclose(ref.velocity(times[[0, -1]]), 0.0, atol=1e-14)
    d = 1e-9
    for tk in times[1:-1]:
        np.testing.assert_allclose(ref.velocity(tk - d), ref.velocity(tk + d), rtol=0, atol=1e-7)
        np.testing.assert_allclose(ref.acceleration(tk - d), ref.acceleration(tk + d), rtol=0, atol=1e-6)
    with pytest.raises(ValueError, match="increasing"):
        trajectories.via_points(pts, [0.0, 1.0, 1.0, 2.0])
    with pytest.raises(ValueError, match="`kind`"):
        trajectories.via_points(pts, times, "linear")


def test_pick_place_reaches_its_cartesian_points():
    ref = trajectories.pick_place(ROBOT)
    assert (ref.t0, ref.tf, ref.n) == (0.0, 4.0, 4)
    tip = forward_kinematics(ROBOT, ref.position(ref.breaks))
    np.testing.assert_allclose(tip[:, :3], ref.cartesian_points, rtol=0, atol=1e-14)
    assert ref.position(2.0)[3] == pytest.approx(-0.10)  # q4 down 10 cm at the pick


# -- controllers ------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def pick_place_runs():
    ref = trajectories.pick_place(ROBOT)
    x0 = ref.state(0.0)
    ct = simulate(ROBOT, (0, ref.tf), x0, u=ComputedTorque(ROBOT, KP, KD, ref))  # default tolerances
    pd = simulate(ROBOT, (0, ref.tf), x0, u=PD(KP, KD, ref, ROBOT))
    return ref, tracking_report(ct, ref), tracking_report(pd, ref)


def test_computed_torque_tracks_pick_place(pick_place_runs):
    ref, ct, _ = pick_place_runs
    # measured (default RelTol 1e-3, AbsTol 1e-6): q1 6.5e-5, q2 5.7e-6, q3 5.9e-5 rad, q4 7.0e-6 m
    assert np.all(ct.max_error < 1e-3), str(ct)
    assert ct.reference.shape == ct.error.shape == (len(ct.t), 4)
    np.testing.assert_allclose(ct.reference, ref.position(ct.t))
    # effort: tau4 holds the weight m4 g = 29.43 N on average
    assert 25.0 < ct.effort_rms[3] < 35.0
    assert np.all(ct.effort_max >= ct.effort_rms)


def test_pd_with_gravity_compensation_is_worse(pick_place_runs):
    _, ct, pd = pick_place_runs
    # measured: PD q1 0.127 rad (~2000 x computed torque), q4 0.015 m
    print(f"\nmax |error| computed torque: {ct.max_error}\nmax |error| PD + gravity: {pd.max_error}")
    assert np.max(pd.max_error) > 100.0 * np.max(ct.max_error)
    assert pd.max_error[0] > 1e-2


def test_computed_torque_error_dynamics_closed_form():
    # From an offset start, each joint error obeys dde + Kd de + Kp e = 0:
    # critically damped, e(t) = e0 (1 + wn t) exp(-wn t) with wn = 20 rad/s.
    ref = trajectories.quintic([0.0, 1.0, 0.0, 0.0], [0.5, 1.5, -0.5, -0.1], 1.0)
    e0 = np.array([0.02, -0.01, 0.01, 0.005])
    res = simulate(ROBOT, (0, 1.0), ref.state(0.0) - np.r_[e0, np.zeros(4)],
                   u=ComputedTorque(ROBOT, KP, KD, ref), reltol=1e-10, abstol=1e-12)
    rep = tracking_report(res, ref)
    wn = 20.0
    exact = e0 * ((1 + wn * res.t) * np.exp(-wn * res.t))[:, None]
    np.testing.assert_allclose(rep.error, exact, rtol=0, atol=1e-8)


def test_tracking_bad_input():
    ref = trajectories.pick_place(ROBOT)
    with pytest.raises(ValueError, match="underactuated"):
        ComputedTorque(FurutaPendulum(), KP, KD, trajectories.quintic([0, 0], [1, 0], 1.0))
    with pytest.raises(ValueError, match="`trajectory` has 2 coordinates"):
        ComputedTorque(ROBOT, KP, KD, trajectories.quintic([0, 0], [1, 0], 1.0))
    with pytest.raises(ValueError, match="`Kp`"):
        ComputedTorque(ROBOT, [1.0, 2.0], KD, ref)
    with pytest.raises(ValueError, match="needs `model`"):
        PD(KP, KD, ref)
    with pytest.raises(ValueError, match="x must have 8"):
        ComputedTorque(ROBOT, KP, KD, ref)(0.0, [0.0] * 4)
    u = PD(KP, KD, ref, gravity_compensation=False)(0.0, ref.state(0.0))
    np.testing.assert_array_equal(u, 0.0)
    u = PD(KP, KD, ref, ROBOT)(0.0, ref.state(0.0))
    np.testing.assert_allclose(u, [0, 0, 0, ROBOT.params["m4"] * ROBOT.params["g"]])
