"""Small checks shared by the validators of files, configs and arguments (imports numpy only)."""

from __future__ import annotations

import math
import reprlib
from collections.abc import Iterable
from typing import Any

import numpy as np


def is_int(value: Any, *, numpy: bool = False) -> bool:
    """Whether ``value`` is an integer and not a bool (``True`` is an ``int`` in Python, so ``version: true``
    would pass as 1); with ``numpy``, numpy integer scalars count too."""
    if isinstance(value, bool):
        return False
    return isinstance(value, int | np.integer) if numpy else isinstance(value, int)


def is_number(value: Any, *, finite: bool = True, numpy: bool = False) -> bool:
    """Whether ``value`` is a real number and not a bool, and finite unless ``finite=False`` (finite as a float:
    an int beyond the float range, as JSON can write, is not); with ``numpy``, numpy integer and floating scalars
    count too."""
    if isinstance(value, bool):
        return False
    if not isinstance(value, (int, float, np.integer, np.floating) if numpy else (int, float)):
        return False
    try:
        return not finite or math.isfinite(value)
    except OverflowError:
        return False


def short_repr(value: Any, limit: int = 200) -> str:
    """``repr(value)`` cut to ``limit`` characters and three levels of at most eight items each, so an error
    message never prints a whole list, nor expands a YAML alias bomb."""
    shortener = reprlib.Repr()
    shortener.maxlevel, shortener.maxlist, shortener.maxstring = 3, 8, limit
    text = shortener.repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def check_fields(config: Any, positive: Iterable[str] = (), counts: Iterable[str] = ()) -> None:
    """Raise a ``ValueError`` naming ``<Class>.<field>`` unless each ``positive`` field is a number > 0 and
    each ``counts`` field an integer >= 1 (the check of the collector's and the trainer's configs)."""
    cls = type(config).__name__
    for name in positive:
        if not getattr(config, name) > 0:
            raise ValueError(f"{cls}.{name}: expected a positive number, got {getattr(config, name)!r}")
    for name in counts:
        value = getattr(config, name)
        if not (isinstance(value, int) and value >= 1):
            raise ValueError(f"{cls}.{name}: expected an integer >= 1, got {value!r}")
