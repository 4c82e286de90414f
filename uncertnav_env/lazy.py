"""Package faces that load their names on first use: ``import uncertnav_env.world`` stays cheap (no numba
kernels compiled, no torch imported) until a name is asked for."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from importlib import import_module
from typing import Any


def lazy_getattr(package: str, homes: Mapping[str, str]) -> Callable[[str], Any]:
    """A module ``__getattr__`` for ``package`` that imports ``package.<homes[name]>`` when ``name`` is asked."""

    def __getattr__(name: str) -> Any:
        if name not in homes:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(import_module(f"{package}.{homes[name]}"), name)

    return __getattr__


def homes_of(**modules: str) -> dict[str, str]:
    """``{name: module}`` from ``module="name name ..."`` keyword arguments."""
    return {name: module for module, names in modules.items() for name in names.split()}
