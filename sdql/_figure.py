"""Figures without pyplot: every figure sdql draws is a :class:`matplotlib.figure.Figure`
it creates itself. ``matplotlib.pyplot`` would choose a backend on first use (and the
library used to force Agg, switching a user's backend as a side effect) and would keep
every figure in its global registry until closed. A Figure built
directly needs neither: it saves with ``fig.savefig`` (the file format picks the
renderer), displays in Jupyter by itself, and is freed like any object once unreferenced.
matplotlib is imported when a figure is first drawn, never by ``import sdql``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def subplots(
    nrows: int = 1,
    ncols: int = 1,
    *,
    figsize: tuple[float, float] | None = None,
    dpi: float | None = None,
    **subplot_kwargs: Any,
) -> tuple[Figure, Any]:
    """A new Figure and its grid of axes, as ``matplotlib.pyplot.subplots`` returns them.

    Parameters
    ----------
    nrows, ncols : int, default 1
        Rows and columns of the axes grid.
    figsize : (float, float), optional
        Width and height in inches; matplotlib's default (``rcParams``) if not given.
    dpi : float, optional
        Dots per inch; matplotlib's default if not given.
    **subplot_kwargs
        Passed to :meth:`matplotlib.figure.Figure.subplots` (``sharex``, ``sharey``,
        ``squeeze``, ``subplot_kw``, ``gridspec_kw``, ...).

    Returns
    -------
    fig : matplotlib.figure.Figure
        Not registered with pyplot, so nothing needs closing; no backend is chosen.
    axes : matplotlib.axes.Axes or numpy.ndarray of them
        One Axes, or an array of them, as ``squeeze`` decides.
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, dpi=dpi)
    return fig, fig.subplots(nrows, ncols, **subplot_kwargs)
