"""Model abstraction: named states, inputs and parameters with units.

A model is an object with a right-hand side ``rhs(t, x, u)`` that returns the
state derivative ``dx/dt`` as a 1-D array, plus the metadata a simulation lab
needs to label plots and files: the names and units of the states, inputs and
parameters, a one-line ``description`` and an ``equations`` text.

Two base classes live here:

* `Model` for any first-order system ``dx/dt = f(t, x, u)``;
* `MechanicalModel` for a Lagrangian system with generalized coordinates
  ``q``, state ``x = [q, dq]`` and equations of motion

  .. math:: M(q)\\,\\ddot q + C(q, \\dot q)\\,\\dot q + g(q) + f(\\dot q) = \\tau(u)

  where ``M`` is the mass matrix, ``C`` the Coriolis/centrifugal matrix built
  from the Christoffel symbols of ``M`` (so that ``dM/dt - 2C`` is
  skew-symmetric), ``g`` the gravity vector, ``f`` the friction forces and
  ``tau`` the generalized forces of the inputs.

Parameters are plain keyword overrides of the defaults: ``Scara(m1=10)``.
Models are immutable; `Model.with_params` returns a modified copy.

References
----------
.. [1] M. W. Spong, S. Hutchinson, M. Vidyasagar, *Robot Modeling and
   Control*, Wiley, 2006, ch. 7 (Euler-Lagrange equations, Christoffel
   symbols, skew symmetry of dM/dt - 2C).
"""

from __future__ import annotations

from types import MappingProxyType
from typing import Any, ClassVar, Mapping

import numpy as np

from ..i18n import _, ngettext
from .parameter import Parameter
from .spd import MassMatrixError, not_spd_error, solve_spd
from .texts import class_or_instance_method, translated

__all__ = ["Parameter", "Model", "MechanicalModel", "MassMatrixError", "solve_spd",
           "not_spd_error", "check_state", "rate_unit"]

def _rebuilt_model(cls, options, params):
    """The model of class ``cls`` with these options and parameters (for pickle)."""
    return cls(**options, **params)


class Model:
    """Base class of every dynalab model: ``dx/dt = rhs(t, x, u)``.

    Subclasses set the class attributes below and implement `rhs`; they may
    implement `energy` and compute derived constants in `_setup`.

    Parameters
    ----------
    **params : float
        Overrides of the default parameter values, by name (see the class
        attribute `parameters`). An unknown name raises `TypeError`; a value
        that is not a finite real number (or breaks the parameter's domain,
        e.g. a negative mass) raises `ValueError`.

    Attributes
    ----------
    name : str
        Registry name, e.g. ``"scara"`` (see `dynalab.models.get_model`).
    description : str
        One-line description, the English source (marked ``N_("...")`` where
        written); `describe` gives it in the current language.
    equations : str
        Notes for ``dynalab show`` and the lab: what the symbols mean, options,
        the default scenario. A model with a symbolic source has its equations
        derived (`dynalab.symbolic.equations_text`); any other writes them here.
        The English source, marked ``N_("...")``; `notes` gives them in the
        current language.
    parameters : tuple of Parameter
        Parameter definitions, with defaults and units.
    state_names, state_units : tuple of str
        Names and units of the state components, in state order.
    input_names, input_units : tuple of str
        Names and units of the input components (empty for an autonomous
        system).
    params : mapping
        The parameter values of this instance (read-only). Each value is also
        readable as an attribute: ``Scara().m1``.
    """

    name: ClassVar[str] = ""
    description: ClassVar[str] = ""
    equations: ClassVar[str] = ""
    parameters: ClassVar[tuple[Parameter, ...]] = ()
    state_names: ClassVar[tuple[str, ...]] = ()
    state_units: ClassVar[tuple[str, ...]] = ()
    input_names: ClassVar[tuple[str, ...]] = ()
    input_units: ClassVar[tuple[str, ...]] = ()

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if cls.__dict__.get("_abstract", False):
            return
        _check_model_class(cls)

    def __init__(self, **params: float) -> None:
        object.__setattr__(self, "_params", MappingProxyType(self._clean_params(params)))
        self._setup()

    # -- texts in the current language (dynalab.i18n) ----------------------------

    @class_or_instance_method
    def describe(self) -> str:
        """The one-line `description` in the current language (class or instance).

        ``Scara.describe()`` or ``Scara().describe()``; ``with language("es"):`` gives
        the Spanish. A text the catalog does not hold (a model file's) comes back as is.
        """
        return translated(self.description)

    @class_or_instance_method
    def notes(self) -> str:
        """The `equations` notes in the current language (class or instance)."""
        return translated(self.equations)

    # -- parameters -------------------------------------------------------------

    @classmethod
    def _clean_params(cls, overrides: Mapping[str, Any]) -> dict[str, float]:
        """Merge `overrides` into the defaults; report every problem at once."""
        known = {p.name: p for p in cls.parameters}
        unknown = [key for key in overrides if key not in known]
        if unknown:
            names = ", ".join(repr(k) for k in unknown)
            valid = ", ".join(known) if known else _("(none)")
            # Translators: the English keeps one wording for one name or several.
            raise TypeError(ngettext("{model}: unknown parameter {names}. Valid parameters: "
                                     "{valid}.",
                                     "{model}: unknown parameter {names}. Valid parameters: "
                                     "{valid}.", len(unknown))
                            .format(model=cls.__name__, names=names, valid=valid))
        values: dict[str, float] = {}
        problems = []
        for p in cls.parameters:
            value, problem = p.check(overrides.get(p.name, p.default))
            if problem is not None:
                problems.append(problem)
            values[p.name] = value  # type: ignore[assignment]
        if problems:
            raise ValueError(f"{cls.__name__}: " + "; ".join(problems) + ".")
        return values

    def _setup(self) -> None:
        """Compute derived constants from ``self.params`` (hook for subclasses)."""

    @property
    def params(self) -> Mapping[str, float]:
        """The parameter values of this model (read-only mapping)."""
        return self._params

    def __getattr__(self, key: str) -> float:
        # Only called when normal lookup fails: expose parameters as attributes.
        params = self.__dict__.get("_params")
        if params is not None and key in params:
            return params[key]
        # Python's own wording, as for any object (hasattr() and getattr() rely on this error)
        raise AttributeError(
            f"{type(self).__name__!r} object has no attribute {key!r}")  # i18n: not translated (Python's)

    def __setattr__(self, key: str, value: Any) -> None:
        if key in self.__dict__.get("_params", {}):
            raise AttributeError(
                _("{model}: parameters are read-only; use with_params({key}=...) for a "
                  "modified copy.").format(model=type(self).__name__, key=key))
        object.__setattr__(self, key, value)

    def _options(self) -> dict[str, Any]:
        """Keyword options other than parameters (e.g. ``full=True``), for copies and repr."""
        return {}

    def with_params(self, **changes: float) -> "Model":
        """Return a copy of this model with some parameters changed.

        Parameters
        ----------
        **changes : float
            New parameter values, by name.

        Returns
        -------
        Model
            A new model of the same class; this one is unchanged.
        """
        return type(self)(**self._options(), **{**self._params, **changes})

    def __reduce__(self):
        # Pickled as "the class, called with its options and parameters" (the parameters
        # live in a read-only mappingproxy, which does not pickle): what a Dask worker or
        # a process pool receives is built again by __init__, derived constants included.
        return _rebuilt_model, (type(self), self._options(), dict(self._params))

    def __repr__(self) -> str:
        parts = [f"{k}={v!r}" for k, v in self._options().items()]
        defaults = {p.name: float(p.default) for p in self.parameters}
        parts += [f"{k}={v!r}" for k, v in self._params.items() if v != defaults[k]]
        return f"{type(self).__name__}({', '.join(parts)})"

    # -- sizes and defaults -----------------------------------------------------

    @property
    def n_states(self) -> int:
        """Number of state components."""
        return len(self.state_names)

    @property
    def n_inputs(self) -> int:
        """Number of input components (0 for an autonomous system)."""
        return len(self.input_names)

    @property
    def default_x0(self) -> np.ndarray:
        """Default initial state, shape ``(n_states,)`` (zeros unless a model says otherwise)."""
        return np.zeros(self.n_states)

    @property
    def default_u(self) -> Any:
        """Default input: a constant array of shape ``(n_inputs,)`` or a signal ``u(t)``.

        Anything returned here is accepted by `dynalab.signals.as_input`.
        Models whose default is a time signal document the scenario in their
        class docstring and `equations` text.
        """
        return np.zeros(self.n_inputs)

    # -- dynamics ---------------------------------------------------------------

    def rhs(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """State derivative ``dx/dt``.

        Parameters
        ----------
        t : float
            Time (s).
        x : ndarray, shape (n_states,)
            State, in the order and units of `state_names` / `state_units`.
        u : ndarray, shape (n_inputs,)
            Input values at time `t` (an empty array, or None, for an
            autonomous system).

        Returns
        -------
        ndarray, shape (n_states,)
            The derivative ``dx/dt``.
        """
        raise NotImplementedError(_("{model} does not define rhs().")
                                  .format(model=type(self).__name__))

    # -- scalar kernel (fast path and sweeps) ---------------------------------------
    #
    # A model may define ``kernel(x, u, c, lib)`` (static): the derivative written with
    # plain arithmetic and ``lib.cos``/``lib.sin``/``lib.sqrt``, so that the same code runs
    # on floats (``lib = math``, the fast scalar solver) and on one NumPy array per
    # component (``lib = numpy``, many variants at once in `dynalab.sweep`), and
    # ``kernel_constants_of(params, **options)`` (static) computing its constants ``c`` from
    # parameter values that may be floats or arrays (``options`` from `kernel_options`).
    # Both are the public model-author protocol; the physics they compute is checked
    # against the model's symbolic source (`dynalab.models.symbolic_forms`).

    kernel = None

    @property
    def has_kernel(self) -> bool:
        """True when the model has a scalar kernel (fast solver path, vectorised sweeps)."""
        return type(self).kernel is not None

    def kernel_options(self) -> dict:
        """Keyword options of `kernel_constants_of` besides the parameters (e.g. ``full``)."""
        return {}

    def kernel_constants(self, params: Mapping[str, Any] | None = None) -> tuple:
        """Constants of the kernel for ``params`` (default: this model's own values)."""
        if params is None:
            cached = self.__dict__.get("_kernel_constants_cache")
            if cached is None:  # parameters are read-only, so once per model is enough
                cached = type(self).kernel_constants_of(dict(self.params), **self.kernel_options())
                self.__dict__["_kernel_constants_cache"] = cached
            return cached
        return type(self).kernel_constants_of(params, **self.kernel_options())

    def kernel_spec(self, u):
        """``(kernel, c, u_const, ufun)`` for the solver to inline the kernel, or None.

        ``u_const`` is the constant input as a tuple of floats (then ``ufun`` is
        None), else None and ``ufun(t, x) -> list`` evaluates the input.
        """
        if not self.has_kernel:
            return None
        c = tuple(float(v) for v in self.kernel_constants())
        if u.kind == "constant":
            return type(self).kernel, c, tuple(float(v) for v in u(0.0, None)), None
        return type(self).kernel, c, None, u.values_list  # (the Input: see solvers/compiled_signals)

    def scalar_rhs(self, u):
        """``rhs`` in scalar form for the fast solver path: ``f(t, x) -> list``.

        Parameters
        ----------
        u : Input
            From `dynalab.signals.as_input` (constant, ``u(t)`` or ``u(t, x)``).

        Returns
        -------
        callable or None
            ``f(t, x)`` with ``x`` a list of floats, equal to `rhs` to round-off;
            None when the model has no scalar kernel.
        """
        if not self.has_kernel:
            return None
        import math

        kernel = type(self).kernel
        c = tuple(float(v) for v in self.kernel_constants())
        if u.kind == "constant":
            u_const = tuple(float(v) for v in u(0.0, None))

            def f(t, x):
                return kernel(x, u_const, c, math)
        else:
            def f(t, x):
                return kernel(x, u(t, x).tolist(), c, math)
        return f

    @property
    def has_energy(self) -> bool:
        """True when `energy` is defined for this model."""
        return type(self).energy is not Model.energy

    def energy(self, x: np.ndarray) -> np.ndarray | float:
        """Total energy of the state `x` (J for mechanical models).

        Parameters
        ----------
        x : array_like, shape (n_states,) or (n_points, n_states)
            One state or a trajectory (one state per row, the layout of
            ``t, y = sol``).

        Returns
        -------
        float or ndarray, shape (n_points,)
        """
        raise NotImplementedError(_("{model} has no energy function.")
                                  .format(model=type(self).__name__))


def _check_model_class(cls: type) -> None:
    """Check a concrete model class when it is defined (contract of `Model`)."""
    problems = []
    if len(cls.state_names) != len(cls.state_units):
        problems.append(_("{names} state_names but {units} state_units").format(
            names=len(cls.state_names), units=len(cls.state_units)))
    if len(cls.input_names) != len(cls.input_units):
        problems.append(_("{names} input_names but {units} input_units").format(
            names=len(cls.input_names), units=len(cls.input_units)))
    if not cls.state_names:
        problems.append(_("no state_names"))
    if not cls.name:
        problems.append(_("no registry name"))
    if not cls.description or "\n" in cls.description:
        problems.append(_("description must be one non-empty line"))
    if not cls.equations:
        problems.append(_("no equations text"))
    names = [p.name for p in cls.parameters]
    if len(set(names)) != len(names):
        problems.append(_("duplicate parameter names"))
    if problems:
        raise TypeError(_("model class {model}: {problems}.").format(
            model=cls.__name__, problems="; ".join(problems)))


class MechanicalModel(Model):
    """A Lagrangian system with state ``x = [q, dq]``.

    The equations of motion are

        M(q) ddq + C(q, dq) dq + g(q) + friction(dq) = tau(u)

    and `rhs` returns ``[dq, M^-1 (tau - C dq - g - friction)]`` using a
    Cholesky solve (``M`` is symmetric positive definite).

    Subclasses define `coordinates` (names of ``q``), the closed forms
    `mass_matrix`, `coriolis`, `gravity`, `potential_energy`, optionally
    `friction` (default: none) and `input_forces` (default: the inputs are
    the generalized forces). `state_names` and `state_units` are built from
    `coordinates` and `coordinate_units` as ``q..., dq...``.

    Attributes
    ----------
    coordinates : tuple of str
        Names of the generalized coordinates, e.g. ``("q1", "q2")``.
    coordinate_units : tuple of str
        Their units (``"rad"`` or ``"m"``).
    """

    _abstract = True
    coordinates: ClassVar[tuple[str, ...]] = ()
    coordinate_units: ClassVar[tuple[str, ...]] = ()

    def __init_subclass__(cls, **kwargs: Any) -> None:
        if "coordinates" in cls.__dict__:
            cls.state_names = tuple(cls.coordinates) + tuple("d" + c for c in cls.coordinates)
            cls.state_units = tuple(cls.coordinate_units) + tuple(rate_unit(u) for u in cls.coordinate_units)
        super().__init_subclass__(**kwargs)

    @property
    def n_dof(self) -> int:
        """Number of degrees of freedom (length of ``q``)."""
        return len(self.coordinates)

    # -- closed forms supplied by subclasses ------------------------------------

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Mass (inertia) matrix ``M(q)``, shape ``(n_dof, n_dof)``, symmetric positive definite."""
        raise NotImplementedError

    def coriolis(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Coriolis/centrifugal matrix ``C(q, dq)``, shape ``(n_dof, n_dof)``.

        Built from the Christoffel symbols of the first kind,
        ``C[k, j] = sum_i c_ijk dq_i`` with
        ``c_ijk = (dM_kj/dq_i + dM_ki/dq_j - dM_ij/dq_k) / 2``, so that
        ``C dq`` is the Coriolis/centrifugal force and ``dM/dt - 2C`` is
        skew-symmetric [1]_.
        """
        raise NotImplementedError

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Potential forces ``g(q) = dV/dq`` (gravity, springs), shape ``(n_dof,)``."""
        raise NotImplementedError

    def friction(self, dq: np.ndarray) -> np.ndarray:
        """Generalized friction forces, shape ``(n_dof,)`` (default: no friction)."""
        return np.zeros(self.n_dof)

    def input_forces(self, u: np.ndarray) -> np.ndarray:
        """Generalized forces ``tau`` produced by the inputs `u`, shape ``(n_dof,)``.

        Default: the inputs are the generalized forces themselves.
        """
        return np.asarray(u, dtype=float)

    def potential_energy(self, q: np.ndarray) -> float:
        """Potential energy ``V(q)`` (J)."""
        raise NotImplementedError

    def kinetic_energy(self, q: np.ndarray, dq: np.ndarray) -> float:
        """Kinetic energy ``dq^T M(q) dq / 2`` (J)."""
        dq = np.asarray(dq, dtype=float)
        return 0.5 * float(dq @ self.mass_matrix(np.asarray(q, dtype=float)) @ dq)

    # -- derived ----------------------------------------------------------------

    def energy(self, x: np.ndarray) -> np.ndarray | float:
        """Total mechanical energy ``T + V`` (J); see `Model.energy`."""
        x = np.asarray(x, dtype=float)
        n = self.n_dof
        if x.ndim == 2:
            return np.array([self.energy(row) for row in x])
        check_state(self, x)
        q, dq = x[:n], x[n:]
        return self.kinetic_energy(q, dq) + self.potential_energy(q)

    def rhs(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """State derivative ``[dq, ddq]``; see `Model.rhs`."""
        n = len(self.coordinates)
        q = x[:n]
        dq = x[n:]
        force = self.input_forces(u) - self.coriolis(q, dq) @ dq - self.gravity(q) - self.friction(dq)
        out = np.empty(2 * n)
        out[:n] = dq
        out[n:] = self.solve_mass(q, force)
        return out

    def solve_mass(self, q: np.ndarray, force: np.ndarray) -> np.ndarray:
        """Accelerations ``M(q)^-1 force`` by a Cholesky solve, shape ``(n_dof,)``.

        Subclasses may override it to exploit the structure of ``M`` (e.g. a
        block-diagonal mass matrix).
        """
        return solve_spd(self.mass_matrix(q), force)


def check_state(model: Model, x: np.ndarray) -> None:
    """Refuse a state `x` whose shape is not ``(model.n_states,)``, naming the states."""
    if x.shape != (model.n_states,):
        raise ValueError(
            _("{model}: x must have shape ({n},) ({names}), got {shape}.").format(
                model=type(model).__name__, n=model.n_states,
                names=", ".join(model.state_names), shape=x.shape))


def rate_unit(unit: str) -> str:
    """Unit of the time derivative of a quantity in `unit` ("rad" -> "rad/s")."""
    return f"{unit}/s" if unit not in ("", "1") else "1/s"
