"""dynalab.symbolic: equations of motion derived from a Lagrangian, and their generated code.

The SCARA robot and the Furuta pendulum are derived here from energies written
from their geometry (positions of the centres of mass, rotation matrices), and
must equal the hand-written built-in models at random states to round-off. The
double pendulum, the cart-pole, the driven damped pendulum, a particle in a
rotating frame and a chain of masses are checked against closed forms written
out independently below.
"""

from __future__ import annotations

import functools
import math
import os
import subprocess
import sys

import numpy as np
import pytest
import sympy as sp
from sympy.physics.mechanics import dynamicsymbols

import dynalab
from dynalab.models import FurutaPendulum, Scara
from dynalab.signals import as_input
from dynalab.symbolic import LagrangianModel, from_lagrangian
from helpers import derived_double_pendulum, derived_furuta, derived_scara
from helpers import sum_of_squares as _sq
from helpers import time_derivative as _d

t = dynamicsymbols._t
RTOL = 1e-12


def _random_params(model, rng):
    return {k: (v * rng.uniform(0.5, 1.5) if v else rng.uniform(0.05, 0.5))
            for k, v in model.params.items()}


@pytest.mark.parametrize("case", ["scara", "furuta", "furuta_full"])
def test_paper_models_equal_the_built_in_ones(case):
    """M(q), rhs, energy, C, g of the derived model equal the built-in one's at random states."""
    rng = np.random.default_rng(7)
    if case == "scara":
        derived, builtin = derived_scara(), Scara
    else:
        full = case == "furuta_full"
        derived, builtin = derived_furuta(full), functools.partial(FurutaPendulum, full=full)
    base = builtin()
    assert derived.state_names == base.state_names
    assert derived.input_names == base.input_names
    assert [p.name for p in derived.parameters] == [p.name for p in base.parameters]
    for k in range(3):
        params = dict(base.params) if k == 0 else _random_params(base, rng)
        ours, ref = derived.with_params(**params), builtin(**params)
        for _ in range(10):
            n = ref.n_dof
            x = np.concatenate([rng.uniform(-math.pi, math.pi, n), rng.uniform(-3, 3, n)])
            u = rng.uniform(-2, 2, ref.n_inputs)
            q, dq = x[:n], x[n:]
            M = ref.mass_matrix(q)
            np.testing.assert_allclose(ours.mass_matrix(q), M, rtol=RTOL, atol=1e-14 * abs(M).max())
            want = ref.rhs(0.0, x, u)
            scale = np.abs(want).max()
            np.testing.assert_allclose(ours.rhs(0.0, x, u), want, rtol=1e-10, atol=1e-12 * scale)
            np.testing.assert_allclose(ours.scalar_rhs(as_input(u, len(u)))(0.0, x.tolist()), want,
                                       rtol=1e-10, atol=1e-12 * scale)
            e_scale = abs(ref.kinetic_energy(q, dq)) + abs(ref.potential_energy(q)) + 1.0
            assert ours.energy(x) == pytest.approx(ref.energy(x), abs=1e-13 * e_scale)
            C = ref.coriolis(q, dq)
            np.testing.assert_allclose(ours.coriolis(q, dq), C, rtol=RTOL, atol=1e-13 * (abs(C).max() + 1))
            np.testing.assert_allclose(ours.gravity(q), ref.gravity(q), rtol=RTOL, atol=1e-13)
            np.testing.assert_allclose(ours.friction(dq), ref.friction(dq), rtol=RTOL, atol=1e-15)
            np.testing.assert_allclose(ours.input_forces(u), ref.input_forces(u), rtol=RTOL)


def test_derived_scara_simulates_as_the_built_in_one():
    """The paper's run: same steps, values to round-off (through simulate)."""
    ours = dynalab.simulate(derived_scara(), (0, 10), u=[3, 2, 0, 30])
    ref = dynalab.simulate(Scara(), (0, 10), u=[3, 2, 0, 30])
    assert ours.stats.nsteps == ref.stats.nsteps and ours.stats.nfailed == ref.stats.nfailed
    np.testing.assert_allclose(ours.x, ref.x, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(ours.energy(), ref.energy(), rtol=1e-9, atol=1e-9)


# -- closed forms ------------------------------------------------------------------------------


def test_double_pendulum_closed_form():
    """Accelerations of the frictionless double pendulum (absolute angles), the textbook form."""
    model = derived_double_pendulum()
    m1, m2, l1, l2, g = (model.params[k] for k in ("m1", "m2", "l1", "l2", "g"))
    rng = np.random.default_rng(1)
    for _ in range(20):
        a1, a2 = rng.uniform(-math.pi, math.pi, 2)
        w1, w2 = rng.uniform(-4, 4, 2)
        d = a1 - a2
        den = 2 * m1 + m2 - m2 * math.cos(2 * a1 - 2 * a2)
        dd1 = (-g * (2 * m1 + m2) * math.sin(a1) - m2 * g * math.sin(a1 - 2 * a2)
               - 2 * math.sin(d) * m2 * (w2**2 * l2 + w1**2 * l1 * math.cos(d))) / (l1 * den)
        dd2 = (2 * math.sin(d) * (w1**2 * l1 * (m1 + m2) + g * (m1 + m2) * math.cos(a1)
                                  + w2**2 * l2 * m2 * math.cos(d))) / (l2 * den)
        got = model.rhs(0.0, np.array([a1, a2, w1, w2]), np.zeros(0))
        np.testing.assert_allclose(got, [w1, w2, dd1, dd2], rtol=1e-11, atol=1e-12)
        energy = (0.5 * (m1 + m2) * l1**2 * w1**2 + 0.5 * m2 * l2**2 * w2**2
                  + m2 * l1 * l2 * w1 * w2 * math.cos(d)
                  - (m1 + m2) * g * l1 * math.cos(a1) - m2 * g * l2 * math.cos(a2))
        assert model.energy([a1, a2, w1, w2]) == pytest.approx(energy, rel=1e-12, abs=1e-12)


def test_cartpole_closed_form():
    """Barto et al.'s cart-pole (uniform pole of half-length l, no friction)."""
    x, th = q = dynamicsymbols("x th")
    mc, mp, l, g, F = sp.symbols("mc mp l g F")
    com = sp.Matrix([x + l * sp.sin(th), l * sp.cos(th)])
    J = mp * (2 * l) ** 2 / 12
    T = mc * _d(x) ** 2 / 2 + mp * _sq(_d(com)) / 2 + J * _d(th) ** 2 / 2
    V = mp * g * com[1]
    model = from_lagrangian(T - V, q, params={mc: 1.0, mp: 0.1, l: 0.5, g: 9.8}, inputs=[F],
                            forces=[F, 0], name="cartpole_derived")
    assert model.state_names == ("x", "th", "dx", "dth") and model.input_names == ("F",)
    rng = np.random.default_rng(2)
    for _ in range(20):
        s = np.array([rng.uniform(-1, 1), rng.uniform(-math.pi, math.pi), rng.uniform(-2, 2),
                      rng.uniform(-3, 3)])
        f = rng.uniform(-10, 10)
        total = 1.1
        temp = (f + 0.1 * 0.5 * s[3] ** 2 * math.sin(s[1])) / total
        ddth = (9.8 * math.sin(s[1]) - math.cos(s[1]) * temp) / (
            0.5 * (4.0 / 3.0 - 0.1 * math.cos(s[1]) ** 2 / total))
        ddx = temp - 0.1 * 0.5 * ddth * math.cos(s[1]) / total
        np.testing.assert_allclose(model.rhs(0.0, s, np.array([f])), [s[2], s[3], ddx, ddth],
                                   rtol=1e-11, atol=1e-12)


def test_pendulum_with_torque_damping_and_time():
    """m l^2 ddth = tau + A sin(w t) - b dth - m g l sin th, and its equations and LaTeX."""
    th = dynamicsymbols("th")
    m, l, g, b, A, w = sp.symbols("m l g b A w", positive=True)
    tau = dynamicsymbols("tau")  # a dynamic input symbol works too
    L = m * l**2 * _d(th) ** 2 / 2 + m * g * l * sp.cos(th)
    model = from_lagrangian(L, th, params={m: (2.0, "kg"), l: (0.5, "m", "rod"), g: 9.81,
                                           b: 0.3, A: 0.4, w: 3.0},
                            inputs=[tau], forces=[tau + A * sp.sin(w * t)],
                            dissipation=b * _d(th) ** 2 / 2, coordinate_units=["rad"],
                            x0=[0.5, 0.0], u0=[0.1], description="driven damped pendulum")
    assert model.state_units == ("rad", "rad/s")
    assert model.parameters[0].unit == "kg" and model.parameters[1].description == "rod"
    assert model.parameters[0].domain == "positive"
    np.testing.assert_array_equal(model.default_x0, [0.5, 0.0])
    rng = np.random.default_rng(3)
    for _ in range(10):
        x = rng.uniform(-3, 3, 2)
        u, tt = rng.uniform(-1, 1), rng.uniform(0, 10)
        want = (u + 0.4 * math.sin(3.0 * tt) - 0.3 * x[1] - 2.0 * 9.81 * 0.5 * math.sin(x[0])) / (2.0 * 0.25)
        np.testing.assert_allclose(model.rhs(tt, x, np.array([u])), [x[1], want], rtol=1e-12, atol=1e-13)
    # the time-dependent force is not an input force; friction depends on dth only
    with pytest.raises(NotImplementedError):
        model.input_forces([0.0])
    np.testing.assert_allclose(model.friction([2.0]), [0.6])
    # equations: M q'' = F as sympy equations, and their LaTeX
    (eq,) = model.equations()
    assert isinstance(eq, sp.Eq)
    lhs_want = l**2 * m * th.diff(t, 2)
    rhs_want = tau + A * sp.sin(w * t) - b * _d(th) - m * g * l * sp.sin(th)
    assert sp.simplify(eq.lhs - lhs_want) == 0 and sp.simplify(eq.rhs - rhs_want) == 0
    assert "\\ddot{th}" in model.latex() and "aligned" in model.latex()
    assert "l^2*m" in model.equations and "dissipation" in model.equations
    res = dynalab.simulate(model, (0, 2))
    assert res.success and res.x.shape[1] == 2 and np.isfinite(res.energy()).all()


def test_rotating_frame_gyroscopic_terms():
    """A particle seen from a frame turning at w: L has terms linear in the velocities."""
    x, y = q = dynamicsymbols("x y")
    m, w = sp.symbols("m w", positive=True)
    L = m * ((_d(x) - w * y) ** 2 + (_d(y) + w * x) ** 2) / 2
    model = from_lagrangian(L, q, params={m: 2.0, w: 0.7})
    s = np.array([0.3, -1.2, 0.5, 0.25])
    want = [s[2], s[3], 2 * 0.7 * s[3] + 0.49 * s[0], -2 * 0.7 * s[2] + 0.49 * s[1]]
    np.testing.assert_allclose(model.rhs(0.0, s, None), want, rtol=1e-13)
    with pytest.raises(NotImplementedError):
        model.coriolis(s[:2], s[2:])
    # Jacobi integral: h = m (v^2 - w^2 r^2) / 2
    assert model.energy(s) == pytest.approx(1.0 * (0.25 + 0.0625 - 0.49 * (0.09 + 1.44)), rel=1e-13)


def test_chain_of_nine_masses_uses_the_array_solve():
    """Above the unrolled size the generated code calls a Cholesky solve; K x = -M a."""
    n = 9
    q = dynamicsymbols(f"x1:{n + 1}")
    k = sp.Symbol("k", positive=True)
    ms = sp.symbols(f"m1:{n + 1}", positive=True)
    T = sum(mi * _d(qi) ** 2 for mi, qi in zip(ms, q)) / 2
    # masses coupled to their neighbours by springs, and the first to a wall;
    # an extra inertial coupling makes M dense-ish: (dx1 + dx2)^2
    V = k * q[0] ** 2 / 2 + sum(k * (q[i + 1] - q[i]) ** 2 for i in range(n - 1)) / 2
    T += ms[0] * (_d(q[0]) + _d(q[1])) ** 2 / 4
    values = {mi: 1.0 + 0.1 * i for i, mi in enumerate(ms)}
    model = from_lagrangian(T - V, q, params={k: 3.0, **values})
    assert "_solve_spd" in model.source
    rng = np.random.default_rng(4)
    x = rng.uniform(-1, 1, 2 * n)
    M = np.diag([1.0 + 0.1 * i for i in range(n)])
    M[:2, :2] += 1.0 / 2.0
    K = np.zeros((n, n))
    K[0, 0] += 3.0
    for i in range(n - 1):
        K[i:i + 2, i:i + 2] += 3.0 * np.array([[1, -1], [-1, 1]])
    np.testing.assert_allclose(model.mass_matrix(x[:n]), M, rtol=1e-14)
    np.testing.assert_allclose(model.rhs(0.0, x, []), np.concatenate([x[n:], np.linalg.solve(M, -K @ x[:n])]),
                               rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(model.scalar_rhs(as_input(None, 0))(0.0, x.tolist()), model.rhs(0.0, x, []))


# -- generated code --------------------------------------------------------------------------


_DETERMINISM_SCRIPT = """
import sympy as sp
from sympy.physics.mechanics import dynamicsymbols
from dynalab.symbolic import from_lagrangian
t = dynamicsymbols._t
th1, th2 = q = dynamicsymbols("th1 th2")
m1, m2, l1, l2, g = sp.symbols("m1 m2 l1 l2 g", positive=True)
p1 = sp.Matrix([l1 * sp.sin(th1), -l1 * sp.cos(th1)])
p2 = p1 + sp.Matrix([l2 * sp.sin(th2), -l2 * sp.cos(th2)])
T = m1 * sum(c**2 for c in p1.diff(t)) / 2 + m2 * sum(c**2 for c in p2.diff(t)) / 2
V = g * (m1 * p1[1] + m2 * p2[1])
model = from_lagrangian(T - V, q, params={m1: 1.3, m2: 0.7, l1: 1.1, l2: 0.8, g: 9.81},
                        name="double_pendulum_derived")
print(model.source, end="")
"""


def test_generated_code_is_deterministic():
    """Same text for the same model: again in this process, and in a process with another hash seed."""
    first = derived_double_pendulum().source
    derived_double_pendulum.cache_clear()
    assert derived_double_pendulum().source == first
    assert "def make(m1, m2, l1, l2, g):" in first and "def rhs(t, _x, _u):" in first
    env = dict(os.environ, PYTHONHASHSEED="12345")
    out = subprocess.run([sys.executable, "-c", _DETERMINISM_SCRIPT], capture_output=True, text=True,
                         env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout == first


def test_generated_code_structure():
    """Parameter-only work happens once per model; no inverse, no lambdify; structural zeros skipped."""
    src = derived_scara().source
    rhs = src[src.index("def rhs("):src.index("def scalar_rhs(")]
    assert "m1" not in rhs and "lc2" not in rhs  # parameters only through precomputed constants
    assert rhs.count("cos(") == 1 and rhs.count("sin(") == 1  # shared by cse
    assert "_L3_" not in src  # q4 decouples: no factorization entries in row/column 4
    assert "lambdify" not in src and "inv" not in src


def test_with_params_and_parameter_checks():
    model = derived_double_pendulum()
    other = model.with_params(m1=2.0)
    assert other.params["m1"] == 2.0 and model.params["m1"] == 1.3
    assert type(other) is type(model) and other.source == model.source
    assert repr(other) == "DoublePendulumDerived(m1=2.0)"
    with pytest.raises(ValueError, match="m1 must be positive"):
        model.with_params(m1=-1.0)
    with pytest.raises(TypeError, match="unknown parameter"):
        model.with_params(mass=1.0)


def test_not_positive_definite_mass_matrix_is_reported():
    x = dynamicsymbols("x")
    m = sp.Symbol("m")  # real: a zero mass is accepted as a value, then refused by the solve
    model = from_lagrangian(m * _d(x) ** 2 / 2, [x], params={m: 1.0})
    with pytest.raises(np.linalg.LinAlgError, match="positive definite"):
        model.with_params(m=0.0)  # constant M: factored when the model is made
    y = dynamicsymbols("y")
    model = from_lagrangian(m * (1 + y) * _d(y) ** 2 / 2, [y], params={m: 1.0})
    with pytest.raises(np.linalg.LinAlgError, match="positive definite"):
        model.rhs(0.0, np.array([-2.0, 0.0]), None)


def test_bad_lagrangians_are_refused():
    q1, q2 = dynamicsymbols("q1 q2")
    m, k = sp.symbols("m k")
    T = m * _d(q1) ** 2 / 2
    with pytest.raises(ValueError, match="symbol 'k' is neither"):
        from_lagrangian(T - k * q1**2, [q1], params={m: 1.0})
    with pytest.raises(ValueError, match="quadratic in the velocities"):
        from_lagrangian(T + m * _d(q1) ** 4, [q1], params={m: 1.0})
    with pytest.raises(ValueError, match="neither a coordinate nor an input"):
        from_lagrangian(T + q2, [q1], params={m: 1.0})
    with pytest.raises(ValueError, match="plain symbol"):
        from_lagrangian(T + sp.Symbol("q1"), [q1], params={m: 1.0})
    with pytest.raises(ValueError, match="expected 1 generalized forces"):
        from_lagrangian(T, [q1], params={m: 1.0}, forces=[0, 0])
    with pytest.raises(ValueError, match="explicitly"):
        from_lagrangian(T * (1 + t), [q1], params={m: 1.0})
    with pytest.raises(ValueError, match="only in the forces"):
        from_lagrangian(T, [q1], params={m: 1.0}, inputs=[k], dissipation=k * _d(q1) ** 2)
    with pytest.raises(ValueError, match="reserved"):
        from_lagrangian(T + sp.Symbol("sin") * q1, [q1], params={m: 1.0, "sin": 1.0})
    with pytest.raises(ValueError, match="used twice"):
        from_lagrangian(T, [q1], params={m: 1.0, "dq1": 2.0})
    with pytest.raises(ValueError, match="dynamicsymbol"):
        from_lagrangian(T, [sp.Symbol("q1")], params={m: 1.0})


def test_string_parameter_keys_and_symbols_with_assumptions():
    """Parameters match the symbols of L by name (assumptions may differ)."""
    x = dynamicsymbols("x")
    m, k = sp.symbols("m k", positive=True)
    model = from_lagrangian(m * _d(x) ** 2 / 2 - k * x**2 / 2, x, params={"m": 2.0, sp.Symbol("k"): 8.0})
    np.testing.assert_allclose(model.rhs(0, [1.0, 0.0], []), [0.0, -4.0])
    assert [p.domain for p in model.parameters] == ["positive", "positive"]
