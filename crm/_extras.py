"""Optional parts of the install: check that an extra's modules import, or say which to add."""

from __future__ import annotations

import importlib

from crm.errors import MissingExtraError


def require(feature: str, extra: str, *modules: str) -> None:
    """Raise :class:`~crm.errors.MissingExtraError` unless every module in ``modules`` imports.

    Example:
        >>> require("crm.viz", "light", "numpy")  # present: nothing happens
    """
    missing = []
    for name in modules:
        try:
            importlib.import_module(name)
        except ImportError:
            missing.append(name)
    if missing:
        raise MissingExtraError(feature, extra, missing)
