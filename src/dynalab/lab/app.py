"""The lab's web application (Starlette): the page, its static files and the JSON API.

``create_app()`` gives an ASGI app; ``dynalab serve`` runs it with uvicorn.
Routes (see the README's "Browser lab" section and `dynalab.lab.api`):

=====================  =================================================================
``GET /``              the page (``static/index.html``)
``GET /static/...``    the page's files (Starlette's `StaticFiles`: no path outside it)
``GET /api/models``    the catalog
``GET /api/models/X``  one model: states, inputs, parameters with units, equations, controls
``POST /api/simulate`` a run: frames of the dense output, stats, check, geometry
``POST /api/export/F`` the run as a file: ``csv``, ``mat``, ``png``, ``m`` (zip of .m files)
=====================  =================================================================

Errors are JSON ``{"error": one line, "field": name or null}``: 400 malformed
JSON, 404 unknown model or path, 413 body over 64 KiB, 422 a bad value or a run
over its budget (with ``"budget": "time" | "steps" | "rows"``), 503 busy. Runs
go to a `WorkerPool` of processes (`dynalab.lab.budget`), never the event loop.
Works with Starlette 0.26 (Debian 12) to 1.x.
"""

from __future__ import annotations

import contextlib
import os
import threading

from .api import MAX_BODY, ApiError, Catalog, describe, list_entry, parse_json, parse_request
from .budget import Budget, BudgetExceeded, ServerBusy, WorkerError, WorkerPool

__all__ = ["create_app", "STATIC_DIR"]

STATIC_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "static")
_HEADERS = {"X-Content-Type-Options": "nosniff", "Cache-Control": "no-store"}


def _error(exc: ApiError):
    from starlette.responses import JSONResponse

    return JSONResponse(exc.body(), status_code=exc.status, headers=_HEADERS)


async def _body(request) -> dict:
    """The request's JSON object, read at most `MAX_BODY` bytes far (413 beyond)."""
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > MAX_BODY:
        raise ApiError(f"the request body is over {MAX_BODY // 1024} KiB", status=413)
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > MAX_BODY:
            raise ApiError(f"the request body is over {MAX_BODY // 1024} KiB", status=413)
        chunks.append(chunk)
    return parse_json(b"".join(chunks))


def _job(request, data: dict, **extra) -> dict:
    catalog: Catalog = request.app.state.catalog
    parse_request(data, catalog)  # a bad value is answered here, without a worker
    budget: Budget = request.app.state.budget
    return {"data": data, "entries": {n: (e.kind, e.path) for n, e in catalog.entries.items()},
            "budget": {"max_steps": budget.max_steps, "max_rows": budget.max_rows}, **extra}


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
        raise ApiError(f"internal error: {type(exc).__name__}: {text} (please report)", None,
                       500) from None


def _handled(endpoint):
    """Answer an `ApiError` (from this process or a worker) as its JSON body."""
    async def wrapper(request):
        try:
            return await endpoint(request)
        except ApiError as exc:
            return _error(exc)
    wrapper.__name__ = endpoint.__name__
    return wrapper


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
    info = await run_in_threadpool(describe, request.app.state.catalog, name)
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
        raise ApiError(f"unknown export format {fmt[:20]!r}; choose from {', '.join(EXPORTS)}",
                       "fmt", 404)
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
    text = "method not allowed" if code == 405 else f"no such page: {request.url.path[:80]}"
    if request.url.path.startswith("/api/"):
        return JSONResponse({"error": text, "field": None}, status_code=code, headers=_HEADERS)
    return PlainTextResponse(text, status_code=code)


def create_app(models_dir=None, budget: Budget | None = None):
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

    Returns
    -------
    starlette.applications.Starlette
    """
    from starlette.applications import Starlette
    from starlette.routing import Mount, Route
    from starlette.staticfiles import StaticFiles

    budget = Budget() if budget is None else budget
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
        Route("/api/models", models, methods=["GET"]),
        Route("/api/models/{name}", model, methods=["GET"]),
        Route("/api/simulate", simulate, methods=["POST"]),
        Route("/api/export/{fmt}", export, methods=["POST"]),
        Mount("/static", StaticFiles(directory=STATIC_DIR), name="static"),
    ]
    app = Starlette(routes=routes, lifespan=lifespan,
                    exception_handlers={404: _not_found, 405: _not_found})
    app.state.catalog, app.state.budget, app.state.pool = catalog, budget, pool
    return app
