"""The text of an input expression read into a Python syntax tree (`parse`), with clear errors.

One line of printable ASCII (comments, ``;``, line breaks and control characters are
refused with the character and its column: Python's parser would silently drop a ``#``
comment), MATLAB's spellings ``.*``, ``./``, ``.^``, ``~=`` and ``^`` rewritten with a
column map so that each error points at what the user typed, and brackets that do not
match named. The tree is then checked and compiled by `dynalab.expressions`.
"""

from __future__ import annotations

import ast

__all__ = ["parse", "fail", "PREFIX", "MAX_LENGTH"]

#: Longest accepted text, in characters.
MAX_LENGTH = 1000

#: The start of every message about an input expression.
PREFIX = "input expression: "


def fail(message):
    """Raise the `ValueError` of an input expression: ``input expression: <message>``."""
    raise ValueError(PREFIX + message)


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
            return i, "'#' (comments are not allowed)"
        if " " < ch <= "~":
            return i, f"{ch!r} is not allowed"
        return i, f"U+{ord(ch):04X} is not allowed (one line of ASCII text)"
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
        raise TypeError(f"{PREFIX}expected a string, got {type(text).__name__}")
    if len(text) > MAX_LENGTH:
        fail(f"too long ({len(text)} characters, at most {MAX_LENGTH})")
    if not text.strip(" \t\r\n"):
        fail("empty expression")
    problem = _character_problem(text)
    if problem is not None:
        column, what = problem
        fail(f"invalid syntax at column {column + 1} in {text.strip()!r}: character {what}")
    source, columns = _translate(text)
    try:
        return ast.parse(source.strip(), mode="eval")
    except SyntaxError as exc:
        bracket = _bracket_problem(source, columns)
        if bracket is not None:
            where, why = bracket
            fail(f"invalid syntax at {where} {text.strip()!r}: {why}")
        lead = len(source) - len(source.lstrip())
        # Python's offset is 1-based; 0 or None (or past the text) means "ran out of text"
        offset = (exc.offset - 1 + lead if exc.offset and (exc.lineno or 1) == 1
                  else len(source))
        if offset >= len(source.rstrip()):
            fail(f"invalid syntax at the end of {text.strip()!r}: it stops before the "
                  "expression is complete")
        fail(f"invalid syntax at column {columns[offset] + 1} in {text.strip()!r}")
    except (ValueError, RecursionError, MemoryError):
        fail(f"cannot read {text.strip()[:40]!r}")


_CLOSING = {")": "(", "]": "[", "}": "{"}


def _bracket_problem(source, columns):
    """What is wrong with the brackets of `source`, or None.

    Returns ``(where, why)``, e.g. ``("the end of", "the '(' at column 4 is never
    closed: add ')'")``, columns 1-based in the typed text. Python's own message
    points at the opening bracket of ``sin(t`` as if the error were there; the
    missing ``)`` belongs at the end.
    """
    stack = []
    for i, ch in enumerate(source):
        if ch in "([{":
            stack.append((ch, i))
        elif ch in _CLOSING:
            if not stack:
                return f"column {columns[i] + 1} in", f"this {ch!r} closes nothing"
            opening, j = stack.pop()
            if opening != _CLOSING[ch]:
                return (f"column {columns[i] + 1} in",
                        f"{ch!r} does not match the {opening!r} at column {columns[j] + 1}")
    if stack:
        opening, j = stack[-1]
        closing = {v: k for k, v in _CLOSING.items()}[opening]
        return ("the end of",
                f"the {opening!r} at column {columns[j] + 1} is never closed: add {closing!r}")
    return None
