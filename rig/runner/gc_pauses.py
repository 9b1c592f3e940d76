"""Freeze a long-lived process's start-up objects so the garbage collector stops walking them.

A full (generation 2) collection of CPython's cyclic garbage collector visits every tracked object
while holding the interpreter lock, so every thread of the process stops meanwhile. `rig serve`
starts with about 140,000 such objects from its imports (FastAPI, pydantic, numpy, scipy, pymodbus)
that live as long as the process does; at 16 stands under load a full collection of them took
about 100 ms, every 1.5 to 7 s, and each one held up every run's stand polls, probe reads and
commits at once: it was most of the p99 of the per-pose overhead (docs/benchmarks-load.md).
`gc.freeze()` moves them to a permanent generation that collections no longer visit; objects
made later are collected as before.
"""

from __future__ import annotations

import gc


def freeze_startup_objects() -> int:
    """Collect once, then freeze what is left; returns how many objects were frozen."""
    gc.collect()
    gc.freeze()
    return gc.get_freeze_count()
