"""The model API: metadata, parameters, registry, defaults and error messages."""

from __future__ import annotations

import doctest
import math

import numpy as np
import pytest

import dynalab.models
import dynalab.models.base
import dynalab.models.furuta
import dynalab.models.registry
import dynalab.models.scara
from dynalab.models import (
    FurutaPendulum,
    MechanicalModel,
    Model,
    Parameter,
    Scara,
    get_model,
    list_models,
)
from dynalab.models.registry import MODELS
from dynalab.signals import as_input

ALL = sorted(MODELS)


@pytest.mark.parametrize("name", ALL)
def test_metadata_is_consistent(name):
    """Names and units line up, the description is one line and every parameter has a unit and description."""
    model = get_model(name)
    assert model.name == name
    assert len(model.state_names) == len(model.state_units) == model.n_states > 0
    assert len(model.input_names) == len(model.input_units) == model.n_inputs
    assert len(set(model.state_names)) == model.n_states
    assert model.description and "\n" not in model.description
    assert model.equations.strip()
    for p in model.parameters:
        assert isinstance(p, Parameter) and p.unit and p.description
        assert model.params[p.name] == pytest.approx(p.default)
        assert getattr(model, p.name) == model.params[p.name]


@pytest.mark.parametrize("name", ALL)
def test_defaults_give_a_finite_derivative(name):
    """default_x0 and default_u are accepted and rhs returns a finite float array of n_states."""
    model = get_model(name)
    x0 = model.default_x0
    assert x0.shape == (model.n_states,)
    u = as_input(model.default_u, model.n_inputs)
    dx = model.rhs(0.0, x0, u(0.0, x0))
    assert isinstance(dx, np.ndarray) and dx.dtype == float and dx.shape == (model.n_states,)
    assert np.all(np.isfinite(dx))


@pytest.mark.parametrize("name", ALL)
def test_energy_on_trajectory_layout(name):
    """energy() takes one state or a (n_points, n_states) trajectory; models without one say so."""
    model = get_model(name)
    x = model.default_x0 + 0.1
    if not model.has_energy:
        with pytest.raises(NotImplementedError, match="no energy"):
            model.energy(x)
        return
    E = model.energy(np.vstack([x, 2 * x, x]))
    assert E.shape == (3,)
    assert E[0] == pytest.approx(model.energy(x)) and E[2] == E[0]
    with pytest.raises(ValueError, match="shape"):
        model.energy(np.zeros(model.n_states + 1))


def test_mechanical_models_are_mechanical():
    """The mechanical classics and the paper's robots are MechanicalModel with state [q, dq]."""
    for name in ("scara", "furuta", "pendulum", "double_pendulum", "cartpole", "mass_spring_damper"):
        model = get_model(name)
        assert isinstance(model, MechanicalModel)
        n = model.n_dof
        assert model.state_names == tuple(model.coordinates) + tuple("d" + c for c in model.coordinates)
        assert model.state_units[n:] == tuple(u + "/s" for u in model.coordinate_units)
    for name in ("duffing", "vanderpol", "lorenz", "dc_motor"):
        assert not isinstance(get_model(name), MechanicalModel)


def test_scara_names_units_and_paper_defaults():
    """SCARA: q4 is the prismatic joint (m, N); the default run is the paper's from rest."""
    robot = Scara()
    assert robot.state_names == ("q1", "q2", "q3", "q4", "dq1", "dq2", "dq3", "dq4")
    assert robot.state_units == ("rad", "rad", "rad", "m", "rad/s", "rad/s", "rad/s", "m/s")
    assert robot.input_names == ("tau1", "tau2", "tau3", "tau4")
    assert robot.input_units == ("N m", "N m", "N m", "N")
    np.testing.assert_array_equal(robot.default_x0, np.zeros(8))
    np.testing.assert_array_equal(robot.default_u, [3, 2, 0, 30])
    # Table 1, inertias as multiples of the masses
    assert (robot.I1, robot.I2, robot.I3, robot.I4) == pytest.approx((0.3, 0.96, 0.15, 0.06))


def test_furuta_names_and_option():
    """Furuta: states th0, th1, dth0, dth1, one torque input; full is a keyword option kept by copies."""
    pend = FurutaPendulum()
    assert pend.state_names == ("th0", "th1", "dth0", "dth1") and pend.input_names == ("tau",)
    assert pend.full is False and FurutaPendulum(full=True).full is True
    copy = FurutaPendulum(full=True, m1=0.3).with_params(b0=0.01)
    assert copy.full is True and copy.m1 == 0.3 and copy.b0 == 0.01
    assert repr(copy) == "FurutaPendulum(full=True, m1=0.3, b0=0.01)"
    with pytest.raises(TypeError, match="full must be True or False"):
        FurutaPendulum(full="yes")
    assert get_model("furuta", full=True).full is True


# -- parameters ------------------------------------------------------------------------


def test_parameter_override_and_copy():
    """Keyword overrides set parameters; with_params copies; parameters are read-only."""
    robot = Scara(m1=10)
    assert robot.params["m1"] == 10.0 and isinstance(robot.params["m1"], float)
    assert robot.m2 == 12.0
    other = robot.with_params(m2=5.0)
    assert other.m2 == 5.0 and robot.m2 == 12.0 and other.m1 == 10.0
    with pytest.raises(AttributeError, match="read-only"):
        robot.m1 = 3.0
    with pytest.raises(TypeError):
        robot.params["m1"] = 3.0
    assert repr(robot) == "Scara(m1=10.0)"
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        robot.nope  # noqa: B018


def test_override_changes_dynamics():
    """A changed parameter reaches rhs (here m4 changes the vertical acceleration)."""
    x, u = np.zeros(8), np.array([0.0, 0.0, 0.0, 30.0])
    assert Scara(m4=2.0).rhs(0.0, x, u)[7] == pytest.approx(30.0 / 2.0 - 9.81)


def test_unknown_parameter_is_a_type_error_listing_valid_names():
    """An unknown keyword raises TypeError naming it and listing the valid parameters."""
    with pytest.raises(TypeError, match=r"unknown parameter 'mass'\. Valid parameters: m1, m2, m3, m4, l1"):
        Scara(mass=3)
    with pytest.raises(TypeError, match=r"unknown parameter 'a', 'b'"):
        get_model("lorenz", a=1, b=2)


@pytest.mark.parametrize(
    "value, message",
    [
        ("heavy", r"m1 must be a real number, got 'heavy'"),
        (float("nan"), r"m1 must be finite, got nan"),
        (math.inf, r"m1 must be finite, got inf"),
        (True, r"m1 must be a real number, got True"),
        ([1.0], r"m1 must be a real number"),
        (-1.0, r"m1 must be positive, got -1.0"),
        (0.0, r"m1 must be positive, got 0.0"),
    ],
)
def test_bad_parameter_values_raise_value_error(value, message):
    """Non-numeric, non-finite or out-of-domain values raise ValueError naming the parameter."""
    with pytest.raises(ValueError, match=message):
        Scara(m1=value)


def test_all_bad_values_reported_at_once():
    """Several bad values are reported in one message."""
    with pytest.raises(ValueError, match=r"l2 must be positive, got 0.0; B1 must be zero or positive, got -0.1") as info:
        Scara(B1=-0.1, l2=0)
    assert "Scara" in str(info.value)
    # numpy scalars and ints are fine; negative values are fine where the domain allows them
    assert Scara(m1=np.float32(2.5), m2=np.int64(4)).m2 == 4.0
    assert get_model("duffing", alpha=-2).alpha == -2.0


# -- registry --------------------------------------------------------------------------


def test_registry_names_and_descriptions():
    """list_models gives (name, description) for every model, the paper's first; get_model is case-insensitive."""
    entries = list_models()
    names = [n for n, _ in entries]
    assert names[:2] == ["scara", "furuta"]
    assert set(names) == {
        "scara", "furuta", "pendulum", "double_pendulum", "cartpole", "mass_spring_damper",
        "duffing", "vanderpol", "lorenz", "dc_motor",
    }
    for name, description in entries:
        assert description == get_model(name).description
    assert isinstance(get_model("SCARA"), Scara)
    assert isinstance(get_model("Furuta"), FurutaPendulum)
    assert get_model("Double-Pendulum").name == "double_pendulum"
    assert get_model("scara", m1=10).m1 == 10.0


def test_unknown_model_lists_valid_names():
    """An unknown model name raises ValueError listing the valid ones."""
    with pytest.raises(ValueError, match=r"unknown model 'robot'\. Valid models: scara, furuta, pendulum"):
        get_model("robot")
    with pytest.raises(TypeError, match="model name must be a string"):
        get_model(3)


def test_public_imports():
    """The documented import line works and __all__ names exist."""
    from dynalab.models import FurutaPendulum, Scara, get_model, list_models  # noqa: F401

    for name in dynalab.models.__all__:
        assert hasattr(dynalab.models, name)


# -- subclass contract -----------------------------------------------------------------


def test_model_class_contract_checked_at_definition():
    """A model class with mismatched names and units is rejected when it is defined."""
    with pytest.raises(TypeError, match="2 state_names but 1 state_units"):

        class Broken(Model):  # noqa: F841
            name = "broken"
            description = "broken"
            equations = "none"
            state_names = ("a", "b")
            state_units = ("m",)

    with pytest.raises(TypeError, match="description must be one non-empty line"):

        class NoDescription(Model):  # noqa: F841
            name = "nodesc"
            equations = "none"
            state_names = ("a",)
            state_units = ("m",)


def test_non_positive_definite_mass_matrix_is_reported():
    """A mass matrix that is not positive definite raises LinAlgError with a clear message."""

    class Bad(MechanicalModel):
        name = "bad"
        description = "bad"
        equations = "none"
        coordinates = ("a", "b")
        coordinate_units = ("m", "m")
        input_names = ("f1", "f2")
        input_units = ("N", "N")

        def mass_matrix(self, q):
            return np.array([[1.0, 2.0], [2.0, 1.0]])

        def coriolis(self, q, dq):
            return np.zeros((2, 2))

        def gravity(self, q):
            return np.zeros(2)

        def potential_energy(self, q):
            return 0.0

    with pytest.raises(np.linalg.LinAlgError, match="not positive definite"):
        Bad().rhs(0.0, np.zeros(4), np.zeros(2))
    assert Bad().state_names == ("a", "b", "da", "db")


@pytest.mark.parametrize("n", [1, 2, 3, 4, 6])
def test_cholesky_solve_matches_numpy(n):
    """The small-system Cholesky solve agrees with numpy.linalg.solve."""
    rng = np.random.default_rng(n)
    A = rng.normal(size=(n, n))
    M = A @ A.T + n * np.eye(n)
    b = rng.normal(size=n)
    np.testing.assert_allclose(dynalab.models.base.solve_spd(M, b), np.linalg.solve(M, b), rtol=1e-12)


@pytest.mark.parametrize(
    "module", [dynalab.models, dynalab.models.registry, dynalab.models.scara, dynalab.models.furuta]
)
def test_doctests(module):
    """The examples in the docstrings run."""
    result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0


@pytest.mark.parametrize("name", [n for n, _ in list_models()])
def test_a_model_pickles_to_the_same_model(name):
    # What a worker process receives (a process pool, Dask): the same class, options and
    # parameters, and the same right-hand side to the last bit.
    import pickle

    model = get_model(name)
    changed = model.with_params(**{model.parameters[0].name: 1.5 * model.parameters[0].default
                                   + 0.25})
    for original in (model, changed):
        copy = pickle.loads(pickle.dumps(original))
        assert type(copy) is type(original) and repr(copy) == repr(original)
        assert dict(copy.params) == dict(original.params)
        x = np.linspace(0.1, 0.9, original.n_states)
        u = np.full(original.n_inputs, 0.3)
        np.testing.assert_array_equal(copy.rhs(0.2, x, u), original.rhs(0.2, x, u))


def test_a_furuta_with_full_inertia_pickles_with_its_option():
    import pickle

    from dynalab.models import FurutaPendulum

    copy = pickle.loads(pickle.dumps(FurutaPendulum(full=True, m1=0.3)))
    assert copy.full is True and copy.m1 == 0.3
