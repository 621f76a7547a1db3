"""The language of dynalab's messages: gettext catalogs, English source, Spanish translation.

Every user-facing string is written in English and marked for the catalog::

    from .i18n import _, N_, ngettext

    raise ValueError(_("tspan must have at least 2 elements [t0, tf], got {tspan!r}")
                     .format(tspan=tspan))

* ``_(text)`` translates now (at the raise, the print, the figure label);
* ``N_(text)`` only marks a text defined before a language is known (a model's
  ``description``, a table of labels); the code that shows it calls ``_(text)``;
* ``ngettext(singular, plural, n)`` picks the plural form of the language.

Placeholders are named (``{name}``), so that a translation may reorder them, and filled
with ``str.format`` after the lookup (gettext cannot see inside an f-string).

The language is, first to last: ``--lang`` / ``lang=`` (:func:`language`,
:func:`set_language`), then the environment as GNU gettext reads it (``LANGUAGE``,
``LC_ALL``, ``LC_MESSAGES``, ``LANG``; ``es_MX.UTF-8`` gives ``es``), then English.
Numbers are never localized: dynalab does not call :func:`locale.setlocale`, so CSV,
``.mat`` and ``.m`` files and printed numbers keep the decimal point.

The catalogs are ``locale/<lang>/LC_MESSAGES/dynalab.mo`` beside this file, compiled from
the ``.po`` files at build time (``hatch_build.py``); ``tools/catalog.py`` extracts and
checks them.
"""

from __future__ import annotations

import contextlib
import contextvars
import gettext
import operator
import os
from pathlib import Path

__all__ = ["_", "N_", "ngettext", "LANGUAGES", "language", "set_language", "current_language",
           "check_language", "language_from_environment"]

DOMAIN = "dynalab"
LOCALEDIR = Path(__file__).with_name("locale")
#: The languages dynalab speaks: English (the source) and Spanish (Mexican usage).
LANGUAGES = ("en", "es")
SOURCE_LANGUAGE = "en"

# The language of a `with language(...)` block: a context variable, so that each request
# of the lab's server (and each thread) has its own; None outside such a block.
_chosen: contextvars.ContextVar[str | None] = contextvars.ContextVar("dynalab_language",
                                                                    default=None)
# The program's language (--lang, set_language), for every thread; None: the environment's.
_program_language: str | None = None
_translations: dict[str, gettext.NullTranslations] = {}


def check_language(lang, argname: str = "lang") -> str:
    """Return ``lang`` as one of :data:`LANGUAGES` (``"es_MX"`` -> ``"es"``), or raise.

    Raises
    ------
    ValueError
        One line naming ``argname`` and the choices.
    """
    if isinstance(lang, str):
        code = _language_code(lang)
        if code in LANGUAGES:
            return code
    raise ValueError(_("{arg} must be one of {choices}, got {got!r}")
                     .format(arg=argname, choices=", ".join(LANGUAGES), got=lang))


def _language_code(value: str) -> str:
    """``"es_MX.UTF-8@euro"`` -> ``"es"``; ``"C"``/``"POSIX"`` -> ``"en"``."""
    code = value.strip().split(".")[0].split("@")[0].replace("-", "_").split("_")[0].lower()
    return SOURCE_LANGUAGE if code in ("c", "posix") else code


def language_from_environment(environ=None) -> str:
    """The language the environment asks for, as GNU gettext reads it; English by default.

    ``LANGUAGE`` may list several (``es:en``): the first that dynalab speaks wins.
    """
    environ = os.environ if environ is None else environ
    for variable in ("LANGUAGE", "LC_ALL", "LC_MESSAGES", "LANG"):
        value = environ.get(variable)
        if not value:
            continue
        for item in value.split(":"):
            code = _language_code(item) if item.strip() else ""
            if code in LANGUAGES:
                return code
        return SOURCE_LANGUAGE  # a language dynalab does not speak: English, as gettext falls back
    return SOURCE_LANGUAGE


def current_language() -> str:
    """The language messages are written in now."""
    chosen = _chosen.get()
    if chosen is not None:
        return chosen
    return _program_language if _program_language is not None else language_from_environment()


def set_language(lang) -> None:
    """Choose the language of the whole program, every thread (``None``: the environment's).

    ``dynalab --lang`` calls it; a ``with language(...)`` block still takes precedence.
    """
    global _program_language
    _program_language = None if lang is None else check_language(lang)


@contextlib.contextmanager
def language(lang):
    """Messages in ``lang`` inside the ``with`` block (``None``: leave the language as it is).

    Used by ``simulate(..., lang=)``, ``res.plot(lang=)`` and the lab's requests.
    """
    if lang is None:
        yield current_language()
        return
    token = _chosen.set(check_language(lang))
    try:
        yield _chosen.get()
    finally:
        _chosen.reset(token)


def _translation(lang: str) -> gettext.NullTranslations:
    found = _translations.get(lang)
    if found is None:
        if lang == SOURCE_LANGUAGE:
            found = gettext.NullTranslations()
        else:
            found = gettext.translation(DOMAIN, str(LOCALEDIR), languages=[lang], fallback=True)
        _translations[lang] = found
    return found


def _(message: str) -> str:
    """``message`` in the current language (the English text where no translation exists).

    ``""`` stays ``""`` (gettext would give the catalog's header).
    """
    if not message:
        return message
    return _translation(current_language()).gettext(message)


def ngettext(singular: str, plural: str, n: int) -> str:
    """``singular`` or ``plural`` for ``n``, in the current language.

    ``n`` may be a NumPy integer (gettext itself warns on anything but an int).
    """
    return _translation(current_language()).ngettext(singular, plural, operator.index(n))


def N_(message: str) -> str:
    """Mark ``message`` for the catalog without translating it (see the module's notes)."""
    return message
