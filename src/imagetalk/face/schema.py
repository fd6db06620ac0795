"""A small JSON Schema checker for Image Talk's own data files.

Only the keywords our schemas use are understood: ``type``, ``const``,
``enum``, ``required``, ``properties``, ``items``, ``minItems``,
``maxItems``, ``minimum`` and ``exclusiveMinimum``. That keeps ``jsonschema``
out of the dependencies while the schema file stays the one description of
the format (editors and other tools can read it with any full validator).
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from importlib import resources
from typing import Any

__all__ = ["load_schema", "schema_errors"]

_TYPES: dict[str, tuple[type, ...]] = {
    "object": (dict,),
    "array": (list,),
    "string": (str,),
    "number": (int, float),
    "integer": (int,),
    "boolean": (bool,),
    "null": (type(None),),
}


def load_schema(name: str) -> dict[str, Any]:
    """A schema from package data (``imagetalk/data/<name>``)."""
    return json.loads((resources.files("imagetalk") / "data" / name).read_text(encoding="utf-8"))


def _is_type(value: Any, name: str) -> bool:
    # JSON has no separate boolean-as-number: True must not pass as a number.
    if isinstance(value, bool) and name in ("number", "integer"):
        return False
    if name == "integer" and isinstance(value, float):
        return value.is_integer()
    return isinstance(value, _TYPES[name])


def schema_errors(value: Any, schema: dict[str, Any], path: str = "") -> Iterator[tuple[str, str]]:
    """Every place where ``value`` breaks ``schema``, as ``(field, problem)``.

    Parameters
    ----------
    value : any
        Parsed JSON.
    schema : dict
        A JSON Schema using only the keywords listed in the module docstring.
    path : str
        Where ``value`` is, for the messages: ``"vertices[3][0]"``.

    Yields
    ------
    (str, str)
        The field's path (``"(root)"`` for the document) and what is wrong with it.

    Examples
    --------
    >>> list(schema_errors({"a": "x"}, {"properties": {"a": {"type": "number"}}}))
    [('a', 'is a string, not a number')]
    """
    where = path or "(root)"
    expected = schema.get("type")
    if expected is not None:
        names = expected if isinstance(expected, list) else [expected]
        if not any(_is_type(value, n) for n in names):
            yield where, f"is {_describe(value)}, not {' or '.join(_article(n) for n in names)}"
            return
    if "const" in schema and value != schema["const"]:
        yield where, f"is {value!r}, must be {schema['const']!r}"
    if "enum" in schema and value not in schema["enum"]:
        yield where, f"is {value!r}, must be one of {', '.join(map(repr, schema['enum']))}"
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if "minimum" in schema and value < schema["minimum"]:
            yield where, f"is {value!r}, must be at least {schema['minimum']}"
        if "exclusiveMinimum" in schema and value <= schema["exclusiveMinimum"]:
            yield where, f"is {value!r}, must be more than {schema['exclusiveMinimum']}"
    if isinstance(value, dict):
        for key in schema.get("required", ()):
            if key not in value:
                yield (f"{path}.{key}" if path else key), "is missing"
        for key, sub in schema.get("properties", {}).items():
            if key in value:
                yield from schema_errors(value[key], sub, f"{path}.{key}" if path else key)
    if isinstance(value, list):
        if "minItems" in schema and len(value) < schema["minItems"]:
            yield where, f"has {len(value)} items, needs at least {schema['minItems']}"
        if "maxItems" in schema and len(value) > schema["maxItems"]:
            yield where, f"has {len(value)} items, allows at most {schema['maxItems']}"
        if "items" in schema:
            for i, item in enumerate(value):
                yield from schema_errors(item, schema["items"], f"{path}[{i}]")


def _describe(value: Any) -> str:
    for name in ("boolean", "integer", "number", "string", "array", "object", "null"):
        if _is_type(value, name):
            return _article(name)
    return type(value).__name__


def _article(name: str) -> str:
    return f"an {name}" if name[0] in "aeiou" else f"a {name}"
