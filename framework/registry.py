"""One registry per extension point (robots, learners).

In-tree plugins register with a decorator; third-party packages are found through the
Python entry-point group of the registry (``pinrl.robots``, ``pinrl.learners``). The
registry key is the Hydra option name. A name registered twice is an error naming both sources.
"""

from __future__ import annotations

from collections.abc import Callable
from importlib import import_module
from importlib.metadata import entry_points
from typing import Generic, TypeVar

T = TypeVar("T")


class RegistryError(ValueError):
    """A plugin name is unknown or registered twice."""


class Registry(Generic[T]):
    """Name → plugin class, fed by ``@registry.register(name)`` and by entry points."""

    def __init__(self, kind: str, entry_point_group: str, builtin_package: str):
        self.kind = kind
        self.entry_point_group = entry_point_group
        self.builtin_package = builtin_package
        self._items: dict[str, T] = {}
        self._sources: dict[str, str] = {}
        self._entry_points_loaded = False

    def register(self, name: str, source: str | None = None) -> Callable[[T], T]:
        """Class decorator adding ``obj`` under ``name``; ``source`` defaults to its module."""

        def decorator(obj: T) -> T:
            origin = source or f"{obj.__module__}.{getattr(obj, '__qualname__', obj)}"
            if name in self._items and self._items[name] is not obj:
                raise RegistryError(
                    f"{self.kind} {name!r} is registered twice: by {self._sources[name]} "
                    f"and by {origin}"
                )
            self._items[name] = obj
            self._sources[name] = origin
            return obj

        return decorator

    def load_entry_points(self) -> None:
        """Import the in-tree plugins, then the third-party ones of ``entry_point_group``."""
        if self._entry_points_loaded:
            return
        self._entry_points_loaded = True
        import_module(self.builtin_package)  # the in-tree plugins register on import
        for ep in entry_points(group=self.entry_point_group):
            obj = ep.load()
            dist = ep.dist.name if ep.dist else "unknown distribution"
            self.register(ep.name, source=f"entry point {ep.value} of {dist}")(obj)

    def names(self) -> list[str]:
        """Sorted names of all registered plugins, third-party ones included."""
        self.load_entry_points()
        return sorted(self._items)

    def source(self, name: str) -> str:
        """Where ``name`` was registered from."""
        self.get(name)
        return self._sources[name]

    def get(self, name: str) -> T:
        """The plugin called ``name``; unknown names raise listing the available ones."""
        self.load_entry_points()
        if name not in self._items:
            raise RegistryError(
                f"{self.kind}={name!r} is unknown; available: {', '.join(self.names())}"
            )
        return self._items[name]
