"""Octave/MATLAB text primitives of the export: numbers, strings, names, comments.

Whatever a user typed or a model file holds reaches an exported file only through
these printers, each of which can emit nothing but the token it means: names pass
`octave_name`, numbers `octave_number`, free text `octave_comment_text` and
`octave_string`; `check_generated` checks each finished file once more.
"""

from __future__ import annotations

import math
import re
import textwrap
import unicodedata
from typing import Any, Sequence

from ..i18n import _

__all__ = ["ExportError", "octave_number", "octave_vector", "octave_atom", "octave_comment_text",
           "octave_string", "octave_name", "check_generated", "comment_block", "unit_label",
           "one_line", "OCTAVE_NAME", "OCTAVE_KEYWORDS"]


class ExportError(ValueError):
    """The model, its input or an option cannot be written as Octave code."""


# ----------------------------------------------------------------------------- literals


def octave_number(value: float) -> str:
    """Format a float as an Octave/MATLAB literal that reads back as the same double.

    Examples
    --------
    >>> octave_number(15.0), octave_number(0.1 * 3), octave_number(-1e-6)
    ('15', '0.30000000000000004', '-1e-06')
    """
    x = float(value)
    if math.isnan(x):
        return "NaN"
    if math.isinf(x):
        return "Inf" if x > 0 else "-Inf"
    if x == int(x) and abs(x) < 1e15:
        return str(int(x)) if x != 0 or math.copysign(1.0, x) > 0 else "-0"
    return repr(x)


def octave_vector(values: Sequence[float], column: bool = True) -> str:
    """A column (``[a; b]``) or row (``[a b]``) of `octave_number` literals."""
    sep = "; " if column else " "
    return "[" + sep.join(octave_number(v) for v in values) + "]"


#: Unicode categories that never reach a generated line: control characters (``\n``,
#: ``\r``, U+0085...), format characters, line and paragraph separators (U+2028,
#: U+2029), surrogates. Each could end a comment or a string, or not encode.
_UNSAFE_CATEGORIES = frozenset({"Cc", "Cf", "Zl", "Zp", "Cs"})

#: Octave/MATLAB identifiers (MATLAB's length limit is 63).
OCTAVE_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,62}")


def one_line(text: Any) -> str:
    """`text` with every unsafe character (see `_UNSAFE_CATEGORIES`) replaced by a space."""
    text = str(text)
    return "".join(" " if unicodedata.category(ch) in _UNSAFE_CATEGORIES else ch for ch in text)


def octave_comment_text(text: Any) -> str:
    r"""`text` made safe to follow ``%`` on one line of an Octave/MATLAB file.

    Line breaks (``\n``, ``\r``, U+0085, U+2028...), other control and format
    characters become spaces, so nothing can end the comment; the block-comment
    markers ``%{ %} #{ #}`` get a space inside, so no line can open or close one.

    Examples
    --------
    >>> octave_comment_text("kg\nsystem('touch x'); %{")
    "kg system('touch x'); % {"
    """
    text = one_line(text)
    for marker in ("%{", "%}", "#{", "#}"):
        text = text.replace(marker, marker[0] + " " + marker[1])
    return text


def octave_string(text: Any) -> str:
    r"""`text` as a single-quoted Octave/MATLAB string literal on one line (``'`` doubled).

    Examples
    --------
    >>> octave_string("it's\r%")
    "'it''s %'"
    """
    return "'" + one_line(text).replace("'", "''") + "'"


#: What `octave_name` checks, in the current language (the callers pass the English key).
_WHAT = {"name": lambda: _("name"), "state name": lambda: _("state name"),
         "parameter name": lambda: _("parameter name"), "input name": lambda: _("input name")}


def octave_name(name: Any, what: str = "name") -> str:
    """`name` when it is an Octave/MATLAB variable name, else `ExportError`.

    An ASCII letter, then letters, digits or ``_`` (63 at most), and no keyword.
    """
    if not isinstance(name, str) or not OCTAVE_NAME.fullmatch(name) or name in OCTAVE_KEYWORDS:
        what = _WHAT[what]() if what in _WHAT else what
        raise ExportError(_("{what} {name!r} is not an Octave identifier (ASCII "
                            "letters, digits and '_', starting with a letter, no keyword)")
                          .format(what=what, name=one_line(name)))
    return name


def check_generated(text: str, file: str) -> None:
    """The last line of defence: no character of a generated file may break a line."""
    for number, line in enumerate(text.split("\n"), start=1):
        for ch in line:
            if unicodedata.category(ch) in _UNSAFE_CATEGORIES:
                raise ExportError(_("{file}, line {number}: unexpected character U+{code:04X} "
                                    "(a dynalab bug: please report it)")
                                  .format(file=file, number=number, code=ord(ch)))


def octave_atom(value: float) -> str:
    """A number usable inside an expression (negative numbers in parentheses)."""
    text = octave_number(value)
    return f"({text})" if text.startswith("-") else text



#: Words of the Octave and MATLAB languages, never usable as variable names.
OCTAVE_KEYWORDS = frozenset("""
    break case catch classdef continue do else elseif end end_try_catch end_unwind_protect
    endclassdef endenumeration endevents endfor endfunction endif endmethods endparfor
    endproperties endspmd endswitch endwhile enumeration events for function global if
    methods otherwise parfor persistent properties return spmd switch try until
    unwind_protect unwind_protect_cleanup while""".split())


# ----------------------------------------------------------------------------- comments


def comment_block(text: str, width: int = 88, indent: str = "%   ") -> list[str]:
    """`text` as comment lines, wrapped; paragraphs (blank-line separated) kept."""
    lines = []
    for paragraph in str(text).strip().split("\n\n"):
        if lines:
            lines.append("")
        words = octave_comment_text(" ".join(paragraph.split()))
        lines += textwrap.wrap(" ".join(words.split()), width=width - len(indent),
                               break_on_hyphens=False) or [""]
    return [(indent + line) if line else indent.rstrip() for line in lines]


def unit_label(name: str, unit: str) -> str:
    """``name [unit]``, or just the name without a unit."""
    return f"{name} [{unit}]" if unit else name
