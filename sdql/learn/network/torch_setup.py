"""PyTorch, imported on demand, in the one configuration sdql's results rely on."""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Iterator
from typing import Any

from sdql import distribute
from sdql.errors import ConfigError

#: The extra that installs PyTorch.
EXTRA = "network"


@functools.cache
def torch() -> Any:
    """The ``torch`` module, set to deterministic algorithms; :class:`ConfigError` in
    one line naming the extra when it is not installed."""
    try:
        import torch as module
    except ImportError:
        raise ConfigError(
            f"a [network] config needs PyTorch, an optional extra: pip install 'sdql[{EXTRA}]'"
        ) from None
    # Bit-identical results for a seed: no algorithm whose result varies between calls.
    module.use_deterministic_algorithms(True)
    return module


@contextlib.contextmanager
def threads(count: int) -> Iterator[None]:
    """PyTorch's intra-op threads set to ``count`` inside, the process's own setting
    given back after. The network's products are small (a batch of 128 through 256 ×
    256 units): on this machine's 2 shared cores one gradient step took 3.4 ms on one
    thread and 25.7 ms on two, whose threads wait on each other and on other work."""
    if count > 1 and distribute.FORKED_AFTER_TORCH:
        raise ConfigError(
            f"network.threads = {count} in a pool worker forked from a process that had "
            "imported torch, where more than one thread can hang; use network.threads = 1 "
            "or SDQL_START_METHOD=forkserver"
        )
    module = torch()
    before = module.get_num_threads()
    if before == count:
        yield
        return
    module.set_num_threads(count)
    try:
        yield
    finally:
        module.set_num_threads(before)
