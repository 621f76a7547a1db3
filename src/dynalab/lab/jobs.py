"""What a lab worker process runs: a simulation or an export, under the budget.

`simulate_job` and `export_job` take a plain dict (the request body, the
catalog's entries and the budget) so that they cross the worker's pipe; they
check the body again with `dynalab.lab.api.parse_request`, run it through
`dynalab.simulate` (open loop) or `dynalab.control.scenario` (``control``),
and return JSON-ready values (NaN and infinities as None) or a file's bytes.
Files are made in a private temporary folder of the worker and read back:
nothing the client sends names a path. A job runs in the request's language
(``job["lang"]``, `dynalab.i18n.language`): its messages, the check's verdict, the figure.
"""

from __future__ import annotations

import io
import os
import tempfile
import time
import zipfile

import numpy as np

from ..i18n import _, N_, language
from .api import ApiError, Catalog, Entry, field_error, parse_request


__all__ = ["simulate_job", "export_job", "EXPORTS"]

#: Export formats: (file suffix, media type).
EXPORTS = {"csv": (".csv", "text/csv; charset=utf-8"), "mat": (".mat", "application/x-matlab-data"),
           "png": (".png", "image/png"), "m": ("_octave.zip", "application/zip")}
_catalogs: dict = {}
#: The budgets a solver's message may name (`_budget_error`), as the messages say them.
BUDGET_NAMES = {"steps": N_("steps"), "rows": N_("rows")}


def _catalog(entries) -> Catalog:
    """The worker's catalog of these entries (models made once per worker)."""
    key = tuple(sorted(entries.items()))
    if key not in _catalogs:
        _catalogs[key] = Catalog({name: Entry(name, kind, path)
                                  for name, (kind, path) in entries.items()})
    return _catalogs[key]


def _clean(values):
    """Nested lists of floats, None where not finite (JSON has no NaN)."""
    a = np.asarray(values, dtype=float)
    return np.where(np.isfinite(a), a, None).tolist()


def _budget_error(text: str):
    """The budget kind named by a solver's refusal or stop message, or None."""
    if "MaxSteps" in text:
        return "steps"
    if "MaxRows" in text:
        return "rows"
    return None


def _options(req, budget, with_budget=True):
    from ..options import odeset

    extra = ({"MaxSteps": int(budget["max_steps"]), "MaxRows": int(budget["max_rows"])}
             if with_budget else {})
    return odeset(**req.options, **extra)


def _scenario(req):
    from ..control.scenarios import scenario

    c = req.control
    try:
        return scenario(req.entry.name, c["name"], track=c["track"], umax=c["umax"], Ts=c["Ts"],
                        x0=req.x0, params=req.params or None, tspan=req.tspan)
    except (TypeError, ValueError) as exc:
        raise field_error("control", exc) from None


def _run(req, budget):
    """``(result, scenario or None, elapsed s)``; budget stops as `ApiError` with ``budget``."""
    from ..simulate import simulate

    options = _options(req, budget)
    scn = _scenario(req) if req.control is not None else None
    start = time.perf_counter()
    try:
        if scn is not None:
            res = scn.run(options)
        else:
            res = simulate(req.model, req.tspan, x0=req.x0, u=req.u_law, solver=req.solver,
                           options=options, check=req.check)
    except (ArithmeticError, ValueError, TypeError) as exc:
        text = " ".join(str(exc).split())
        kind = _budget_error(text)
        if kind is not None:
            raise ApiError(_("stopped before the start: the server's {kind} budget: {why}")
                           .format(kind=_(BUDGET_NAMES[kind]), why=text),
                           budget=kind) from None
        if isinstance(exc, ArithmeticError) or text.startswith("math "):
            text = (_("the model's equations cannot be evaluated ({why}); check x0, u and "
                      "params").format(why=text))
        raise ApiError(text, None) from None
    elapsed = time.perf_counter() - start
    if not res.success:
        kind = _budget_error(res.message)
        if kind is not None:
            raise ApiError(_("the run was stopped: the server's {kind} budget: {why}")
                           .format(kind=_(BUDGET_NAMES[kind]), why=res.message),
                           budget=kind)
    return res, scn, elapsed


def _inputs_at(req, res, scn, t, x):
    """The input at the frames: evaluated for an open loop, interpolated for a closed one."""
    from ..signals import as_input

    model = res.model
    if not model.n_inputs:
        return np.empty((len(t), 0))
    if scn is not None:
        return np.column_stack([np.interp(t, res.t, res.u[:, j]) for j in range(model.n_inputs)])
    law = as_input(model.default_u if req.u_law is None else req.u_law, model.n_inputs)
    return np.array([np.ravel(law(ti, xi)) for ti, xi in zip(t, x)], dtype=float)


def _geometry(model, x):
    draw = getattr(model, "geometry", None)
    if not callable(draw):
        return None
    geo = draw(x)
    return {"dim": geo.dim, "view": None if geo.view is None else list(geo.view),
            "points": {k: _clean(v) for k, v in geo.points.items()},
            "links": [list(link) for link in geo.links], "joints": list(geo.joints),
            "trace": geo.trace, "limits": None if geo.limits is None else _clean(geo.limits),
            "labels": list(geo.labels[:geo.dim])}


def _check(res):
    check = getattr(res, "check", None)
    if check is None:
        return None
    verdict = ("cannot check" if not check.checked else
               "converged" if check.converged else "not converged")
    return {"verdict": verdict, "text": check.verdict()}


def simulate_job(job: dict) -> dict:
    """``POST /api/simulate``: the frames, stats, check, switches, reference and geometry."""
    with language(job.get("lang")):
        return _simulate(job)


def _simulate(job: dict) -> dict:
    from ..control.scenarios import reference_rows

    req = parse_request(job["data"], _catalog(job["entries"]))
    res, scn, elapsed = _run(req, job["budget"])
    model = res.model
    t = np.linspace(res.t[0], res.t[-1], req.points)
    t[-1] = res.t[-1]
    x = np.asarray(res(t), dtype=float).reshape(len(t), -1)
    reference = None
    if scn is not None and scn.reference is not None:
        reference = _clean(reference_rows(scn.reference, t, model.n_states))
    elif scn is not None and scn.target is not None:
        reference = _clean(np.repeat(np.asarray(scn.target, dtype=float)[None, :], len(t), 0))
    return {
        "model": req.entry.name, "t": _clean(t), "x": _clean(x),
        "u": _clean(_inputs_at(req, res, scn, t, x)),
        "state_names": list(model.state_names), "state_units": list(model.state_units),
        "input_names": list(model.input_names), "input_units": list(model.input_units),
        "stats": {"nsteps": int(res.stats.nsteps), "nfailed": int(res.stats.nfailed),
                  "nfevals": int(res.stats.nfevals), "elapsed_s": elapsed},
        "success": bool(res.success), "message": res.message or "",
        "check": _check(res),
        "switches": [[float(s[0]), str(s[1]), str(s[2])] for s in getattr(res, "switches", ())],
        "reference": reference, "geometry": _geometry(model, x),
    }


def _stem(req) -> str:
    name = req.entry.name if req.control is None else \
        f"{req.entry.name}_{req.control['name'].replace('-', '_')}"
    safe = "".join(c if c.isascii() and (c.isalnum() or c in "_-") else "_" for c in name)
    return safe[:64] or "model"


def _octave_files(req, folder, stem) -> None:
    from ..export_m import export_m

    options = _options(req, None, with_budget=False) if req.options else None
    if req.control is not None:
        from ..export_control import export_closed_loop

        scn = _scenario(req)
        export_closed_loop(scn.model, scn.controller, scn.tspan, scn.x0, folder,
                           options=options, name=stem)
    else:
        u = req.u if isinstance(req.u, str) or req.u is None else np.array(req.u)
        export_m(req.model, folder, tspan=req.tspan, x0=req.x0, u=u, options=options,
                 solver=req.solver)


def _zip(folder) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        for name in sorted(os.listdir(folder)):
            archive.write(os.path.join(folder, name), name)
    return buffer.getvalue()


def export_job(job: dict) -> tuple[str, str, bytes]:
    """``POST /api/export/{fmt}``: ``(file name, media type, bytes)``."""
    with language(job.get("lang")):
        return _export(job)


def _export(job: dict) -> tuple[str, str, bytes]:
    from ..cli_control import plot_extras, write_csv
    from ..export_m import ExportError

    fmt = job["fmt"]
    req = parse_request(job["data"], _catalog(job["entries"]))
    suffix, media = EXPORTS[fmt]
    stem = _stem(req)
    with tempfile.TemporaryDirectory(prefix="dynalab-lab-") as folder:
        path = os.path.join(folder, stem + suffix)
        if fmt == "m":
            try:
                _octave_files(req, folder, stem)
            except ExportError as exc:
                raise ApiError(" ".join(str(exc).split()), None) from None
            return stem + suffix, media, _zip(folder)
        res, scn, _elapsed = _run(req, job["budget"])
        if fmt == "csv":
            if scn is None:
                res.to_csv(path)
            else:
                write_csv(path, *scn.columns(res))
        elif fmt == "mat":
            res.to_mat(path)
        else:
            res.plot(path, **({} if scn is None else plot_extras(scn, res)))
        with open(path, "rb") as handle:
            return stem + suffix, media, handle.read()
