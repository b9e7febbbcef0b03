"""A small local Ray instance for the tests that run on Ray (skipped without Ray)."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import pytest


@contextlib.contextmanager
def local_ray() -> Iterator[None]:
    """Start a 2-CPU local Ray instance for the block, and shut it down after."""
    ray = pytest.importorskip("ray")
    ray.init(
        address="local",
        num_cpus=2,
        object_store_memory=80 * 1024**2,
        include_dashboard=False,
        log_to_driver=False,
    )
    try:
        yield
    finally:
        ray.shutdown()
