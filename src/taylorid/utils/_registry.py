"""The one registry pattern behind every extension point.

Term kinds, structures, solvers, derivative estimators, file readers and model
kinds are each a `Registry`: a name rule, a protocol check run on every object at
registration (so a bad object is refused when it is registered, not when a fit or
a file reaches it), and built-in names that are only replaced on purpose
(``replace=True``). A replaced built-in is remembered with where its replacement
comes from (`replacements`), so that a model file can record it and a reader can
refuse a file whose kinds now compute something else.

Examples
--------
>>> colours = Registry("colour", check=lambda name, obj: None)
>>> colours.add("red", (255, 0, 0), builtin=True)
(255, 0, 0)
>>> colours.add("red", (250, 0, 0))
Traceback (most recent call last):
...
ValueError: colour 'red' is built in; pass replace=True to replace it.
>>> colours.add("red", (250, 0, 0), replace=True)
(250, 0, 0)
>>> colours.replaced()
{'red': 'tuple'}
>>> colours.remove("red"); colours["red"]
(255, 0, 0)
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from typing import Any, Generic, TypeVar

__all__ = ["Registry", "origin", "replacements"]

T = TypeVar("T")

#: Every registry whose names a model file stores (term kinds, structures), by ``what``.
_IN_FILES: dict[str, Registry[Any]] = {}


def origin(obj: Any) -> str:
    """Where ``obj`` comes from, as text: ``module.qualname`` of a function or class."""
    if isinstance(obj, type) or callable(obj):
        mod, qual = getattr(obj, "__module__", None), getattr(obj, "__qualname__", None)
        if qual:
            return f"{mod}.{qual}" if mod else str(qual)
    return type(obj).__name__


def _identifier(name: Any) -> str | None:
    if not isinstance(name, str) or not name or not name.isprintable() or " " in name:
        return "must be one printable word"
    return None


class Registry(Mapping[str, T], Generic[T]):
    """Named extension objects of one kind, each checked against its protocol when added.

    Parameters
    ----------
    what : str
        What an entry is, for messages (``"term kind"``).
    check : callable ``(name, obj) -> None``
        The protocol check: raises `TypeError` (or `ValueError`) naming what is wrong.
    name_rule : callable ``(name) -> str or None``
        Why a name is refused, or ``None``; one printable word by default.
    in_files : bool
        Model files store these names: replacements are recorded in them (`replacements`).
    describe : callable ``(obj) -> str``
        Where an entry comes from, as recorded for a replaced built-in (`origin`).
    """

    def __init__(
        self,
        what: str,
        *,
        check: Callable[[str, Any], None],
        name_rule: Callable[[Any], str | None] = _identifier,
        in_files: bool = False,
        describe: Callable[[Any], str] = origin,
    ) -> None:
        self.what = what
        self._describe = describe
        self._check = check
        self._name_rule = name_rule
        self._entries: dict[str, T] = {}
        self._builtins: dict[str, T] = {}
        self._replaced: dict[str, str] = {}
        if in_files:
            _IN_FILES[what] = self

    # Mapping
    def __getitem__(self, name: str) -> T:
        return self._entries[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def add(self, name: str, obj: T, *, replace: bool = False, builtin: bool = False) -> T:
        """Check ``obj`` against the protocol and register it as ``name``; returns it.

        A built-in name is refused unless ``replace=True``; a replaced built-in is
        recorded (`replaced`). A name registered by a user is simply registered again
        (a notebook cell run twice).
        """
        why = self._name_rule(name)
        if why:
            raise ValueError(f"A {self.what}'s name {why}; got {name!r}.")
        if name in self._builtins and not builtin and not replace:
            raise ValueError(f"{self.what} {name!r} is built in; pass replace=True to replace it.")
        self._check(name, obj)
        self._entries[name] = obj
        if builtin:
            self._builtins[name] = obj
        elif name in self._builtins:
            self._replaced[name] = self._describe(obj)
        return obj

    def remove(self, name: str) -> None:
        """Unregister ``name``; a replaced built-in gets its built-in object back."""
        if name in self._replaced:
            self._entries[name] = self._builtins[name]
            del self._replaced[name]
        elif name in self._builtins:
            raise ValueError(f"{self.what} {name!r} is built in; it cannot be removed.")
        elif name in self._entries:
            del self._entries[name]
        else:
            raise ValueError(f"No {self.what} {name!r} is registered.")

    def seal(self) -> None:
        """Take every entry registered so far as built in (a package's own, at import)."""
        self._builtins.update(self._entries)

    def is_builtin(self, name: str) -> bool:
        return name in self._builtins and name not in self._replaced

    def builtin(self, name: str) -> T:
        """The package's own entry ``name``, whatever replaced it."""
        return self._builtins[name]

    def replaced(self) -> dict[str, str]:
        """The built-in names replaced, with where each replacement comes from."""
        return dict(self._replaced)

    def copy(self) -> Registry[T]:
        """An independent registry with the same entries (for tests that add their own;
        one that replaces a built-in replaces it here and removes it after)."""
        new: Registry[T] = Registry(
            self.what, check=self._check, name_rule=self._name_rule, describe=self._describe
        )
        new._entries, new._builtins = dict(self._entries), dict(self._builtins)
        new._replaced = dict(self._replaced)
        return new


def replacements() -> dict[str, dict[str, str]]:
    """The replaced built-ins of every registry whose names model files store, by registry."""
    return {what: reg.replaced() for what, reg in _IN_FILES.items() if reg.replaced()}
