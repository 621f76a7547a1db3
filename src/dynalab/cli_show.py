"""``dynalab list`` and ``dynalab show`` (``show --linear`` is `dynalab.cli_control`'s)."""

from __future__ import annotations

import os

from .cli_common import CliError, model_from_args
from .cli_text import input_with_units
from .i18n import _


def cmd_list(args) -> int:
    """``dynalab list``: every built-in model and its description."""
    from .models import list_models

    entries = list_models()
    width = max(len(entry[0]) for entry in entries)
    for name, description in entries:
        print(f"{name:<{width}}  {description}")
    return 0


def _file_descriptions(path: str) -> dict:
    """``{"coordinates": {name: text}, "inputs": {name: text}}`` of a model file.

    The loader checks these texts but its models do not keep them, so ``show``
    reads them from the file (already parsed once by the loader: it is valid TOML).
    """
    if not path.lower().endswith(".toml") or not os.path.isfile(path):
        return {}
    try:
        import tomllib
    except ImportError:  # Python 3.10
        import tomli as tomllib  # type: ignore[no-redef]
    from .symbolic.model_file import read_model_text

    try:
        data = tomllib.loads(read_model_text(path))
    except (OSError, ValueError):
        return {}
    found = {}
    for table in ("coordinates", "inputs"):
        entries = data.get(table)
        if isinstance(entries, dict):
            found[table] = {k: v["description"].strip() for k, v in entries.items()
                            if isinstance(v, dict) and isinstance(v.get("description"), str)}
    return found


def _descriptions(model, path: str, kind: str, names) -> list[str]:
    """One description per name ('' where there is none).

    A model attribute ``<kind>_descriptions`` (``state``, ``coordinate``,
    ``input``) is used when it has one text per name; else a model file's own
    texts. Velocities get their coordinate's text only through an attribute.
    """
    texts = getattr(model, f"{kind}_descriptions", None)
    if isinstance(texts, (tuple, list)) and len(texts) == len(names):
        return [_(str(x)) for x in texts]
    if kind == "state":
        coordinates = getattr(model, "coordinates", ())
        by_coordinate = dict(zip(coordinates, _descriptions(model, path, "coordinate",
                                                            coordinates)))
        return [by_coordinate.get(name, "") for name in names]
    table = _file_descriptions(path).get("inputs" if kind == "input" else "coordinates", {})
    return [table.get(name, "") for name in names]


def cmd_show(args) -> int:
    """``dynalab show``: states, inputs, parameters and equations of a model."""
    if args.linear:
        from .cli_control import show_linear

        return show_linear(args)
    if args.x0 is not None:
        raise CliError(_("--x0 is for --linear (the point to linearize about); add --linear"))
    model = model_from_args(args.model, None)
    print(f"{model.name}: {model.describe()}")
    print("\n" + _("states:"))
    texts = _descriptions(model, args.model, "state", model.state_names)
    width = max((len(u) for u in model.state_units + model.input_units), default=0) + 2
    starts = [_("initial {x0:g}").format(x0=x0) for x0 in model.default_x0]
    swidth = max(len(x) for x in starts)
    for name, unit, start, text in zip(model.state_names, model.state_units, starts, texts):
        print(f"  {name:<8} {f'[{unit}]':<{width}}  {start:<{swidth}}  {text}".rstrip())
    if model.n_inputs:
        print(_("inputs:"))
        texts = _descriptions(model, args.model, "input", model.input_names)
        for name, unit, text in zip(model.input_names, model.input_units, texts):
            print(f"  {name:<8} {f'[{unit}]':<{width}}  {text}".rstrip())
        print(_("  default: {u}").format(u=input_with_units(model, model.default_u)))
    print(_("parameters:"))
    for p in model.parameters:
        unit = f" [{p.unit}]" if p.unit else ""
        print(f"  {p.name:<8} = {model.params[p.name]:g}{unit}  {p.describe()}")
    rows, paragraphs = _equations_paragraphs(model)
    if paragraphs:
        print("\n" + _("equations:"))
        import textwrap

        for k, paragraph in enumerate(paragraphs):
            hanging = "      " if k < rows else "  "  # a wrapped equation reads as one
            print(textwrap.fill(paragraph, width=88, initial_indent="  ",
                                subsequent_indent=hanging))
    return 0


def _equations_paragraphs(model) -> tuple[int, list[str]]:
    """``(number of equations, paragraphs)``: the equations derived from the model's
    symbolic source, then its notes; without sympy, the model's own text only."""
    try:
        from .symbolic import equations_paragraphs, equations_text
    except ImportError:
        text = (model.notes() or "").strip()
        return 0, [" ".join(p.split()) for p in text.split("\n\n")] if text else []
    rows = equations_text(model) or []
    return len(rows), equations_paragraphs(model, rows)
