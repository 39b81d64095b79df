"""Model factories by name: a built-in example ("rimless-wheel"), a function of one's own
named "FILE.py:factory" or "package.module:factory", or the callable itself. The command
line's `--model` and the sweeps' workers (which import a factory anew in their own process)
resolve them here."""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import os
import sys

from .errors import ContactSOSError

__all__ = ["load_factory", "resolve_factory", "factory_parameters", "unsafe_sets_of"]


def load_factory(spec: str):
    """The callable named by "FILE.py:factory" or "package.module:factory"."""
    where, sep, name = spec.rpartition(":")
    if not sep or not where or not name.isidentifier():
        raise ContactSOSError(f"--model {spec!r}: give FILE.py:factory or "
                              "package.module:factory (the function that builds the system)")
    module = _module_of_file(spec, where) if where.endswith(".py") else _module(spec, where)
    factory = getattr(module, name, None)
    if not callable(factory):
        raise ContactSOSError(f"--model {spec!r}: {where} has no function {name!r}")
    return factory


def _module_of_file(spec, where):
    if not os.path.isfile(where):
        raise ContactSOSError(f"--model {spec!r}: no file {where}")
    path = os.path.abspath(where)
    mod_spec = importlib.util.spec_from_file_location(
        f"contactsos_model_{abs(hash(path))}", path)
    module = importlib.util.module_from_spec(mod_spec)
    sys.path.insert(0, os.path.dirname(path))
    try:
        mod_spec.loader.exec_module(module)
    except Exception as exc:
        raise ContactSOSError(f"--model {spec!r}: {where} fails on import: "
                              f"{type(exc).__name__}: {exc}") from None
    finally:
        sys.path.pop(0)
    return module


def _module(spec, where):
    try:
        return importlib.import_module(where)
    except ImportError as exc:
        raise ContactSOSError(f"--model {spec!r}: cannot import {where} ({exc})") from None


def resolve_factory(model):
    """(factory, label) for an example name, a "FILE.py:factory" spec or a callable."""
    if callable(model):
        return model, getattr(model, "__name__", "model")
    if not isinstance(model, str) or not model:
        raise ContactSOSError(f"a model is an example name, FILE.py:factory or a function; "
                              f"got {model!r}")
    if ":" in model:
        return load_factory(model), model
    from .examples import EXAMPLES
    if model not in EXAMPLES:
        raise ContactSOSError(f"unknown example {model!r}; choose one of {sorted(EXAMPLES)} "
                              "(`contactsos list`), or give FILE.py:factory")
    return EXAMPLES[model], model


def factory_parameters(factory) -> list[str]:
    """The keyword arguments a factory takes (`--param`'s and a sweep's names)."""
    return list(inspect.signature(factory).parameters)


def unsafe_sets_of(model, system) -> dict:
    """{name: [u ≥ 0, ...]} for `verify_safety`: an example's own (`examples.UNSAFE_SETS`),
    or `unsafe_sets(system)` defined beside a factory of one's own."""
    from .examples import UNSAFE_SETS
    factory, label = resolve_factory(model)
    if isinstance(model, str) and ":" not in model:
        if model not in UNSAFE_SETS:
            raise ContactSOSError(f"{model!r} has no unsafe sets; examples with them: "
                                  f"{sorted(UNSAFE_SETS)}, or a model of one's own with "
                                  "unsafe_sets(system)")
        return UNSAFE_SETS[model](system)
    maker = getattr(factory, "__globals__", {}).get("unsafe_sets")      # beside it
    if not callable(maker):
        raise ContactSOSError(f"{label}: define unsafe_sets(system) → {{name: [u ≥ 0, ...]}} "
                              "beside the factory for verify-safety")
    return maker(system)

