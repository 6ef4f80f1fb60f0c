"""Names of a package imported on first use (PEP 562), so that `import microdex` and the
command line load only what they use."""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any


def lazy_names(package: str, where: Mapping[str, str],
               ) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """`__getattr__` and `__dir__` for `package`: `where` maps a public name to the module
    that defines it; a name mapped to "" is the package's submodule of that name.
    `dir()` lists the package's globals, the lazy names and `__all__`."""
    namespace = importlib.import_module(package).__dict__

    def __getattr__(name: str) -> Any:
        if name not in where:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        if where[name]:
            value = getattr(importlib.import_module(where[name]), name)
        else:
            value = importlib.import_module(f"{package}.{name}")
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(where) | set(namespace.get("__all__", ())))

    return __getattr__, __dir__
