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
"""

from __future__ import annotations

import importlib
import importlib.metadata
from collections.abc import Callable, Collection
from typing import Any

from predictor.contract import ForecasterProtocol

#: the entry-point group installed packages register forecaster factories in
ENTRY_POINT_GROUP = "crowdenv.forecasters"


def installed_plugins() -> dict[str, importlib.metadata.EntryPoint]:
    """Entry points of the group :data:`ENTRY_POINT_GROUP`, by name (none are loaded)."""
    return {ep.name: ep for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)}


def is_import_path(name: str) -> bool:
    """Whether ``name`` has the form ``"package.module:attribute"``."""
    module, sep, attr = name.partition(":")
    return bool(sep and module and attr) and all(
        part.isidentifier() for part in (*module.split("."), *attr.split(".")))


def is_plugin(name: str) -> bool:
    """Whether ``name`` is an import path or an installed entry point (neither is loaded)."""
    return is_import_path(name) or name in installed_plugins()


def unknown_forecaster_message(name: str, builtins: Collection[str] = ()) -> str:
    """The error text for a name that is neither built in nor a plug-in: what exists instead."""
    return (f"unknown forecaster {name!r}; built-in: {sorted(builtins)}; installed plug-ins "
            f"(entry points in {ENTRY_POINT_GROUP!r}): {sorted(installed_plugins())}; "
            f"or an import path 'package.module:factory'")


def check_forecaster_name(name: str, builtins: Collection[str] = ()) -> None:
    """``ValueError`` listing the built-ins and installed plug-ins if ``name`` is none of the
    three kinds of forecaster name."""
    if not isinstance(name, str) or not (name in builtins or is_plugin(name)):
        raise ValueError(unknown_forecaster_message(str(name), builtins))


def plugin_factory(name: str) -> Callable[..., Any]:
    """The factory plug-in ``name`` denotes (its entry point, or its import path), loaded now."""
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
            raise ValueError(unknown_forecaster_message(name))
        try:
            obj = points[name].load()
        except Exception as exc:
            raise ValueError(f"forecaster {name!r}: entry point {points[name].value!r} failed to "
                             f"load ({type(exc).__name__}: {exc})") from exc
    if not callable(obj):
        raise ValueError(f"forecaster {name!r}: {obj!r} is not callable (a factory is needed)")
    return obj


def make_plugin(name: str, split: str, **options: Any) -> ForecasterProtocol:
    """Build plug-in forecaster ``name`` for ``split``: ``factory(split=split, **options)``,
    checked to have a ``predict`` method."""
    forecaster = plugin_factory(name)(split=split, **options)
    if not callable(getattr(forecaster, "predict", None)):
        raise ValueError(f"forecaster {name!r}: its factory returned {type(forecaster).__name__}, "
                         "which has no predict(histories, num_samples, rng, observed) method")
    return forecaster
