"""Small checks shared by the validators of files, configs and arguments (imports numpy only)."""

from __future__ import annotations

import reprlib
from typing import Any

import numpy as np


def is_int(value: Any, *, numpy: bool = False) -> bool:
    """Whether ``value`` is an integer and not a bool (``True`` is an ``int`` in Python, so ``version: true``
    would pass as 1); with ``numpy``, numpy integer scalars count too."""
    if isinstance(value, bool):
        return False
    return isinstance(value, int | np.integer) if numpy else isinstance(value, int)


def short_repr(value: Any, limit: int = 200) -> str:
    """``repr(value)`` cut to ``limit`` characters and three levels of at most eight items each, so an error
    message never prints a whole list, nor expands a YAML alias bomb."""
    shortener = reprlib.Repr()
    shortener.maxlevel, shortener.maxlist, shortener.maxstring = 3, 8, limit
    text = shortener.repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."
