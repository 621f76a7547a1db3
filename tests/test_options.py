"""odeset / odeget: Octave's names, case-insensitive, every value validated."""

import numpy as np
import pytest

import dynalab
from dynalab import odeget, odeset


def test_name_value_pairs_and_keywords_agree():
    a = odeset("RelTol", 1e-6, "AbsTol", 1e-9, "NormControl", "on")
    b = odeset(RelTol=1e-6, AbsTol=1e-9, NormControl=True)
    assert a == b
    assert a.RelTol == 1e-6 and a.AbsTol == 1e-9 and a.NormControl is True


def test_names_are_case_insensitive():
    opts = odeset("reltol", 1e-5, ABSTOL=[1e-6, 1e-7], maxstep=0.5)
    assert odeget(opts, "RelTol") == 1e-5
    assert odeget(opts, "relTOL") == 1e-5
    np.testing.assert_array_equal(opts.AbsTol, [1e-6, 1e-7])
    assert opts.MaxStep == 0.5


def test_update_an_existing_set():
    base = odeset(RelTol=1e-4)
    new = odeset(base, "AbsTol", 1e-8)
    assert new.RelTol == 1e-4 and new.AbsTol == 1e-8
    assert base.AbsTol is None  # the original is not changed


def test_odeget_default_for_unset():
    assert odeget(odeset(), "InitialStep", 0.1) == 0.1
    assert odeget(None, "RelTol", 1e-3) == 1e-3


def test_unknown_option_lists_valid_names():
    with pytest.raises(TypeError) as info:
        odeset(RelTolerance=1e-6)
    message = str(info.value)
    assert "RelTolerance" in message
    for name in ("RelTol", "AbsTol", "NormControl", "InitialStep", "MaxStep", "Refine",
                 "Events", "OutputFcn", "Stats", "NonNegative", "Mass"):
        assert name in message
    with pytest.raises(TypeError, match="unknown option 'Foo'"):
        odeget(odeset(), "Foo")


@pytest.mark.parametrize("name, value", [
    ("RelTol", -1e-3), ("RelTol", 0), ("RelTol", np.nan), ("RelTol", "small"),
    ("AbsTol", 0.0), ("AbsTol", [1e-6, -1]), ("AbsTol", [[1e-6]]), ("AbsTol", "x"),
    ("InitialStep", -0.1), ("MaxStep", 0), ("MaxStep", np.inf),
    ("Refine", 0), ("Refine", 2.5), ("Refine", True),
    ("NormControl", "maybe"), ("Stats", 3),
    ("NonNegative", [-1]), ("NonNegative", [0.5]),
    ("Mass", [[1, 2, 3]]), ("Mass", "eye"),
])
def test_bad_values_name_the_option(name, value):
    with pytest.raises(ValueError, match=name):
        odeset(**{name: value})


@pytest.mark.parametrize("name", ["Events", "OutputFcn"])
def test_function_options_must_be_callable(name):
    with pytest.raises(TypeError, match=name):
        odeset(**{name: 3})


def test_odd_pairs_and_bad_options_argument():
    with pytest.raises(TypeError, match="name/value pairs"):
        odeset("RelTol")
    with pytest.raises(TypeError, match="odeset"):
        dynalab.ode45(lambda t, y: -y, [0, 1], [1.0], {"RelTol": 1e-6})


def test_options_pickle_to_equal_options():
    # what a worker process receives with a sweep's chunk
    import pickle

    import numpy as np

    from dynalab import odeset

    opts = odeset(RelTol=1e-6, AbsTol=np.array([1e-8, 1e-7]), Refine=1, MaxStep=0.1)
    copy = pickle.loads(pickle.dumps(opts))
    assert copy == opts and copy.items().__len__() == 4
    assert copy.AbsTol.tolist() == [1e-8, 1e-7]
