"""A counter-free random generator for compiled loops whose state is a plain array.

numba's built-in generator is per thread and its state cannot be saved with a
checkpoint, so the loops use xoshiro256** (Blackman and Vigna) on a ``uint64[4]``
array instead: it is saved and restored with the learner, which is what makes a
killed and resumed run bit-identical to an uninterrupted one.
"""

from __future__ import annotations

import numpy as np
from numba import int64, uint64

from sdql import compiled

_SHIFT_53 = 1.0 / 9007199254740992.0  # 2**-53


@compiled.kernel(cache=True, inline=True)
def _rotl(x, k):  # pragma: no cover - compiled
    return (x << uint64(k)) | (x >> uint64(64 - k))


@compiled.kernel(cache=True)
def next_u64(state):  # pragma: no cover - compiled
    """Advance ``state`` in place and return the next 64 random bits."""
    result = _rotl(state[1] * uint64(5), 7) * uint64(9)
    t = state[1] << uint64(17)
    state[2] ^= state[0]
    state[3] ^= state[1]
    state[1] ^= state[2]
    state[0] ^= state[3]
    state[2] ^= t
    state[3] = _rotl(state[3], 45)
    return result


@compiled.kernel(cache=True)
def uniform(state):  # pragma: no cover - compiled
    """A float64 uniform on [0, 1) with 53 random bits."""
    return float(next_u64(state) >> uint64(11)) * _SHIFT_53


@compiled.kernel(cache=True)
def integer(state, n):  # pragma: no cover - compiled
    """An integer uniform on [0, n) (n >= 1); the modulo bias is below 2**-40 for n < 2**24."""
    # int64 explicitly: numba would unify a uint64 with int64 indices as float64.
    return int64(next_u64(state) % uint64(n))


@compiled.kernel(cache=True)
def fill_uniform(state, out):  # pragma: no cover - compiled
    """Fill ``out`` with uniforms on [0, 1)."""
    for i in range(out.shape[0]):
        out[i] = uniform(state)


def new_state(seed: int | np.random.SeedSequence) -> np.ndarray:
    """A generator state seeded from an integer or a :class:`numpy.random.SeedSequence`."""
    sequence = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    state = sequence.generate_state(4, np.uint64)
    if not state.any():  # the all-zero state is the one fixed point of xoshiro
        state[0] = 1
    return state
