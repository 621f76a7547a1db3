"""A plant and a controller with states as one model: the augmented state ``[x; xi]``.

A `DynamicController` (e.g. the continuous `PID`) has states ``xi`` of its
own, ``dxi/dt = derivative(t, x, xi)``, and gives the plant's input
``u = output(t, x, xi)``. `ControlledModel` is the closed loop as a
`dynalab.models.Model`:

    d/dt [x; xi] = [plant.rhs(t, x, u); derivative(t, x, xi)],  u = output(t, x, xi)

Its states are the plant's, then the controller's (``th, w, i, int_e_th``);
its inputs are the plant's, fed back by default (``default_u``), so
``dynalab.simulate(ControlledModel(plant, pid), tspan)`` integrates both
together with one adaptive solver (the integral is as accurate as the plant's
states) and the result's ``u`` is the input history. `dynalab.simulate` builds
it when given ``u=pid`` (`simulate_controlled`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..i18n import _, ngettext
from ..models.base import Model
from .controllers import is_dynamic

__all__ = ["ControlledModel", "simulate_controlled"]


class ControlledModel(Model):
    """The closed loop of `plant` and a controller with states, as one model.

    Parameters
    ----------
    plant : Model
    controller : DynamicController
        Its ``output`` must give ``plant.n_inputs`` values.

    Notes
    -----
    ``rhs(t, z, u)`` uses ``u`` for the plant: pass the controller's output
    (``default_u`` does). Parameters, energy and geometry are the plant's.
    """

    _abstract = True  # names are per instance: no class-level contract check

    def __init__(self, plant: Model, controller: Any):
        if not isinstance(plant, Model):
            raise TypeError(_("`plant` must be a dynalab model, got {got}.")
                            .format(got=type(plant).__name__))
        if not is_dynamic(controller):
            raise TypeError(_("`controller` must have states of its own (a DynamicController, "
                              "e.g. a continuous PID), got {got}.")
                            .format(got=type(controller).__name__))
        names = tuple(controller.controller_state_names)
        units = tuple(controller.controller_state_units)
        if not names or len(units) != len(names) or not all(isinstance(n, str) for n in names):
            raise ValueError(_("`controller`: controller_state_names must be non-empty strings, "
                               "with one unit each (controller_state_units)."))
        clash = sorted(set(names) & set(plant.state_names))
        if clash or len(set(names)) != len(names):
            raise ValueError(_("`controller`: state name {state!r} is used twice "
                               "(plant states: {states}).")
                             .format(state=(clash or list(names))[0],
                                     states=", ".join(plant.state_names)))
        object.__setattr__(self, "_params", plant.params)
        self.plant, self.controller = plant, controller
        self.name = plant.name
        self.equations = plant.equations
        self.parameters = plant.parameters
        self.state_names = tuple(plant.state_names) + names
        self.state_units = tuple(plant.state_units) + units
        self.input_names, self.input_units = tuple(plant.input_names), tuple(plant.input_units)
        self._n = plant.n_states
        xi0 = np.asarray(controller.initial_state, dtype=float).reshape(-1)
        if xi0.size != len(names) or not np.all(np.isfinite(xi0)):
            raise ValueError(ngettext("`controller`: initial_state must be {n} finite values.",
                                      "`controller`: initial_state must be {n} finite values.",
                                      len(names)).format(n=len(names)))
        self._xi0 = xi0
        u = np.asarray(controller.output(0.0, plant.default_x0, xi0), dtype=float).reshape(-1)
        if u.size != plant.n_inputs:
            raise ValueError(_("`controller` gives {got} input value(s) but {model} has "
                               "{n} ({inputs}).")
                             .format(got=u.size, model=plant.name, n=plant.n_inputs,
                                     inputs=", ".join(plant.input_names)))

    @property
    def description(self) -> str:
        """The plant's description (in the current language), in closed loop with the controller."""
        return _("{description}, in closed loop with {controller}").format(
            description=self.plant.describe(), controller=repr(self.controller))

    def with_params(self, **changes: float):
        return type(self)(self.plant.with_params(**changes), self.controller)

    def __repr__(self) -> str:
        return f"ControlledModel({self.plant!r}, {self.controller!r})"

    @property
    def default_x0(self) -> np.ndarray:
        return np.concatenate([self.plant.default_x0, self._xi0])

    @property
    def default_u(self):
        """The controller's output, fed back: ``u(t, z) = output(t, x, xi)``."""
        output, n = self.controller.output, self._n
        return lambda t, z: output(t, z[:n], z[n:])

    def x0(self, x0: Any = None) -> np.ndarray:
        """The augmented initial state: `x0` of the plant (xi appended) or of both."""
        from .._validation import check_y0

        if x0 is None:
            return self.default_x0
        z0 = check_y0(x0)
        if z0.size == self._n:
            return np.concatenate([z0, self._xi0])
        if z0.size != self.n_states:
            raise ValueError(_("x0 must have {n} values ({states}) or {n_all} (and {extra}), "
                               "got {got}")
                             .format(n=self._n, states=", ".join(self.plant.state_names),
                                     n_all=self.n_states,
                                     extra=", ".join(self.state_names[self._n:]), got=z0.size))
        return z0

    def rhs(self, t, z, u):
        """``[plant.rhs(t, x, u); controller.derivative(t, x, xi)]``."""
        z = np.asarray(z, dtype=float)
        x, xi = z[:self._n], z[self._n:]
        return np.concatenate([np.asarray(self.plant.rhs(t, x, u), dtype=float).reshape(-1),
                               np.asarray(self.controller.derivative(t, x, xi), dtype=float).reshape(-1)])

    @property
    def has_energy(self) -> bool:
        return self.plant.has_energy

    def energy(self, z):
        """The plant's energy (J) of the plant part of `z`."""
        return self.plant.energy(np.asarray(z, dtype=float)[..., :self._n])

    @property
    def geometry(self):
        draw = getattr(self.plant, "geometry", None)
        if draw is None:
            # hasattr(model, "geometry") is False, as for the plant
            raise AttributeError("geometry")  # i18n: not translated (the attribute's name)
        n = self._n
        return lambda z: draw(np.asarray(z, dtype=float)[..., :n])


def simulate_controlled(model, tspan, x0, u, **simulate_args):
    """`dynalab.simulate` with a controller of `dynalab.control` as ``u``.

    Parameters
    ----------
    model : Model
    tspan, x0
        As in `dynalab.simulate`; with a controller with states, `x0` is the
        plant's (the controller's `initial_state` is appended) or the whole
        augmented state.
    u : DynamicController, Switched or Sampled
    **simulate_args
        ``solver``, ``options``, ``h``, ``check``, ... of `dynalab.simulate`.
        `Switched` and `Sampled` loops run ode45 segments: they take only
        ``options``.

    Returns
    -------
    SimulationResult
        States: the plant's, then the controller's; ``u`` the input history.
        For `Switched` / `Sampled`: a `ClosedLoopSimulation`.
    """
    from ..simulate import simulate

    if is_dynamic(u):
        cm = ControlledModel(model, u)
        return simulate(cm, tspan, cm.x0(x0), None, **simulate_args)
    from .closed_loop import simulate_closed_loop

    solver = simulate_args.pop("solver", "ode45")
    options = simulate_args.pop("options", None)
    if not (isinstance(solver, str) and solver.lower() == "ode45"):
        raise ValueError(_("u: a {kind} controller runs ode45 segments (simulate_closed_loop); "
                           "solver={solver!r} is not available with it")
                         .format(kind=type(u).__name__, solver=solver))
    extra = [k for k, v in simulate_args.items() if v is not None and v is not False]
    if extra:
        raise ValueError(_("u: a {kind} controller runs ode45 segments (simulate_closed_loop); "
                           "it takes options=odeset(...) but not {option}=")
                         .format(kind=type(u).__name__, option=extra[0]))
    return simulate_closed_loop(model, tspan, x0, u, options=options)
