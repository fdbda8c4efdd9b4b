"""Change simulator settings by dotted keys, as ``iso simulate --set key=value`` gives them.

Values are TOML literals (``6``, ``0.02``, ``[0.02, 0.02, 0.03]``, ``true``, ``"opk"``); a bare word is a string;
``none`` clears an optional value. A 3-vector setting also takes one number for all three components; a list of
3-vectors (``rig.boresights_deg=[[1, -1, 0.5], [0, 0, 0]]``) a list of them; a list of texts also bare words
(``rig.cameras=[nadir, forward-45]``). An
unknown key, a value of the wrong type or an impossible value is an :class:`InputError` whose column is the key.
"""

import dataclasses
import numbers
import tomllib
import types
import typing

from iso.errors import InputError
from iso.simulate.settings import Settings

#: Short keys accepted by :func:`apply_overrides`, for the settings changed most often.
ALIASES = {"strips": "plan.strips", "images_per_strip": "plan.images_per_strip", "height_agl_m": "plan.height_agl_m",
           "cross_strips": "plan.cross_strips", "boresight_deg": "mount.boresight_deg",
           "tie_per_image": "points.tie_per_image", "gcps": "points.gcps", "check_points": "points.check_points",
           "sigma_px": "observations.sigma_px"}
#: Setting one of a pair clears the other (both cannot hold at once).
EXCLUSIVE = {"plan.exposure_interval_s": "plan.forward_overlap_pct",
             "plan.forward_overlap_pct": "plan.exposure_interval_s"}


def setting_keys(settings: Settings) -> list[str]:
    """Every dotted key of the tree, in declaration order."""
    return [f"{s.name}.{k.name}" for s in dataclasses.fields(settings) if s.name != "preset"
            for k in dataclasses.fields(getattr(settings, s.name))]


def _parse_literal(text: str):
    text = text.strip()
    if text.lower() in ("none", "null"):
        return None
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text  # a bare word: a string


def _coerce(key: str, value, hint):
    """``value`` (from TOML) as the type ``hint`` of the setting ``key``, or InputError."""
    def bad(expected):
        return InputError(f"must be {expected}, got {value!r}", column=key)

    args = typing.get_args(hint)
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        if value is None:
            return None
        hint = next(a for a in args if a is not type(None))
        args = typing.get_args(hint)
    elif value is None:
        raise bad("a value (it cannot be unset)")
    if hint is bool:
        if not isinstance(value, bool):
            raise bad("true or false")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise bad("an integer")
        return int(value)
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise bad("a number")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise bad("a text")
        return value
    if typing.get_origin(hint) is tuple:
        variable = len(args) == 2 and args[1] is Ellipsis
        n = None if variable else len(args)
        if args and args[0] is str:  # a list of texts; a bare "[a, b]" or "a, b" is split at the commas
            if isinstance(value, str):
                value = [w.strip().strip("\"'") for w in value.strip().strip("[]").split(",") if w.strip()]
            if not isinstance(value, list) or not all(isinstance(x, str) for x in value):
                raise bad("a list of texts")
            return tuple(value)
        if args and typing.get_origin(args[0]) is tuple:  # a list of vectors, e.g. one per camera
            if not isinstance(value, list):
                raise bad("a list of lists of numbers")
            return tuple(_coerce(key, x, args[0]) for x in value)
        if isinstance(value, numbers.Real) and not isinstance(value, bool) and n is not None:
            value = [value] * n  # one number for every component
        if not isinstance(value, list) or (n is not None and len(value) != n):
            raise bad(f"a list of {n if n else 'any number of'} numbers")
        if any(isinstance(x, bool) or not isinstance(x, numbers.Real) for x in value):
            raise bad("a list of numbers")
        return tuple(float(x) for x in value)
    raise TypeError(f"no coercion for {hint!r}")  # pragma: no cover


def resolve_key(settings: Settings, key: str) -> str:
    """A dotted key (or an alias of :data:`ALIASES`) -> the full dotted key; InputError if unknown."""
    key = ALIASES.get(key.strip(), key.strip())
    if key not in setting_keys(settings):
        sections = [s.name for s in dataclasses.fields(settings) if s.name != "preset"]
        section = key.split(".")[0]
        if section in sections:
            known = [k for k in setting_keys(settings) if k.startswith(section + ".")]
            raise InputError(f"unknown setting {key!r}; {section} has {', '.join(known)}", column=key)
        raise InputError(f"unknown setting {key!r}; sections are {', '.join(sections)} (and the short keys "
                         f"{', '.join(ALIASES)})", column=key)
    return key


def apply_overrides(settings: Settings, items) -> Settings:
    """Apply ``key=value`` texts (in order) to ``settings``; returns the new, validated tree."""
    pending: dict[str, dict] = {}
    given: dict[str, object] = {}
    for item in items:
        if "=" not in item:
            raise InputError(f"expected key=value, got {item!r}", column=item.strip() or None)
        raw_key, text = item.split("=", 1)
        key = resolve_key(settings, raw_key)
        section, name = key.split(".")
        hint = typing.get_type_hints(type(getattr(settings, section)))[name]
        value = given[key] = _coerce(key, _parse_literal(text), hint)
        pending.setdefault(section, {})[name] = value
        other = EXCLUSIVE.get(key)
        if other and value is not None:
            if given.get(other) is not None:
                raise InputError(f"excludes {other}; give only one of them", column=key)
            pending[section][other.split(".")[1]] = None
    changed = {}
    for section, values in pending.items():
        changed[section] = dataclasses.replace(getattr(settings, section), **values)
    return dataclasses.replace(settings, **changed)
