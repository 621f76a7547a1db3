"""Every built-in model equals its one symbolic source (issue 15), `dynalab.models.symbolic_forms`.

At 50 random states, inputs and parameter sets per model, the hand-written
``rhs``, ``kernel`` (on floats, ``lib = math``) and, for mechanical models,
``mass_matrix``, ``coriolis(q, dq) @ dq``, ``gravity``, ``friction`` and
``input_forces`` equal the sympy derivation from ``T``, ``V``, ``R``, ``P``
(or ``f(x, u)``), lambdified, to 1e-12 relative. The accelerations of the
reference are solved from the lambdified ``M`` by NumPy's LU.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

sp = pytest.importorskip("sympy")

from dynalab.models import FurutaPendulum  # noqa: E402
from dynalab.models.registry import MODELS  # noqa: E402
from dynalab.models.symbolic_forms import symbolic_form  # noqa: E402

SAMPLES = 50
RTOL = 1e-12

CASES = [(name, {}) for name in MODELS] + [("furuta", {"full": True})]


def _random_params(model, rng) -> dict:
    """Each parameter scaled by U(0.5, 2); zero defaults (friction) drawn from U(0.1, 1)."""
    out = {}
    for p in model.parameters:
        out[p.name] = p.default * rng.uniform(0.5, 2.0) if p.default != 0 else rng.uniform(0.1, 1.0)
    return out


def _close(actual, expected, what) -> None:
    actual, expected = np.asarray(actual, dtype=float), np.asarray(expected, dtype=float)
    scale = max(float(np.max(np.abs(expected), initial=0.0)), 1e-300)
    err = float(np.max(np.abs(actual - expected), initial=0.0))
    assert err <= RTOL * scale, f"{what}: max error {err:.3e} of scale {scale:.3e}"


def _lambdified(form):
    """Numeric functions of the form's derived terms, arguments (q, dq, u, p)."""
    q, dq, u = list(form.q), list(form.dq), list(form.u)
    p = [form.params[name] for name in form.params]
    args = (q, dq, u, p)
    return {
        "M": sp.lambdify(args, form.mass_matrix(), "numpy"),
        "Cdq": sp.lambdify(args, form.coriolis() * sp.Matrix(dq), "numpy"),
        "g": sp.lambdify(args, form.gravity(), "numpy"),
        "fr": sp.lambdify(args, form.friction(), "numpy"),
        "Q": sp.lambdify(args, form.input_forces(), "numpy"),
    }


@pytest.mark.parametrize(("name", "options"), CASES, ids=[f"{n}{'-full' if o else ''}" for n, o in CASES])
def test_built_in_model_equals_its_symbolic_form(name, options):
    rng = np.random.default_rng(sum(map(ord, name)) + len(options))
    base = MODELS[name](**options)
    form = symbolic_form(base)
    assert form is not None
    mechanical = form.kind == "mechanical"
    funcs = _lambdified(form) if mechanical else sp.lambdify(
        (list(form.x), list(form.u), [form.params[k] for k in form.params]),
        list(form.derivatives), "numpy")
    n_x, n_u = len(base.state_names), len(base.input_names)
    for _ in range(SAMPLES):
        params = _random_params(base, rng)
        model = MODELS[name](**options, **params)
        x = rng.uniform(-2.0, 2.0, n_x)
        u = rng.uniform(-3.0, 3.0, n_u)
        p = [params[k] for k in form.params]
        if mechanical:
            n = n_x // 2
            q, dq = x[:n], x[n:]
            a = (q, dq, u, p)
            M = np.array(funcs["M"](*a), dtype=float)
            terms = {k: np.array(funcs[k](*a), dtype=float).ravel() for k in ("Cdq", "g", "fr", "Q")}
            _close(model.mass_matrix(q), M, f"{name} mass_matrix")
            _close(model.coriolis(q, dq) @ dq, terms["Cdq"], f"{name} coriolis @ dq")
            _close(model.gravity(q), terms["g"], f"{name} gravity")
            _close(model.friction(dq), terms["fr"], f"{name} friction")
            _close(model.input_forces(u), terms["Q"], f"{name} input_forces")
            force = terms["Q"] - terms["Cdq"] - terms["fr"] - terms["g"]
            expected = np.concatenate([dq, np.linalg.solve(M, force)])
        else:
            expected = np.array(funcs(list(x), list(u), p), dtype=float)
        _close(model.rhs(0.0, x, u), expected, f"{name} rhs")
        kernel = type(model).kernel(list(x), list(u), model.kernel_constants(), math)
        _close(kernel, expected, f"{name} kernel")


def test_every_built_in_model_has_a_form_and_others_have_none():
    assert all(symbolic_form(cls()) is not None for cls in MODELS.values())

    class Tweaked(FurutaPendulum):
        """A user's subclass may change the physics: no form is claimed for it."""

    assert symbolic_form(Tweaked()) is None


def test_full_furuta_form_differs_from_the_paper_form():
    """``full=True`` adds ``I1 sin^2 th1`` to ``M00`` (erratum 6); the form follows the option."""
    paper = symbolic_form(FurutaPendulum()).mass_matrix()
    full = symbolic_form(FurutaPendulum(full=True)).mass_matrix()
    I1, th1 = sp.Symbol("I1", real=True), sp.Symbol("th1", real=True)
    assert sp.simplify(full[0, 0] - paper[0, 0] - I1 * sp.sin(th1) ** 2) == 0
    assert sp.simplify(full[1, 1] - paper[1, 1]) == 0
