"""The language of a lab request: which language the API's messages and texts are in.

The rule, first to last:

1. the query parameter ``lang`` (``?lang=es``; ``es-MX`` is ``es``); a language dynalab
   does not speak is refused (HTTP 400);
2. the ``Accept-Language`` header: the first language by weight (``q``) that dynalab
   speaks (``es-MX,es;q=0.9,en;q=0.8`` gives ``es``); others are skipped, as HTTP says;
3. the server's language: ``create_app(lang=)``, else `dynalab.i18n.current_language`
   (``dynalab serve --lang``, else the environment: ``LANG=es_MX.UTF-8``).

The page sends ``Accept-Language`` with the language the user chose (or the browser's).
The request then runs inside `dynalab.i18n.language` (a context variable: concurrent
requests keep their own); the jobs carry it to the worker processes.
"""

from __future__ import annotations

from ..i18n import _, LANGUAGES, check_language, current_language


__all__ = ["request_language", "from_accept_language"]


def from_accept_language(header: str | None) -> str | None:
    """The language of an ``Accept-Language`` header that dynalab speaks, or None."""
    if not header:
        return None
    weighted = []
    for position, item in enumerate(header.split(",")[:32]):
        tag, _sep, rest = item.strip().partition(";")
        weight = 1.0
        for param in rest.split(";"):
            key, _eq, value = param.strip().partition("=")
            if key.strip().lower() == "q":
                try:
                    weight = float(value)
                except ValueError:
                    weight = 0.0
        code = tag.strip().replace("_", "-").split("-")[0].lower()
        if code in LANGUAGES and weight > 0:
            weighted.append((-weight, position, code))
    return min(weighted)[2] if weighted else None


def request_language(query: str | None, header: str | None, default: str | None) -> str:
    """The request's language by the module's rule; ValueError for a bad ``?lang=``."""
    if query is not None:
        try:
            return check_language(query, "lang")
        except ValueError:
            raise ValueError(_("lang: no such language {got!r}; choose from {choices}")
                             .format(got=query[:20], choices=", ".join(LANGUAGES))) from None
    found = from_accept_language(header)
    if found is not None:
        return found
    return default if default is not None else current_language()
