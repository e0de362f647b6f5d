"""Name → class registries, one kind for interfaces, tasks, heads and extractors.

A class joins a registry through the registry's decorator (`@register_interface`,
`@register_task`, `@register_head`, `@register_extractor`) in the module that defines it. A
registry given a `package` imports every module of that package the first time it is asked for
a name, so adding a built-in is one new module and no table in the library is edited. Listing
order is declared by the registry (`order`), never by which module happened to import first.
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Callable
from typing import Any, Generic, TypeVar

T = TypeVar("T", bound=type)


class Registry(Generic[T]):
    def __init__(self, kind: str, package: str | None = None, order: Callable[[T], Any] | None = None):
        self.kind = kind
        self._package = package
        self._order = order
        self._discovered = package is None
        self._classes: dict[str, T] = {}

    def register(self, cls: T) -> T:
        if cls.name in self._classes:
            raise ValueError(f"{self.kind} {cls.name!r} is registered twice")
        self._classes[cls.name] = cls
        return cls

    def _discover(self) -> None:
        if self._discovered:
            return
        self._discovered = True  # before importing: a module may ask for names while it loads
        package = importlib.import_module(self._package)
        for module in pkgutil.iter_modules(package.__path__):
            importlib.import_module(f"{self._package}.{module.name}")

    def names(self) -> list[str]:
        """In the registry's `order`, else in registration order."""
        self._discover()
        classes = list(self._classes.values())
        if self._order is not None:
            classes.sort(key=self._order)
        return [cls.name for cls in classes]

    def __contains__(self, name: str) -> bool:
        self._discover()
        return name in self._classes

    def __getitem__(self, name: str) -> T:
        self._discover()
        return self._classes[name]
