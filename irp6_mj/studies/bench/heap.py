"""The collector around the bench's timed pieces: no collection of earlier garbage inside a
timed piece, and no full collection before each one either."""

from __future__ import annotations

import gc
from collections.abc import Iterator
from contextlib import contextmanager

_freezing = [False]
"""Whether a :func:`frozen_heap` block froze the heap (and will give it back)."""


@contextmanager
def frozen_heap() -> Iterator[None]:
    """Collect garbage, then keep the objects alive out of later collections while the block
    runs (:func:`gc.freeze`), so that each timed piece's :func:`settle_heap` scans only what
    was made since the last one (a full collection with numba's kernels loaded takes
    40-60 ms, more than a whole quick run of a controller); the objects go back to the
    collector on exit (:func:`gc.unfreeze`), whatever the block raised. Objects that become
    cyclic garbage after they were frozen are freed only then. Where the process had frozen
    objects of its own (or within another such block) the collector is left as it is: each
    timed piece then runs a full collection.
    """
    owner = not _freezing[0] and gc.get_freeze_count() == 0
    if owner:
        gc.collect()
        gc.freeze()
        _freezing[0] = True
    try:
        yield
    finally:
        if owner:
            _freezing[0] = False
            gc.unfreeze()


def settle_heap() -> None:
    """Collect garbage before a timed piece, so that no collection of earlier garbage falls
    inside it; within a :func:`frozen_heap` block that froze the heap, also freeze what
    survives (the next call scans only newer objects)."""
    gc.collect()
    if _freezing[0]:
        gc.freeze()
