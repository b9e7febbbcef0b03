"""Figures of the FODL and SODL value functions and their histories (§4.3).

Each function draws one kind of figure of Chapter 4 and returns the matplotlib Figure
without showing it; the caller saves it (``fig.savefig``). The figures are not
registered with pyplot (:mod:`sdql._figure`), so they need no closing and leave the
caller's backend alone.

* :func:`plot_value_1d`: V_1 over τ after some episodes (Figures 4.10–4.14, 4.16–4.20).
* :func:`plot_value_history`: V_1 of every τ over episodes (Figures 4.15, 4.21).
* :func:`plot_value_2d`: V_2 over (ω_n, ζ) (Figures 4.22–4.26, 4.34–4.38).
* :func:`plot_marginals`: V_2 averaged over ζ per ω_n and over ω_n per ζ
  (Figures 4.27–4.31).
* :func:`plot_marginal_history`: those averages over episodes (Figures 4.32, 4.33).

Values only need to be real numbers here: NaN (say a candidate not yet visited) leaves
a gap in a line, and the marked argmax is taken over the finite values.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from sdql import _validate
from sdql._figure import subplots

__all__ = [
    "plot_marginal_history",
    "plot_marginals",
    "plot_value_1d",
    "plot_value_2d",
    "plot_value_history",
]

_TAU = r"$\tau$ [s]"
_OMEGA = r"$\omega_n$ [rad/s]"
_ZETA = r"$\zeta$"
_V1 = r"$V_1$"
_V2 = r"$V_2$"


def _grid(name: str, value: Any) -> np.ndarray:
    """Return ``value`` as a 1-D float array, or raise unless finite and strictly increasing."""
    return _validate.increasing_grid(name, value)


def _array(name: str, value: Any, shape: tuple[int, ...], *, ndim: int) -> np.ndarray:
    """Return ``value`` as a float array of ``ndim`` dimensions and trailing ``shape``."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of real numbers, got {value!r}") from None
    if array.ndim != ndim or array.shape[ndim - len(shape) :] != shape or array.size == 0:
        want = ("episodes", *shape) if ndim > len(shape) else shape
        raise ValueError(f"{name} must have shape {want}, got {array.shape}")
    if not np.isfinite(array).any():
        raise ValueError(f"{name} must hold at least one finite value")
    return array


def _argmax(values: np.ndarray) -> tuple[int, ...]:
    # NaN marks a candidate without a value; the best is the best of the rest.
    flat = int(np.nanargmax(values))
    return tuple(int(k) for k in np.unravel_index(flat, values.shape))


def _label(value: Any) -> str:
    return f"{value:g}" if isinstance(value, int | float | np.number) else str(value)


def _colors(n: int) -> list[Any]:
    """One colour per line: the default cycle, or a colour map once it would repeat."""
    if n <= 10:
        return [f"C{k}" for k in range(n)]
    # Twenty τ candidates would reuse the ten cycle colours; an ordered map also shows
    # which end of the grid a line belongs to.
    import matplotlib

    return [matplotlib.colormaps["viridis"](k / (n - 1)) for k in range(n)]


def _edges(grid: np.ndarray) -> np.ndarray:
    """Cell edges halfway between grid points, for a heat map of a non-uniform grid."""
    if grid.size == 1:
        return np.array([grid[0] - 0.5, grid[0] + 0.5])
    middle = 0.5 * (grid[1:] + grid[:-1])
    first = grid[0] - (middle[0] - grid[0])
    last = grid[-1] + (grid[-1] - middle[-1])
    return np.concatenate([[first], middle, [last]])


def plot_value_1d(
    grid: ArrayLike,
    values: ArrayLike,
    title: str | None = None,
    true_value: float | None = None,
) -> Any:
    """V_1 over the τ grid, argmax marked (Figures 4.10–4.14, 4.16–4.20).

    Parameters
    ----------
    grid : array_like, shape (n,)
        Strictly increasing τ candidates in s.
    values : array_like, shape (n,)
        V_1 of each candidate (Tables 4.1, 4.2).
    title : str, optional
        Axes title, e.g. ``"1st order value function for τ = 0.2: 200 episodes"``.
    true_value : float, optional
        The plant's τ in s, drawn as a vertical dashed line.

    Returns
    -------
    matplotlib.figure.Figure
        One axes with the value line, the argmax marker and, if given, the true-τ line.
    """
    tau = _grid("grid", grid)
    v = _array("values", values, tau.shape, ndim=1)
    (best,) = _argmax(v)
    fig, ax = subplots(figsize=(6, 4))
    ax.plot(tau, v, "o-", lw=1.5, ms=4, label=_V1)
    ax.plot(tau[best], v[best], "*", ms=14, color="C3", label=f"argmax τ = {tau[best]:g} s")
    if true_value is not None:
        true_tau = _validate.finite("true_value", true_value)
        ax.axvline(true_tau, ls="--", color="k", lw=1, label=f"true τ = {true_tau:g} s")
    ax.set_xlabel(_TAU)
    ax.set_ylabel(_V1)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    if title is not None:
        ax.set_title(title)
    fig.tight_layout()
    return fig


def plot_value_2d(
    omega_grid: ArrayLike,
    zeta_grid: ArrayLike,
    values: ArrayLike,
    title: str | None = None,
    true_value: tuple[float, float] | None = None,
    kind: str = "heatmap",
) -> Any:
    """V_2 over the (ω_n, ζ) grid, argmax marked (Figures 4.22–4.26, 4.34–4.38).

    Parameters
    ----------
    omega_grid, zeta_grid : array_like, shapes (n_omega,) and (n_zeta,)
        Strictly increasing ω_n candidates in rad/s and ζ candidates.
    values : array_like, shape (n_omega, n_zeta)
        V_2 of each pair, ``values[i, j]`` at ``(omega_grid[i], zeta_grid[j])``
        (Tables 4.3–4.6 transposed: those put ζ on the rows).
    title : str, optional
        Figure title.
    true_value : (float, float), optional
        The plant's ``(ω_n, ζ)``, drawn as a cross.
    kind : {"heatmap", "surface"}, default "heatmap"
        A colour map with a colour bar (two axes), or a 3-D surface (one axes) like the
        dissertation's figures.

    Returns
    -------
    matplotlib.figure.Figure
        The argmax is a star; the true pair, if given, a cross.
    """
    _validate.one_of("kind", kind, ("heatmap", "surface"))
    omega = _grid("omega_grid", omega_grid)
    zeta = _grid("zeta_grid", zeta_grid)
    v = _array("values", values, (omega.size, zeta.size), ndim=2)
    i, j = _argmax(v)
    truth = None if true_value is None else _validate.point("true_value", true_value)
    best_label = f"argmax ({omega[i]:g}, {zeta[j]:g})"
    if kind == "heatmap":
        fig, ax = subplots(figsize=(6, 4.5))
        # Rows of the image are ζ, columns ω_n, so ω_n runs along x as in the tables.
        mesh = ax.pcolormesh(_edges(omega), _edges(zeta), v.T, shading="flat", cmap="viridis")
        fig.colorbar(mesh, ax=ax, label=_V2)
        ax.plot(omega[i], zeta[j], "*", ms=16, color="C3", mec="w", label=best_label)
        if truth is not None:
            # A filled cross, white with a black rim, shows on light and dark cells alike.
            ax.plot(
                *truth, "X", ms=11, mfc="w", mec="k", label=f"true ({truth[0]:g}, {truth[1]:g})"
            )
        ax.set_xticks(omega)
        ax.set_yticks(zeta)
        ax.legend(loc="upper right", fontsize="small")
    else:
        from matplotlib.figure import Figure

        fig = Figure(figsize=(7, 5))
        # Drawing order by call rather than by depth, so the surface cannot hide the marks.
        ax = fig.add_subplot(projection="3d", computed_zorder=False)
        big_omega, big_zeta = np.meshgrid(omega, zeta, indexing="ij")
        ax.plot_surface(big_omega, big_zeta, v, cmap="viridis", edgecolor="k", lw=0.3, zorder=1)
        ax.plot(
            [omega[i]],
            [zeta[j]],
            [v[i, j]],
            "*",
            ms=14,
            color="C3",
            mec="w",
            zorder=3,
            label=best_label,
        )
        if truth is not None:
            # The true pair has no value of its own: a vertical line through the value range.
            low, high = float(np.nanmin(v)), float(np.nanmax(v))
            ax.plot(
                [truth[0], truth[0]],
                [truth[1], truth[1]],
                [low, high],
                "k--",
                lw=1.5,
                zorder=2,
                label=f"true ({truth[0]:g}, {truth[1]:g})",
            )
        ax.set_zlabel(_V2, labelpad=12)
        ax.legend(loc="upper left", fontsize="small")
    ax.set_xlabel(_OMEGA)
    ax.set_ylabel(_ZETA)
    if title is not None:
        fig.suptitle(title)
    return fig


def plot_value_history(
    grid_labels: Sequence[Any],
    history: ArrayLike,
    title: str | None = None,
    episodes: ArrayLike | None = None,
    parameter: str = "τ",
) -> Any:
    """The value of every grid candidate over learning episodes (Figures 4.15, 4.21).

    Parameters
    ----------
    grid_labels : sequence, length n_grid
        The candidates (numbers are shown with ``:g``), e.g. the τ grid.
    history : array_like, shape (episodes, n_grid)
        Row k is the value table after the k-th recorded episode.
    title : str, optional
        Axes title.
    episodes : array_like, shape (episodes,), optional
        Episode number of each row (for histories recorded every few episodes); row
        indices by default.
    parameter : str, default "τ"
        Name used in the legend, ``"<parameter> = <label>"``.

    Returns
    -------
    matplotlib.figure.Figure
        One axes with one line per candidate.
    """
    labels = list(grid_labels)
    h = _array("history", history, (len(labels),), ndim=2)
    x = _episodes(episodes, h.shape[0])
    fig, ax = subplots(figsize=(7, 4.5))
    for k, (label, color) in enumerate(zip(labels, _colors(len(labels)), strict=True)):
        ax.plot(x, h[:, k], lw=1.2, color=color, label=f"{parameter} = {_label(label)}")
    ax.set_xlabel("episode")
    ax.set_ylabel("value")
    ax.grid(True, alpha=0.3)
    # Twenty candidates (the τ grid) need two legend columns beside the axes to stay legible.
    ax.legend(
        loc="center left",
        bbox_to_anchor=(1.01, 0.5),
        fontsize="x-small",
        ncol=2 if len(labels) > 10 else 1,
    )
    if title is not None:
        ax.set_title(title)
    fig.tight_layout()
    return fig


def _episodes(episodes: ArrayLike | None, rows: int) -> np.ndarray:
    if episodes is None:
        return np.arange(rows)
    x = np.asarray(episodes, dtype=float)
    if x.shape != (rows,):
        raise ValueError(f"episodes must have shape ({rows},) to match history, got {x.shape}")
    return x


def plot_marginals(
    omega_grid: ArrayLike,
    zeta_grid: ArrayLike,
    values: ArrayLike,
    title: str | None = None,
) -> Any:
    """Average V_2 per ω_n (over ζ) and per ζ (over ω_n), two panels (Figures 4.27–4.31).

    §4.3.2 reads the parameters separately from V_2 by averaging the table entries
    sharing one ω_n, and likewise for ζ. NaN entries are left out of the averages.

    Parameters
    ----------
    omega_grid, zeta_grid : array_like, shapes (n_omega,) and (n_zeta,)
        Strictly increasing ω_n candidates in rad/s and ζ candidates.
    values : array_like, shape (n_omega, n_zeta)
        V_2 of each pair.
    title : str, optional
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        Two axes (ω_n, then ζ), each with the average line and its argmax marker.
    """
    omega = _grid("omega_grid", omega_grid)
    zeta = _grid("zeta_grid", zeta_grid)
    v = _array("values", values, (omega.size, zeta.size), ndim=2)
    fig, axes = subplots(1, 2, figsize=(10, 4))
    for ax, grid, average, name, other in (
        (axes[0], omega, _nanmean(v, axis=1), _OMEGA, _ZETA),
        (axes[1], zeta, _nanmean(v, axis=0), _ZETA, r"$\omega_n$"),
    ):
        ax.plot(grid, average, "o-", lw=1.5, ms=4)
        (best,) = _argmax(average)
        ax.plot(grid[best], average[best], "*", ms=14, color="C3", label=f"argmax {grid[best]:g}")
        ax.set_xlabel(name)
        ax.set_ylabel(f"{_V2} averaged over {other}")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    if title is not None:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def plot_marginal_history(
    omega_grid: ArrayLike,
    zeta_grid: ArrayLike,
    history: ArrayLike,
    title: str | None = None,
    episodes: ArrayLike | None = None,
) -> Any:
    """The ω_n and ζ averages of V_2 over episodes, two panels (Figures 4.32, 4.33).

    Parameters
    ----------
    omega_grid, zeta_grid : array_like, shapes (n_omega,) and (n_zeta,)
        Strictly increasing ω_n candidates in rad/s and ζ candidates.
    history : array_like, shape (episodes, n_omega, n_zeta)
        V_2 after each recorded episode.
    title : str, optional
        Figure title.
    episodes : array_like, shape (episodes,), optional
        Episode number of each row; row indices by default.

    Returns
    -------
    matplotlib.figure.Figure
        Two axes: one line per ω_n (averaged over ζ), then one line per ζ (averaged
        over ω_n).
    """
    omega = _grid("omega_grid", omega_grid)
    zeta = _grid("zeta_grid", zeta_grid)
    h = _array("history", history, (omega.size, zeta.size), ndim=3)
    x = _episodes(episodes, h.shape[0])
    fig, axes = subplots(1, 2, figsize=(11, 4), sharex=True)
    for ax, grid, average, symbol, other in (
        (axes[0], omega, _nanmean(h, axis=2), r"$\omega_n$", _ZETA),
        (axes[1], zeta, _nanmean(h, axis=1), _ZETA, r"$\omega_n$"),
    ):
        for k, (value, color) in enumerate(zip(grid, _colors(grid.size), strict=True)):
            ax.plot(x, average[:, k], lw=1.2, color=color, label=f"{symbol} = {value:g}")
        ax.set_xlabel("episode")
        ax.set_ylabel(f"{_V2} averaged over {other}")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="x-small")
    if title is not None:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def _nanmean(values: np.ndarray, *, axis: int) -> np.ndarray:
    # An all-NaN slice is a candidate never valued: NaN, without numpy's RuntimeWarning.
    count = np.sum(~np.isnan(values), axis=axis)
    total = np.nansum(values, axis=axis)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)
