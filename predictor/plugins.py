"""Forecasters named from outside the project: entry points and import paths.

A forecaster name is one of

1. a built-in name (each caller knows its own: the env's ``predictor.type`` values, for example);
2. the name of an entry point in the group :data:`ENTRY_POINT_GROUP` of an installed package,
   e.g. in its ``pyproject.toml``::

       [project.entry-points."crowdenv.forecasters"]
       kalman = "kalman_forecaster:make"

3. an import path ``"package.module:factory"`` (the same thing without installing).

Either plug-in form names a *factory*, loaded lazily (nothing is imported until a forecaster is
built), called as ``factory(split=<scene or split name>, **options)`` and returning an object
with the :class:`~predictor.contract.ForecasterProtocol` ``predict``. A name is a plain string,
so it travels to worker processes where the object would not.

A plug-in name may carry its factory's options in brackets, the one grammar for them wherever a
name goes (``mpc:<name>``, ``--predictor``, ``--forecaster``, a sweep's predictors)::

    kalman[q=0.04,r=0.0001]
    my_pkg.forecast:make[width=0.2,layers=[3,4]]

``key=value`` items separated by commas (a comma inside a value's own brackets belongs to the
value); keys are identifiers; values are read as YAML (numbers, booleans, lists, strings), a
value that Python reads as a float (``1e-4``) being a number. Options given as keys of the env's
``predictor`` section override the name's.
"""

from __future__ import annotations

import importlib
import importlib.metadata
from collections.abc import Callable, Collection
from typing import Any

import yaml

from predictor.contract import ForecasterProtocol

#: the entry-point group installed packages register forecaster factories in
ENTRY_POINT_GROUP = "crowdenv.forecasters"


def split_outside_brackets(text: str, sep: str = ",") -> list[str]:
    """``text`` split at every ``sep`` outside square brackets (``"a,b[1,2],c"`` -> ``["a",
    "b[1,2]", "c"]``); ``ValueError`` for unbalanced brackets."""
    items, depth, start = [], 0, 0
    for i, ch in enumerate(text):
        depth += (ch == "[") - (ch == "]")
        if depth < 0:
            break
        if ch == sep and depth == 0:
            items.append(text[start:i])
            start = i + 1
    if depth != 0:
        raise ValueError(f"unbalanced brackets in {text!r}")
    return [*items, text[start:]]


def _option_value(text: str) -> Any:
    value = yaml.safe_load(text)
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return value
    return value


def parse_forecaster_name(name: str) -> tuple[str, dict[str, Any]]:
    """``"kalman[q=0.04,r=1e-4]"`` -> ``("kalman", {"q": 0.04, "r": 0.0001})``; a name without
    brackets -> ``(name, {})``. ``ValueError`` naming the name for a malformed one (see the
    module docstring for the grammar)."""
    if not isinstance(name, str) or "[" not in name:
        return name, {}
    base, _, rest = name.partition("[")
    if not base or not rest.endswith("]"):
        raise ValueError(f"forecaster {name!r}: expected <name>[key=value,...] with the options last")
    options: dict[str, Any] = {}
    try:
        items = split_outside_brackets(rest[:-1]) if rest[:-1].strip() else []
    except ValueError as err:
        raise ValueError(f"forecaster {name!r}: {err}") from None
    for item in items:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key.isidentifier():
            raise ValueError(f"forecaster {name!r}: option {item!r} is not key=value")
        if key in options:
            raise ValueError(f"forecaster {name!r}: option {key!r} is given twice")
        try:
            options[key] = _option_value(value)
        except yaml.YAMLError as err:
            raise ValueError(f"forecaster {name!r}: option {item!r} is no YAML value ({err})") from None
    return base, options


def installed_plugins() -> dict[str, importlib.metadata.EntryPoint]:
    """Entry points of the group :data:`ENTRY_POINT_GROUP`, by name (none are loaded)."""
    return {ep.name: ep for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)}


def is_import_path(name: str) -> bool:
    """Whether ``name`` has the form ``"package.module:attribute"``."""
    module, sep, attr = name.partition(":")
    return bool(sep and module and attr) and all(
        part.isidentifier() for part in (*module.split("."), *attr.split(".")))


def is_plugin(name: str) -> bool:
    """Whether ``name`` (options in brackets aside) is an import path or an installed entry point
    (neither is loaded); False for a malformed name."""
    try:
        base, _ = parse_forecaster_name(name)
    except ValueError:
        return False
    return is_import_path(base) or base in installed_plugins()


def unknown_forecaster_message(name: str, builtins: Collection[str] = ()) -> str:
    """The error text for a name that is neither built in nor a plug-in: what exists instead."""
    return (f"unknown forecaster {name!r}; built-in: {sorted(builtins)}; installed plug-ins "
            f"(entry points in {ENTRY_POINT_GROUP!r}): {sorted(installed_plugins())}; "
            f"or an import path 'package.module:factory'")


def check_forecaster_name(name: str, builtins: Collection[str] = ()) -> None:
    """``ValueError`` listing the built-ins and installed plug-ins if ``name`` is none of the
    three kinds of forecaster name (or naming what is wrong in its options)."""
    if isinstance(name, str) and name in builtins:
        return
    if not isinstance(name, str):
        raise ValueError(unknown_forecaster_message(str(name), builtins))
    base, options = parse_forecaster_name(name)
    if base in builtins:
        raise ValueError(f"forecaster {name!r}: options in brackets are for plug-in forecasters; "
                         f"the built-in {base!r} takes its settings as keys of the predictor section")
    if not is_plugin(base):
        raise ValueError(unknown_forecaster_message(name, builtins))


def plugin_factory(name: str) -> Callable[..., Any]:
    """The factory plug-in ``name`` denotes (its entry point, or its import path; options in
    brackets aside), loaded now."""
    full = name
    name, _ = parse_forecaster_name(name)
    if is_import_path(name):
        module_name, _, attr = name.partition(":")
        try:
            obj: Any = importlib.import_module(module_name)
        except ImportError as exc:
            raise ValueError(f"forecaster {name!r}: cannot import module {module_name!r} ({exc})") from exc
        for part in attr.split("."):
            if not hasattr(obj, part):
                raise ValueError(f"forecaster {name!r}: module {module_name!r} has no {attr!r}")
            obj = getattr(obj, part)
    else:
        points = installed_plugins()
        if name not in points:
            raise ValueError(unknown_forecaster_message(full))
        try:
            obj = points[name].load()
        except Exception as exc:
            raise ValueError(f"forecaster {name!r}: entry point {points[name].value!r} failed to "
                             f"load ({type(exc).__name__}: {exc})") from exc
    if not callable(obj):
        raise ValueError(f"forecaster {name!r}: {obj!r} is not callable (a factory is needed)")
    return obj


def make_plugin(name: str, split: str, **options: Any) -> ForecasterProtocol:
    """Build plug-in forecaster ``name`` for ``split``: ``factory(split=split, **options)``, the
    name's own options (in brackets) under ``options``, checked to have a ``predict`` method."""
    _, own = parse_forecaster_name(name)
    forecaster = plugin_factory(name)(split=split, **{**own, **options})
    if not callable(getattr(forecaster, "predict", None)):
        raise ValueError(f"forecaster {name!r}: its factory returned {type(forecaster).__name__}, "
                         "which has no predict(histories, num_samples, rng, observed) method")
    return forecaster
