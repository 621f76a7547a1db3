"""dynalab.control against independent references.

* the Furuta pendulum's linearization about upright vs a hand derivation from the paper's
  eqs. 8-9 (errata applied, ``/work/shared/paper/README.md``);
* lqr, dlqr, place and c2d vs GNU Octave's control package run at test time, and vs
  python-control when it is installed;
* LQR balance of the Furuta pendulum in closed loop (`dynalab.simulate`);
* complex step vs Richardson finite differences vs the closed-form Jacobian of a pendulum;
* bad inputs give one-line errors.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
import sympy as sp

from dynalab import control, simulate
from dynalab.models import DrivenPendulum, FurutaPendulum, Model

FURUTA = FurutaPendulum()  # the paper's parameters (Table 2), no friction
Q = np.diag([1.0, 10.0, 1.0, 1.0])
R = np.array([[10.0]])
N = np.array([[0.1], [0.2], [0.0], [0.05]])
TS = 0.01
POLES = [-2.0, -3.0, -4.0 + 1.0j, -4.0 - 1.0j]


def furuta_by_hand(p):
    """A, B of the Furuta pendulum about th1 = 0 (upright), derived from eqs. 8-9.

    At q = 0, dq = 0 the velocity terms are quadratic (their derivative vanishes) and
    M(0) = [[I0 + L0^2 m1, L0 l1 m1], [L0 l1 m1, I1 + l1^2 m1]] (sin 0 = 0, cos 0 = 1).
    The gravity term of eq. 9 is -m1 g l1 sin th1, derivative -m1 g l1 at 0, so
    M(0) ddq = [tau, m1 g l1 th1] to first order.
    """
    M0 = np.array([[p["I0"] + p["L0"] ** 2 * p["m1"], p["L0"] * p["l1"] * p["m1"]],
                   [p["L0"] * p["l1"] * p["m1"], p["I1"] + p["l1"] ** 2 * p["m1"]]])
    G = np.array([[0.0, 0.0], [0.0, p["m1"] * p["g"] * p["l1"]]])  # -d(gravity)/dq
    A = np.zeros((4, 4))
    A[:2, 2:] = np.eye(2)
    A[2:, :2] = np.linalg.solve(M0, G)
    B = np.zeros((4, 1))
    B[2:, 0] = np.linalg.solve(M0, [1.0, 0.0])
    return A, B


@pytest.fixture(scope="module")
def furuta_sys():
    return control.linearize(FURUTA, np.zeros(4))


def one_line(exc_info) -> str:
    text = str(exc_info.value)
    assert "\n" not in text and text, text
    return text


# -- linearization --------------------------------------------------------------------------


def test_furuta_upright_linearization_equals_hand_derivation(furuta_sys):
    A, B = furuta_by_hand(FURUTA.params)
    assert furuta_sys.method == "complex-step"
    np.testing.assert_allclose(furuta_sys.A, A, rtol=0, atol=1e-9)
    np.testing.assert_allclose(furuta_sys.B, B, rtol=0, atol=1e-9)
    assert np.max(np.abs(furuta_sys.A - A)) <= max(furuta_sys.error_estimate, 1e-13)
    assert furuta_sys.state_names == ("th0", "th1", "dth0", "dth1")
    assert furuta_sys.input_names == ("tau",)
    np.testing.assert_array_equal(furuta_sys.C, np.eye(4))
    np.testing.assert_array_equal(furuta_sys.D, np.zeros((4, 1)))
    # upright is unstable: +-sqrt(a33-ish) and a double zero for the cyclic arm angle
    poles = furuta_sys.poles()
    assert poles[-1] > 9 and abs(poles[0] + poles[-1]) < 1e-9
    assert furuta_sys.is_controllable() and furuta_sys.is_observable()
    # finite differences agree within their own error estimate
    fd = control.linearize(FURUTA, np.zeros(4), method="finite-difference")
    assert fd.method == "finite-difference"
    assert np.max(np.abs(fd.A - A)) <= fd.error_estimate < 1e-6


def test_equilibrium_upright_and_trim():
    pt = control.equilibrium(FURUTA, [0.0, 0.1, 0.0, 0.0])
    np.testing.assert_allclose(pt.x, 0.0, atol=1e-10)
    assert pt.free_states == FURUTA.state_names and pt.free_inputs == ()
    x, u = pt
    assert u.shape == (1,)
    pend = DrivenPendulum()
    x, u = control.equilibrium(pend, [3.0, 0.0])
    assert x[0] == pytest.approx(math.pi, abs=1e-12)
    # trim: hold th = 0.3 rad; the torque is m g l sin th
    pt = control.equilibrium(pend, [0.3, 0.0], free_inputs=True, free_states=["dth"])
    assert pt.x[0] == 0.3 and pt.free_inputs == ("tau",)
    assert pt.u[0] == pytest.approx(pend.m * pend.g * pend.l * math.sin(0.3), rel=1e-12)


def pendulum_jacobian(p, th):
    ml2 = p["m"] * p["l"] ** 2
    A = np.array([[0.0, 1.0], [-p["g"] / p["l"] * math.cos(th), -p["b"] / ml2]])
    return A, np.array([[0.0], [1.0 / ml2]])


def test_complex_step_vs_finite_difference_vs_exact():
    pend = DrivenPendulum(b=0.3)
    x0, u0 = np.array([0.7, -0.4]), np.array([0.2])
    A, B = pendulum_jacobian(pend.params, 0.7)
    cs = control.linearize(pend, x0, u0, method="complex-step")
    fd = control.linearize(pend, x0, u0, method="finite-difference")
    auto = control.linearize(pend, x0, u0)
    assert auto.method == cs.method == "complex-step" and fd.method == "finite-difference"
    err_cs = max(np.max(np.abs(cs.A - A)), np.max(np.abs(cs.B - B)))
    err_fd = max(np.max(np.abs(fd.A - A)), np.max(np.abs(fd.B - B)))
    assert err_cs <= cs.error_estimate <= 1e-13
    assert err_fd <= fd.error_estimate <= 1e-8
    # the same pendulum derived symbolically: exact Jacobian from the sympy equations
    from sympy.physics.mechanics import dynamicsymbols

    from dynalab.symbolic import from_lagrangian

    th, t = dynamicsymbols("th"), dynamicsymbols._t
    m, l, g, b, tau = sp.symbols("m l g b tau")
    L = m * l ** 2 * th.diff(t) ** 2 / 2 + m * g * l * sp.cos(th)
    derived = from_lagrangian(L, [th], params=dict(pend.params), inputs=[tau], forces=[tau],
                              dissipation=b * th.diff(t) ** 2 / 2)
    sym = control.linearize(derived, x0, u0)
    assert sym.method == "symbolic"
    np.testing.assert_allclose(sym.A, A, rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose(sym.B, B, rtol=1e-15, atol=1e-15)


def test_first_order_model_outputs_give_C_and_D():
    from dynalab.symbolic import from_equations

    x, v, k, u = sp.symbols("x v k u")
    model = from_equations({x: v, v: -k * sp.sin(x) + u}, params={k: 2.0}, inputs=[u],
                           outputs={"p": x ** 2 + 3 * u})
    sys = control.linearize(model, [0.5, 0.1], [0.0])
    assert sys.method == "symbolic" and sys.output_names == ("p",)
    np.testing.assert_allclose(sys.A, [[0, 1], [-2 * math.cos(0.5), 0]], rtol=1e-15)
    np.testing.assert_allclose(sys.C, [[1.0, 0.0]], rtol=1e-15)
    np.testing.assert_allclose(sys.D, [[3.0]], rtol=1e-15)


class _MathOnly(Model):
    """rhs with math.sin: refuses complex states; no kernel."""

    name = "math_only"
    description = "a test model that refuses complex states"
    equations = "dx/dt = -sin(x) + u"
    state_names = ("x",)
    state_units = ("1",)
    input_names = ("u",)
    input_units = ("1",)

    def rhs(self, t, x, u):
        return np.array([-math.sin(x[0]) + u[0]])


class _NotAnalytic(_MathOnly):
    """abs() passes the complex step silently (its derivative would be 0): caught."""

    name = "not_analytic"

    def rhs(self, t, x, u):
        return -abs(x) + u[0]


def test_fallback_to_finite_differences():
    sys = control.linearize(_MathOnly(), [0.4], [0.0])
    assert sys.method == "finite-difference"
    assert sys.A[0, 0] == pytest.approx(-math.cos(0.4), abs=sys.error_estimate)
    with pytest.raises(ValueError, match="complex") as exc:
        control.linearize(_MathOnly(), [0.4], method="complex-step")
    one_line(exc)
    sys = control.linearize(_NotAnalytic(), [0.4], [0.0])
    assert sys.method == "finite-difference" and sys.A[0, 0] == pytest.approx(-1.0, abs=1e-9)
    with pytest.raises(ValueError, match="not analytic") as exc:
        control.linearize(_NotAnalytic(), [0.4], method="complex-step")
    one_line(exc)
    with pytest.raises(ValueError, match="symbolic") as exc:
        control.linearize(FURUTA, np.zeros(4), method="symbolic")
    one_line(exc)


# -- design vs GNU Octave and python-control -----------------------------------------------------


def _octave_matrices(octave, script: str) -> dict:
    """Run `script` (which prints ``#name rows cols`` then values) and parse the matrices."""
    out = octave.run_octave("pkg load control;\n" + r"""
function dl_put(name, a)
  fprintf('#%s %d %d\n', name, rows(a), columns(a));
  fprintf('%.17g\n', a.');
end
""".replace("function", "1;\nfunction", 1) + script)
    result, lines, i = {}, out.splitlines(), 0
    while i < len(lines):
        m = re.match(r"#(\w+) (\d+) (\d+)$", lines[i])
        i += 1
        if not m:
            continue
        r, c = int(m.group(2)), int(m.group(3))
        vals = [complex(v.replace("i", "j")) if "i" in v else float(v) for v in lines[i:i + r * c]]
        i += r * c
        result[m.group(1)] = np.array(vals).reshape(r, c)
    return result


@pytest.fixture(scope="module")
def octave_design(requires_octave, furuta_sys):
    octave = requires_octave
    lit = octave.literal
    A, B = furuta_sys.A, furuta_sys.B
    script = f"""
A = {lit(A)}; B = {lit(B)}; Q = {lit(Q)}; R = {lit(R)}; N = {lit(N)};
[K, S, E] = lqr(A, B, Q, R); dl_put('K', K); dl_put('S', S); dl_put('Er', real(E)); dl_put('Ei', imag(E));
[K, S, E] = lqr(A, B, Q, R, N); dl_put('KN', K); dl_put('SN', S);
sysd = c2d(ss(A, B, eye(4), zeros(4, 1)), {lit(TS)}); [Ad, Bd] = ssdata(sysd);
dl_put('Ad', Ad); dl_put('Bd', Bd);
[K, S, E] = dlqr(Ad, Bd, Q, R); dl_put('Kd', K); dl_put('Sd', S);
[K, S, E] = dlqr(Ad, Bd, Q, R, N); dl_put('KdN', K);
K = place(A, B, {lit(np.real(POLES))} + 1i * {lit(np.imag(POLES))}); dl_put('Kp', K);
"""
    return _octave_matrices(octave, script)


def _rel(a, b) -> float:
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / np.max(np.abs(b)))


@pytest.mark.requires_octave
def test_lqr_equals_octave(octave_design, furuta_sys):
    oct_ = octave_design
    K, S, E = control.lqr(furuta_sys.A, furuta_sys.B, Q, R)
    assert K.shape == (1, 4) and S.shape == (4, 4)
    assert _rel(K, oct_["K"]) < 1e-8
    assert _rel(S, oct_["S"]) < 1e-8
    Eo = np.sort_complex((oct_["Er"] + 1j * oct_["Ei"]).ravel())
    assert _rel(np.sort_complex(E), Eo) < 1e-8
    # the LinearSystem form and the cross term N
    K2, _, _ = control.lqr(furuta_sys, Q, R)
    np.testing.assert_array_equal(K2, K)
    KN, SN, _ = control.lqr(furuta_sys, Q, R, N)
    assert _rel(KN, oct_["KN"]) < 1e-8 and _rel(SN, oct_["SN"]) < 1e-8
    closed = np.linalg.eigvals(furuta_sys.A - furuta_sys.B @ K)
    np.testing.assert_allclose(np.sort_complex(E), np.sort_complex(closed), rtol=1e-12)


@pytest.mark.requires_octave
def test_c2d_dlqr_place_equal_octave(octave_design, furuta_sys):
    oct_ = octave_design
    sysd = furuta_sys.c2d(TS)
    assert sysd.dt == TS and sysd.is_discrete
    assert _rel(sysd.A, oct_["Ad"]) < 1e-12 and _rel(sysd.B, oct_["Bd"]) < 1e-12
    Kd, Sd, Ed = control.dlqr(sysd, Q, R)
    assert _rel(Kd, oct_["Kd"]) < 1e-8 and _rel(Sd, oct_["Sd"]) < 1e-8
    assert np.all(np.abs(Ed) < 1)
    KdN, _, _ = control.dlqr(sysd.A, sysd.B, Q, R, N)
    assert _rel(KdN, oct_["KdN"]) < 1e-8
    Kp = control.place(furuta_sys, POLES)
    assert _rel(Kp, oct_["Kp"]) < 1e-8
    closed = np.sort_complex(np.linalg.eigvals(furuta_sys.A - furuta_sys.B @ Kp))
    np.testing.assert_allclose(closed, np.sort_complex(POLES), rtol=1e-9)


def test_lqr_equals_python_control(furuta_sys):
    ct = pytest.importorskip("control")
    K, S, E = control.lqr(furuta_sys, Q, R)
    Kc, Sc, Ec = ct.lqr(furuta_sys.A, furuta_sys.B, Q, R)
    assert _rel(K, Kc) < 1e-8 and _rel(S, Sc) < 1e-8
    sys = furuta_sys.to_control()
    assert sys.nstates == 4


def test_c2d_double_integrator_closed_form():
    sys = control.LinearSystem([[0, 1], [0, 0]], [[0], [1]])
    d = sys.c2d(0.5)
    np.testing.assert_allclose(d.A, [[1, 0.5], [0, 1]], rtol=0, atol=1e-15)
    np.testing.assert_allclose(d.B, [[0.125], [0.5]], rtol=0, atol=1e-15)


# -- closed loop -------------------------------------------------------------------------------


def test_lqr_balances_furuta(furuta_sys):
    x_eq, u_eq = control.equilibrium(FURUTA, np.zeros(4))
    K, S, E = control.lqr(furuta_sys, Q, R)
    ctrl = control.StateFeedback(K, x_eq, u_eq, wrap=["th1"], state_names=FURUTA.state_names)
    res = simulate(FURUTA, (0, 5), [0.0, 0.2, 0.0, 0.0], u=ctrl)
    assert res.success
    assert abs(res["th1"][-1]) < 1e-3
    assert np.max(np.abs(res["th1"])) <= 0.2 + 1e-12  # the pendulum never falls further
    # closed-loop Jacobian of x -> f(x, ctrl(x)) (central differences) has the poles E
    f = lambda x: FURUTA.rhs(0.0, x, ctrl(0.0, x))  # noqa: E731
    h = 1e-6
    J = np.column_stack([(f(h * e) - f(-h * e)) / (2 * h) for e in np.eye(4)])
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(J)), np.sort_complex(E), rtol=1e-6)
    # with the actuator limited to 0.5 N m it still balances from 0.2 rad
    res = simulate(FURUTA, (0, 5), [0.0, 0.2, 0.0, 0.0], u=control.Saturation(ctrl, -0.5, 0.5))
    assert np.max(np.abs(res.u)) <= 0.5 and abs(res["th1"][-1]) < 1e-3


def test_state_feedback_wraps_angles():
    ctrl = control.StateFeedback([[0.0, 2.0, 0.0, 0.0]], wrap=[1])
    np.testing.assert_allclose(ctrl(0.0, [0, 2 * math.pi + 0.01, 0, 0]), [-0.02], rtol=1e-12)
    assert control.wrap_angle(math.pi) == math.pi and control.wrap_angle(-math.pi) == math.pi
    sat = control.Saturation(lambda t: np.array([3.0, -3.0]), -1.0, [2.0, 0.5])
    np.testing.assert_array_equal(sat(0.0, None), [2.0, -1.0])


# -- bad inputs ----------------------------------------------------------------------------


@pytest.mark.parametrize("call, match", [
    (lambda s: control.lqr(s.A, s.B, np.eye(3), R), "`Q` must have shape 4 x 4"),
    (lambda s: control.lqr(s.A, s.B, Q, [[1, 0], [0, 1]]), "`R` must have shape 1 x 1"),
    (lambda s: control.lqr(s.A, s.B, Q, -1.0), "`R` must be positive definite"),
    (lambda s: control.lqr(s.A, s.B[:3], Q, R), "`B` must have shape 4 x 1"),
    (lambda s: control.lqr(s.A[:3], s.B, Q, R), "`A` must be square"),
    (lambda s: control.lqr(s, Q, R, np.ones((4, 2))), "`N` must have shape 4 x 1"),
    (lambda s: control.lqr(np.diag([1.0, -1.0]), [[0.0], [1.0]], np.eye(2), 1), "not stabilizable"),
    (lambda s: control.dlqr(np.diag([2.0, 0.5]), [[0.0], [1.0]], np.eye(2), 1), "not stabilizable"),
    (lambda s: control.dlqr(s, Q, R), "continuous-time"),
    (lambda s: control.lqr(s.c2d(0.1), Q, R), "discrete-time"),
    (lambda s: control.place(s, [-1, -2, -3]), "`poles` must have 4 values"),
    (lambda s: control.place(s, [-1, -2, -3 + 1j, -3 + 2j]), "conjugate pairs"),
    (lambda s: control.place(s, [-1, -1, -2, -3]), "repeated more than rank"),
    (lambda s: control.place(np.diag([1.0, -1.0]), [[0.0], [1.0]], [-1, -2]), "not controllable"),
    (lambda s: control.StateFeedback(np.ones((1, 4)), x_ref=[0, 0]), "`x_ref` must have 4 values"),
    (lambda s: control.StateFeedback(np.ones((1, 4)), wrap=["th1"]), "state_names"),
    (lambda s: control.StateFeedback(np.ones((1, 4)), wrap=["th9"], state_names=FURUTA.state_names),
     "'th9' is not a state name"),
    (lambda s: control.linearize(FURUTA, [0, 0]), "`x0` must have 4 values"),
    (lambda s: control.linearize(FURUTA, np.zeros(4), [1, 2]), "`u0` must have 1 values"),
    (lambda s: control.linearize(FURUTA, np.zeros(4), method="exact"), "`method` must be one of"),
    (lambda s: control.equilibrium(DrivenPendulum(), [0.3, 0.0], u=[100.0]), "no equilibrium found"),
    (lambda s: control.equilibrium(FURUTA, np.zeros(4), free_inputs=["F"]), "'F' is not an input name"),
    (lambda s: control.equilibrium(FURUTA, np.zeros(4), free_states=[]), "nothing to solve for"),
    (lambda s: s.c2d(-1.0), "positive sample time"),
    (lambda s: control.Saturation(lambda t, x: x, 1.0, 0.0), "`umin` must not exceed"),
])
def test_bad_inputs_give_one_line_errors(furuta_sys, call, match):
    with pytest.raises((ValueError, TypeError)) as exc:
        call(furuta_sys)
    assert match in one_line(exc)


def test_lqr_without_stabilizing_solution():
    # an undamped oscillator that Q does not see: the Riccati solution is not stabilizing
    A = np.array([[0.0, 1.0], [-1.0, 0.0]])
    with pytest.raises(ValueError, match="stabilizing") as exc:
        control.lqr(A, [[0.0], [1.0]], np.zeros((2, 2)), 1.0)
    one_line(exc)


def test_to_control_message_without_the_package(furuta_sys, monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_control(name, *args, **kwargs):
        if name == "control":
            raise ImportError("no control")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_control)
    with pytest.raises(ImportError, match="python-control") as exc:
        furuta_sys.to_control()
    one_line(exc)
