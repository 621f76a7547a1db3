"""Equations of motion from a Lagrangian, turned into fast numeric models.

* `from_lagrangian` derives ``M(q) ddq = F(q, dq, u)`` with
  `sympy.physics.mechanics.LagrangesMethod` and returns a dynalab model whose
  numeric functions are generated Python code (`dynalab.symbolic.codegen`);
* `from_equations` makes a first-order model ``dx/dt = f(t, x, u)`` from one
  derivative expression per state (circuits, tanks, reactors, epidemics), with
  optional named outputs (`FirstOrderModel.outputs`);
* `load_model` reads a model file (TOML: coordinates, parameters with units,
  inputs, kinetic and potential energy, dissipation as expressions; or a
  ``[states]`` table with each state's derivative, and ``[outputs]``), which
  is data: its expressions are checked against a whitelist and parsed,
  never executed. ``dynalab run my_system.toml`` uses it.

This subpackage needs sympy (``pip install 'dynalab[symbolic]'``).

Examples
--------
>>> import sympy as sp
>>> from sympy.physics.mechanics import dynamicsymbols
>>> from dynalab.symbolic import from_lagrangian
>>> x = dynamicsymbols("x")
>>> m, k = sp.symbols("m k", positive=True)
>>> t = dynamicsymbols._t
>>> model = from_lagrangian(m * x.diff(t)**2 / 2 - k * x**2 / 2, [x], params={m: 2.0, k: 8.0})
>>> model.rhs(0.0, [1.0, 0.0], [])
array([ 0., -4.])
"""

from .first_order import FirstOrderModel, FirstOrderSystem, from_equations
from .lagrangian import Derivation, LagrangianModel, from_lagrangian
from .latex import equations_latex, equations_paragraphs, equations_text
from .model_file import load_model, parse_model_text

__all__ = ["from_lagrangian", "LagrangianModel", "Derivation", "from_equations",
           "FirstOrderModel", "FirstOrderSystem", "load_model", "parse_model_text",
           "equations_latex", "equations_text", "equations_paragraphs"]
