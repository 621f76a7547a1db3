"""The Octave form of each built-in model, written by hand from the model's documented
equations (`GENERATORS`), and the mechanical models' terms M, C, G, Fr (`MECHANICAL_TERMS`)."""

from __future__ import annotations

from typing import Any, Callable

from ..models import (CartPole, DCMotor, DoublePendulum, DrivenPendulum, Duffing, FurutaPendulum,
                      Lorenz, MassSpringDamper, Scara, VanDerPol)

__all__ = ["GENERATORS", "MECHANICAL_TERMS"]


# Each generator returns the Octave statements of a model's equations, after the
# parameters (one variable per parameter, named as in dynalab) and the input ``u``
# are set. The statements use ``t``, ``x``, ``u`` and must assign the column ``dx``.
# Mechanical models use ``q``, ``dq``, the mass matrix ``M``, the Coriolis matrix
# ``C``, the potential forces ``G``, the friction ``Fr`` and the generalized forces
# ``tau`` (names chosen not to clash with any parameter name).


def _mechanical(n: int, body: list[str], tau: str = "u", comment: str = "") -> list[str]:
    first, second = f"q = x(1:{n});", f"dq = x({n + 1}:{2 * n});"
    width = max(len(first), len(second))
    head = [f"{first:<{width}}  % generalized coordinates",
            f"{second:<{width}}  % their velocities", ""]
    tail = ["",
            f"% Generalized forces of the inputs{comment}",
            f"tau = {tau};",
            "",
            "% M(q) ddq + C(q, dq) dq + G(q) + Fr(dq) = tau, solved for ddq with backslash",
            "ddq = M \\ (tau - C*dq - G - Fr);",
            "dx = [dq; ddq];"]
    return head + body + tail


def _scara_terms(model: Scara) -> list[str]:
    return [
        "% Mass matrix M(q) (paper eq. 2, symmetric)",
        "M11 = I1 + I2 + I3 + I4 + m1*lc1^2 + m2*l1^2 + m2*(lc2^2 + 2*l1*lc2*cos(q(2))) ...",
        "      + (m3 + m4)*(l1^2 + l2^2 + 2*l1*l2*cos(q(2)));",
        "M12 = I2 + I3 + I4 + m2*(lc2^2 + l1*lc2*cos(q(2))) + (m3 + m4)*(l2^2 + l1*l2*cos(q(2)));",
        "M22 = I2 + I3 + I4 + m2*lc2^2 + (m3 + m4)*l2^2;",
        "M33 = I3 + I4;",
        "M = [M11, M12, M33, 0;",
        "     M12, M22, M33, 0;",
        "     M33, M33, M33, 0;",
        "     0,   0,   0,   m4];",
        "",
        "% Coriolis and centrifugal matrix C(q, dq) (Christoffel symbols)",
        "h = (m2*lc2 + (m3 + m4)*l2)*l1*sin(q(2));",
        "C = [-h*dq(2), -h*(dq(1) + dq(2)), 0, 0;",
        "     h*dq(1),  0,                  0, 0;",
        "     0,        0,                  0, 0;",
        "     0,        0,                  0, 0];",
        "",
        "% Gravity acts on the vertical joint q4 only; viscous friction B dq",
        "G = [0; 0; 0; m4*g];",
        "Fr = [B1; B2; B3; B4].*dq;",
    ]


def _scara(model: Scara) -> list[str]:
    return _mechanical(4, _scara_terms(model), tau="u",
                       comment=": the joint torques and force themselves")


def _furuta_terms(model: FurutaPendulum) -> list[str]:
    k = ("m1*l1^2 + I1;  % full=True: with the pendulum inertia about its other axes"
         if model.full else "m1*l1^2;  % the paper's model (full=False)")
    return [
        "s = sin(q(2));",
        "c = cos(q(2));",
        f"k = {k}",
        "",
        "% Mass matrix M(q) (paper eqs. 8-9)",
        "M = [I0 + L0^2*m1 + k*s^2, L0*l1*m1*c;",
        "     L0*l1*m1*c,           I1 + l1^2*m1];",
        "",
        "% Coriolis and centrifugal matrix C(q, dq) (Christoffel symbols)",
        "C = [k*s*c*dq(2),  k*s*c*dq(1) - L0*l1*m1*s*dq(2);",
        "     -k*s*c*dq(1), 0];",
        "",
        "% Gravity (th1 = 0 upright) and viscous friction",
        "G = [0; -m1*g*l1*s];",
        "Fr = [b0*dq(1); b1*dq(2)];",
    ]


def _furuta(model: FurutaPendulum) -> list[str]:
    return _mechanical(2, _furuta_terms(model), tau="[u(1); 0]",
                       comment=": the motor torque acts on the arm")


def _pendulum(model: DrivenPendulum) -> list[str]:
    return [
        "th = x(1);   % angle from the downward vertical (rad)",
        "dth = x(2);  % angular velocity (rad/s)",
        "",
        "% m l^2 ddth + b dth + m g l sin(th) = tau",
        "ddth = (u(1) - b*dth - m*g*l*sin(th)) / (m*l^2);",
        "dx = [dth; ddth];",
    ]


def _double_pendulum_terms(model: DoublePendulum) -> list[str]:
    return [
        "d = q(1) - q(2);",
        "",
        "% Mass matrix M(q)",
        "M = [(m1 + m2)*l1^2,    m2*l1*l2*cos(d);",
        "     m2*l1*l2*cos(d),   m2*l2^2];",
        "",
        "% Coriolis and centrifugal matrix C(q, dq) (Christoffel symbols)",
        "C = m2*l1*l2*sin(d)*[0, dq(2); -dq(1), 0];",
        "",
        "% Gravity, and viscous friction at the pivot and at the elbow (relative angle)",
        "G = [(m1 + m2)*g*l1*sin(q(1)); m2*g*l2*sin(q(2))];",
        "w = b2*(dq(2) - dq(1));",
        "Fr = [b1*dq(1) - w; w];",
    ]


def _double_pendulum(model: DoublePendulum) -> list[str]:
    return _mechanical(2, _double_pendulum_terms(model), tau="[u(1) - u(2); u(2)]",
                       comment=": tau2 acts on rod 2, its reaction on rod 1")


def _cartpole_terms(model: CartPole) -> list[str]:
    return [
        "% Mass matrix M(q)",
        "M = [mc + mp,           mp*l*cos(q(2));",
        "     mp*l*cos(q(2)),    J + mp*l^2];",
        "",
        "% Coriolis and centrifugal matrix C(q, dq)",
        "C = [0, -mp*l*sin(q(2))*dq(2);",
        "     0, 0];",
        "",
        "% Gravity (th = 0 upright) and viscous friction",
        "G = [0; -mp*g*l*sin(q(2))];",
        "Fr = [bc*dq(1); bp*dq(2)];",
    ]


def _cartpole(model: CartPole) -> list[str]:
    return _mechanical(2, _cartpole_terms(model), tau="[u(1); 0]",
                       comment=": the force acts on the cart")


def _mass_spring_damper(model: MassSpringDamper) -> list[str]:
    return [
        "% x(1): displacement (m), x(2): velocity (m/s)",
        "% m ddx + c dx + k x = F",
        "dx = [x(2); (u(1) - c*x(2) - k*x(1)) / m];",
    ]


def _duffing(model: Duffing) -> list[str]:
    return [
        "% x(1): position (m), x(2): velocity (m/s)",
        "% ddx + delta dx + alpha x + beta x^3 = F",
        "dx = [x(2); u(1) - delta*x(2) - alpha*x(1) - beta*x(1)^3];",
    ]


def _vanderpol(model: VanDerPol) -> list[str]:
    return [
        "% x(1): x, x(2): y = dx/dt (dimensionless)",
        "% ddx - mu (1 - x^2) dx + x = 0",
        "dx = [x(2); mu*(1 - x(1)*x(1))*x(2) - x(1)];",
    ]


def _lorenz(model: Lorenz) -> list[str]:
    return [
        "% x(1), x(2), x(3): the states x, y, z (dimensionless)",
        "dx = [sigma*(x(2) - x(1));",
        "      x(1)*(rho - x(3)) - x(2);",
        "      x(1)*x(2) - beta*x(3)];",
    ]


def _dc_motor(model: DCMotor) -> list[str]:
    return [
        "w = x(2);    % speed (rad/s)",
        "ia = x(3);   % armature current (A)",
        "V = u(1);    % armature voltage (V)",
        "tl = u(2);   % load torque (N m)",
        "",
        "% dth/dt = w;  J dw/dt = K i - b w - tau_load;  L di/dt = V - R i - K w",
        "dx = [w; (K*ia - b*w - tl) / J; (V - R*ia - K*w) / L];",
    ]


#: The mechanical models' terms M, C, G, Fr as Octave statements of ``q``, ``dq`` and the
#: parameters (the bodies `_mechanical` wraps), by model class: the controllers of
#: `dynalab.export_control` that need the model (gravity compensation, computed torque).
MECHANICAL_TERMS: dict[type, Callable[[Any], list[str]]] = {
    Scara: _scara_terms, FurutaPendulum: _furuta_terms, DoublePendulum: _double_pendulum_terms,
    CartPole: _cartpole_terms,
}

#: Octave code generators of the built-in models, by model class.
GENERATORS: dict[type, Callable[[Any], list[str]]] = {
    Scara: _scara, FurutaPendulum: _furuta, DrivenPendulum: _pendulum,
    DoublePendulum: _double_pendulum, CartPole: _cartpole,
    MassSpringDamper: _mass_spring_damper, Duffing: _duffing, VanDerPol: _vanderpol,
    Lorenz: _lorenz, DCMotor: _dc_motor,
}
