"""Name -> factory registries: backends are chosen by name from a config, never by if-chains."""
from __future__ import annotations

from typing import Callable, Generic, TypeVar

from falh.errors import FalhError

T = TypeVar("T")


class Registry(Generic[T]):
    """A small dict of factories; an unknown name is an error that lists every valid name."""

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self._factories: dict[str, Callable[..., T]] = {}

    def register(self, name: str, factory: Callable[..., T] | None = None):
        """Register `factory` under `name`; usable as a decorator. Re-registering is refused so
        two backends cannot silently shadow each other."""

        def add(fn: Callable[..., T]) -> Callable[..., T]:
            if name in self._factories:
                raise FalhError(f"{self.kind} {name!r} is already registered")
            self._factories[name] = fn
            return fn

        return add(factory) if factory is not None else add

    def create(self, name: str, *args, **kwargs) -> T:
        try:
            factory = self._factories[name]
        except KeyError:
            valid = ", ".join(sorted(self._factories)) or "(none)"
            raise FalhError(f"unknown {self.kind} {name!r}; valid names: {valid}") from None
        return factory(*args, **kwargs)

    def names(self) -> list[str]:
        return sorted(self._factories)

    def __contains__(self, name: object) -> bool:
        return name in self._factories
