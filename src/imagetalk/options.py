"""Every user-settable value declares its range and help once, as dataclass field metadata.

The settings classes (:class:`imagetalk.settings.Settings`, ``LifeSettings``, ``TimingRules``) declare
their fields with :func:`option`. The command line's options, the web app's request model and the
checks all read that one declaration, so a default or a range can never disagree between them.

>>> from dataclasses import dataclass
>>> @dataclass(frozen=True)
... class Speed:
...     rate: float = option(1.0, "speaking rate", flag="--rate", low=0.5, high=2.0)
...     def __post_init__(self):
...         check_options(self)
>>> Speed(3.0)
Traceback (most recent call last):
...
imagetalk.errors.SettingsError: --rate 3 is out of range; use 0.5 to 2 (default 1)
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from imagetalk.errors import SettingsError

__all__ = ["Option", "option", "option_of", "default_of", "options", "check_options", "add_option_arguments"]


@dataclass(frozen=True)
class Option:
    """What a user needs to know about one setting.

    Attributes
    ----------
    help : str
        One line for ``--help`` and the web page.
    flag : str or None
        The command-line option (``"--rate"``); ``None`` for values no front end exposes.
    low, high : float or None
        The inclusive range of a number.
    unit : str
        Named after the range in messages (``"pixels"``).
    choices : tuple of str or None
        The allowed values of a string.
    metavar : str or None
        How ``--help`` names the value.
    invert : bool
        The flag switches a true default off (``--no-blink`` sets ``blink`` false).
    """

    help: str
    flag: str | None = None
    low: float | None = None
    high: float | None = None
    unit: str = ""
    choices: tuple[str, ...] | None = None
    metavar: str | None = None
    invert: bool = False

    def range_text(self) -> str:
        """``"0.5 to 2"``, with the unit if any; ``""`` when the value has no range."""
        if self.low is None or self.high is None:
            return ""
        return f"{self.low:g} to {self.high:g}" + (f" {self.unit}" if self.unit else "")


def option(default: Any = dataclasses.MISSING, help: str = "", *, default_factory: Any = dataclasses.MISSING,
           **facts: Any) -> Any:
    """A dataclass field with its :class:`Option` metadata: ``rate: float = option(1.0, "speaking rate", ...)``.

    Parameters
    ----------
    default : object
        The field's default (or give ``default_factory``).
    help : str
        One line of help.
    **facts
        The other attributes of :class:`Option` (``flag``, ``low``, ``high``, ``unit``, ``choices``, ...).
    """
    metadata = {"option": Option(help, **facts)}
    if default_factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


def option_of(cls: type, name: str) -> Option:
    """The :class:`Option` of field ``name`` of the dataclass ``cls``."""
    for item in dataclasses.fields(cls):
        if item.name == name and "option" in item.metadata:
            return item.metadata["option"]
    raise KeyError(f"{cls.__name__} has no option {name!r}")


def default_of(cls: type, name: str) -> Any:
    """The default of field ``name`` of the dataclass ``cls`` (its factory called, if it has one)."""
    for item in dataclasses.fields(cls):
        if item.name == name:
            return item.default_factory() if item.default is dataclasses.MISSING else item.default
    raise KeyError(f"{cls.__name__} has no field {name!r}")


def options(cls: type) -> Iterator[tuple[dataclasses.Field, Option]]:
    """Each field of ``cls`` that declares an :class:`Option`, in order."""
    for item in dataclasses.fields(cls):
        if "option" in item.metadata:
            yield item, item.metadata["option"]


def _default_text(item: dataclasses.Field) -> str:
    if item.default is dataclasses.MISSING or item.default is None:
        return ""
    return f" (default {item.default:g})" if isinstance(item.default, int | float) else ""


def check_options(value: Any) -> None:
    """Raise :class:`~imagetalk.errors.SettingsError` naming the first field out of its range or choices.

    ``None`` passes (an optional value left unset), and so do fields without an :class:`Option`.
    """
    for item, facts in options(type(value)):
        current = getattr(value, item.name)
        if current is None:
            continue
        name = facts.flag or item.name
        if facts.choices is not None and current not in facts.choices:
            raise SettingsError(f"unknown {name} {current!r}; use one of: {', '.join(facts.choices)}")
        if facts.low is not None and facts.high is not None:
            number = float(current)
            if not (math.isfinite(number) and facts.low <= number <= facts.high):
                raise SettingsError(f"{name} {number:g} is out of range; use {facts.range_text()}"
                                    f"{_default_text(item)}")


#: How a setting's annotation (a string: the settings modules use ``from __future__ import annotations``) is read
#: from the command line; anything else (a name, a comma list) is read as text.
_ARGUMENT_TYPES = {"int": int, "float": float}


def _add_argument(command: argparse.ArgumentParser, item: dataclasses.Field, facts: Option, default: object) -> None:
    """One option, with its help, range and default, from the setting's own declaration."""
    text = facts.help
    if facts.range_text():
        text += f", {facts.range_text()}"
    if facts.invert or isinstance(default, bool):
        command.add_argument(facts.flag, action="store_true", help=text)
        return
    if default not in (None, ()):
        text += f" (default {default:g})" if isinstance(default, int | float) else f" (default {default})"
    kind = _ARGUMENT_TYPES.get(str(item.type).removesuffix(" | None"), str)
    command.add_argument(facts.flag, type=kind, default=None if default == () else default, choices=facts.choices,
                         metavar=facts.metavar, help=text)


def add_option_arguments(command: argparse.ArgumentParser, classes: tuple[type, ...], **defaults: object) -> None:
    """A command-line option for every field of ``classes`` that declares a flag; ``defaults`` overrides a few."""
    for cls in classes:
        for item, facts in options(cls):
            if facts.flag is not None:
                _add_argument(command, item, facts, defaults.get(item.name, item.default))
