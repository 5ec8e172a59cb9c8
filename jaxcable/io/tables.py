"""Typed, checked access to the tables of jaxcable's TOML files (study files and cable files): every
unknown key, wrong type or bad value is one ValueError line naming the key as ``table.key`` and its value.
"""

from __future__ import annotations

import math

from ..runtime.inputs import check_integer

__all__ = ["Table", "check_number", "check_integer", "check_name"]


class Table:
    """Typed, checked access to one TOML table: every unknown key, wrong type or bad value is a one-line
    ValueError naming the key as ``where.key``."""

    def __init__(self, raw, where: str, known):
        if not isinstance(raw, dict):
            raise ValueError(f"{where}={raw!r} is invalid: it must be a table")
        self.raw, self.where = raw, where
        for key in raw:
            if key not in known:
                raise ValueError(f"{self.name(key)} is an unknown key (known: {', '.join(sorted(known))})")

    def name(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def __contains__(self, key: str) -> bool:
        return key in self.raw

    def table(self, key: str, known) -> Table:
        return Table(self.raw.get(key, {}), self.name(key), known)

    def number(self, key: str, default=None, positive: bool = True, minimum: float | None = None) -> float:
        return check_number(self.raw.get(key, default), self.name(key), positive, minimum)

    def integer(self, key: str, default: int, minimum: int, maximum: int | None = None) -> int:
        return check_integer(self.raw.get(key, default), self.name(key), minimum, maximum)

    def integers(self, key: str, default: list, minimum: int, maximum: int | None = None) -> list[int]:
        values = self.list(key, default, "a list of integers")
        return [check_integer(value, self.name(key), minimum, maximum) for value in values]

    def boolean(self, key: str, default: bool) -> bool:
        value = self.raw.get(key, default)
        if not isinstance(value, bool):
            raise ValueError(f"{self.name(key)}={value!r} is invalid: true or false")
        return value

    def string(self, key: str, default: str, allowed=None, what: str = "a string") -> str:
        value = self.raw.get(key, default)
        if not isinstance(value, str) or (allowed is not None and value not in allowed):
            choices = what if allowed is None else " or ".join(repr(a) for a in allowed)
            raise ValueError(f"{self.name(key)}={value!r} is invalid: {choices}")
        return value

    def list(self, key: str, default, what: str) -> list:
        value = self.raw.get(key, default)
        if not isinstance(value, list):
            raise ValueError(f"{self.name(key)}={value!r} is invalid: {what}")
        return value

    def cable(self, key: str = "cable"):
        """``(Cable, fields)`` from the sub-table ``key`` of `Cable` fields in SI units (validated)."""
        from ..physics.cable import Cable

        fields = self.table(key, set(Cable.__dataclass_fields__))
        for name, value in fields.raw.items():
            check_number(value, fields.name(name), positive=False)
        return Cable(**fields.raw), dict(fields.raw)


def check_name(value, default: str) -> str:
    """A study's ``name``, the stem of its output files: a plain file name (no folder, not ``.`` or
    ``..``, no path separator), so every output lands inside ``--out``; ValueError naming it otherwise."""
    value = default if value is None else value
    if (not isinstance(value, str) or not value.strip() or value in (".", "..") or "/" in value or "\\" in value
            or "\0" in value):
        raise ValueError(f"name={value!r} is invalid: it must be a plain file name (no folder), the stem of the "
                         "output files")
    return value


def check_number(value, name: str, positive: bool = True, minimum: float | None = None) -> float:
    """``value`` as a finite float (positive, or at least ``minimum``); ValueError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{name}={value!r} is invalid: it must be a finite number")
    if positive and value <= 0:
        raise ValueError(f"{name}={value!r} is invalid: it must be positive")
    if minimum is not None and value < minimum:
        raise ValueError(f"{name}={value!r} is invalid: it must be >= {minimum:g}")
    return float(value)
