"""Every public class and function of ``crm`` documents itself with a runnable example.

The examples themselves run as doctests (``--doctest-modules`` in the pytest config); this
test makes sure none is missing, so the API reference never shows an object without one.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import crm


def _public_objects():
    seen = set()
    for info in pkgutil.walk_packages(crm.__path__, "crm."):
        if any(part.startswith("_") for part in info.name.split(".")[1:]):
            continue
        module = importlib.import_module(info.name)
        names = getattr(module, "__all__", None) or [n for n in vars(module) if not n.startswith("_")]
        for name in names:
            obj = getattr(module, name, None)
            if not (inspect.isclass(obj) or inspect.isfunction(obj)):
                continue
            if not getattr(obj, "__module__", "").startswith("crm") or obj in seen:
                continue
            seen.add(obj)
            yield obj


def test_public_classes_and_functions_have_examples():
    objects = list(_public_objects())
    assert len(objects) > 50  # the walk found the package
    missing = [f"{o.__module__}.{o.__qualname__}" for o in objects
               if ">>>" not in (inspect.getdoc(o) or "")]
    assert not missing, f"no >>> example in the docstring of: {', '.join(missing)}"


def test_public_methods_have_docstrings():
    missing = []
    for cls in filter(inspect.isclass, _public_objects()):
        for name, value in vars(cls).items():
            if name.startswith("_"):
                continue
            func = value.fget if isinstance(value, property) else getattr(value, "__func__", value)
            if inspect.isfunction(func) and not inspect.getdoc(func):
                missing.append(f"{cls.__module__}.{cls.__qualname__}.{name}")
    assert not missing, f"public methods without a docstring: {', '.join(missing)}"
