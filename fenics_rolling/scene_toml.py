"""The machinery of scene files: keys declared with their unit and check, their validation, and
reading and writing TOML.

`fenics_rolling.scene` declares the sections with the helpers here, one per kind of key:
``quantity(unit, gt=, ge=, lt=, le=, auto=, none=)`` (a finite float; ints are accepted and
converted, bools are not; optionally the string "auto" or "none" too), ``integer(unit, ge=,
choices=)``, ``choice(choices)``, ``flag()`` and ``points(unit)`` (a list of [x, y] pairs).
Each stores the unit in the field's ``metadata["unit"]`` (written by `scene_to_toml` as a
comment) and its check in ``metadata["check"]``; `validate` applies them.
A failed check raises `SceneError` as ``section.key = value: what is allowed``.

`read_sections` reads a scene file onto the embedded default scene and applies ``--set``
overrides (`fenics_rolling.scene.load_scene` builds the `Scene` of them); `scene_to_dict` and
`scene_to_toml` write a scene back (and are imported from `fenics_rolling.scene`).
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import importlib.resources
import math
import os
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import field
from pathlib import Path
from typing import Any, NoReturn


class SceneError(ValueError):
    """Invalid scene: a one-line message naming the key, the value and what is allowed;
    ``key``: the "section.key" it is about, where it is about one (``fail``)."""

    def __init__(self, message: str, key: str | None = None) -> None:
        super().__init__(" ".join(str(message).split("\n")))
        self.key = key


# --------------------------------------------------------------------------------------------
# Messages
# --------------------------------------------------------------------------------------------


def fmt(value: object) -> str:
    """Format an offending value for a message (``repr``; tuples shown as TOML-like lists)."""
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(fmt(item) for item in value) + "]"
    if isinstance(value, bool):
        return "true" if value else "false"     # as the scene file writes it
    if isinstance(value, float):
        return repr(float(value))        # numpy 2's repr of its scalars names the type
    return repr(value)


def num(value: float) -> str:
    """Format a derived number (a bound, a centre, ...) compactly for a message."""
    return format(value, ".10g")


def fail(name: str, value: object, allowed: str) -> NoReturn:
    """Raise `SceneError` as ``name = value: allowed``."""
    raise SceneError(f"{name} = {fmt(value)}: {allowed}", key=name.split("[", 1)[0])


#: A bound of a range (``None``: no bound).
Bound = float | None


def _to_float(name: str, value: object) -> float:
    """Return ``value`` as a finite float; ints are accepted, bools and everything else are not."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        fail(name, value, "must be a number")
    try:
        result = float(value)
    except OverflowError:
        fail(name, value, "must be a finite number")
    if not math.isfinite(result):
        fail(name, value, "must be a finite number")
    return result


def _range_text(gt: Bound, ge: Bound, lt: Bound, le: Bound) -> str | None:
    """The range the bounds allow, e.g. ``> 0`` or ``in (-1, 0.5)``; None without bounds."""
    low = gt if gt is not None else ge
    high = lt if lt is not None else le
    if low is not None and high is not None:
        left = "(" if gt is not None else "["
        right = ")" if lt is not None else "]"
        return f"in {left}{num(low)}, {num(high)}{right}"
    for sign, bound in ((">", gt), (">=", ge), ("<", lt), ("<=", le)):
        if bound is not None:
            return f"{sign} {num(bound)}"
    return None


def _check_range(name: str, value: float, gt: Bound, ge: Bound, lt: Bound, le: Bound) -> None:
    """Raise `SceneError` unless ``value`` satisfies all the given bounds, e.g. with ``must be
    > 0`` or ``must be in (-1, 0.5)``."""
    if (
        (gt is None or value > gt)
        and (ge is None or value >= ge)
        and (lt is None or value < lt)
        and (le is None or value <= le)
    ):
        return
    fail(name, value, f"must be {_range_text(gt, ge, lt, le)}")


def _choices_text(choices: Sequence[object]) -> str:
    """Describe a set of allowed values, e.g. ``must be one of 'a', 'b'``."""
    if len(choices) == 1:
        return f"must be {fmt(choices[0])}"
    return "must be one of " + ", ".join(fmt(choice) for choice in choices)


def _is_list(value: object) -> bool:
    """Whether ``value`` is a TOML array (a sequence that is not a string)."""
    return isinstance(value, Sequence) and not isinstance(value, (str, bytes, Mapping))


# --------------------------------------------------------------------------------------------
# Declarations: one helper per kind of key, and the validation that reads them
# --------------------------------------------------------------------------------------------

#: A field's check: (full key name, value) -> the coerced value, or raise `SceneError`.
Check = Callable[[str, Any], Any]


def _declare(unit: str, check: Check, allowed: str) -> Any:
    """A required dataclass field with its SI unit (``"-"``: dimensionless), its check and
    the values it allows in words (``allowed``: the keys' reference, ``fenics_rolling.keys``;
    a section's checks across its keys come on top)."""
    return field(metadata={"unit": unit, "check": check, "allowed": allowed})


def quantity(unit: str, *, gt: Bound = None, ge: Bound = None, lt: Bound = None,
             le: Bound = None, auto: bool = False, none: bool = False) -> Any:
    """A float key in ``unit`` within the given bounds (none: any finite value). Ints are
    accepted and converted; bools, other types and non-finite values are not. With ``auto``
    the string "auto" is accepted too (the section resolves it from other keys); with ``none``
    the string "none" (the key is not used: one of a section's ``one_of`` keys)."""
    word = "auto" if auto else "none" if none else None

    def check(name: str, value: Any) -> float | str:
        if word is not None and value == word:
            return value
        if word is not None and isinstance(value, str):
            fail(name, value, f"must be '{word}' or a number")
        result = _to_float(name, value)
        _check_range(name, result, gt, ge, lt, le)
        return result

    bounds = _range_text(gt, ge, lt, le)
    allowed = "a number" + (f" {bounds}" if bounds else "")
    return _declare(unit, check, allowed + (f', or "{word}"' if word else ""))


def integer(unit: str, *, ge: int | None = None, choices: Sequence[int] | None = None) -> Any:
    """An int key (not a bool, not a float) in ``unit``, >= ``ge`` and/or one of ``choices``."""

    def check(name: str, value: Any) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            fail(name, value, "must be an integer")
        if choices is not None and value not in choices:
            fail(name, value, _choices_text(choices))
        _check_range(name, value, None, ge, None, None)
        return value

    allowed = ("one of " + ", ".join(map(str, choices)) if choices is not None
               else f"an integer {_range_text(None, ge, None, None)}" if ge is not None
               else "an integer")
    return _declare(unit, check, allowed)


def choice(choices: Sequence[str], unit: str = "-") -> Any:
    """A string key that must be one of ``choices``."""

    def check(name: str, value: Any) -> str:
        if not isinstance(value, str) or value not in choices:
            fail(name, value, _choices_text(choices))
        return value

    return _declare(unit, check, "one of " + ", ".join(f'"{c}"' for c in choices))


def flag(unit: str = "-") -> Any:
    """A bool key (``true`` or ``false``)."""

    def check(name: str, value: Any) -> bool:
        if not isinstance(value, bool):
            fail(name, value, "must be true or false")
        return value

    return _declare(unit, check, "true or false")


def points(unit: str) -> Any:
    """A list of ``[x, y]`` pairs of finite numbers in ``unit``, stored as a tuple of float
    pairs; may be empty; or "auto" (the scene resolves it from the wheel)."""

    def check(name: str, value: Any) -> tuple[tuple[float, float], ...] | str:
        if value == "auto":
            return value
        if not _is_list(value):
            fail(name, value, "must be 'auto' or a list of [x, y] pairs")
        converted = []
        for i, pair in enumerate(value):
            item = f"{name}[{i}]"
            if not _is_list(pair) or len(pair) != 2:
                fail(item, pair, "must be an [x, y] pair of numbers")
            converted.append((_to_float(f"{item}[0]", pair[0]), _to_float(f"{item}[1]", pair[1])))
        return tuple(converted)

    return _declare(unit, check, 'a list of [x, y] pairs, or "auto"')


def validate(section: Any, *keys: str) -> None:
    """Coerce and check the fields ``keys`` of the section dataclass ``section`` (all of them, in
    declaration order, if none are given) by the checks declared in their metadata, in the
    order given. The first failure raises `SceneError`, naming the key ``table.key`` where the
    table is the class name in lower case."""
    table = type(section).__name__.lower()
    declared = {f.name: f for f in dataclasses.fields(section)}
    for key in keys or declared:
        check = declared[key].metadata["check"]
        object.__setattr__(section, key, check(f"{table}.{key}", getattr(section, key)))


class Section:
    """Base of a scene section, a frozen dataclass of declared keys named after its TOML table
    (``Wheel``: ``[wheel]``). Building one checks each key by its declaration (`validate`); a
    section with checks across its keys overrides ``__post_init__`` to add them.

    ``one_of``: keys that are alternatives, exactly one of them a number and the others "none"
    (checked by the section). Where the scene file (or the tables given) or the ``--set``
    overrides name any of them, `read_sections` sets those of them that they do not name to
    "none": ``--set steady.moment=1450`` replaces the default's ``steady.slip_ratio``."""

    one_of: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        validate(self)


# --------------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=1)
def _parsed_defaults() -> dict[str, dict[str, Any]]:
    """The embedded default scene, parsed once (never mutate: use `_default_data`)."""
    resource = importlib.resources.files("fenics_rolling") / "scenes" / "default.toml"
    return tomllib.loads(resource.read_text(encoding="utf-8"))


def _default_data(sections: Mapping[str, type]) -> dict[str, dict[str, Any]]:
    """Fresh, mutable copy of the embedded default scene, checked against ``sections``."""
    data = copy.deepcopy(_parsed_defaults())
    _check_structure(data, sections)
    return data


def _read_toml(path: Path) -> dict[str, Any]:
    """Read and parse a TOML file, turning every failure into a one-line `SceneError`."""
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise SceneError(f"cannot read scene file '{path}': {err.strerror or err}") from err
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as err:
        raise SceneError(f"invalid TOML in '{path}': not UTF-8 ({err.reason})") from err
    except tomllib.TOMLDecodeError as err:
        raise SceneError(f"invalid TOML in '{path}': {err}") from err


def _allowed_keys(cls: type) -> list[str]:
    return sorted(f.name for f in dataclasses.fields(cls))


def _check_key(section: str, key: str | None, sections: Mapping[str, type]) -> None:
    """Raise `SceneError` unless ``section`` is a section and ``key`` (if given) one of its keys."""
    if section not in sections:
        raise SceneError(f"unknown section '{section}' (allowed: {', '.join(sorted(sections))})")
    allowed = _allowed_keys(sections[section])
    if key is not None and key not in allowed:
        raise SceneError(f"unknown key '{section}.{key}' (allowed: {', '.join(allowed)})")


def _check_structure(data: Mapping[str, Any], sections: Mapping[str, type]) -> None:
    """Check that ``data`` has only known sections, each a table with only known keys."""
    for section, table in data.items():
        _check_key(section, None, sections)
        if not isinstance(table, Mapping):
            fail(section, table, f"must be a table (section [{section}])")
        for key in table:
            _check_key(section, key, sections)


def _parse_override(item: str, sections: Mapping[str, type]) -> tuple[str, str, Any]:
    """Split a ``--set`` string ``section.key=value`` into its parts, parsing the value."""
    if not isinstance(item, str):
        raise SceneError(f"--set {fmt(item)}: expected section.key=value")
    name, sep, text = item.partition("=")
    parts = name.strip().split(".")
    if not sep or len(parts) != 2 or not all(parts):
        raise SceneError(f"--set {item!r}: expected section.key=value")
    section, key = parts
    _check_key(section, key, sections)
    try:
        parsed = tomllib.loads("v = " + text)
    except tomllib.TOMLDecodeError:
        parsed = {}
    value = parsed["v"] if list(parsed) == ["v"] else text.strip()
    return section, key, value


def noting_defaults(err: SceneError, given: set[str]) -> SceneError:
    """``err``, saying so where the key it names is not one the user gave (``given``: their
    "section.key" names): a default that conflicts with the user's other values."""
    name = err.key
    if name is None or name in given:
        return err
    return SceneError(f"{err} ({name} is the default's value, not one you set: set {name} to "
                      "change it)")


def read_sections(
    path: str | os.PathLike[str] | None,
    overrides: Sequence[str],
    sections: Mapping[str, type],
    data: Mapping[str, Any] | None = None,
) -> tuple[dict[str, Any], set[str], dict[str, Any]]:
    """The validated section objects ``{name: sections[name](**table)}`` of the embedded default
    scene updated by the file ``path`` (or the tables ``data``, e.g. a run.json's resolved
    scene) and then by the ``--set`` strings ``overrides``, as
    `fenics_rolling.scene.load_scene` describes, the "section.key" names the user gave, and
    the file's own tables (or ``data``).
    Where the file or the overrides name any of a section's ``one_of`` keys, the others of them
    become "none" first (`Section`)."""
    if isinstance(overrides, str):
        raise TypeError("overrides must be a sequence of strings, not a single string")
    user: dict[str, Any] = dict(data or {}) if path is None else _read_toml(Path(path))
    _check_structure(user, sections)
    # two layers on the default: the file (or data), then all the --set overrides together
    layers = [{section: dict(table) for section, table in user.items()}, {}]
    for item in overrides:
        section, key, value = _parse_override(item, sections)
        layers[1].setdefault(section, {})[key] = value
    data = _default_data(sections)
    for layer in layers:
        for section, table in layer.items():
            one_of = getattr(sections[section], "one_of", ())
            if any(key in table for key in one_of):
                data[section].update(dict.fromkeys(one_of, "none"))
            data[section].update(table)
    given = {f"{section}.{key}" for layer in layers for section, table in layer.items()
             for key in table}
    built = {}
    for name, cls in sections.items():
        table = data[name]
        missing = sorted(set(_allowed_keys(cls)) - set(table))
        if missing:
            raise SceneError(f"section '{name}' is missing keys: {', '.join(missing)}")
        try:
            built[name] = cls(**table)
        except SceneError as err:
            raise noting_defaults(err, given) from None
    return built, given, user


# --------------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------------


def _plain(value: Any) -> Any:
    """Tuples -> lists, recursively."""
    if isinstance(value, (list, tuple)):
        return [_plain(item) for item in value]
    return value


def _keys(scene: Any) -> list[tuple[str, list[tuple[dataclasses.Field[Any], Any]]]]:
    """``[(section name, [(field, value), ...]), ...]`` of a scene, in declaration order."""
    result = []
    for section_field in dataclasses.fields(scene):
        section = getattr(scene, section_field.name)
        values = [(f, getattr(section, f.name)) for f in dataclasses.fields(section)]
        result.append((section_field.name, values))
    return result


def scene_to_dict(scene: Any) -> dict[str, dict[str, Any]]:
    """Plain nested dict ``{section: {key: value}}`` of a scene (JSON-serialisable, lists only)."""
    return {name: {f.name: _plain(value) for f, value in keys} for name, keys in _keys(scene)}


_TOML_ESCAPES = {
    '"': '\\"',
    "\\": "\\\\",
    "\b": "\\b",
    "\t": "\\t",
    "\n": "\\n",
    "\f": "\\f",
    "\r": "\\r",
}


def _toml_string(text: str) -> str:
    out = []
    for char in text:
        if char in _TOML_ESCAPES:
            out.append(_TOML_ESCAPES[char])
        elif ord(char) < 0x20 or ord(char) == 0x7F:
            out.append(f"\\u{ord(char):04x}")
        else:
            out.append(char)
    return '"' + "".join(out) + '"'


def _toml_value(value: Any) -> str:
    """TOML literal of a bool, int, float, string or (nested) list of those."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"cannot write non-finite float {value!r}")
        return repr(float(value))        # a numpy scalar too (numpy 2's repr names its type)
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(item) for item in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} value {value!r} as TOML")


def scene_to_toml(scene: Any) -> str:
    """TOML text of a scene, with a unit comment per key; ``load_scene`` of it equals ``scene``.

    Floats are written with ``repr`` so that they round-trip exactly.
    """
    lines = ["# fenics_rolling scene (SI units)"]
    for name, keys in _keys(scene):
        lines += ["", f"[{name}]"]
        for f, value in keys:
            entry = f"{f.name} = {_toml_value(value)}"
            unit = f.metadata.get("unit")
            lines.append(f"{entry:<39} # {unit}" if unit else entry)
    return "\n".join(lines) + "\n"
