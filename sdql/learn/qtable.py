"""The discretized Q table with nearest-grid-point or k-NN lookup (Alg. 2.3, Eq. 2.8).

Each observation dimension c has a regular grid of ``bins[c]`` points from ``low[c]``
to ``high[c]``. A state's value is the average of the Q rows of its k nearest grid
points by the scaled Euclidean distance

.. math:: d(s, g) = \\sqrt{\\textstyle\\sum_c ((s_c - g_c) / w_c)^2},

with the widths ``w_c`` defaulting to the grid spacing (distance in grid cells).
k = 1 is the nearest grid point, a plain table.

Update rule for k > 1 (the dissertation gives only the lookup): every one of the k
neighbours moves by α δ, with δ the TD error of the k-NN estimate. The estimate then
moves by exactly α δ, as a tabular entry would under Eq. 2.3.

The neighbour search is exact: it scans a block of grid points around the nearest one
and widens it until no point outside the block can be closer than the k-th found.
Ties in distance go to the lower flat index, in the search and in brute force alike.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from sdql import _validate, compiled
from sdql.settings import DEFAULT_MEMORY_BUDGET


@compiled.kernel(cache=True)
def _insert(idx, dist, count, k, cand, d):  # pragma: no cover - compiled
    """Insert candidate (d, cand) into the sorted best-k lists; return the new count."""
    if count == k and (d > dist[k - 1] or (d == dist[k - 1] and cand > idx[k - 1])):
        return count
    pos = count if count < k else k - 1
    while pos > 0 and (dist[pos - 1] > d or (dist[pos - 1] == d and idx[pos - 1] > cand)):
        if pos < k:
            dist[pos] = dist[pos - 1]
            idx[pos] = idx[pos - 1]
        pos -= 1
    dist[pos] = d
    idx[pos] = cand
    return min(count + 1, k)


@compiled.kernel(cache=True, inline=True)
def nearest_point(obs, low, spacing, bins, strides):  # pragma: no cover - compiled
    """Flat index of the grid point nearest ``obs`` (k = 1), as :func:`neighbours` finds it.

    Inlined: the loop looks a state up at every decision, and the general search is
    too large to inline.
    """
    flat = 0
    for c in range(bins.shape[0]):
        p = (obs[c] - low[c]) / spacing[c]
        if not math.isfinite(p):
            p = 0.0
        n = math.ceil(p - 0.5)  # halves round down: ties go to the lower index
        n = min(max(n, 0), bins[c] - 1)
        flat += n * strides[c]
    return flat


@compiled.kernel(cache=True)
def neighbours(obs, low, spacing, sigma, bins, strides, k, idx, dist, pos, nearest, odo):
    """Write the flat indices of the k grid points nearest ``obs`` into ``idx[:k]``.

    ``pos``, ``nearest`` and ``odo`` are scratch arrays of the grid's dimension.
    ``sigma[c] = spacing[c] / w[c]`` converts grid cells to scaled distance. The
    training loop calls :func:`nearest_point` itself for k = 1.
    """  # pragma: no cover - compiled
    if k == 1:
        idx[0] = nearest_point(obs, low, spacing, bins, strides)
    else:
        _block_search(obs, low, spacing, sigma, bins, strides, k, idx, dist, pos, nearest, odo)


@compiled.kernel(cache=True)
def table_rows(lookup, obs, i_t, idx, dist, pos, nearest, odo, obs_idx, obs_dist):
    """Rows of the flat Q table (``q.reshape(n_T * cells, actions)``) that estimate
    Q(s, T_i, ·): the k nearest (grid point, candidate T) pairs.

    Without sharing (``lookup.share`` false) they are the k nearest grid points in T_i's
    own slice. With sharing, T is a k-NN dimension of its own: the distance of the pair
    (g, T_j) is ``d(s, g)² + ((T_j − T_i) / w_T)²``, so for k > 1 neighbours can come
    from adjacent candidates (Eq. 3.3 with Alg. 2.3 over the whole state). The k nearest
    pairs are among the k nearest grid points combined with every candidate; ties go to
    the lower flat row. ``obs_idx`` and ``obs_dist`` (length k) are scratch.
    """  # pragma: no cover - compiled
    k = lookup.k
    n_cells = lookup.n_cells
    neighbours(
        obs,
        lookup.low,
        lookup.spacing,
        lookup.sigma,
        lookup.bins,
        lookup.strides,
        k,
        obs_idx,
        obs_dist,
        pos,
        nearest,
        odo,
    )
    if not lookup.share or k == 1:  # (with k = 1 the nearest pair is at T_i itself)
        base = i_t * n_cells
        for j in range(k):
            idx[j] = base + obs_idx[j]
            dist[j] = obs_dist[j]
        return
    t_scaled = lookup.t_scaled
    t0 = t_scaled[i_t]
    count = 0
    for j in range(t_scaled.shape[0]):
        gap = t_scaled[j] - t0
        b = gap * gap
        if count == k and b > dist[k - 1]:
            continue
        for i in range(k):
            count = _insert(idx, dist, count, k, j * n_cells + obs_idx[i], obs_dist[i] + b)


@compiled.kernel(cache=True, allocates=True)
def lookup_scratch(k, ndim):  # pragma: no cover - compiled
    """``(dist, pos, nearest, odo, obs_idx, obs_dist)``: the scratch of :func:`table_rows`
    (compiled, so the compiled loop and Python callers make it alike)."""
    return (
        np.zeros(k),
        np.zeros(ndim),
        np.zeros(ndim, dtype=np.int64),
        np.zeros(ndim, dtype=np.int64),
        np.zeros(k, dtype=np.int64),
        np.zeros(k),
    )


@compiled.kernel(cache=True)
def _block_search(obs, low, spacing, sigma, bins, strides, k, idx, dist, pos, nearest, odo):
    """The exact k-NN search (see the module docstring)."""  # pragma: no cover - compiled
    ndim = bins.shape[0]
    flat = 0
    for c in range(ndim):
        p = (obs[c] - low[c]) / spacing[c]
        if not math.isfinite(p):
            p = 0.0
        pos[c] = p
        n = math.ceil(p - 0.5)  # halves round down: ties go to the lower index
        n = min(max(n, 0), bins[c] - 1)
        nearest[c] = n
        flat += n * strides[c]
    radius = 1
    while True:
        count = 0
        # Odometer over the block [nearest - radius, nearest + radius], clipped.
        for c in range(ndim):
            odo[c] = max(nearest[c] - radius, 0)
        done = False
        while not done:
            d2 = 0.0
            cand = 0
            for c in range(ndim):
                delta = (pos[c] - odo[c]) * sigma[c]
                d2 += delta * delta
                cand += odo[c] * strides[c]
            count = _insert(idx, dist, count, k, cand, d2)
            c = ndim - 1
            while c >= 0:
                odo[c] += 1
                if odo[c] <= min(nearest[c] + radius, bins[c] - 1):
                    break
                odo[c] = max(nearest[c] - radius, 0)
                c -= 1
            done = c < 0
        # Closest any point outside the block can be (squared), dimension by dimension.
        bound = np.inf
        covers_all = True
        for c in range(ndim):
            below = nearest[c] - radius - 1
            above = nearest[c] + radius + 1
            if below >= 0:
                covers_all = False
                gap = (pos[c] - below) * sigma[c]
                bound = min(bound, gap * gap)
            if above <= bins[c] - 1:
                covers_all = False
                gap = (above - pos[c]) * sigma[c]
                bound = min(bound, gap * gap)
        if count == k and (covers_all or dist[k - 1] < bound):
            return
        if covers_all:
            return
        radius += 1


@compiled.kernel(cache=True, inline=True)
def estimate(q_slice, idx, k, n_actions, out):  # pragma: no cover - compiled
    """Write the k-NN average Q(s, ·) over the neighbours ``idx[:k]`` into ``out``."""
    inv_k = 1.0 / k
    for a in range(n_actions):
        total = 0.0
        for j in range(k):
            total += q_slice[idx[j], a]
        out[a] = total * inv_k


def _grid_argument(part: str) -> str:
    """QGrid's own name for a part of the grid (``grid.bins`` -> ``bins``)."""
    return part.removeprefix("grid.")


def check_grid(
    low: Any,
    high: Any,
    bins: Any,
    k: Any,
    widths: Any,
    name: Callable[[str], str] = _grid_argument,
) -> None:
    """The checks of :class:`QGrid`, naming each part by ``name("grid.bins")`` and so
    on: QGrid's own argument (``bins``), or a config key (``learning.grid.bins``)."""
    n = len(bins)
    if n == 0 or len(low) != n or len(high) != n:
        raise ValueError(
            f"{name('grid.low')}, high and bins must have one entry per observation "
            f"dimension, got {len(low)}, {len(high)} and {n}"
        )
    for c in range(n):
        _validate.positive_int(name(f"grid.bins[{c}]"), bins[c], minimum=2)
        lo = _validate.finite(name(f"grid.low[{c}]"), low[c])
        hi = _validate.finite(name(f"grid.high[{c}]"), high[c])
        if hi <= lo:
            raise ValueError(f"{name(f'grid.high[{c}]')} must be > low[{c}] = {lo:g}, got {hi:g}")
    _validate.positive_int(name("grid.k"), k)
    n_cells = int(np.prod(bins, dtype=np.int64))
    if k > n_cells:
        raise ValueError(f"{name('grid.k')} must be <= the {n_cells} grid points, got {k}")
    if widths is not None:
        if len(widths) != n:
            raise ValueError(f"{name('grid.widths')} must have {n} entries, got {len(widths)}")
        for c, w in enumerate(widths):
            _validate.positive(name(f"grid.widths[{c}]"), w)


@dataclass(frozen=True)
class QGrid:
    """A regular grid over the observation, one (low, high, bins) per dimension.

    Parameters
    ----------
    low, high : tuple of float
        Grid limits per dimension, in the observation's units; values outside are
        looked up at the nearest edge point.
    bins : tuple of int
        Grid points per dimension (>= 2).
    k : int
        Neighbours averaged by the lookup (1 = nearest grid point).
    widths : tuple of float or None
        Distance scale w_c per dimension for Eq. 2.8; ``None`` uses the grid spacing.
    """

    low: tuple[float, ...]
    high: tuple[float, ...]
    bins: tuple[int, ...]
    k: int = 1
    widths: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        check_grid(self.low, self.high, self.bins, self.k, self.widths)

    @property
    def ndim(self) -> int:
        return len(self.bins)

    @property
    def n_cells(self) -> int:
        return int(np.prod(self.bins, dtype=np.int64))

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(low, spacing, sigma, bins, strides)`` for the compiled lookup."""
        low = np.asarray(self.low, dtype=np.float64)
        high = np.asarray(self.high, dtype=np.float64)
        bins = np.asarray(self.bins, dtype=np.int64)
        spacing = (high - low) / (bins - 1)
        widths = spacing if self.widths is None else np.asarray(self.widths, dtype=np.float64)
        strides = np.ones(self.ndim, dtype=np.int64)
        for c in range(self.ndim - 2, -1, -1):
            strides[c] = strides[c + 1] * bins[c + 1]
        return low, spacing, spacing / widths, bins, strides

    def points(self) -> np.ndarray:
        """Every grid point, shape ``(n_cells, ndim)``, in flat-index order."""
        axes = [
            np.linspace(lo, hi, b) for lo, hi, b in zip(self.low, self.high, self.bins, strict=True)
        ]
        mesh = np.meshgrid(*axes, indexing="ij")
        return np.stack([m.ravel() for m in mesh], axis=1)

    def check_budget(
        self,
        n_sample_times: int,
        n_actions: int,
        budget: int = DEFAULT_MEMORY_BUDGET,
        name: str = "grid",
    ) -> None:
        """Raise ``ValueError`` (naming ``name``) if the Q table would exceed ``budget`` bytes."""
        size = self.n_cells * n_sample_times * n_actions * 8
        if size > budget:
            raise ValueError(
                f"{name} gives a Q table of {size / 1024**2:.0f} MiB "
                f"({self.n_cells} points x {n_sample_times} sample times x {n_actions} actions), "
                f"over the {budget / 1024**2:.0f} MiB budget; use fewer bins"
            )

    def lookup(self, obs: np.ndarray) -> np.ndarray:
        """Flat indices of the k nearest grid points of one observation (for Python use)."""
        low, spacing, sigma, bins, strides = self.arrays()
        idx = np.zeros(self.k, dtype=np.int64)
        scratch = [np.zeros(self.ndim, dtype=dt) for dt in (np.float64, np.int64, np.int64)]
        neighbours(
            np.asarray(obs, dtype=np.float64),
            low,
            spacing,
            sigma,
            bins,
            strides,
            self.k,
            idx,
            np.zeros(self.k),
            *scratch,
        )
        return idx
