"""A cache whose size is capped in bytes: what ``crm`` keeps of its counterfactual batches.

Counterfactual batches are cached per label (and per real configuration), so that a step
whose label was seen before costs a lookup. A batch holds arrays with one row per machine
configuration, which may be thousands, so the cache is capped by the bytes of the arrays it
holds, not by a number of entries; the oldest entries leave first.
"""

from __future__ import annotations

from collections.abc import Hashable
from typing import Any

import numpy as np


def nbytes(value: Any) -> int:
    """Bytes of the numpy arrays in ``value`` (tuples, lists and attribute dicts walked).

    Example:
        >>> nbytes((np.zeros(4), [np.zeros((2, 2), dtype=np.float32)], "text"))
        48
    """
    if isinstance(value, np.ndarray):
        return int(value.nbytes)
    if isinstance(value, (tuple, list)):
        return sum(nbytes(v) for v in value)
    if hasattr(value, "__dict__") and not isinstance(value, type):
        return sum(nbytes(v) for v in vars(value).values())
    return 0


class ByteCache:
    """A dict capped at ``max_bytes`` bytes of arrays; when full, the oldest entries leave.

    Args:
        max_bytes: the cap; an entry larger than it is never stored.

    Example:
        >>> cache = ByteCache(max_bytes=100)
        >>> cache.put("a", np.zeros(8)), cache.put("b", np.zeros(8))   # 64 bytes each
        (None, None)
        >>> cache.get("a") is None, cache.get("b") is not None, cache.nbytes
        (True, True, 64)
    """

    __slots__ = ("max_bytes", "nbytes", "_items", "_sizes")

    def __init__(self, max_bytes: int) -> None:
        self.max_bytes = int(max_bytes)
        self.nbytes = 0
        self._items: dict[Hashable, Any] = {}
        self._sizes: dict[Hashable, int] = {}

    def __len__(self) -> int:
        return len(self._items)

    def get(self, key: Hashable) -> Any:
        """The value stored under ``key``, or ``None``."""
        return self._items.get(key)

    def put(self, key: Hashable, value: Any, size: int | None = None) -> None:
        """Store ``value`` (of ``size`` bytes, measured if not given), evicting old entries."""
        size = nbytes(value) if size is None else int(size)
        if size > self.max_bytes:
            return
        if key in self._items:
            self.nbytes -= self._sizes.pop(key)
            del self._items[key]
        while self._items and self.nbytes + size > self.max_bytes:
            oldest = next(iter(self._items))
            del self._items[oldest]
            self.nbytes -= self._sizes.pop(oldest)
        self._items[key] = value
        self._sizes[key] = size
        self.nbytes += size

    def clear(self) -> None:
        """Forget every entry."""
        self._items.clear()
        self._sizes.clear()
        self.nbytes = 0
