"""What every test module shares."""

from __future__ import annotations

import contextlib

# The suite's torch on one thread, as a network run sets it: the local pool then forks
# its workers (sdql.distribute.PoolBackend._context), which the tests whose workers
# inherit a patch or an environment registered here rely on.
with contextlib.suppress(ImportError):
    import torch

    torch.set_num_threads(1)
