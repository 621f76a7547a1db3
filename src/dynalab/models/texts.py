"""A model's texts in the current language: its description, its notes, its parameters'.

A model's texts are defined when its class is, before any language is known, so they
are marked for the catalog with ``N_()`` where they are written and stay the English
source (``Scara.description`` is a plain ``str``). The code that shows them asks for
the current language's text (`dynalab.i18n.language`, ``--lang``, the environment)::

    model.describe()        # the one-line description       (Model.describe)
    model.notes()           # the equations notes             (Model.notes)
    parameter.describe()    # a parameter's description       (Parameter.describe)
    translated(text)        # any other text marked with N_() (this module)

A text that is not in the catalog (a model file's own description, written by its
author) comes back as it is.
"""

from __future__ import annotations

import types

from ..i18n import _ as _lookup

__all__ = ["translated", "class_or_instance_method"]


def translated(text):
    """``text`` (marked with ``N_()`` where defined) in the current language.

    ``""`` and ``None`` come back unchanged (gettext would give the catalog's header for
    an empty text); a text the catalog does not hold comes back as it is.
    """
    if not text:
        return text
    return _lookup(text)


class class_or_instance_method:
    """A method bound to the instance when called on one, else to the class.

    ``Scara.describe()`` and ``Scara().describe()`` both work; an instance whose
    ``description`` was set on it (a closed-loop model) describes itself.
    """

    def __init__(self, func):
        self.__func__ = func
        self.__doc__ = func.__doc__
        self.__name__ = func.__name__

    def __get__(self, instance, owner=None):
        return types.MethodType(self.__func__, owner if instance is None else instance)
