"""Look models up by name: `get_model` and `list_models`."""

from __future__ import annotations

import os
from typing import Any

from ..i18n import _
from .base import Model
from .dc_motor import DCMotor
from .furuta import FurutaPendulum
from .lorenz import Lorenz
from .oscillators import Duffing, MassSpringDamper, VanDerPol
from .pendulums import CartPole, DoublePendulum, DrivenPendulum
from .scara import Scara

__all__ = ["MODELS", "get_model", "list_models"]

#: Model classes by registry name, in the order `list_models` shows them.
MODELS: dict[str, type[Model]] = {
    cls.name: cls
    for cls in (
        Scara,
        FurutaPendulum,
        DrivenPendulum,
        DoublePendulum,
        CartPole,
        MassSpringDamper,
        Duffing,
        VanDerPol,
        Lorenz,
        DCMotor,
    )
}


def _key(name: str) -> str:
    return name.strip().lower().replace("-", "_")


def get_model(name: str, **params: Any) -> Model:
    """Create a model by its registry name.

    Parameters
    ----------
    name : str or os.PathLike
        Registry name, case-insensitive (``"scara"``, ``"Furuta"``; ``-``
        and ``_`` are interchangeable). `list_models` gives the names. A
        path ending in ``.toml`` is a model file, derived by
        `dynalab.symbolic.load_model` (needs sympy).
    **params
        Parameter overrides and options passed to the model class, e.g.
        ``get_model("furuta", full=True, b0=0.01)``.

    Returns
    -------
    Model

    Raises
    ------
    ValueError
        `name` is not a known model; the message lists the valid names.
    TypeError
        `name` is not a string, or a parameter name is unknown.

    Examples
    --------
    >>> get_model("SCARA", m1=10.0)
    Scara(m1=10.0)
    """
    if isinstance(name, os.PathLike):
        name = os.fspath(name)
    if not isinstance(name, str):
        raise TypeError(_("model name must be a string, got {name!r}.").format(name=name))
    if name.strip().lower().endswith(".toml"):
        return _load_model_file(name.strip(), params)
    cls = MODELS.get(_key(name))
    if cls is None:
        raise ValueError(_("unknown model {name!r}. Valid models: {valid}.").format(
            name=name, valid=", ".join(MODELS)))
    return cls(**params)


def _load_model_file(path: str, params: dict) -> Model:
    """A model file (see `dynalab.symbolic.model_file`); sympy is imported only here."""
    try:
        from ..symbolic.model_file import load_model
    except ImportError as exc:
        missing = getattr(exc, "name", None) or "sympy"
        raise ValueError(_("{path}: model files need the package {missing!r} "
                           "(pip install 'dynalab[symbolic]').").format(
                               path=path, missing=missing)) from None
    return load_model(path, **params)


def list_models() -> list[tuple[str, str]]:
    """Registry names and one-line descriptions of every model (`Model.describe`).

    Returns
    -------
    list of (str, str)
        ``(name, description)`` pairs, the descriptions in the current language
        (`dynalab.i18n.language`).

    Examples
    --------
    >>> list_models()[0]
    ('scara', "SCARA robot, 4 DOF (3 revolute + 1 prismatic), the paper's case 1")
    """
    return [(name, cls.describe()) for name, cls in MODELS.items()]
