"""The browser lab (``dynalab serve``): a Starlette app, its JSON API and its worker pool.

Needs the extra ``dynalab[lab]`` (starlette, uvicorn). `create_app` is imported
lazily so that ``import dynalab.lab`` does not import Starlette.
"""

__all__ = ["create_app", "Budget"]


def __getattr__(name):
    if name == "create_app":
        from .app import create_app
        return create_app
    if name == "Budget":
        from .budget import Budget
        return Budget
    raise AttributeError(name)
