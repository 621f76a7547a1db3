"""The text of ``dynalab sweep --sample``: ``NAME=DIST(a,b)``, read by a small grammar.

::

    sample  := name "=" dist "(" number "," number ")"
    name    := identifier | "x0[" index "]" | "u[" index "]"
    dist    := "normal" | "uniform" | "lognormal"
    number  := a decimal number, as 1, -0.5, 2.5e-3 (finite; no names, no expressions)

Spaces are allowed between the parts. Nothing is ever evaluated: the text is matched by
regular expressions and the numbers are read by ``float``. ``normal(mean, std)``,
``uniform(low, high)``, ``lognormal(mu, sigma)`` are :data:`dynalab.dist`'s.
"""

from __future__ import annotations

import re

from ..i18n import _
from .sampling import dist

__all__ = ["DISTRIBUTIONS", "parse_sample"]

#: The distributions ``--sample`` knows, by the name typed.
DISTRIBUTIONS = {"normal": dist.normal, "uniform": dist.uniform, "lognormal": dist.lognormal}
_NAME = re.compile(r"\s*(?:(?P<where>x0|u)\[\s*(?P<index>\d+)\s*\]|(?P<param>[A-Za-z_]\w*))\s*")
_CALL = re.compile(r"\s*(?P<dist>[A-Za-z_]\w*)\s*\((?P<args>[^()]*)\)\s*")
_NUMBER = re.compile(r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?")


def parse_sample(text: str):
    """``--sample`` text as ``(where, key, distribution)``.

    ``where`` is "params" (``key`` the parameter's name), "x0" or "u" (``key`` the index).

    Raises
    ------
    ValueError
        One line quoting the text and saying which part is wrong and what was expected.
    """
    name, sep, rest = text.partition("=")
    found = _NAME.fullmatch(name)
    if not sep or found is None:
        raise ValueError(_("--sample {text!r}: expected NAME=DIST(a,b), NAME a parameter, "
                           "x0[i] or u[i], e.g. m1=normal(15,1.5)").format(text=text))
    call = _CALL.fullmatch(rest)
    if call is None:
        raise ValueError(_("--sample {text!r}: after '=' expected a distribution and two "
                           "numbers in parentheses, e.g. uniform(0.4,0.6)").format(text=text))
    maker = DISTRIBUTIONS.get(call["dist"])
    if maker is None:
        raise ValueError(_("--sample {text!r}: unknown distribution {name!r}; expected one of "
                           "{choices}").format(text=text, name=call["dist"],
                                               choices=", ".join(DISTRIBUTIONS)))
    args = [item.strip() for item in call["args"].split(",")]
    bad = next((item for item in args if not _NUMBER.fullmatch(item)), None)
    if len(args) != 2 or bad is not None:
        raise ValueError(_("--sample {text!r}: {name}( ) takes two numbers separated by a "
                           "comma, got {got!r}").format(text=text, name=call["dist"],
                                                        got=call["args"].strip()))
    try:
        distribution = maker(*(float(item) for item in args))
    except (TypeError, ValueError) as exc:
        raise ValueError(_("--sample {text!r}: {problem}").format(text=text, problem=exc)
                         ) from None
    if found["param"] is not None:
        return "params", found["param"], distribution
    return found["where"], int(found["index"]), distribution
