"""Typed dataclass configs: recipe files, dotted command-line overrides, saving.

Every command of dpkit is configured by one dataclass. Values come, in order of
precedence, from the dataclass defaults, a YAML/JSON recipe (``--config FILE``)
and dotted overrides on the command line (``--env.control_hz 10`` or
``--env.control_hz=10``). Nothing in a config is ever executed: recipe files are
read with ``yaml.safe_load`` and every value is checked against the field's type.

Why not draccus or tyro: both were tried. draccus turns ``--obs state,rgb`` into a
tuple of characters and answers a bad value with a traceback; tyro wants
``--obs state rgb`` and builds a large argparse tree per command. What dpkit needs
(strict unknown-key errors, comma lists, positional inputs, one-line errors) is a
small, readable layer over :mod:`dataclasses`, so it lives here.
"""

from __future__ import annotations

import dataclasses
import json
import types
import typing
from pathlib import Path
from typing import Any, Literal, Union, get_args, get_origin, get_type_hints

import yaml


class DpkitError(Exception):
    """An error caused by the user's input; the CLI prints it as one line."""


def _field_types(cls) -> dict[str, Any]:
    return get_type_hints(cls)


def _fmt(where: str) -> str:
    return f"'{where}'" if where else "config"


MAX_VALUES = 10**6          # values a recipe or option may hold once its YAML aliases are expanded


def _expanded_size(value: Any, seen: dict[int, int], limit: int) -> int:
    """How many values ``value`` holds with every shared (aliased) part counted each time
    it occurs; stops counting past ``limit``."""
    if not isinstance(value, (dict, list, tuple)):
        return 1
    if id(value) in seen:
        return seen[id(value)]
    seen[id(value)] = limit + 1          # a cycle (``&a [*a]``) counts as too many
    total = 1
    for item in (list(value.keys()) + list(value.values())) if isinstance(value, dict) else value:
        total += _expanded_size(item, seen, limit)
        if total > limit:
            break
    seen[id(value)] = total
    return total


def _safe_yaml(text: str, where: str) -> Any:
    """``yaml.safe_load`` that refuses an alias bomb (a few lines that expand to billions of values)."""
    data = yaml.safe_load(text)
    if isinstance(data, (dict, list)) and _expanded_size(data, {}, MAX_VALUES) > MAX_VALUES:
        raise DpkitError(f"{where}: its YAML aliases expand to more than {MAX_VALUES:,} values")
    return data


def _parse_scalar_text(text: str, where: str = "") -> Any:
    """A command-line string read as YAML (numbers, booleans, null, lists)."""
    try:
        return _safe_yaml(text, f"'{where}'" if where else "a command-line value")
    except yaml.YAMLError:
        return text


def coerce(tp: Any, value: Any, where: str = "") -> Any:
    """Return ``value`` converted to type ``tp`` or raise :class:`DpkitError`."""
    origin = get_origin(tp)
    if tp is Any:
        return value
    if origin in (Union, types.UnionType):
        options = get_args(tp)
        if value is None or (isinstance(value, str) and value.lower() in ("none", "null")):
            if type(None) in options:
                return None
        errors = []
        for option in options:
            if option is type(None):
                continue
            try:
                return coerce(option, value, where)
            except DpkitError as exc:
                errors.append(str(exc))
        raise DpkitError(errors[0] if errors else f"{_fmt(where)}: cannot be {value!r}")
    if origin is Literal:
        allowed = get_args(tp)
        if value not in allowed:
            raise DpkitError(f"{_fmt(where)}: {value!r} is not one of {', '.join(map(str, allowed))}")
        return value
    if dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if isinstance(value, str):
            value = _parse_scalar_text(value)
        if not isinstance(value, dict):
            raise DpkitError(f"{_fmt(where)}: expected a mapping, got {value!r}")
        return from_dict(tp, value, where)
    if origin in (tuple, list):
        args = get_args(tp)
        if isinstance(value, str):
            text = value.strip()
            if text.startswith("["):
                value = _parse_scalar_text(text, where)
            elif text == "":
                value = []
            else:
                value = [_parse_scalar_text(v.strip()) if args and args[0] is not str else v.strip()
                         for v in text.split(",")]
        if not isinstance(value, (list, tuple)):
            value = [value]
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(value) != len(args):
                raise DpkitError(f"{_fmt(where)}: expected {len(args)} values, got {len(value)}")
            out = [coerce(a, v, f"{where}[{i}]") for i, (a, v) in enumerate(zip(args, value))]
        else:
            item = args[0] if args else Any
            out = [coerce(item, v, f"{where}[{i}]") for i, v in enumerate(value)]
        return tuple(out) if origin is tuple else out
    if origin is dict or tp is dict:
        if isinstance(value, str):
            value = _parse_scalar_text(value, where)
        if not isinstance(value, dict):
            raise DpkitError(f"{_fmt(where)}: expected a mapping, got {value!r}")
        kt, vt = get_args(tp) or (Any, Any)
        return {coerce(kt, k, where): coerce(vt, v, f"{where}.{k}") for k, v in value.items()}
    if tp is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "yes", "1", "on"):
            return True
        if isinstance(value, str) and value.lower() in ("false", "no", "0", "off"):
            return False
        if isinstance(value, int) and value in (0, 1):
            return bool(value)
        raise DpkitError(f"{_fmt(where)}: expected true/false, got {value!r}")
    if tp is int:
        if isinstance(value, bool):
            raise DpkitError(f"{_fmt(where)}: expected an integer, got {value!r}")
        if isinstance(value, int):
            return value
        if isinstance(value, float) and value.is_integer():
            return int(value)
        try:
            return int(str(value))
        except ValueError:
            raise DpkitError(f"{_fmt(where)}: expected an integer, got {value!r}") from None
    if tp is float:
        if isinstance(value, bool):
            raise DpkitError(f"{_fmt(where)}: expected a number, got {value!r}")
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise DpkitError(f"{_fmt(where)}: expected a number, got {value!r}") from None
        if number != number:            # NaN is never a setting (it passes every < and > check)
            raise DpkitError(f"{where or 'config'} must be a finite number, got {value!r}")
        return number
    if tp is str:
        if isinstance(value, (dict, list)):
            raise DpkitError(f"{_fmt(where)}: expected a string, got {value!r}")
        return str(value)
    if tp is type(None):
        if value is None:
            return None
        raise DpkitError(f"{_fmt(where)}: expected null, got {value!r}")
    return value


def from_dict(cls, data: dict, where: str = ""):
    """Build dataclass ``cls`` from a mapping; unknown keys are an error."""
    hints = _field_types(cls)
    names = {f.name for f in dataclasses.fields(cls) if f.init}
    unknown = [k for k in data if k not in names]
    if unknown:
        key = f"{where}.{unknown[0]}" if where else unknown[0]
        raise DpkitError(f"unknown config key '{key}' (known: {', '.join(sorted(names))})")
    kwargs = {}
    for name, value in data.items():
        sub = f"{where}.{name}" if where else name
        kwargs[name] = coerce(hints[name], value, sub)
    obj = cls(**kwargs)
    check = getattr(obj, "validate", None)
    if callable(check):
        check()
    return obj


def to_dict(cfg) -> dict:
    """A plain, JSON/YAML-serialisable mapping of a dataclass config."""

    def conv(v):
        if dataclasses.is_dataclass(v):
            return {f.name: conv(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, (list, tuple)):
            return [conv(x) for x in v]
        if isinstance(v, dict):
            return {k: conv(x) for k, x in v.items()}
        if isinstance(v, Path):
            return str(v)
        return v

    return conv(cfg)


MAX_SEED = 2**63 - 1        # torch.manual_seed and numpy's SeedSequence both take 0 .. this


def check_seed(value: int, name: str = "seed") -> None:
    """A seed is an integer in 0 .. 2^63 - 1 (one line otherwise)."""
    if not 0 <= value <= MAX_SEED:
        raise DpkitError(f"{name} must be an integer in 0 .. 2^63-1, got {value}")


def check_workers(value: int, name: str = "workers") -> None:
    """A number of worker processes: 0 or more, at most 4 per CPU core (more is a typo that
    would start thousands of processes)."""
    import os
    most = 4 * (os.cpu_count() or 1)
    if value < 0:
        raise DpkitError(f"{name} must be 0 or more, got {value}")
    if value > most:
        raise DpkitError(f"{name} {value} is more than 4 per CPU core ({most} here)")


def first_line(exc: BaseException) -> str:
    """The first line of an exception's message (for one-line errors), or the name of its
    type when it has no message."""
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def load_recipe(path: str | Path) -> dict:
    """Read a YAML or JSON recipe file into a mapping (never executes anything)."""
    path = Path(path)
    if not path.is_file():
        raise DpkitError(f"recipe file not found: {path}")
    try:
        text = path.read_text()
        data = json.loads(text) if path.suffix == ".json" else _safe_yaml(text, f"recipe {path}")
    except (ValueError, yaml.YAMLError) as exc:       # ValueError: JSON errors, bytes that are not UTF-8
        raise DpkitError(f"cannot parse recipe {path}: {first_line(exc)}") from None
    except OSError as exc:
        raise DpkitError(f"cannot read recipe {path}: {exc.strerror or exc}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise DpkitError(f"recipe {path} must be a mapping at the top level")
    return data


def _set_dotted(tree: dict, dotted: str, value: Any) -> None:
    parts = dotted.split(".")
    node = tree
    for part in parts[:-1]:
        nxt = node.get(part)
        if not isinstance(nxt, dict):
            nxt = {}
            node[part] = nxt
        node = nxt
    node[parts[-1]] = value


def merge(base: dict, extra: dict) -> dict:
    out = dict(base)
    for k, v in extra.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge(out[k], v)
        else:
            out[k] = v
    return out


def fold_aliases(data: dict, aliases: dict[str, str]) -> dict:
    """``data`` with each top-level key of ``aliases`` moved to the dotted field it
    stands for (``{"obs": "policy.obs"}``); an alias wins over the field it names, as
    the more specific spelling a user chose. Recipes and saved configs go through this
    as command-line flags do."""
    out = dict(data)
    for alias, dotted in aliases.items():
        if alias in out and alias != dotted:
            value = out.pop(alias)
            parts = dotted.split(".")
            node = out
            for part in parts[:-1]:
                node[part] = dict(node.get(part) or {})
                node = node[part]
            node[parts[-1]] = value
    return out


def _field_type(cls, dotted: str):
    """The type of the field a dotted key names, or None."""
    node = cls
    for part in dotted.split("."):
        if not dataclasses.is_dataclass(node):
            return None
        hints = _field_types(node)
        if part not in hints:
            return None
        node = hints[part]
    return node


def _bool_path(cls, dotted: str) -> bool:
    """Whether a dotted key names a bool field (so ``--flag`` alone means true)."""
    return _field_type(cls, dotted) is bool


def _list_path(cls, dotted: str) -> bool:
    """Whether a dotted key names a list field (so ``--key a --key b`` means ``a,b``)."""
    return get_origin(_field_type(cls, dotted)) is list


def parse_args(cls, argv: list[str], positional: str | None = None,
               aliases: dict[str, str] | None = None, base: dict | None = None, build=None):
    """Parse ``argv`` into dataclass ``cls``.

    ``positional`` names the field that collects bare arguments (a list/tuple field
    takes all of them, any other field exactly one). ``aliases`` maps a flag name
    to a dotted field path, e.g. ``{"steps": "eval.steps"}``. ``base`` holds preset
    values between the dataclass defaults and the recipe (e.g. a task variant).
    ``build(mapping) -> config`` replaces ``from_dict(cls, mapping)`` for a command
    whose values depend on each other (a preset named among them).
    """
    aliases = aliases or {}
    overrides: dict = {}
    recipe: dict = {}
    bare: list[str] = []
    given: dict[str, Any] = {}
    i = 0
    while i < len(argv):
        tok = argv[i]
        if tok.startswith("--") and len(tok) > 2:
            key, eq, val = tok[2:].partition("=")
            key = key.replace("-", "_")
            key = aliases.get(key, key)
            if not eq:
                nxt = argv[i + 1] if i + 1 < len(argv) else None
                if _bool_path(cls, key) and (nxt is None or nxt.startswith("--")
                                             or nxt.lower() not in ("true", "false", "yes", "no", "1", "0")):
                    val = "true"
                elif nxt is None:
                    raise DpkitError(f"option --{key} needs a value")
                else:
                    val = nxt
                    i += 1
            if key == "config":
                recipe = merge(recipe, load_recipe(val))
            elif key in given and _list_path(cls, key) and isinstance(val, str):
                given[key] = f"{given[key]},{val}"          # a repeated list option adds to it
                _set_dotted(overrides, key, given[key])
            else:
                given[key] = val
                _set_dotted(overrides, key, val)
        else:
            bare.append(tok)
        i += 1
    data = merge(merge(base or {}, fold_aliases(recipe, aliases)), overrides)
    if bare:
        if positional is None:
            raise DpkitError(f"unexpected argument '{bare[0]}'")
        tp = _field_types(cls)[positional]
        if get_origin(tp) in (list, tuple):
            data[positional] = bare
        elif len(bare) == 1:
            data[positional] = bare[0]
        else:
            raise DpkitError(f"expected one {positional}, got {len(bare)}: {' '.join(bare)}")
    return build(data) if build is not None else from_dict(cls, data)


def save_config(cfg, path: str | Path) -> Path:
    """Write the resolved config beside an output (YAML), atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(yaml.safe_dump(to_dict(cfg), sort_keys=False))
    tmp.replace(path)
    return path


def help_text(cls, prefix: str = "") -> list[str]:
    """One line per field: ``--dotted.name  type  default``."""
    lines = []
    hints = _field_types(cls)
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        name = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(tp):
            lines.extend(help_text(tp, name + "."))
            continue
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
            default = f.default_factory()  # type: ignore[misc]
        else:
            default = "(required)"
        tname = getattr(tp, "__name__", None) or str(tp).replace("typing.", "")
        lines.append(f"  --{name:<34} {tname:<24} {to_dict(default) if dataclasses.is_dataclass(default) else default}")
    return lines
