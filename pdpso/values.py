"""The base of pdpso's settings objects (:class:`Settings`): frozen dataclasses that derive
variants with :meth:`~Settings.replace` and round-trip through plain dicts, so that checkpoints,
summaries and TOML tables are made from them rather than re-listed."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, ClassVar, Self

from pdpso.checks import strict_keywords
from pdpso.exceptions import ConfigError, UnknownOptionError

#: what :meth:`Settings._read` returns for a value that stands for the field's default
DEFAULT: Any = object()
#: the annotations of integer fields (counts, seeds): :meth:`Settings.from_dict` hands their
#: values to the constructor as they are, which refuses anything but an integer
COUNTS = ("int", "int | None")


class Settings:
    """Mixin of a frozen settings dataclass: ``replace``, ``to_dict``, ``from_dict`` and (with
    ``repr=False`` on the dataclass) a repr of the fields that differ from their defaults."""

    #: the name a bad :meth:`from_dict` argument is reported under (``"cost"``, ``"run"``)
    label: ClassVar[str] = "settings"

    def replace(self, **changes: Any) -> Self:
        """A copy with some fields changed, validated like a new one.

        Raises:
            UnknownOptionError: a name that is not a field.
        """
        return dataclasses.replace(self, **changes)  # type: ignore[type-var]

    def to_dict(self) -> dict[str, Any]:
        """The fields by name (each class states what it writes differently)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}  # type: ignore[arg-type]

    @classmethod
    @strict_keywords
    def from_dict(cls, d: Mapping[str, Any]) -> Self:
        """The settings of a :meth:`to_dict` dict (a missing field: its default). An integer
        field's value goes to the constructor as it is (a string or a float is refused there);
        the others are decoded by :meth:`_read`.

        Args:
            d: some of the fields, by name.

        Raises:
            UnknownOptionError: a key that is no field, naming it.
            ConfigError: a bad value, naming its field.
        """
        if not isinstance(d, Mapping):
            raise ConfigError(cls.label, f"a mapping of {cls.__name__}'s fields", d)
        types = {f.name: f.type for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
        known = list(types)
        kwargs: dict[str, Any] = {}
        for key, value in d.items():
            if key not in known:
                raise UnknownOptionError(f"{cls.__name__}.from_dict", key, known)
            if types[key] in COUNTS and value is not None:
                kwargs[key] = value  # a count as written: "20" or 2.5 is refused, not decoded
                continue
            value = cls._read(key, value)
            if value is not DEFAULT:
                kwargs[key] = value
        return cls(**kwargs)

    @classmethod
    def _read(cls, key: str, value: Any) -> Any:
        """A field's value as a file writes it -> the constructor's (:data:`DEFAULT`: leave the
        field at its default). Here: as it is; a class whose :meth:`to_dict` encodes a value
        decodes it here."""
        return value

    def __repr__(self) -> str:
        changed = [
            f"{f.name}={getattr(self, f.name)!r}"
            for f in dataclasses.fields(self)  # type: ignore[arg-type]
            if getattr(self, f.name) != f.default
        ]
        return f"{type(self).__name__}({', '.join(changed)})"
