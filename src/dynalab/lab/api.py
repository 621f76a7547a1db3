"""The lab's JSON API: the model catalog and the checks of a run request.

A request body becomes a `Request` (model, parameters, x0, input, span, solver,
options, control, check, points), each value checked with the messages the
command line gives (``x0: needs 4 values (th0, th1, dth0, dth1), got 3``).
An `ApiError` carries the message, the field it names and the HTTP status.
Nothing the client sends is executed: input expressions go through
`dynalab.expressions.compile_input`; a model is chosen by name from the
`Catalog` (built-in models and the model files listed at start from
``--models DIR``), never by a path.

The same `parse_request` runs in the server (an answer 422 at once) and in the
worker that runs it (`dynalab.lab.jobs`), so both see the same values.
"""

from __future__ import annotations

import json
import math
import os
import threading
from dataclasses import dataclass, field
from typing import Any

from ..solvers.step_control import ABSTOL_DEFAULT, RELTOL_DEFAULT
from ..i18n import _, N_, ngettext


__all__ = ["ApiError", "Catalog", "Request", "parse_json", "parse_request",
           "ALLOWED_OPTIONS", "SOLVERS", "MAX_POINTS", "MAX_BODY"]

#: Largest request body (bytes).
MAX_BODY = 64 * 1024
#: Frames resampled from the dense output: default, smallest, largest.
DEFAULT_POINTS, MIN_POINTS, MAX_POINTS = 400, 2, 5000
#: Solvers of the lab (adaptive, with dense output).
SOLVERS = ("ode45", "ode23")
#: Options a client may set; MaxSteps/MaxRows are the server's budget.
ALLOWED_OPTIONS = ("RelTol", "AbsTol", "MaxStep", "InitialStep", "Refine")
KEYS = ("model", "params", "x0", "u", "tspan", "solver", "options", "control", "check", "points")
CONTROL_KEYS = ("name", "umax", "Ts", "track")
DEFAULT_TSPAN = (0.0, 10.0)


class ApiError(ValueError):
    """A bad request: one line, the field it names (or None), the HTTP status."""

    def __init__(self, message: str, field: str | None = None, status: int = 422,
                 budget: str | None = None):
        super().__init__(message)
        self.field, self.status, self.budget = field, status, budget

    def __reduce__(self):  # crosses the worker's pipe with its field and status
        return (ApiError, (str(self), self.field, self.status, self.budget))

    def body(self) -> dict:
        out = {"error": str(self), "field": self.field}
        if self.budget is not None:
            out["budget"] = self.budget
        return out


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def field_error(name: str, exc: BaseException) -> "ApiError":
    """``name: message`` of ``exc`` (already in the user's language), naming the field."""
    return ApiError(f"{name}: {_one_line(exc)}", field=name)


def parse_json(raw: bytes) -> dict:
    """The body as a JSON object (400 if it is not one; NaN and Infinity refused)."""
    def no_constant(name):
        raise ValueError(_("{name} is not JSON (send null)").format(name=name))

    try:
        data = json.loads(raw.decode("utf-8"), parse_constant=no_constant)
    except UnicodeDecodeError:
        raise ApiError(_("the body is not UTF-8 text"), status=400) from None
    except (ValueError, RecursionError) as exc:
        raise ApiError(_("malformed JSON: {why}").format(why=_one_line(exc)), status=400) from None
    if not isinstance(data, dict):
        raise ApiError(_("the body must be a JSON object, got {got}")
                       .format(got=type(data).__name__), status=400)
    return data


@dataclass(frozen=True)
class Entry:
    """A model of the catalog: built-in (`name`) or a model file (`path`, server-side)."""

    name: str
    kind: str  # "builtin" or "file"
    path: str | None = None

    def make(self, **params):
        from ..models import get_model

        return get_model(self.name if self.kind == "builtin" else self.path, **params)


@dataclass
class Catalog:
    """The models a lab offers, by name; file models from a folder listed once."""

    entries: dict = field(default_factory=dict)
    skipped: list = field(default_factory=list)  # (file, why) of files not offered
    _models: dict = field(default_factory=dict, repr=False)
    _latex: dict = field(default_factory=dict, repr=False)
    _text: dict = field(default_factory=dict, repr=False)
    _sympy_lock: Any = field(default_factory=threading.Lock, repr=False)

    @classmethod
    def build(cls, models_dir: str | os.PathLike | None = None) -> "Catalog":
        from ..models.registry import MODELS

        cat = cls({name: Entry(name, "builtin") for name in MODELS})
        if models_dir is None:
            return cat
        folder = os.fspath(models_dir)
        if not os.path.isdir(folder):
            raise ValueError(_("--models: {folder!r} is not a folder").format(folder=folder))
        for file in sorted(os.listdir(folder)):
            path = os.path.abspath(os.path.join(folder, file))
            if not file.lower().endswith(".toml") or not os.path.isfile(path):
                continue
            name = file[:-5]
            if name in cat.entries or not name.replace("_", "").replace("-", "").isalnum() \
                    or not name.isascii():
                cat.skipped.append((file, _("name {name!r} is taken or not a plain name")
                                    .format(name=name)))
                continue
            entry = Entry(name, "file", path)
            try:
                cat._models[name] = entry.make()
            except (ValueError, TypeError, OSError) as exc:
                cat.skipped.append((file, _one_line(exc)))
                continue
            cat.entries[name] = entry
        return cat

    def entry(self, name: Any, field_name: str = "model", status: int = 422) -> Entry:
        if not isinstance(name, str) or name not in self.entries:
            shown = name if isinstance(name, str) else json.dumps(name)[:40]
            raise ApiError(_("unknown model {name!r}").format(name=shown), field=field_name,
                           status=status)
        return self.entries[name]

    def model(self, name: str):
        """The model with its default parameters (made once)."""
        if name not in self._models:
            self._models[name] = self.entries[name].make()
        return self._models[name]

    def equations_latex(self, name: str) -> list | None:
        """The model's equations as LaTeX (`dynalab.symbolic.equations_latex`), made once.

        None without sympy (the page then shows the plain text): the equations depend on
        the model's options, not on its parameter values, so once per catalog entry is enough.
        """
        with self._sympy_lock:  # (one sympy derivation at a time: many pages open at once)
            if name not in self._latex:
                try:
                    from ..symbolic import equations_latex
                except ImportError:
                    self._latex[name] = None
                else:
                    self._latex[name] = equations_latex(self.model(name))
            return self._latex[name]

    def prepare_equations(self) -> None:
        """Derive every entry's equations now (the server's start-up thread), so that no
        page waits for sympy; an entry that fails is left to its request, which says why."""
        for name in list(self.entries):
            try:
                self.equations_latex(name)
                self.equations_text(name)
            except Exception:  # (its describe request reports it)
                pass

    def equations_text(self, name: str) -> str:
        """The page's plain-text equations: derived ones (made once), then the model's notes
        in the current language (as `dynalab.symbolic.equations_paragraphs` orders them).

        Without sympy, the model's own text (its notes).
        """
        with self._sympy_lock:
            if name not in self._text:
                try:
                    from ..symbolic import equations_text
                except ImportError:
                    rows = []
                else:
                    rows = equations_text(self.model(name)) or []
                self._text[name] = list(rows)
            rows = self._text[name]
        notes = (self.model(name).notes() or "").strip().split("\n\n")
        paragraphs = [*rows, *(" ".join(p.split()) for p in notes if p.strip())]
        return "\n\n".join(paragraphs)


@dataclass(frozen=True)
class Request:
    """A checked run request (see the module docstring)."""

    entry: Entry
    model: Any
    params: dict
    x0: Any
    u: Any  # None, a list of numbers, or an expression text
    u_law: Any  # what simulate gets: None, an array or a u(t, x) function
    tspan: tuple
    solver: str
    options: dict
    control: dict | None
    check: bool
    points: int


def _number(value, name, positive=False) -> float:
    """A finite JSON number; the error names the top-level field (``params`` of ``params.m1``)."""
    top = name.split(".")[0]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ApiError(_("{name}: expected a finite number, got {got}")
                       .format(name=name, got=json.dumps(value)[:40]), field=top)
    if positive and not value > 0:
        raise ApiError(_("{name}: expected a number > 0, got {got!r}").format(name=name, got=value),
                       field=top)
    return float(value)


def _numbers(values, name) -> list[float]:
    if not isinstance(values, list):
        raise ApiError(_("{name}: expected a list of numbers, got {got}")
                       .format(name=name, got=type(values).__name__), field=name)
    return [_number(v, name) for v in values]


def _params(data, catalog, entry):
    params = data.get("params") or {}
    if not isinstance(params, dict):
        raise ApiError(_("params: expected an object of parameter values"), field="params")
    clean = {}
    for key, value in params.items():
        clean[key] = _number(value, f"params.{key}")
    base = catalog.model(entry.name)
    known = [p.name for p in base.parameters]
    for key in clean:
        if key not in known:
            raise ApiError(_("params: {model} has no parameter {name!r}; valid: {valid}")
                           .format(model=entry.name, name=key, valid=", ".join(known)),
                           field="params")
    try:
        model = base.with_params(**clean) if clean else base
    except (TypeError, ValueError) as exc:
        raise field_error("params", exc) from None
    return clean, model


def _state(data, model):
    if data.get("x0") is None:
        return None
    x0 = _numbers(data["x0"], "x0")
    if len(x0) != model.n_states:
        n = model.n_states
        raise ApiError(ngettext("x0: needs {n} value ({names}), got {got}",
                                "x0: needs {n} values ({names}), got {got}", n)
                       .format(n=n, names=", ".join(model.state_names), got=len(x0)), field="x0")
    return x0


def _input(data, model):
    """``(u as sent, what simulate gets)``."""
    import numpy as np

    u = data.get("u")
    if u is None:
        return None, None
    if isinstance(u, list):
        values = _numbers(u, "u")
        if len(values) != model.n_inputs:
            n = model.n_inputs
            raise ApiError(ngettext("u: needs {n} value ({names}), got {got}",
                                    "u: needs {n} values ({names}), got {got}", n)
                           .format(n=n, names=", ".join(model.input_names), got=len(values)),
                           field="u")
        return values, np.array(values)
    if not isinstance(u, str):
        raise ApiError(_("u: expected a list of numbers, an expression text or null"), field="u")
    from ..expressions import compile_input

    try:
        law = compile_input(u, model.input_names, model.state_names, label="u")
    except (ValueError, TypeError, RecursionError) as exc:
        raise ApiError(_one_line(exc), field="u") from None

    def feedback(t, x):  # two parameters: simulate passes the state
        return law(t, x)
    return u, feedback


def _span(data):
    if data.get("tspan") is None:
        return DEFAULT_TSPAN
    tspan = _numbers(data["tspan"], "tspan")
    if len(tspan) != 2 or not tspan[1] > tspan[0]:
        raise ApiError(_("tspan: expected [t0, tf] with tf > t0 (s), got {got!r}")
                       .format(got=data["tspan"]), field="tspan")
    return tuple(tspan)


def _options(data):
    from ..options import odeset

    options = data.get("options") or {}
    if not isinstance(options, dict):
        raise ApiError(_("options: expected an object such as {example}")
                       .format(example='{"RelTol": 1e-3}'), field="options")
    clean = {}
    for key, value in options.items():
        if key not in ALLOWED_OPTIONS:
            text = (_("options: {name!r} cannot be set here (the server's budget sets it); "
                      "allowed: {allowed}") if key.lower() in ("maxsteps", "maxrows") else
                    _("options: {name!r} cannot be set here; allowed: {allowed}"))
            raise ApiError(text.format(name=key, allowed=", ".join(ALLOWED_OPTIONS)),
                           field="options")
        if value is not None:
            clean[key] = (_number(value, f"options.{key}") if key != "Refine" else value)
    try:
        odeset(**clean)  # Octave's checks and messages
    except (TypeError, ValueError) as exc:
        raise field_error("options", exc) from None
    return clean


def _control(data, entry, u, solver, check):
    from ..control.scenarios import SCENARIOS

    ctrl = data.get("control")
    if ctrl is None:
        return None
    if not isinstance(ctrl, dict):
        raise ApiError(_("control: expected an object such as {example} or null")
                       .format(example='{"name": "lqr"}'), field="control")
    for key in ctrl:
        if key not in CONTROL_KEYS:
            raise ApiError(_("control: unknown key {key!r}; allowed: {allowed}")
                           .format(key=key, allowed=", ".join(CONTROL_KEYS)), field="control")
    if entry.kind != "builtin" or entry.name not in SCENARIOS:
        raise ApiError(_("control: no ready scenario for {model!r}; scenarios exist for "
                         "{models}").format(model=entry.name, models=", ".join(SCENARIOS)),
                       field="control")
    refused = ((u is not None, "u", N_("the controller computes the input")),
               (solver != "ode45", "solver", N_("closed loops run on ode45, segment by segment")),
               (check, "check", N_("a closed loop is not rerun tighter")))
    for bad, name, why in refused:
        if bad:
            raise ApiError(_("{name} cannot be used with control ({why}); remove it")
                           .format(name=name, why=_(why)), field=name)
    name = ctrl.get("name")
    if name not in SCENARIOS[entry.name]:
        raise ApiError(_("control: unknown control {name!r} for {model}; choose from {choices}")
                       .format(name=name, model=entry.name,
                               choices=", ".join(SCENARIOS[entry.name])), field="control")
    clean = {"name": name, "track": ctrl.get("track")}
    for key in ("umax", "Ts"):
        value = ctrl.get(key)
        clean[key] = None if value is None else _number(value, f"control.{key}", positive=True)
    if clean["track"] is not None and not isinstance(clean["track"], str):
        raise ApiError(_("control.track: expected a name such as {example}")
                       .format(example='"pick-place"'), field="control")
    return clean


def parse_request(data: dict, catalog: Catalog) -> Request:
    """Check a run request; raise `ApiError` naming the first bad field."""
    for key in data:
        if key not in KEYS:
            raise ApiError(_("unknown key {key!r}; allowed: {allowed}")
                           .format(key=key, allowed=", ".join(KEYS)), field=str(key)[:40])
    if "model" not in data:
        raise ApiError(_("model: missing (a name from GET /api/models)"), field="model")
    entry = catalog.entry(data["model"])
    params, model = _params(data, catalog, entry)
    x0 = _state(data, model)
    u, u_law = _input(data, model)
    tspan = _span(data)
    solver = data.get("solver") or "ode45"
    if solver not in SOLVERS:
        raise ApiError(_("solver: expected one of {choices}, got {got!r}")
                       .format(choices=", ".join(SOLVERS), got=solver), field="solver")
    options = _options(data)
    check = data.get("check", False)
    if not isinstance(check, bool):
        raise ApiError(_("check: expected true or false, got {got!r}").format(got=check),
                       field="check")
    points = data.get("points", DEFAULT_POINTS)
    if isinstance(points, bool) or not isinstance(points, int) \
            or not MIN_POINTS <= points <= MAX_POINTS:
        raise ApiError(_("points: expected an integer from {low} to {high}, got {got!r}")
                       .format(low=MIN_POINTS, high=MAX_POINTS, got=points), field="points")
    control = _control(data, entry, u, solver, check)
    if control is not None and data.get("tspan") is None:
        tspan = None  # the scenario's own span
    return Request(entry, model, params, x0, u, u_law, tspan, solver, options, control, check,
                   points)


# -- the catalog's answers -------------------------------------------------------------


def _controls(entry) -> list[dict]:
    from ..control.scenarios import SCENARIOS, SWING_UP_UMAX, TRACKS, scenario

    if entry.kind != "builtin" or entry.name not in SCENARIOS:
        return []
    out = []
    for name in SCENARIOS[entry.name]:
        scn = scenario(entry.name, name)
        out.append({"name": name, "description": _(scn.description),
                    "tracks": list(TRACKS) if entry.name == "scara" else [],
                    "umax": SWING_UP_UMAX if name == "swing-up" else None,
                    "tspan": [float(v) for v in scn.tspan]})
    return out


def list_entry(catalog: Catalog, name: str) -> dict:
    """One row of ``GET /api/models``."""
    from ..control.scenarios import SCENARIOS

    entry, model = catalog.entries[name], catalog.model(name)
    controls = list(SCENARIOS.get(name, ())) if entry.kind == "builtin" else []
    return {"name": name, "title": model.describe(), "kind": entry.kind,
            "n_states": model.n_states, "has_geometry": callable(getattr(model, "geometry", None)),
            "controls": controls}


def describe(catalog: Catalog, name: str) -> dict:
    """``GET /api/models/{name}``."""
    import numpy as np

    from ..signals import as_input

    entry = catalog.entry(name, "name", status=404)
    model = catalog.model(entry.name)
    x0 = np.asarray(model.default_x0, dtype=float)
    u0 = (np.ravel(as_input(model.default_u, model.n_inputs)(0.0, x0)) if model.n_inputs
          else [])
    return {
        "name": entry.name, "title": model.describe(),
        "description": model.describe(),
        "states": [{"name": n, "unit": u, "x0": float(v)}
                   for n, u, v in zip(model.state_names, model.state_units, x0)],
        "inputs": [{"name": n, "unit": u, "u0": float(v)}
                   for n, u, v in zip(model.input_names, model.input_units, u0)],
        "parameters": [{"name": p.name, "value": float(model.params[p.name]), "unit": p.unit,
                        "description": p.describe()} for p in model.parameters],
        "equations": catalog.equations_text(entry.name),
        "equations_latex": catalog.equations_latex(entry.name),
        "controls": _controls(entry),
        "defaults": {"tspan": list(DEFAULT_TSPAN), "solver": "ode45",
                     "RelTol": RELTOL_DEFAULT, "AbsTol": ABSTOL_DEFAULT},
    }
