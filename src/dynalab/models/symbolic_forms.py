"""The physics of each built-in model written once, in sympy (issue 15: one source per model).

Mechanical models are given by their kinetic energy ``T(q, dq)``, potential
energy ``V(q)``, Rayleigh dissipation ``R(dq)`` and input power ``P(dq, u)``
(the generalized input forces are ``dP/ddq``); first-order models by their
vector field ``f(x, u)``. Everything else is derived here: the mass matrix
(Hessian of ``T``), the Coriolis matrix (Christoffel symbols of ``M``),
gravity (``dV/dq``), friction (``dR/ddq``) and the equations of motion

    M(q) ddq + C(q, dq) dq + dR/ddq + dV/dq = dP/ddq.

`dynalab.symbolic.equations_latex` renders these equations for the lab, and
``tests/test_model_sources.py`` checks every built-in model's ``rhs``,
``kernel``, ``mass_matrix``, ``coriolis``, ``gravity`` and ``friction``
against them. sympy is imported only when a form is built.

Symbols are plain `sympy.Symbol` objects named as the model names them:
coordinates ``q``, velocities ``"d" + q``, accelerations ``"dd" + q``, inputs
and parameters by their names (``model.params``).
"""

from __future__ import annotations

from typing import Any

__all__ = ["MechanicalForm", "FirstOrderForm", "symbolic_form"]


class MechanicalForm:
    """A mechanical model as ``T``, ``V``, ``R`` and ``P`` in sympy.

    Parameters
    ----------
    q, dq, u : tuple of sympy.Symbol
        Coordinates, velocities and inputs, in the model's order.
    params : dict of str to sympy.Symbol
        The parameter symbols by name.
    kinetic, potential, dissipation, power : sympy.Expr
        ``T(q, dq)`` (J), ``V(q)`` (J), ``R(dq)`` (W, friction forces ``dR/ddq``)
        and ``P(dq, u)`` (W, the power the inputs put in).
    """

    kind = "mechanical"

    def __init__(self, q, dq, u, params, kinetic, potential, dissipation, power) -> None:
        import sympy as sp

        self.q, self.dq, self.u, self.params = tuple(q), tuple(dq), tuple(u), dict(params)
        self.ddq = tuple(sp.Symbol("d" + s.name) for s in self.dq)
        self.kinetic, self.potential = kinetic, potential
        self.dissipation, self.power = dissipation, power

    def mass_matrix(self):
        """``M(q)``: the Hessian of ``T`` in the velocities (sympy.Matrix, n x n)."""
        import sympy as sp

        return sp.hessian(self.kinetic, self.dq).applyfunc(sp.expand)

    def coriolis(self):
        """``C(q, dq)`` from the Christoffel symbols of ``M`` (so ``dM/dt - 2C`` is skew)."""
        import sympy as sp

        M, q, dq = self.mass_matrix(), self.q, self.dq
        n = len(q)
        return sp.Matrix(n, n, lambda k, j: sp.expand(sum(
            (M[k, j].diff(q[i]) + M[k, i].diff(q[j]) - M[i, j].diff(q[k])) / 2 * dq[i]
            for i in range(n))))

    def gravity(self):
        """``dV/dq`` (sympy.Matrix, n x 1): gravity, and springs where ``V`` holds them."""
        import sympy as sp

        return sp.Matrix([sp.expand(self.potential.diff(a)) for a in self.q])

    def friction(self):
        """``dR/ddq`` (sympy.Matrix, n x 1)."""
        import sympy as sp

        return sp.Matrix([sp.expand(self.dissipation.diff(v)) for v in self.dq])

    def input_forces(self):
        """``dP/ddq``: the generalized forces of the inputs (sympy.Matrix, n x 1)."""
        import sympy as sp

        return sp.Matrix([sp.expand(self.power.diff(v)) for v in self.dq])

    def equations(self) -> list:
        """One `sympy.Eq` per coordinate: ``sum_j M_ij ddq_j + (C dq + dR/ddq + dV/dq)_i = Q_i``."""
        import sympy as sp

        M, n = self.mass_matrix(), len(self.q)
        rest = self.coriolis() * sp.Matrix(self.dq) + self.friction() + self.gravity()
        Q = self.input_forces()
        out = []
        for i in range(n):
            inertial = [sp.factor(M[i, j]) * self.ddq[j] for j in range(n) if M[i, j] != 0]
            lhs = sp.Add(*inertial, sp.factor_terms(sp.expand(rest[i])))
            out.append(sp.Eq(lhs, Q[i], evaluate=False))
        return out


class FirstOrderForm:
    """A first-order model ``dx/dt = f(x, u)`` in sympy.

    Parameters
    ----------
    x, u : tuple of sympy.Symbol
        States and inputs, in the model's order.
    params : dict of str to sympy.Symbol
        The parameter symbols by name.
    derivatives : tuple of sympy.Expr
        ``f(x, u)``, one expression per state (state units per second).
    """

    kind = "first_order"

    def __init__(self, x, u, params, derivatives) -> None:
        self.x, self.u, self.params = tuple(x), tuple(u), dict(params)
        self.derivatives = tuple(derivatives)

    def equations(self) -> list:
        """``[(state symbol, f_i), ...]``: ``dx_i/dt = f_i``."""
        return list(zip(self.x, self.derivatives))


def _symbols(model, names) -> tuple:
    import sympy as sp

    return tuple(sp.Symbol(n, real=True) for n in names)


def _parameters(model) -> dict:
    import sympy as sp

    return {p.name: sp.Symbol(p.name, real=True) for p in model.parameters}


def _mechanical(model, build) -> MechanicalForm:
    """A `MechanicalForm` from ``build(q, dq, u, p) -> (T, V, R, P)``."""
    q = _symbols(model, model.coordinates)
    dq = _symbols(model, ["d" + n for n in model.coordinates])
    u = _symbols(model, model.input_names)
    p = _parameters(model)
    return MechanicalForm(q, dq, u, p, *build(q, dq, u, p, model))


def _scara(q, dq, u, p, model):
    import sympy as sp

    (q1, q2, q3, q4), (d1, d2, d3, d4) = q, dq
    m34, i34 = p["m3"] + p["m4"], p["I3"] + p["I4"]
    def speed2(r):
        """Squared planar speed of the point at distance r along link 2 from the elbow."""
        return (p["l1"] ** 2 * d1**2 + r**2 * (d1 + d2) ** 2
                + 2 * p["l1"] * r * sp.cos(q2) * d1 * (d1 + d2))

    # link 2's centre of mass at lc2; links 3 and 4 ride at its end (l2), turning by q3
    T = ((p["I1"] + p["m1"] * p["lc1"] ** 2) * d1**2
         + p["m2"] * speed2(p["lc2"]) + p["I2"] * (d1 + d2) ** 2
         + m34 * speed2(p["l2"]) + i34 * (d1 + d2 + d3) ** 2 + p["m4"] * d4**2) / 2
    V = p["m4"] * p["g"] * q4
    R = (p["B1"] * d1**2 + p["B2"] * d2**2 + p["B3"] * d3**2 + p["B4"] * d4**2) / 2
    P = sum(ui * di for ui, di in zip(u, dq))
    return T, V, R, P


def _furuta(q, dq, u, p, model):
    import sympy as sp

    (_, th1), (d0, d1) = q, dq
    s, c = sp.sin(th1), sp.cos(th1)
    T = (p["I0"] * d0**2 + p["I1"] * d1**2
         + p["m1"] * (p["L0"] ** 2 * d0**2 + p["l1"] ** 2 * (d1**2 + d0**2 * s**2)
                      + 2 * p["L0"] * p["l1"] * d0 * d1 * c)) / 2
    if model.full:  # erratum 6: the pendulum's inertia about its other transverse axis
        T += p["I1"] * s**2 * d0**2 / 2
    V = p["m1"] * p["g"] * p["l1"] * (c - 1)
    R = (p["b0"] * d0**2 + p["b1"] * d1**2) / 2
    return T, V, R, u[0] * d0


def _pendulum(q, dq, u, p, model):
    import sympy as sp

    T = p["m"] * p["l"] ** 2 * dq[0] ** 2 / 2
    V = p["m"] * p["g"] * p["l"] * (1 - sp.cos(q[0]))
    return T, V, p["b"] * dq[0] ** 2 / 2, u[0] * dq[0]


def _double_pendulum(q, dq, u, p, model):
    import sympy as sp

    (th1, th2), (d1, d2) = q, dq
    # point masses at the rod ends, absolute angles from the downward vertical
    T = ((p["m1"] + p["m2"]) * p["l1"] ** 2 * d1**2 + p["m2"] * p["l2"] ** 2 * d2**2) / 2 \
        + p["m2"] * p["l1"] * p["l2"] * sp.cos(th1 - th2) * d1 * d2
    V = -(p["m1"] + p["m2"]) * p["g"] * p["l1"] * sp.cos(th1) - p["m2"] * p["g"] * p["l2"] * sp.cos(th2)
    # the elbow's friction and torque act on the relative angle th2 - th1
    R = (p["b1"] * d1**2 + p["b2"] * (d2 - d1) ** 2) / 2
    return T, V, R, u[0] * d1 + u[1] * (d2 - d1)


def _cart_pole(q, dq, u, p, model):
    import sympy as sp

    (_, th), (dx, dth) = q, dq
    # the pole's centre of mass at (x + l sin th, l cos th)
    T = ((p["mc"] + p["mp"]) * dx**2 + 2 * p["mp"] * p["l"] * sp.cos(th) * dx * dth
         + (p["J"] + p["mp"] * p["l"] ** 2) * dth**2) / 2
    V = p["mp"] * p["g"] * p["l"] * sp.cos(th)
    R = (p["bc"] * dx**2 + p["bp"] * dth**2) / 2
    return T, V, R, u[0] * dx


def _mass_spring_damper(q, dq, u, p, model):
    T = p["m"] * dq[0] ** 2 / 2
    return T, p["k"] * q[0] ** 2 / 2, p["c"] * dq[0] ** 2 / 2, u[0] * dq[0]


def _first_order(model, build) -> FirstOrderForm:
    x = _symbols(model, model.state_names)
    u = _symbols(model, model.input_names)
    p = _parameters(model)
    return FirstOrderForm(x, u, p, build(x, u, p))


def _duffing(x, u, p):
    pos, vel = x
    return vel, u[0] - p["delta"] * vel - p["alpha"] * pos - p["beta"] * pos**3


def _van_der_pol(x, u, p):
    pos, vel = x
    return vel, p["mu"] * (1 - pos**2) * vel - pos


def _lorenz(x, u, p):
    a, b, z = x
    return p["sigma"] * (b - a), a * (p["rho"] - z) - b, a * b - p["beta"] * z


def _dc_motor(x, u, p):
    _, w, i = x
    voltage, load = u
    return w, (p["K"] * i - p["b"] * w - load) / p["J"], (voltage - p["R"] * i - p["K"] * w) / p["L"]


#: Registry name -> (kind, builder). One entry per built-in model (`models.registry.MODELS`).
FORMS: dict[str, tuple[str, Any]] = {
    "scara": ("mechanical", _scara),
    "furuta": ("mechanical", _furuta),
    "pendulum": ("mechanical", _pendulum),
    "double_pendulum": ("mechanical", _double_pendulum),
    "cartpole": ("mechanical", _cart_pole),
    "mass_spring_damper": ("mechanical", _mass_spring_damper),
    "duffing": ("first_order", _duffing),
    "vanderpol": ("first_order", _van_der_pol),
    "lorenz": ("first_order", _lorenz),
    "dc_motor": ("first_order", _dc_motor),
}


def symbolic_form(model) -> MechanicalForm | FirstOrderForm | None:
    """The symbolic definition of a built-in model (its options applied), or None.

    Parameters
    ----------
    model : Model
        An instance of a built-in model class (`dynalab.models.registry.MODELS`);
        ``FurutaPendulum(full=True)`` gives the full model's form.

    Returns
    -------
    MechanicalForm or FirstOrderForm or None
        None for any other model (derived models hold their own sympy equations).
    """
    from .registry import MODELS

    name = getattr(type(model), "name", None)
    if name not in FORMS or type(model) is not MODELS.get(name):
        return None
    kind, build = FORMS[name]
    return _mechanical(model, build) if kind == "mechanical" else _first_order(model, build)
