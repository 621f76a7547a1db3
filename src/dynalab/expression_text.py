"""The text of an input expression read into a Python syntax tree (`parse`), with clear errors.

One line of printable ASCII (comments, ``;``, line breaks and control characters are
refused with the character and its column: Python's parser would silently drop a ``#``
comment), MATLAB's spellings ``.*``, ``./``, ``.^``, ``~=`` and ``^`` rewritten with a
column map so that each error points at what the user typed, and brackets that do not
match named. The tree is then checked and compiled by `dynalab.expressions`.
"""

from __future__ import annotations

import ast

from .i18n import _

__all__ = ["parse", "fail", "PREFIX", "MAX_LENGTH"]

#: Longest accepted text, in characters.
MAX_LENGTH = 1000

#: The start of every message about an input expression, in English (the messages are
#: translated whole: ``_("input expression: {message}")``).
PREFIX = "input expression: "


def fail(message):
    """Raise the `ValueError` of an input expression: ``input expression: <message>``.

    ``message`` is already in the user's language (``_("...")`` at the call).
    """
    raise ValueError(_("input expression: {message}").format(message=message))


#: Printable ASCII characters that are no part of any expression (``#`` starts a
#: comment for Python's parser, ``;`` separates statements for Octave's).
_FOREIGN = frozenset("#;\\$?`")


def _character_problem(text):
    """``(column, description)`` of the first character outside the grammar, or None.

    Only printable ASCII is accepted (a space is the only blank): a line break
    or a ``#`` would let the text end a comment or a statement wherever it is
    shown, and Python's parser drops ``# ...`` silently.
    """
    for i, ch in enumerate(text):
        if " " <= ch <= "~" and ch not in _FOREIGN:
            continue
        if ch == "#":
            return i, _("'#' (comments are not allowed)")
        if " " < ch <= "~":
            return i, _("{ch!r} is not allowed").format(ch=ch)
        return i, _("U+{code:04X} is not allowed (one line of ASCII text)").format(code=ord(ch))
    return None


def _translate(text):
    """Rewrite MATLAB spellings; return the new text and a column map.

    ``columns[i]`` is the position in ``text`` of character ``i`` of the
    result, so syntax errors point at what the user typed.
    """
    out, columns = [], []
    i, n = 0, len(text)
    while i < n:
        pair = text[i:i + 2]
        if pair in (".*", "./", ".^"):
            i += 1  # drop the MATLAB element-wise dot
            continue
        if pair == "~=":
            out.append("!=")
            columns += [i, i + 1]
            i += 2
            continue
        if text[i] == "^":
            out.append("**")
            columns += [i, i]
        else:
            out.append(text[i])
            columns.append(i)
        i += 1
    columns.append(n)
    return "".join(out), columns


def parse(text):
    """Parse ``text`` into an :class:`ast.Expression`, with clear errors."""
    if not isinstance(text, str):
        raise TypeError(_("input expression: expected a string, got {got}")
                        .format(got=type(text).__name__))
    if len(text) > MAX_LENGTH:
        fail(_("too long ({n} characters, at most {most})").format(n=len(text), most=MAX_LENGTH))
    if not text.strip(" \t\r\n"):
        fail(_("empty expression"))
    problem = _character_problem(text)
    if problem is not None:
        column, what = problem
        fail(_("invalid syntax at column {column} in {text!r}: character {what}")
             .format(column=column + 1, text=text.strip(), what=what))
    source, columns = _translate(text)
    try:
        return ast.parse(source.strip(), mode="eval")
    except SyntaxError as exc:
        bracket = _bracket_problem(source, columns)
        if bracket is not None:
            column, why = bracket
            if column is None:
                fail(_("invalid syntax at the end of {text!r}: {why}")
                     .format(text=text.strip(), why=why))
            fail(_("invalid syntax at column {column} in {text!r}: {why}")
                 .format(column=column, text=text.strip(), why=why))
        lead = len(source) - len(source.lstrip())
        # Python's offset is 1-based; 0 or None (or past the text) means "ran out of text"
        offset = (exc.offset - 1 + lead if exc.offset and (exc.lineno or 1) == 1
                  else len(source))
        if offset >= len(source.rstrip()):
            fail(_("invalid syntax at the end of {text!r}: it stops before the expression "
                   "is complete").format(text=text.strip()))
        fail(_("invalid syntax at column {column} in {text!r}")
             .format(column=columns[offset] + 1, text=text.strip()))
    except (ValueError, RecursionError, MemoryError):
        fail(_("cannot read {text!r}").format(text=text.strip()[:40]))


_CLOSING = {")": "(", "]": "[", "}": "{"}


def _bracket_problem(source, columns):
    """What is wrong with the brackets of `source`, or None.

    Returns ``(column, why)``, e.g. ``(None, "the '(' at column 4 is never closed:
    add ')'")`` (None: at the end of the text), columns 1-based in the typed text. Python's own message
    points at the opening bracket of ``sin(t`` as if the error were there; the
    missing ``)`` belongs at the end.
    """
    stack = []
    for i, ch in enumerate(source):
        if ch in "([{":
            stack.append((ch, i))
        elif ch in _CLOSING:
            if not stack:
                return columns[i] + 1, _("this {ch!r} closes nothing").format(ch=ch)
            opening, j = stack.pop()
            if opening != _CLOSING[ch]:
                return (columns[i] + 1,
                        _("{ch!r} does not match the {opening!r} at column {column}")
                        .format(ch=ch, opening=opening, column=columns[j] + 1))
    if stack:
        opening, j = stack[-1]
        closing = {v: k for k, v in _CLOSING.items()}[opening]
        return (None, _("the {opening!r} at column {column} is never closed: add {closing!r}")
                .format(opening=opening, column=columns[j] + 1, closing=closing))
    return None
