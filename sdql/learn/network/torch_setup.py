"""PyTorch, imported on demand, in the one configuration sdql's results rely on."""

from __future__ import annotations

import functools
from typing import Any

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
