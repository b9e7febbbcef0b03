"""Gymnasium spaces a tabular learner can take: discrete observations, binned actions.

The Q table is a grid over a 1-D float observation (:class:`sdql.learn.qtable.QGrid`).
:class:`IndexObservation` turns the other observation spaces a table can hold into one:

=====================================  ==================================================
observation space                      what the learner sees
=====================================  ==================================================
``Box`` of shape ``(n,)``              the values, on the grid of ``learning.grid``
``Discrete(n, start)``                 the value itself: one dimension, one cell per value
``MultiDiscrete(nvec, start)`` (1-D)   one such dimension per entry
``Tuple`` / ``Dict`` of the above      their dimensions in order (a ``Dict`` in key order)
=====================================  ==================================================

A discrete dimension with values ``start … start + n − 1`` gets the exact grid
``low = start, high = start + n − 1, bins = n``: grid points are the values, so every
value is its own cell and the nearest-point lookup never merges two (a space with one
value gets two points, the grid's least; the second is never visited). A space whose
dimensions are all discrete needs no ``learning.grid``; one with a ``Box`` part needs
a grid for every dimension, and its discrete dimensions must be given exactly.

:func:`discretize_actions` applies Gymnasium's own
:class:`gymnasium.wrappers.DiscretizeAction` to a ``Box`` action space: ``N`` bins per
dimension, each action the centre of its bin, the product of bins flattened into one
``Discrete`` space (``system.action_bins`` in a config).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

#: A discrete dimension: its grid ``(low, high, bins)``; ``None`` for a continuous one.
Exact = tuple[float, float, int] | None


@dataclass(frozen=True)
class ObservationLayout:
    """How an observation space maps onto the dimensions of the Q grid.

    ``names`` labels each dimension for messages (``obs[2] (Discrete(2))``), ``exact``
    holds the exact grid of a discrete dimension (``None`` for a ``Box`` one), ``low``
    and ``high`` the bounds of each dimension (a ``Box``'s own, possibly infinite).
    """

    names: tuple[str, ...]
    exact: tuple[Exact, ...]
    low: tuple[float, ...]
    high: tuple[float, ...]

    @property
    def ndim(self) -> int:
        return len(self.names)

    @property
    def discrete(self) -> bool:
        """Whether every dimension is discrete (no ``learning.grid`` is needed)."""
        return all(e is not None for e in self.exact)

    @property
    def n_values(self) -> int:
        """Distinct observations of a purely discrete space (cells of its exact grid)."""
        return int(np.prod([e[2] for e in self.exact if e is not None], dtype=np.int64))


SUPPORTED = (
    "a 1-D Box, Discrete, 1-D MultiDiscrete, or a Tuple or Dict of those (see sdql.envs.spaces)"
)


def _exact(start: int, n: int) -> tuple[float, float, int]:
    return float(start), float(start + max(n, 2) - 1), max(int(n), 2)


def _parts(space: gym.Space, label: str) -> list[tuple[str, Exact, float, float]]:
    """``(name, exact, low, high)`` per dimension of ``space``; ValueError if unsupported."""
    if isinstance(space, gym.spaces.Discrete):
        e = _exact(int(space.start), int(space.n))
        return [(f"{label} ({space})", e, e[0], e[1])]
    if isinstance(space, gym.spaces.MultiDiscrete) and space.nvec.ndim == 1:
        out: list[tuple[str, Exact, float, float]] = []
        for i, (n, s) in enumerate(zip(space.nvec, space.start, strict=True)):
            e = _exact(int(s), int(n))
            out.append((f"{label}[{i}] (Discrete({int(n)}))", e, e[0], e[1]))
        return out
    if isinstance(space, gym.spaces.Box) and len(space.shape) == 1:
        return [
            (f"{label}[{i}]", None, float(lo), float(hi))
            for i, (lo, hi) in enumerate(zip(space.low, space.high, strict=True))
        ]
    if isinstance(space, gym.spaces.Tuple):
        return [p for i, sub in enumerate(space.spaces) for p in _parts(sub, f"{label}[{i}]")]
    if isinstance(space, gym.spaces.Dict):
        return [p for key, sub in space.spaces.items() for p in _parts(sub, f"{label}[{key!r}]")]
    raise ValueError(f"env.observation_space must be {SUPPORTED}, got {space!r} at {label}")


def observation_layout(space: gym.Space) -> ObservationLayout:
    """The grid dimensions of an observation space (module docstring); ValueError if unsupported."""
    parts = _parts(space, "obs")
    return ObservationLayout(
        tuple(p[0] for p in parts),
        tuple(p[1] for p in parts),
        tuple(p[2] for p in parts),
        tuple(p[3] for p in parts),
    )


def flatten(space: gym.Space, obs: Any) -> list[float]:
    """An observation of ``space`` as its grid coordinates (module docstring)."""
    if isinstance(space, gym.spaces.Discrete):
        return [float(obs)]
    if isinstance(space, gym.spaces.MultiDiscrete | gym.spaces.Box):
        return [float(v) for v in np.asarray(obs).ravel()]
    if isinstance(space, gym.spaces.Tuple):
        return [v for sub, o in zip(space.spaces, obs, strict=True) for v in flatten(sub, o)]
    if isinstance(space, gym.spaces.Dict):
        return [v for key, sub in space.spaces.items() for v in flatten(sub, obs[key])]
    raise ValueError(f"env.observation_space must be {SUPPORTED}, got {space!r}")


def _leaf_shape(space: gym.Space) -> tuple[int, ...]:
    if isinstance(space, gym.spaces.Discrete):
        return ()
    return tuple(int(n) for n in space.shape or ())


def _leaves(space: gym.Space, obs: Any, label: str) -> list[tuple[gym.Space, Any, str]]:
    """``(leaf space, its part of obs, label)`` in grid order (a Dict's in key order)."""
    if isinstance(space, gym.spaces.Tuple):
        if not isinstance(obs, tuple | list) or len(obs) != len(space.spaces):
            raise ValueError(
                f"{label} must be a tuple of {len(space.spaces)} parts ({space}), "
                f"got {type(obs).__name__} {obs!r:.60}"
            )
        parts = zip(space.spaces, obs, strict=True)
        return [
            leaf for i, (sub, o) in enumerate(parts) for leaf in _leaves(sub, o, f"{label}[{i}]")
        ]
    if isinstance(space, gym.spaces.Dict):
        keys = list(space.spaces)
        if not isinstance(obs, Mapping) or set(obs) != set(keys):
            got = sorted(map(str, obs)) if isinstance(obs, Mapping) else type(obs).__name__
            raise ValueError(f"{label} must be a dict with keys {keys} ({space}), got {got}")
        return [leaf for k in keys for leaf in _leaves(space.spaces[k], obs[k], f"{label}[{k!r}]")]
    return [(space, obs, label)]


def _expected(space: gym.Space, label: str, names: tuple[str, ...] | None) -> str:
    """What one observation of a leaf space must be, for a message."""
    if isinstance(space, gym.spaces.Discrete):
        low = int(space.start)
        return f"{label} must be an integer in [{low}, {low + int(space.n) - 1}] ({space})"
    if isinstance(space, gym.spaces.MultiDiscrete):
        return f"{label} must be {space.nvec.size} integers ({space})"
    listed = ", ".join(names) if names else str(space)
    size = _leaf_shape(space)[0]
    return f"{label} must be {size} number{'' if size == 1 else 's'} ({listed})"


def observation_rows(
    space: gym.Space, observation: Any, names: tuple[str, ...] | None = None
) -> tuple[np.ndarray, bool]:
    """One observation of ``space``, or a batch of them, as grid coordinates.

    A batch is what a vector environment returns: every part of the observation with
    a leading axis of n (a ``Discrete`` space's batch has shape ``(n,)``, a 1-D ``Box``
    of d values ``(n, d)``, a ``Dict``'s a dict of such arrays), the rule of
    Stable-Baselines3's ``is_vectorized_observation``. ``names`` labels the values of a
    ``Box`` space in messages.

    Returns ``(rows, batched)``: ``rows`` of shape ``(n, dimensions)`` in float64 (n = 1
    for one observation) and whether ``observation`` was a batch. ``TypeError`` for a
    part that is not numeric (strings, objects); ``ValueError``, in one line naming what
    was expected and what came, for another shape, a NaN or infinite value, or a
    discrete value that is not a whole number of its range.
    """
    leaves = _leaves(space, observation, "observation")
    columns: list[np.ndarray] = []
    sizes: set[int | None] = set()
    for leaf, part, label in leaves:
        expected = _expected(leaf, label, names if leaf is space else None)
        try:
            arr = np.asarray(part)
        except ValueError:  # a ragged sequence
            raise ValueError(f"{expected}, got a ragged sequence {part!r:.60}") from None
        if arr.dtype.kind not in "biuf":
            raise TypeError(f"{expected}, got an array of dtype {arr.dtype}")
        shape = _leaf_shape(leaf)
        if arr.shape == shape:
            n = None
        elif arr.ndim == len(shape) + 1 and arr.shape[1:] == shape:
            n = arr.shape[0]
        else:
            batch = f"(n, {', '.join(map(str, shape))})" if shape else "(n,)"
            raise ValueError(
                f"{expected}, got an array of shape {arr.shape}; a batch is an array of "
                f"shape {batch}"
            )
        sizes.add(n)
        width = int(np.prod(shape, dtype=np.int64))  # 1 for a Discrete part
        values = arr.astype(np.float64).reshape(1 if n is None else n, width)
        bad = ~np.isfinite(values)
        if isinstance(leaf, gym.spaces.Discrete | gym.spaces.MultiDiscrete):
            count = leaf.n if isinstance(leaf, gym.spaces.Discrete) else leaf.nvec
            low = np.asarray(leaf.start, dtype=np.float64).reshape(-1)
            high = low + np.asarray(count, dtype=np.float64).reshape(-1) - 1
            with np.errstate(invalid="ignore"):
                bad |= (values != np.round(values)) | (values < low) | (values > high)
        if bad.any():
            flat = np.flatnonzero(bad)[0]
            at = np.unravel_index(flat, arr.shape) if arr.ndim else ()
            where = f" at {[int(i) for i in at]}" if at else ""
            finite = re.sub(r" (numbers?) \(", r" finite \1 (", expected, count=1)
            raise ValueError(f"{finite}, got {float(values.flat[flat]):g}{where}")
        columns.append(values)
    if len(sizes) > 1:
        raise ValueError(
            "observation parts must all be one observation or all a batch of the same n, "
            f"got leading sizes {sorted(sizes, key=lambda s: -1 if s is None else s)}"
        )
    rows = columns[0] if len(columns) == 1 else np.hstack(columns)
    return rows, sizes != {None}


class IndexObservation(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """A discrete, tuple or dict observation as a 1-D float ``Box`` of grid coordinates.

    Each discrete entry becomes its value (``Discrete(500)``: 0 … 499), a ``Box`` part
    stays as it is; the wrapped space's ``layout`` says which dimension is which.
    """

    def __init__(self, env: gym.Env):
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.ObservationWrapper.__init__(self, env)
        self.inner_space = env.observation_space
        self.layout = observation_layout(self.inner_space)
        self.observation_space = gym.spaces.Box(
            np.array(self.layout.low), np.array(self.layout.high), dtype=np.float64
        )

    def observation(self, observation: Any) -> np.ndarray:
        return np.array(flatten(self.inner_space, observation), dtype=np.float64)


def layout_of(env: gym.Env) -> ObservationLayout:
    """The layout of ``env``'s observations: an :class:`IndexObservation`'s, else its space's."""
    layer: Any = env
    while isinstance(layer, gym.Wrapper):
        if isinstance(layer, IndexObservation):
            return layer.layout
        layer = layer.env
    return observation_layout(env.observation_space)


def discretize_actions(
    env: gym.Env, bins: int | list[int] | tuple[int, ...] | None, name: str = "system.action_bins"
) -> gym.Env:
    """``env`` with a ``Box`` action space binned by ``DiscretizeAction`` (``bins`` per
    dimension, or one count for all); ValueError naming ``name`` (the config key, or
    GymSDQL's ``action_bins``)."""
    space = env.action_space
    if bins is None:
        if isinstance(space, gym.spaces.Box):
            raise ValueError(
                f"env.action_space is {space!r}: set {name} = N (one int, or one "
                "per action dimension) to bin it with gymnasium.wrappers.DiscretizeAction"
            )
        return env
    if not isinstance(space, gym.spaces.Box):
        raise ValueError(f"{name} bins a Box action space; {space!r} is not one, leave it out")
    bins = list(bins) if isinstance(bins, tuple) else bins
    counts = bins if isinstance(bins, list) else [bins]
    if not counts or not all(
        isinstance(b, int) and not isinstance(b, bool) and b >= 2 for b in counts
    ):
        raise ValueError(f"{name} must be an int >= 2 or a list of them, got {bins!r}")
    n_dims = int(np.prod(space.shape, dtype=np.int64))
    if isinstance(bins, list) and len(bins) != n_dims:
        raise ValueError(
            f"{name} must have {n_dims} entries, one per dimension of {space!r}, got {len(bins)}"
        )
    if not (np.all(np.isfinite(space.low)) and np.all(np.isfinite(space.high))):
        raise ValueError(f"{name} needs finite action bounds, {space!r} has none")
    return gym.wrappers.DiscretizeAction(env, bins=bins if isinstance(bins, int) else tuple(bins))


def refuse_vector(env: Any) -> None:
    """``ValueError`` for a ``gymnasium.vector.VectorEnv``: a tabular learner steps one
    environment, and its copies would each need their own episode state."""
    if isinstance(env, gym.vector.VectorEnv):
        raise ValueError(
            f"env is a vector env ({type(env).__name__} of {env.num_envs} copies); GymSDQL "
            "steps one environment: pass gymnasium.make(id) instead of gymnasium.make_vec(id)"
        )


def adapt(
    env: gym.Env,
    action_bins: int | list[int] | tuple[int, ...] | None = None,
    name: str = "system.action_bins",
) -> gym.Env:
    """``env`` as GymSDQL takes it: binned actions, then a 1-D Box observation (the
    environment itself when it is one already); ``name`` names ``action_bins`` in
    messages."""
    refuse_vector(env)
    env = discretize_actions(env, action_bins, name)
    space = env.observation_space
    if isinstance(space, gym.spaces.Box) and len(space.shape) == 1:
        return env
    observation_layout(space)  # refuses an unsupported space in one line
    return IndexObservation(env)


def _entry(grid: dict[str, list[Any]], c: int) -> str:
    return f"low = {grid['low'][c]!r}, high = {grid['high'][c]!r}, bins = {grid['bins'][c]!r}"


def _same(given: tuple[Any, ...], exact: tuple[float, float, int]) -> bool:
    try:
        return tuple(float(v) for v in given) == (exact[0], exact[1], float(exact[2]))
    except (TypeError, ValueError):
        return False


def grid_for(
    layout: ObservationLayout, grid: dict[str, list[Any]] | None, name: str = "learning.grid"
) -> dict[str, list[Any]]:
    """``learning.grid`` for an observation: the exact grid of a discrete space when
    left out, else the given one, refused in one line where it does not fit; ``name``
    names the grid in messages (the config key, or GymSDQL's ``grid``)."""
    exact: dict[str, list[Any]] = {
        "low": [e[0] if e else None for e in layout.exact],
        "high": [e[1] if e else None for e in layout.exact],
        "bins": [e[2] if e else None for e in layout.exact],
    }
    if grid is None:
        if layout.discrete:
            return exact
        continuous = [n for n, e in zip(layout.names, layout.exact, strict=True) if e is None]
        raise ValueError(
            f"{name} is required: low, high and bins per observation dimension "
            f"({layout.ndim}; continuous: {', '.join(continuous)})"
        )
    sizes = [len(grid[key]) for key in ("low", "high", "bins")]
    if sizes != [layout.ndim] * 3:
        hint = f" or leave {name} out (one cell per value)" if layout.discrete else ""
        raise ValueError(
            f"{name} low, high and bins must each have {layout.ndim} entries, one per "
            f"observation dimension ({', '.join(layout.names)}), got {sizes[0]}, {sizes[1]} "
            f"and {sizes[2]}{hint}"
        )
    for c, e in enumerate(layout.exact):
        if e is None:
            continue
        given = (grid["low"][c], grid["high"][c], grid["bins"][c])
        if not _same(given, e):
            raise ValueError(
                f"{name} does not fit {layout.names[c]}: a discrete dimension needs "
                f"one cell per value, {_entry(exact, c)} (given {_entry(grid, c)})"
                + (f"; or leave {name} out" if layout.discrete else "")
            )
    return grid


def remake(env_id: str, kwargs: dict[str, Any], wrappers: list[list[Any]]) -> gym.Env:
    """``gymnasium.make(env_id, **kwargs)`` wrapped again in ``wrappers``, each an
    ``[entry point, kwargs]`` pair as ``env.spec.additional_wrappers`` lists them."""
    from gymnasium.envs.registration import load_env_creator

    from sdql.tasks.kinds import import_env_module

    import_env_module(env_id)
    env = gym.make(env_id, **kwargs)
    for entry_point, wrapper_kwargs in wrappers:
        wrapper: Any = load_env_creator(entry_point)
        env = wrapper(env, **(wrapper_kwargs or {}))
    return env
