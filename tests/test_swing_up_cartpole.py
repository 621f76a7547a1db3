"""Issue 13: energy swing-up of the cart-pole (Åström and Furuta 2000) and hand-over to an LQR.

References: the energy balance of the pole derived by hand from the cart-pole's
equations (``dE/dt = -mp l a dth cos th - bp dth^2`` for a cart acceleration
``a``), the cart acceleration that the commanded force produces (the model's
own ``rhs``, a different code path from the controller's solve), and the
event condition (the Region function is zero at the hand-over).
"""

import math

import numpy as np
import pytest

from dynalab import control
from dynalab.control import EnergySwingUp, Region, Saturation, StateFeedback, Switched, simulate_closed_loop
from dynalab.models import CartPole

FMAX = 10.0  # N


def test_energy_law_gives_the_commanded_cart_acceleration_and_energy_rate():
    m = CartPole(bc=0.5, bp=0.01)
    p = m.params
    Jp, ml, mgl = p["J"] + p["mp"] * p["l"] ** 2, p["mp"] * p["l"], p["mp"] * p["g"] * p["l"]
    ctrl = EnergySwingUp(m, umax=1e6, k=2.0, amax=30.0)  # limit out of reach: the force is not clipped
    rng = np.random.default_rng(13)
    for x in rng.uniform([-1, -math.pi, -2, -6], [1, math.pi, 2, 6], size=(50, 4)):
        th, dth = x[1], x[3]
        E = 0.5 * Jp * dth**2 + mgl * (math.cos(th) - 1.0)
        assert float(ctrl.energy(x)) == pytest.approx(E, rel=1e-13, abs=1e-15)
        a = ctrl.acceleration(x)  # the paper's eq. (6): sat(k E sign(dth cos th))
        want = min(max(2.0 * E * math.copysign(1.0, dth * math.cos(th)), -30.0), 30.0)
        assert a == pytest.approx(want, rel=1e-13)
        F = ctrl(0.0, x)
        ddx, ddth = m.rhs(0.0, x, F)[2:]
        assert ddx == pytest.approx(a, rel=1e-9, abs=1e-9)
        dE = Jp * dth * ddth - mgl * math.sin(th) * dth  # dE/dt from the model's motion
        assert dE == pytest.approx(-ml * a * dth * math.cos(th) - p["bp"] * dth**2, rel=1e-9, abs=1e-9)
    # below the upright energy the law pumps energy in (dE/dt >= 0 without friction)
    free = EnergySwingUp(CartPole(), umax=1e6)
    for x in rng.uniform([-1, 1.0, -2, -6], [1, math.pi, 2, 6], size=(50, 4)):
        if float(free.energy(x)) < 0:
            ddth = CartPole().rhs(0.0, x, free(0.0, x))[3]
            assert free._J * x[3] * ddth - free._mgl * math.sin(x[1]) * x[3] >= -1e-12


def _swing_up():
    m = CartPole()
    sys = control.linearize(m, [0, 0, 0, 0], [0])
    K, _, _ = control.lqr(sys, np.diag([1.0, 10.0, 1.0, 1.0]), 1.0)
    catch = Saturation(StateFeedback(K, wrap=["th"], state_names=m.state_names), -FMAX, FMAX)
    when = Region(m, {"th": 0.3, "dth": 2.0}, wrap=["th"])
    swing = EnergySwingUp(m, FMAX, k=50.0, amax=10.0)
    res = simulate_closed_loop(m, (0, 15), [0.0, math.pi - 0.05, 0.0, 0.0],
                               Switched(swing, catch, when, names=("swing-up", "lqr")))
    return m, swing, when, res


def test_cartpole_swings_up_hands_over_and_is_held():
    m, swing, when, res = _swing_up()
    assert res.success and res.t[-1] == 15.0
    assert np.all(np.abs(res.u) <= FMAX)  # saturated at every instant, both modes
    assert np.mean(np.abs(res.u[:len(res.segments[0].t)]) == FMAX) > 0.5  # the limit is used
    # one hand-over, at an event time on the boundary of the catch region
    assert len(res.switches) == 1
    ts, frm, to = res.switches[0]
    assert (frm, to) == ("swing-up", "lqr") and 0 < ts < 5
    first = res.segments[0]
    assert first.terminated_by_event and first.te[-1] == ts and res.segments[1].t[0] == ts
    assert abs(when(ts, first.ye[-1])) < 1e-9
    # the energy rises monotonically from hanging (-2 mp g l) to the upright energy (0)
    E = swing.energy(first.y)
    mgl = m.params["mp"] * m.params["g"] * m.params["l"]
    assert E[0] == pytest.approx(mgl * (math.cos(math.pi - 0.05) - 1.0), rel=1e-12)
    assert np.all(np.diff(E) >= -1e-9)
    assert abs(E[-1]) < 0.005 * 2 * mgl
    # upright and held by the LQR, the cart bounded and brought back
    up = np.abs(control.wrap_angle(res["th"])) < 0.05
    assert np.all(up[res.t >= 10.0])
    assert np.max(np.abs(res["x"])) < 10.0  # m: the energy law alone lets the cart drift
    assert abs(res["x"][-1]) < 0.01 and abs(res["dx"][-1]) < 0.01
