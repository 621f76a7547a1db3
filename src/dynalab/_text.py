"""Small helpers for the text of messages (one place, for the translation catalog to come)."""

from __future__ import annotations

__all__ = ["count"]


def count(n: int, noun: str) -> str:
    """``1 value``, ``4 values``: a message built from a number gets the noun right."""
    return f"{n} {noun}{'' if n == 1 else 's'}"
