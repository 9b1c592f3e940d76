"""Freezing a long-lived process's start-up objects (rig serve, rig sim) keeps full collections short."""

from __future__ import annotations

import gc

from rig.runner.gc_pauses import freeze_startup_objects


def test_frozen_objects_are_not_walked_by_a_full_collection():
    import numpy  # noqa: F401  - a process that has imported what rig serve imports
    import scipy.linalg  # noqa: F401

    gc.collect()
    tracked = len(gc.get_objects())
    try:
        frozen = freeze_startup_objects()
        assert frozen >= tracked // 2
        assert len(gc.get_objects()) < tracked - frozen // 2  # the collector no longer sees them
        gc.collect()  # the frozen ones stay frozen; their effect on pauses is in docs/benchmarks-load.md
        assert gc.get_freeze_count() >= frozen
    finally:
        gc.unfreeze()
