"""Models of nonlinear dynamical systems: the paper's SCARA robot and Furuta pendulum, and course classics.

Every model has named states, inputs and parameters with units, and a
right-hand side ``rhs(t, x, u)``; mechanical models also give their mass
matrix, Coriolis matrix, gravity and energies (see `dynalab.models.base`).

A model's texts are English attributes (``description``, ``equations``, each
``Parameter.description``); what is shown asks for them in the current language
(`dynalab.i18n.language`): ``model.describe()``, ``model.notes()``,
``parameter.describe()`` (see `dynalab.models.texts`).

Examples
--------
>>> from dynalab.models import Scara, get_model
>>> robot = Scara(m1=10.0)
>>> robot.params["m1"], robot.state_units[3]
(10.0, 'm')
>>> get_model("lorenz").default_x0
array([1., 1., 1.])
"""

from .base import MechanicalModel as MechanicalModel
from .base import Model as Model
from .base import Parameter as Parameter
from .dc_motor import DCMotor as DCMotor
from .furuta import FurutaPendulum as FurutaPendulum
from .lorenz import Lorenz as Lorenz
from .oscillators import Duffing as Duffing
from .oscillators import MassSpringDamper as MassSpringDamper
from .oscillators import VanDerPol as VanDerPol
from .pendulums import CartPole as CartPole
from .pendulums import DoublePendulum as DoublePendulum
from .pendulums import DrivenPendulum as DrivenPendulum
from .registry import get_model as get_model
from .registry import list_models as list_models
from .scara import Scara as Scara

__all__ = [
    "Model",
    "MechanicalModel",
    "Parameter",
    "get_model",
    "list_models",
    "Scara",
    "FurutaPendulum",
    "DrivenPendulum",
    "DoublePendulum",
    "CartPole",
    "MassSpringDamper",
    "Duffing",
    "VanDerPol",
    "Lorenz",
    "DCMotor",
]
