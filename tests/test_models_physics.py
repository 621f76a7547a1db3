"""Physics of the models, checked against independent references.

Each mechanical model is re-derived here from scratch: the test writes its
kinetic and potential energy from the geometry (positions of the centres of
mass, angular velocities), a Rayleigh dissipation function for the friction
and the virtual power of the inputs, then builds the Euler-Lagrange
equations with sympy. Nothing below copies a number or a matrix from the
code under test; the models only supply their parameter values.

Integrations use scipy's DOP853 at rtol = atol = 1e-12 (dynalab's own
solvers are tested elsewhere).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

from dynalab.models import (
    CartPole,
    DCMotor,
    DoublePendulum,
    DrivenPendulum,
    Duffing,
    FurutaPendulum,
    Lorenz,
    MassSpringDamper,
    Scara,
    VanDerPol,
)

TIGHT = dict(method="DOP853", rtol=1e-12, atol=1e-12)


# -- independent Lagrangian specifications -------------------------------------------


def _velocity(pos: sp.Matrix, q: sp.Matrix, dq: sp.Matrix) -> sp.Matrix:
    return pos.jacobian(sp.Matrix(q)) * sp.Matrix(dq)


def _sq(v: sp.Matrix) -> sp.Expr:
    return (v.T * v)[0, 0]


def scara_spec(q, dq, u, P):
    """SCARA from planar kinematics: link CoMs, joint-3 axis carrying m3 + m4, vertical m4."""
    q1, q2, q3, q4 = q
    d1, d2, d3, d4 = dq
    c1 = sp.Matrix([P["lc1"] * sp.cos(q1), P["lc1"] * sp.sin(q1)])
    c2 = sp.Matrix([P["l1"] * sp.cos(q1) + P["lc2"] * sp.cos(q1 + q2), P["l1"] * sp.sin(q1) + P["lc2"] * sp.sin(q1 + q2)])
    c3 = sp.Matrix([P["l1"] * sp.cos(q1) + P["l2"] * sp.cos(q1 + q2), P["l1"] * sp.sin(q1) + P["l2"] * sp.sin(q1 + q2)])
    T = (
        P["m1"] * _sq(_velocity(c1, q, dq)) / 2 + P["I1"] * d1**2 / 2
        + P["m2"] * _sq(_velocity(c2, q, dq)) / 2 + P["I2"] * (d1 + d2) ** 2 / 2
        + (P["m3"] + P["m4"]) * _sq(_velocity(c3, q, dq)) / 2
        + (P["I3"] + P["I4"]) * (d1 + d2 + d3) ** 2 / 2
        + P["m4"] * d4**2 / 2  # only link 4 slides vertically
    )
    V = P["m4"] * P["g"] * q4
    D = (P["B1"] * d1**2 + P["B2"] * d2**2 + P["B3"] * d3**2 + P["B4"] * d4**2) / 2
    W = sum(ui * di for ui, di in zip(u, dq))
    return T, V, D, W


def _furuta(full: bool):
    def spec(q, dq, u, P):
        """Furuta pendulum as a 3-D rigid body: R = Rz(th0) Rx(-th1), pendulum along body z."""
        th0, th1 = q
        c0, s0 = sp.cos(th0), sp.sin(th0)
        Rz = sp.Matrix([[c0, -s0, 0], [s0, c0, 0], [0, 0, 1]])
        a = -th1
        Rx = sp.Matrix([[1, 0, 0], [0, sp.cos(a), -sp.sin(a)], [0, sp.sin(a), sp.cos(a)]])
        R = Rz * Rx
        pivot = sp.Matrix([P["L0"] * c0, P["L0"] * s0, 0])
        com = pivot + P["l1"] * R[:, 2]
        v = _velocity(com, q, dq)
        Rdot = sum((R.diff(qi) * di for qi, di in zip(q, dq)), sp.zeros(3, 3))
        Wb = sp.simplify(R.T * Rdot)  # body angular velocity, skew form
        w = sp.Matrix([Wb[2, 1], Wb[0, 2], Wb[1, 0]])
        # Slender pendulum: I1 about the pivot-parallel axis (body x) through the CoM,
        # I1 about body y as well in the full model, ~0 about its own long axis.
        Ib = sp.diag(P["I1"], P["I1"] if full else 0, 0)
        T = P["I0"] * dq[0] ** 2 / 2 + P["m1"] * _sq(v) / 2 + (w.T * Ib * w)[0, 0] / 2
        V = P["m1"] * P["g"] * com[2]
        D = (P["b0"] * dq[0] ** 2 + P["b1"] * dq[1] ** 2) / 2
        W = u[0] * dq[0]
        return T, V, D, W

    return spec


def pendulum_spec(q, dq, u, P):
    """Point mass on a rod, angle from the downward vertical, torque and viscous friction at the pivot."""
    (th,) = q
    bob = sp.Matrix([P["l"] * sp.sin(th), -P["l"] * sp.cos(th)])
    T = P["m"] * _sq(_velocity(bob, q, dq)) / 2
    V = P["m"] * P["g"] * bob[1]
    return T, V, P["b"] * dq[0] ** 2 / 2, u[0] * dq[0]


def double_pendulum_spec(q, dq, u, P):
    """Two point masses, absolute angles; tau2 and b2 act on the relative (elbow) angle."""
    th1, th2 = q
    p1 = sp.Matrix([P["l1"] * sp.sin(th1), -P["l1"] * sp.cos(th1)])
    p2 = p1 + sp.Matrix([P["l2"] * sp.sin(th2), -P["l2"] * sp.cos(th2)])
    T = P["m1"] * _sq(_velocity(p1, q, dq)) / 2 + P["m2"] * _sq(_velocity(p2, q, dq)) / 2
    V = P["g"] * (P["m1"] * p1[1] + P["m2"] * p2[1])
    elbow = dq[1] - dq[0]
    D = (P["b1"] * dq[0] ** 2 + P["b2"] * elbow**2) / 2
    W = u[0] * dq[0] + u[1] * elbow
    return T, V, D, W


def cartpole_spec(q, dq, u, P):
    """Cart plus rigid pole (CoM at l, inertia J about the CoM), angle from upright."""
    x, th = q
    com = sp.Matrix([x + P["l"] * sp.sin(th), P["l"] * sp.cos(th)])
    T = P["mc"] * dq[0] ** 2 / 2 + P["mp"] * _sq(_velocity(com, q, dq)) / 2 + P["J"] * dq[1] ** 2 / 2
    V = P["mp"] * P["g"] * com[1]
    D = (P["bc"] * dq[0] ** 2 + P["bp"] * dq[1] ** 2) / 2
    return T, V, D, u[0] * dq[0]


def msd_spec(q, dq, u, P):
    """Mass on a linear spring and a viscous damper."""
    return P["m"] * dq[0] ** 2 / 2, P["k"] * q[0] ** 2 / 2, P["c"] * dq[0] ** 2 / 2, u[0] * dq[0]


@dataclass(frozen=True)
class Case:
    name: str
    make: Callable[..., object]
    spec: Callable
    friction: tuple[str, ...]  # names of the friction parameters
    u_scale: tuple[float, ...]  # typical input magnitudes


CASES = {
    c.name: c
    for c in [
        Case("scara", Scara, scara_spec, ("B1", "B2", "B3", "B4"), (3.0, 2.0, 1.0, 30.0)),
        Case("furuta", FurutaPendulum, _furuta(False), ("b0", "b1"), (0.02,)),
        Case("furuta_full", functools.partial(FurutaPendulum, full=True), _furuta(True), ("b0", "b1"), (0.02,)),
        Case("pendulum", DrivenPendulum, pendulum_spec, ("b",), (5.0,)),
        Case("double_pendulum", DoublePendulum, double_pendulum_spec, ("b1", "b2"), (5.0, 3.0)),
        Case("cartpole", CartPole, cartpole_spec, ("bc", "bp"), (2.0,)),
        Case("mass_spring_damper", MassSpringDamper, msd_spec, ("c",), (2.0,)),
    ]
}


@dataclass
class Derived:
    """Lambdified reference quantities: each takes (q, dq, u, params)."""

    names: list
    T: Callable
    V: Callable
    M: Callable
    bias: Callable  # Coriolis/centrifugal force  d/dt(dT/ddq) - dT/dq - M ddq
    grav: Callable  # dV/dq
    Qin: Callable  # generalized input forces dW/ddq
    Qfric: Callable  # generalized friction forces dD/ddq
    christoffel: Callable  # C[k, j] = sum_i c_ijk dq_i
    power: Callable  # (Qin - Qfric) . dq


@functools.lru_cache(maxsize=None)
def derive(case_name: str) -> Derived:
    """Euler-Lagrange equations of a case, from its energies only."""
    case = CASES[case_name]
    model = case.make()
    n, m = model.n_dof, model.n_inputs
    names = [p.name for p in model.parameters]
    q = sp.Matrix(sp.symbols(f"q0:{n}", real=True))
    dq = sp.Matrix(sp.symbols(f"dq0:{n}", real=True))
    u = sp.Matrix(sp.symbols(f"u0:{m}", real=True))
    P = {k: sp.Symbol(k, positive=True) for k in names}
    T, V, D, W = case.spec(list(q), list(dq), list(u), P)
    T = sp.expand(T)
    dTddq = sp.Matrix([T.diff(v) for v in dq])
    M = dTddq.jacobian(dq)
    bias = dTddq.jacobian(q) * dq - sp.Matrix([T.diff(v) for v in q])
    grav = sp.Matrix([V.diff(v) for v in q])
    Qin = sp.Matrix([sp.sympify(W).diff(v) for v in dq])
    Qfric = sp.Matrix([sp.sympify(D).diff(v) for v in dq])
    C = sp.zeros(n, n)
    for k in range(n):
        for j in range(n):
            C[k, j] = sum(
                (M[k, j].diff(q[i]) + M[k, i].diff(q[j]) - M[i, j].diff(q[k])) / 2 * dq[i] for i in range(n)
            )
    power = ((Qin - Qfric).T * dq)[0, 0]
    args = (list(q), list(dq), list(u), [P[k] for k in names])

    def lam(expr):
        f = sp.lambdify(args, expr, modules="numpy")
        return lambda qv, dqv, uv, pv: np.array(f(list(qv), list(dqv), list(uv), list(pv)), dtype=float)

    return Derived(names, lam(T), lam(V), lam(M), lam(bias), lam(grav), lam(Qin), lam(Qfric), lam(C), lam(power))


def random_params(case: Case, rng: np.random.Generator) -> dict:
    """Every parameter scaled by a random factor (zero defaults become small positives)."""
    out = {}
    for p in case.make().parameters:
        out[p.name] = p.default * rng.uniform(0.5, 1.5) if p.default != 0 else rng.uniform(0.05, 0.5)
    return out


def random_state(model, rng, n_dof):
    q = rng.uniform(-math.pi, math.pi, n_dof)
    dq = rng.uniform(-3.0, 3.0, n_dof)
    return q, dq


def param_vector(model, derived):
    return [model.params[k] for k in derived.names]


MECH = sorted(CASES)


def models_for(case: Case, seed: int):
    """The default model and two models with random parameters."""
    rng = np.random.default_rng(seed)
    return [case.make()] + [case.make(**random_params(case, rng)) for _ in range(2)], rng


# -- structure of M and C --------------------------------------------------------------


@pytest.mark.parametrize("name", MECH)
def test_mass_matrix_symmetric_positive_definite(name):
    """M(q) is symmetric positive definite at random states, default and random parameters."""
    case = CASES[name]
    models, rng = models_for(case, 1)
    for model in models:
        for _ in range(20):
            q, _ = random_state(model, rng, model.n_dof)
            M = model.mass_matrix(q)
            assert M.shape == (model.n_dof, model.n_dof)
            np.testing.assert_allclose(M, M.T, rtol=1e-14, atol=0)
            assert np.linalg.eigvalsh(M).min() > 0


@pytest.mark.parametrize("name", MECH)
def test_mass_matrix_matches_kinetic_energy(name):
    """M(q) equals the Hessian of the independently written kinetic energy."""
    case, ref = CASES[name], derive(name)
    models, rng = models_for(case, 2)
    for model in models:
        pv = param_vector(model, ref)
        for _ in range(5):
            q, dq = random_state(model, rng, model.n_dof)
            u = np.zeros(model.n_inputs)
            np.testing.assert_allclose(model.mass_matrix(q), ref.M(q, dq, u, pv), rtol=1e-12, atol=1e-14)
            assert model.kinetic_energy(q, dq) == pytest.approx(float(ref.T(q, dq, u, pv)), rel=1e-12, abs=1e-14)


@pytest.mark.parametrize("name", MECH)
def test_dmdt_minus_2c_is_skew_symmetric(name):
    """dM/dt - 2C is skew-symmetric, dM/dt from central finite differences of the model's M."""
    case = CASES[name]
    models, rng = models_for(case, 3)
    h = 1e-6
    for model in models:
        for _ in range(10):
            q, dq = random_state(model, rng, model.n_dof)
            Mdot = (model.mass_matrix(q + h * dq) - model.mass_matrix(q - h * dq)) / (2 * h)
            N = Mdot - 2.0 * model.coriolis(q, dq)
            scale = np.abs(model.mass_matrix(q)).max() * np.abs(dq).max()
            np.testing.assert_allclose(N + N.T, 0.0, atol=1e-7 * scale)


@pytest.mark.parametrize("name", MECH)
def test_coriolis_is_christoffel_form(name):
    """C(q, dq) equals the Christoffel-symbol matrix of the reference M, and C dq the reference bias."""
    case, ref = CASES[name], derive(name)
    models, rng = models_for(case, 4)
    for model in models:
        pv = param_vector(model, ref)
        for _ in range(5):
            q, dq = random_state(model, rng, model.n_dof)
            u = np.zeros(model.n_inputs)
            C = model.coriolis(q, dq)
            np.testing.assert_allclose(C, ref.christoffel(q, dq, u, pv), rtol=1e-12, atol=1e-13)
            np.testing.assert_allclose(C @ dq, ref.bias(q, dq, u, pv).ravel(), rtol=1e-12, atol=1e-13)


@pytest.mark.parametrize("name", MECH)
def test_forces_match_reference(name):
    """gravity = dV/dq, friction = dD/ddq and input forces = dW/ddq of the reference."""
    case, ref = CASES[name], derive(name)
    models, rng = models_for(case, 5)
    for model in models:
        pv = param_vector(model, ref)
        for _ in range(5):
            q, dq = random_state(model, rng, model.n_dof)
            u = rng.uniform(-1, 1, model.n_inputs) * np.array(case.u_scale)
            np.testing.assert_allclose(model.gravity(q), ref.grav(q, dq, u, pv).ravel(), rtol=1e-12, atol=1e-13)
            np.testing.assert_allclose(model.friction(dq), ref.Qfric(q, dq, u, pv).ravel(), rtol=1e-12, atol=1e-14)
            np.testing.assert_allclose(model.input_forces(u), ref.Qin(q, dq, u, pv).ravel(), rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("name", MECH)
def test_rhs_matches_euler_lagrange(name):
    """rhs(t, x, u) equals the sympy Euler-Lagrange accelerations at random states and inputs."""
    case, ref = CASES[name], derive(name)
    models, rng = models_for(case, 6)
    for model in models:
        pv = param_vector(model, ref)
        for _ in range(10):
            q, dq = random_state(model, rng, model.n_dof)
            u = rng.uniform(-1, 1, model.n_inputs) * np.array(case.u_scale)
            M = ref.M(q, dq, u, pv)
            rhs_force = (ref.Qin(q, dq, u, pv) - ref.Qfric(q, dq, u, pv) - ref.bias(q, dq, u, pv) - ref.grav(q, dq, u, pv))
            ddq = np.linalg.solve(M, rhs_force.ravel())
            dx = model.rhs(0.0, np.concatenate([q, dq]), u)
            assert isinstance(dx, np.ndarray) and dx.shape == (2 * model.n_dof,)
            np.testing.assert_allclose(dx[: model.n_dof], dq, rtol=0, atol=0)
            np.testing.assert_allclose(dx[model.n_dof :], ddq, rtol=1e-10, atol=1e-10 * (1 + np.abs(ddq).max()))


@pytest.mark.parametrize("name", MECH)
def test_potential_energy_matches_reference(name):
    """V(q) equals the reference potential up to the choice of its zero."""
    case, ref = CASES[name], derive(name)
    models, rng = models_for(case, 7)
    for model in models:
        pv = param_vector(model, ref)
        z = np.zeros(model.n_dof)
        u = np.zeros(model.n_inputs)
        for _ in range(5):
            q, dq = random_state(model, rng, model.n_dof)
            expected = float(ref.V(q, dq, u, pv)) - float(ref.V(z, z, u, pv))
            got = model.potential_energy(q) - model.potential_energy(z)
            assert got == pytest.approx(expected, rel=1e-12, abs=1e-12)
            x = np.concatenate([q, dq])
            assert model.energy(x) == pytest.approx(model.kinetic_energy(q, dq) + model.potential_energy(q), rel=1e-14)


# -- integral laws ----------------------------------------------------------------------


@pytest.mark.parametrize("name", MECH)
def test_energy_conserved_without_friction(name):
    """With zero friction and zero input the total energy is constant along DOP853 trajectories."""
    case = CASES[name]
    model = case.make(**{k: 0.0 for k in case.friction})
    rng = np.random.default_rng(8)
    q, dq = random_state(model, rng, model.n_dof)
    x0 = np.concatenate([0.5 * q, 0.5 * dq])
    u = np.zeros(model.n_inputs)
    sol = solve_ivp(lambda t, x: model.rhs(t, x, u), (0.0, 3.0), x0, **TIGHT)
    assert sol.success
    E = model.energy(sol.y.T)
    scale = abs(E[0]) + model.kinetic_energy(x0[: model.n_dof], x0[model.n_dof :]) + 1e-3
    assert np.abs(E - E[0]).max() < 1e-9 * scale
    assert np.ptp(sol.y[0]) > 1e-3  # the system did move


@pytest.mark.parametrize("name", MECH)
def test_power_balance_with_friction_and_input(name):
    """E(T) - E(0) equals the integral of (tau - friction) . dq, with friction and a time-varying input."""
    case, ref = CASES[name], derive(name)
    rng = np.random.default_rng(9)
    model = case.make(**{k: rng.uniform(0.05, 0.3) * (10 if name == "scara" else 1) for k in case.friction})
    pv = param_vector(model, ref)
    n = model.n_dof
    amp = np.array(case.u_scale)
    omega = rng.uniform(0.5, 3.0, model.n_inputs)

    def u_of(t):
        return amp * np.sin(omega * t + 0.3)

    def f(t, z):
        x, u = z[:-1], u_of(t)
        dx = model.rhs(t, x, u)
        return np.append(dx, float(ref.power(x[:n], x[n:], u, pv)))

    q, dq = random_state(model, rng, n)
    z0 = np.concatenate([0.3 * q, 0.3 * dq, [0.0]])
    sol = solve_ivp(f, (0.0, 2.0), z0, **TIGHT)
    assert sol.success
    E0, E1 = model.energy(sol.y[:-1, 0]), model.energy(sol.y[:-1, -1])
    work = sol.y[-1, -1]
    assert abs(work) > 1e-4  # the test exercises the input and the friction
    assert E1 - E0 == pytest.approx(work, rel=1e-8, abs=1e-9 * (abs(E0) + abs(work) + 1))


# -- the paper's models -------------------------------------------------------------------


def test_scara_paper_run_vertical_joint_closed_form():
    """Paper run: q4 obeys m4 ddq4 + B4 dq4 + m4 g = tau4, solved in closed form."""
    model = Scara()
    u = np.array([3.0, 2.0, 0.0, 30.0])
    ts = np.linspace(0, 10, 11)
    sol = solve_ivp(lambda t, x: model.rhs(t, x, u), (0, 10), np.zeros(8), t_eval=ts, **TIGHT)
    m4, B4, g = 3.0, 0.5, 9.81  # Table 1
    vinf = (30.0 - m4 * g) / B4
    tau = m4 / B4
    np.testing.assert_allclose(sol.y[7], vinf * (1 - np.exp(-ts / tau)), rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(sol.y[3], vinf * (ts - tau * (1 - np.exp(-ts / tau))), rtol=1e-9, atol=1e-11)


def test_scara_paper_run_angular_momentum_of_joint_1():
    """q1 is cyclic: dT/ddq1 (reference M) at time T equals tau1 T - B1 q1(T) from rest."""
    model, ref = Scara(), derive("scara")
    pv = param_vector(model, ref)
    u = np.array([3.0, 2.0, 0.0, 30.0])
    sol = solve_ivp(lambda t, x: model.rhs(t, x, u), (0, 10), np.zeros(8), **TIGHT)
    x = sol.y[:, -1]
    p1 = (ref.M(x[:4], x[4:], u, pv) @ x[4:])[0]
    assert p1 == pytest.approx(3.0 * 10.0 - 0.5 * x[0], rel=1e-9)
    assert abs(x[0]) > 0.1  # the arm turned


@pytest.mark.parametrize("b0, b1", [(0.0, 0.0), (0.01, 0.002)])
def test_furuta_satisfies_paper_equations_8_9(b0, b1):
    """rhs satisfies the paper's eqs. 8-9 (errata applied) with viscous friction added."""
    model = FurutaPendulum(b0=b0, b1=b1)
    m1, L0, l1, I0, I1, g = 0.2866, 0.201, 0.15498, 0.0052, 0.0023, 9.81  # Table 2
    rng = np.random.default_rng(10)
    for _ in range(20):
        th0, th1, d0, d1 = rng.uniform(-3, 3, 4)
        tau = rng.uniform(-0.1, 0.1)
        dd0, dd1 = model.rhs(0.0, np.array([th0, th1, d0, d1]), np.array([tau]))[2:]
        s, c = math.sin(th1), math.cos(th1)
        eq8 = (
            (I0 + L0**2 * m1 + l1**2 * m1 * s**2) * dd0 + L0 * l1 * m1 * c * dd1
            + 2 * l1**2 * m1 * d0 * d1 * s * c - L0 * l1 * m1 * d1**2 * s + b0 * d0 - tau
        )
        eq9 = L0 * l1 * m1 * c * dd0 + (I1 + l1**2 * m1) * dd1 - l1**2 * m1 * d0**2 * s * c - m1 * g * l1 * s + b1 * d1
        assert abs(eq8) < 1e-13 and abs(eq9) < 1e-13


def test_furuta_full_model_adds_inertia_term():
    """full=True differs from the paper's model only by I1 sin^2 th1 in the arm inertia."""
    rng = np.random.default_rng(11)
    paper, full = FurutaPendulum(), FurutaPendulum(full=True)
    for _ in range(5):
        q = rng.uniform(-3, 3, 2)
        diff = full.mass_matrix(q) - paper.mass_matrix(q)
        np.testing.assert_allclose(diff, [[0.0023 * math.sin(q[1]) ** 2, 0], [0, 0]], atol=1e-16)


def test_furuta_upright_rest_is_equilibrium_and_default_pulse_tips_it():
    """The zero state with zero torque is still; the documented default pulse makes the pendulum fall."""
    model = FurutaPendulum()
    np.testing.assert_array_equal(model.rhs(0.0, np.zeros(4), np.zeros(1)), np.zeros(4))
    u = model.default_u
    assert u(0.05)[0] > 0 and u(0.2)[0] == 0
    sol = solve_ivp(lambda t, x: model.rhs(t, x, u(t)), (0, 5), model.default_x0, method="DOP853",
                    rtol=1e-9, atol=1e-12, max_step=0.05, dense_output=True)
    th1 = sol.sol(np.linspace(0, 1.0, 201))[1]
    assert np.abs(th1).max() > 1.0  # fallen within the first second
    assert np.ptp(sol.y[0]) > 0.1  # and the arm moved


def test_driven_pendulum_small_oscillation_period():
    """Undamped, unforced and small amplitude: period 2 pi sqrt(l / g)."""
    model = DrivenPendulum(b=0.0, l=0.7)
    period = 2 * math.pi * math.sqrt(0.7 / 9.81)
    u = np.zeros(1)
    sol = solve_ivp(lambda t, x: model.rhs(t, x, u), (0, period), [1e-4, 0.0], **TIGHT)
    np.testing.assert_allclose(sol.y[:, -1], [1e-4, 0.0], atol=1e-4 * 1e-6 * 10)


def test_mass_spring_damper_step_response_closed_form():
    """Step response of m x'' + c x' + k x = F matches the underdamped closed form."""
    m, c, k, F = 2.0, 1.5, 30.0, 1.0
    model = MassSpringDamper(m=m, c=c, k=k)
    wn = math.sqrt(k / m)
    zeta = c / (2 * math.sqrt(k * m))
    wd = wn * math.sqrt(1 - zeta**2)
    ts = np.linspace(0, 5, 51)
    sol = solve_ivp(lambda t, x: model.rhs(t, x, np.array([F])), (0, 5), [0, 0], t_eval=ts, **TIGHT)
    exact = F / k * (1 - np.exp(-zeta * wn * ts) * (np.cos(wd * ts) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * ts)))
    np.testing.assert_allclose(sol.y[0], exact, rtol=0, atol=1e-11)


# -- non-mechanical classics -----------------------------------------------------------


def _jacobian(f, x, h=1e-6):
    n = len(x)
    J = np.empty((n, n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = h
        J[:, j] = (f(x + e) - f(x - e)) / (2 * h)
    return J


def test_lorenz_fixed_points_and_stability():
    """Origin and C+- are fixed points; eigenvalues match the closed forms; C+- lose stability past rho_H."""
    sigma, beta = 10.0, 8.0 / 3.0
    for rho in (20.0, 28.0):
        model = Lorenz(rho=rho)
        f = lambda x: model.rhs(0.0, x, None)  # noqa: E731
        r = math.sqrt(beta * (rho - 1))
        for fp in ([0, 0, 0], [r, r, rho - 1], [-r, -r, rho - 1]):
            np.testing.assert_allclose(f(np.array(fp, float)), 0.0, atol=1e-12)
        eig0 = np.sort(np.linalg.eigvals(_jacobian(f, np.zeros(3))).real)
        disc = math.sqrt((sigma + 1) ** 2 + 4 * sigma * (rho - 1))
        np.testing.assert_allclose(eig0, sorted([-beta, (-(sigma + 1) - disc) / 2, (-(sigma + 1) + disc) / 2]), rtol=1e-7)
        eigc = np.linalg.eigvals(_jacobian(f, np.array([r, r, rho - 1])))
        rho_h = sigma * (sigma + beta + 3) / (sigma - beta - 1)  # Hopf point, 24.74
        assert (eigc.real.max() > 0) == (rho > rho_h)


def test_lorenz_symmetry_and_volume_contraction():
    """f(-x, -y, z) = (-f1, -f2, f3) and div f = -(sigma + 1 + beta) everywhere."""
    model = Lorenz(sigma=12.0, rho=30.0, beta=2.0)
    rng = np.random.default_rng(12)
    for _ in range(10):
        x = rng.uniform(-20, 20, 3)
        fx = model.rhs(0.0, x, None)
        np.testing.assert_allclose(model.rhs(0.0, x * [-1, -1, 1], None), fx * [-1, -1, 1], rtol=1e-14)
        J = _jacobian(lambda y: model.rhs(0.0, y, None), x)
        assert np.trace(J) == pytest.approx(-(12.0 + 1 + 2.0), rel=1e-7)


def test_vanderpol_symmetry_origin_and_limit_cycle():
    """Origin is an unstable focus, f(-x) = -f(x), and for mu = 1 the limit cycle has period 6.6633 and amplitude 2.0086."""
    model = VanDerPol(mu=1.0)
    np.testing.assert_array_equal(model.rhs(0.0, np.zeros(2), None), np.zeros(2))
    rng = np.random.default_rng(13)
    for _ in range(5):
        x = rng.uniform(-3, 3, 2)
        np.testing.assert_allclose(model.rhs(0.0, -x, None), -model.rhs(0.0, x, None), rtol=1e-15)
    eig = np.linalg.eigvals(_jacobian(lambda y: model.rhs(0.0, y, None), np.zeros(2)))
    np.testing.assert_allclose(sorted(eig.imag), [-math.sqrt(3) / 2, math.sqrt(3) / 2], rtol=1e-7)
    np.testing.assert_allclose(eig.real, [0.5, 0.5], rtol=1e-7)

    def crossing(t, x):  # upward crossings of y = 0 from x > 0: maxima of x
        return x[1]

    crossing.direction = -1
    sol = solve_ivp(lambda t, x: model.rhs(t, x, None), (0, 60), [0.5, 0.0], events=crossing, **TIGHT)
    te, ye = sol.t_events[0], sol.y_events[0]
    maxima = ye[ye[:, 0] > 0]
    tmax = te[ye[:, 0] > 0]
    # Literature: period 6.663286859, amplitude 2.008619861 (Strogatz ch. 7; Andersen & Geer 1982).
    assert np.diff(tmax)[-1] == pytest.approx(6.6632869, abs=1e-5)
    assert maxima[-1, 0] == pytest.approx(2.0086199, abs=1e-5)


def test_duffing_fixed_points_symmetry_and_energy():
    """Unforced Duffing: fixed points at 0 and +-sqrt(-alpha/beta); odd symmetry; energy conserved when undamped."""
    model = Duffing(delta=0.0, alpha=-1.5, beta=0.8)
    zero = np.zeros(1)
    for x in (0.0, math.sqrt(1.5 / 0.8), -math.sqrt(1.5 / 0.8)):
        np.testing.assert_allclose(model.rhs(0.0, np.array([x, 0.0]), zero), 0.0, atol=1e-14)
    rng = np.random.default_rng(14)
    for _ in range(5):
        x, F = rng.uniform(-2, 2, 2), rng.uniform(-1, 1, 1)
        np.testing.assert_allclose(model.rhs(0.0, -x, -F), -model.rhs(0.0, x, F), rtol=1e-15)
    sol = solve_ivp(lambda t, x: model.rhs(t, x, zero), (0, 20), [0.3, 0.4], **TIGHT)
    E = model.energy(sol.y.T)
    reference = 0.4**2 / 2 - 1.5 * 0.3**2 / 2 + 0.8 * 0.3**4 / 4  # v^2/2 + alpha x^2/2 + beta x^4/4
    np.testing.assert_allclose(E, reference, atol=1e-11)


def test_duffing_power_balance():
    """Forced, damped Duffing: dE/dt = F v - delta v^2, integrated."""
    model = Duffing()
    F = lambda t: 0.5 * math.cos(1.2 * t)  # noqa: E731

    def f(t, z):
        dx = model.rhs(t, z[:2], np.array([F(t)]))
        return np.append(dx, F(t) * z[1] - 0.3 * z[1] ** 2)

    sol = solve_ivp(f, (0, 10), [1.0, 0.0, 0.0], **TIGHT)
    assert model.energy(sol.y[:2, -1]) - model.energy(sol.y[:2, 0]) == pytest.approx(sol.y[2, -1], abs=1e-10)


def test_dc_motor_steady_state_and_power_balance():
    """Constant V: speed settles at K V / (R b + K^2); stored energy obeys V i - R i^2 - b w^2 - tau_L w."""
    J, b, K, R, L = 0.02, 0.2, 0.05, 2.0, 0.3
    model = DCMotor(J=J, b=b, K=K, R=R, L=L)
    V = 3.0
    w_ss = K * V / (R * b + K**2)
    i_ss = b * w_ss / K
    np.testing.assert_allclose(model.rhs(0.0, np.array([1.0, w_ss, i_ss]), np.array([V, 0.0])), [w_ss, 0, 0], atol=1e-14)
    sol = solve_ivp(lambda t, x: model.rhs(t, x, np.array([V, 0.0])), (0, 30), [0, 0, 0], **TIGHT)
    assert sol.y[1, -1] == pytest.approx(w_ss, rel=1e-9)

    load = lambda t: 0.05 * math.sin(2 * t)  # noqa: E731

    def f(t, z):
        u = np.array([V * math.cos(t), load(t)])
        w, i = z[1], z[2]
        return np.append(model.rhs(t, z[:3], u), u[0] * i - R * i**2 - b * w**2 - u[1] * w)

    sol = solve_ivp(f, (0, 3), [0.0, 1.0, -0.5, 0.0], **TIGHT)
    E = model.energy(sol.y[:3].T)
    assert E[-1] - E[0] == pytest.approx(sol.y[3, -1], abs=1e-11)
    assert E[0] == pytest.approx(J * 1.0**2 / 2 + L * 0.25 / 2, rel=1e-15)
