"""The text of a model file and how to point into it: errors naming the file, line and key.

`Source.error` makes the one-line `ModelFileError` of every problem (the line found from
the table and key, `find_line`); `entries`, `number` and `string` read the declaration
tables and fields with those errors; `read_draw` reads a ``[draw]`` table and `draw_error`
places its errors; `with_overrides` applies the parameter overrides.
"""

from __future__ import annotations

import re

from . import drawing
from ..i18n import _
from .model_expressions import control_character, one_line

__all__ = ["ModelFileError", "Source", "find_line", "HEADER", "entries", "number", "string",
           "draw_error", "read_draw", "with_overrides", "MAX_FILE_BYTES", "MAX_DECLARED",
           "MAX_COORDINATES", "MAX_TEXT"]

#: Largest model file, in bytes (a model file is a page of text).
MAX_FILE_BYTES = 1 << 20
#: Most entries of one table (parameters, inputs).
MAX_DECLARED = 1000
#: Most generalized coordinates (the derivation grows fast with their number).
MAX_COORDINATES = 50
#: Longest text field (description, unit), in characters.
MAX_TEXT = 200


class ModelFileError(ValueError):
    """A model file is not valid; the message names the file, line and key."""


HEADER = re.compile(r"^\s*\[\s*([^\[\]]+?)\s*\]\s*(#.*)?$")


def _key_pattern(key: str) -> re.Pattern:
    k = re.escape(key)
    return re.compile(rf"^\s*(?:{k}|\"{k}\"|'{k}')\s*(?:=|\.)")


def find_line(text: str, table: str | None, key: str | None) -> int | None:
    """Line number (1-based) of ``key`` in ``[table]`` (None: the top level) of `text`."""
    current = None
    first = None
    for number, line in enumerate(text.splitlines(), start=1):
        header = HEADER.match(line)
        if header:
            current = header.group(1).strip().strip("\"'")
            if key is None and current == table:
                return number
            continue
        if key is None:
            continue
        if _key_pattern(key).match(line):
            if current == table:
                return number
            first = first or number
        elif table is not None and current is None and re.match(
                rf"^\s*{re.escape(table)}\s*=", line) and re.search(rf"\b{re.escape(key)}\b", line):
            return number  # inline table: coordinates = { th = ... }
        elif table is not None and re.match(rf"^\s*{re.escape(table)}\.{re.escape(key)}\s*=", line):
            return number  # dotted key: parameters.m = 1.0
    if key is not None and table is not None:
        return find_line(text, table, None) or first
    return first


class Source:
    """The text of a model file and how to point into it."""

    def __init__(self, text: str, path: str):
        self.text = text
        self.path = path

    def error(self, table, key, message) -> ModelFileError:
        line = find_line(self.text, table, key)
        # Translators: where a model file's error is: "pendulum.toml, line 12".
        where = _("{path}, line {line}").format(path=self.path, line=line) if line else self.path
        label = ".".join(k for k in (table, key) if k)
        text = f"{where}: {label}: {message}" if label else f"{where}: {message}"
        return ModelFileError(one_line(text))


def entries(src: Source, data: dict, table: str, field_names: tuple, short: str | None):
    """Entries of a declaration table as ``[(name, {field: value})]``, in file order."""
    value = data.get(table, {})
    limit = MAX_COORDINATES if table == "coordinates" else MAX_DECLARED
    if isinstance(value, (list, dict)) and len(value) > limit:
        raise src.error(table, None, _("{n} entries, at most {limit} {table}")
                        .format(n=len(value), limit=limit, table=table))
    if isinstance(value, list):
        out = []
        for item in value:
            if not isinstance(item, str):
                raise src.error(None, table, _("expected names in quotes, got {item!r}")
                                .format(item=item))
            out.append((item, {}))
        return out
    if not isinstance(value, dict):
        raise src.error(None, table, _("expected a table [{table}] or a list of names")
                        .format(table=table))
    out = []
    for name, spec in value.items():
        if isinstance(spec, dict):
            unknown = [k for k in spec if k not in field_names]
            if unknown:
                raise src.error(table, name, _("unknown field {field!r} (fields: {fields})")
                                .format(field=unknown[0], fields=", ".join(field_names)))
            out.append((name, dict(spec)))
        elif short is not None and not isinstance(spec, (dict, list, bool)):
            out.append((name, {short: spec}))
        else:
            raise src.error(table, name, _("expected a table of {fields}, got {got!r}")
                            .format(fields=", ".join(field_names), got=spec))
    return out


def number(src, table, key, value, what):
    """A number field as a float (a bool or text is refused)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise src.error(table, key, _("{what} must be a number, got {got!r}")
                        .format(what=what, got=value))
    return float(value)


def string(src, table, key, value, what):
    """A text field: one line, no control characters (it is written into generated code)."""
    if not isinstance(value, str):
        raise src.error(table, key, _("{what} must be text in quotes, got {got!r}")
                        .format(what=what, got=value))
    bad = control_character(value)
    if bad is not None:
        raise src.error(table, key, _("{what} has the control character U+{code:04X} at "
                                      "position {position}; write it on one line without "
                                      "control characters")
                        .format(what=what, code=ord(value[bad]), position=bad + 1))
    if len(value) > MAX_TEXT:
        raise src.error(table, key, _("{what} is too long ({n} characters, at most {limit})")
                        .format(what=what, n=len(value), limit=MAX_TEXT))
    return value


def draw_error(src: Source, exc) -> ModelFileError:
    """A `DrawError` as one line naming the file, the line and ``draw.<key>``."""
    parts = exc.key.split(".")
    line = None
    if parts[0] == "points" and len(parts) > 1 and find_line(src.text, "draw.points", None):
        line = find_line(src.text, "draw.points", parts[1])  # a [draw.points] table
    line = line or find_line(src.text, "draw", parts[0]) or find_line(src.text, "draw", None)
    where = _("{path}, line {line}").format(path=src.path, line=line) if line else src.path
    return ModelFileError(one_line(f"{where}: draw.{exc.key}: {exc.detail}"))


def read_draw(src: Source, data: dict, scope: dict, allow: str):
    """The ``[draw]`` table checked and parsed (`dynalab.symbolic.drawing.read_draw`), or None.

    Its coordinates may use `scope` (the states, or coordinates and velocities, and the
    parameters: no inputs, no time), through `parse_expression` like every expression.
    """
    if "draw" not in data:
        return None
    if not isinstance(data["draw"], dict):
        raise src.error(None, "draw", _('expected a table [draw] with points = {{ name = '
                                        '["x", "y"], ... }}').format())
    try:
        return drawing.read_draw(data["draw"], drawing.expression_parser(scope, allow))
    except drawing.DrawError as exc:
        raise draw_error(src, exc) from None


def with_overrides(src: Source, model, params: dict):
    """`model`, or a model of its class with the parameter overrides `params`."""
    if params:
        try:
            model = type(model)(**params)
        except ValueError as exc:
            raise ModelFileError(f"{src.path}: {exc}") from None
    return model
