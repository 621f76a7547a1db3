"""The lab's web application (Starlette): the page, its static files and the JSON API.

``create_app()`` gives an ASGI app; ``dynalab serve`` runs it with uvicorn.
Routes (see the README's "Browser lab" section and `dynalab.lab.api`):

=====================  =================================================================
``GET /``              the page (``static/index.html``)
``GET /static/...``    the page's files (Starlette's `StaticFiles`: no path outside it)
``GET /api/i18n``      the languages and the server's: ``{"languages", "default"}``
``GET /api/i18n/L``    the page's texts in language ``L`` (`dynalab.lab.page_texts`)
``GET /api/models``    the catalog
``GET /api/models/X``  one model: states, inputs, parameters with units, equations, controls
``POST /api/simulate`` a run: frames of the dense output, stats, check, geometry
``POST /api/export/F`` the run as a file: ``csv``, ``mat``, ``png``, ``m`` (zip of .m files)
=====================  =================================================================

Errors are JSON ``{"error": one line, "field": name or null}``: 400 malformed
JSON, 404 unknown model or path, 413 body over 64 KiB, 422 a bad value or a run
over its budget (with ``"budget": "time" | "steps" | "rows"``), 503 busy. Messages,
model and parameter descriptions and notes are in the request's language
(`dynalab.lab.language`: ``?lang=``, else ``Accept-Language``, else the server's). Runs
go to a `WorkerPool` of processes (`dynalab.lab.budget`), never the event loop.
Works with Starlette 0.26 (Debian 12) to 1.x.
"""

from __future__ import annotations

import contextlib
import os
import threading

from ..i18n import _, LANGUAGES, check_language, current_language, language
from .api import MAX_BODY, ApiError, Catalog, describe, list_entry, parse_json, parse_request
from .budget import Budget, BudgetExceeded, ServerBusy, WorkerError, WorkerPool
from .language import request_language


__all__ = ["create_app", "STATIC_DIR"]

STATIC_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "static")
_HEADERS = {"X-Content-Type-Options": "nosniff", "Cache-Control": "no-store"}


def _error(exc: ApiError):
    from starlette.responses import JSONResponse

    return JSONResponse(exc.body(), status_code=exc.status, headers=_HEADERS)


def _too_large() -> ApiError:
    return ApiError(_("the request body is over {size} KiB").format(size=MAX_BODY // 1024),
                    status=413)


async def _body(request) -> dict:
    """The request's JSON object, read at most `MAX_BODY` bytes far (413 beyond)."""
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > MAX_BODY:
        raise _too_large()
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > MAX_BODY:
            raise _too_large()
        chunks.append(chunk)
    return parse_json(b"".join(chunks))


def _job(request, data: dict, **extra) -> dict:
    catalog: Catalog = request.app.state.catalog
    parse_request(data, catalog)  # a bad value is answered here, without a worker
    budget: Budget = request.app.state.budget
    return {"data": data, "entries": {n: (e.kind, e.path) for n, e in catalog.entries.items()},
            "budget": {"max_steps": budget.max_steps, "max_rows": budget.max_rows},
            "lang": current_language(), **extra}


async def _in_pool(request, function, job):
    pool: WorkerPool = request.app.state.pool
    try:
        return await pool.run(function, job)
    except BudgetExceeded as exc:
        raise ApiError(str(exc), None, 422, budget=exc.kind) from None
    except ServerBusy as exc:
        raise ApiError(str(exc), None, 503) from None
    except WorkerError as exc:
        raise ApiError(str(exc), None, 500) from None
    except ApiError:
        raise
    except Exception as exc:  # a bug: still one line for the page, as the CLI does
        text = " ".join(str(exc).split())
        raise ApiError(_("internal error: {kind}: {text} (please report)")
                       .format(kind=type(exc).__name__, text=text), None, 500) from None


def _language(request) -> str:
    """The request's language (`dynalab.lab.language`); a bad ``?lang=`` is a 400."""
    default = request.app.state.lang
    with language(default):  # the refusal in the server's language
        try:
            return request_language(request.query_params.get("lang"),
                                    request.headers.get("accept-language"), default)
        except ValueError as exc:
            raise ApiError(str(exc), field="lang", status=400) from None


def _handled(endpoint):
    """Run the request in its language; answer an `ApiError` (from this process or a worker)
    as its JSON body."""
    async def wrapper(request):
        try:
            lang = _language(request)
        except ApiError as exc:
            return _error(exc)
        request.state.server_language = request.app.state.lang or current_language()
        with language(lang):
            try:
                return await endpoint(request)
            except ApiError as exc:
                return _error(exc)
    wrapper.__name__ = endpoint.__name__
    return wrapper


def _in_language(lang, function, *args):
    """``function(*args)`` in ``lang`` (a thread of the pool does not share the request's
    context)."""
    with language(lang):
        return function(*args)


@_handled
async def languages(request):
    from starlette.responses import JSONResponse

    # the server's own (the page chooses: the user's, else the browser's, else this one)
    return JSONResponse({"languages": list(LANGUAGES), "default": request.state.server_language},
                        headers=_HEADERS)


@_handled
async def page_texts(request):
    from starlette.responses import JSONResponse

    from .page_texts import page_texts as texts

    asked = request.path_params["lang"]
    try:
        lang = check_language(asked, "lang")
    except ValueError:
        raise ApiError(_("no page texts in the language {got!r}; choose from {choices}")
                       .format(got=asked[:20], choices=", ".join(LANGUAGES)), field="lang",
                       status=404) from None
    return JSONResponse(texts(lang), headers=_HEADERS)


@_handled
async def models(request):
    from starlette.responses import JSONResponse

    catalog = request.app.state.catalog
    return JSONResponse({"models": [list_entry(catalog, n) for n in catalog.entries]},
                        headers=_HEADERS)


@_handled
async def model(request):
    from starlette.concurrency import run_in_threadpool
    from starlette.responses import JSONResponse

    name = request.path_params["name"]
    info = await run_in_threadpool(_in_language, current_language(), describe,
                                   request.app.state.catalog, name)
    return JSONResponse(info, headers=_HEADERS)


@_handled
async def simulate(request):
    from starlette.responses import JSONResponse

    from .jobs import simulate_job

    job = _job(request, await _body(request))
    return JSONResponse(await _in_pool(request, simulate_job, job), headers=_HEADERS)


@_handled
async def export(request):
    from starlette.responses import Response

    from .jobs import EXPORTS, export_job

    fmt = request.path_params["fmt"]
    if fmt not in EXPORTS:
        raise ApiError(_("unknown export format {fmt!r}; choose from {choices}")
                       .format(fmt=fmt[:20], choices=", ".join(EXPORTS)), field="fmt",
                       status=404)
    job = _job(request, await _body(request), fmt=fmt)
    name, media, data = await _in_pool(request, export_job, job)
    headers = {**_HEADERS, "Content-Disposition": f'attachment; filename="{name}"'}
    return Response(data, media_type=media, headers=headers)


async def index(request):
    from starlette.responses import FileResponse

    return FileResponse(os.path.join(STATIC_DIR, "index.html"), headers=_HEADERS)


async def _not_found(request, exc):
    from starlette.responses import JSONResponse, PlainTextResponse

    code = getattr(exc, "status_code", 404)
    try:
        lang = _language(request)
    except ApiError:  # (a bad ?lang= on a page that does not exist: the server's language)
        lang = request.app.state.lang
    with language(lang):
        text = (_("method not allowed") if code == 405 else
                _("no such page: {path}").format(path=request.url.path[:80]))
    if request.url.path.startswith("/api/"):
        return JSONResponse({"error": text, "field": None}, status_code=code, headers=_HEADERS)
    return PlainTextResponse(text, status_code=code)


def create_app(models_dir=None, budget: Budget | None = None, lang: str | None = None):
    """The lab as a Starlette app.

    Parameters
    ----------
    models_dir : str or os.PathLike, optional
        A folder of model files (``*.toml``), listed once now; each is offered
        by its file name without ``.toml``. Files that do not load are left
        out (``app.state.catalog.skipped`` says why).
    budget : Budget, optional
        Limits of every run and of the worker pool (default `Budget()`:
        10 s, 200000 steps, 400000 rows, 2 workers, 64 waiting).
    lang : {"en", "es"}, optional
        The server's language: a request that names none (no ``?lang=``, no
        ``Accept-Language`` dynalab speaks) is answered in it. Default: the language
        current at each request (`dynalab.i18n.current_language`: ``dynalab serve
        --lang``, else the environment).

    Returns
    -------
    starlette.applications.Starlette
    """
    from starlette.applications import Starlette
    from starlette.routing import Mount, Route
    from starlette.staticfiles import StaticFiles

    budget = Budget() if budget is None else budget
    lang = None if lang is None else check_language(lang, "lang")
    catalog = Catalog.build(models_dir)
    pool = WorkerPool(budget)

    @contextlib.asynccontextmanager
    async def lifespan(app):
        pool.start()
        # the equations' LaTeX (sympy, about 1 s a model here) derived behind the first pages
        threading.Thread(target=catalog.prepare_equations, name="dynalab-equations",
                         daemon=True).start()
        try:
            yield
        finally:
            pool.close()

    routes = [
        Route("/", index, methods=["GET"]),
        Route("/api/i18n", languages, methods=["GET"]),
        Route("/api/i18n/{lang}", page_texts, methods=["GET"]),
        Route("/api/models", models, methods=["GET"]),
        Route("/api/models/{name}", model, methods=["GET"]),
        Route("/api/simulate", simulate, methods=["POST"]),
        Route("/api/export/{fmt}", export, methods=["POST"]),
        Mount("/static", StaticFiles(directory=STATIC_DIR), name="static"),
    ]
    app = Starlette(routes=routes, lifespan=lifespan,
                    exception_handlers={404: _not_found, 405: _not_found})
    app.state.catalog, app.state.budget, app.state.pool = catalog, budget, pool
    app.state.lang = lang
    return app
