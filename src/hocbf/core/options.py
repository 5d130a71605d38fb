"""Parsing of the string-valued options (enums) that the public API accepts."""

from __future__ import annotations

import enum
from typing import TypeVar

from hocbf.errors import SettingError

E = TypeVar("E", bound=enum.Enum)


def parse_option(cls: type[E], value: E | str, name: str) -> E:
    """``value`` as a member of ``cls`` (a member, or a member's value); a SettingError
    (a ValueError) naming ``name`` and the valid values otherwise."""
    if isinstance(value, cls):
        return value
    if isinstance(value, str):  # a str equals exactly the str values it hashes with
        member = cls._value2member_map_.get(value)
        if member is not None:
            return member
    for member in cls:
        if value == member.value:
            return member
    raise SettingError(f"{name} must be one of {[m.value for m in cls]}, got {value!r}")
