"""Sub-grid parameter estimates beside the grid argmax of a FODL or SODL value table.

FODL (Alg. 4.1) and SODL (Alg. 4.3) learn a value for each candidate on a grid, V_1
over τ (Tables 4.1, 4.2) and V_2 over (ω_n, ζ) (Tables 4.3–4.6), and the learned
parameter is the grid argmax, so its resolution is the grid spacing. When the true
parameter lies between grid points the values either side of the argmax still carry
where it is: a quadratic through the argmax and its neighbours puts its vertex there.
The argmax stays the dissertation's answer; these functions give the estimate beside it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from sdql import _validate

__all__ = ["refine_1d", "refine_2d"]


def _grid(name: str, value: Any) -> np.ndarray:
    """Return ``value`` as a 1-D float array, or raise unless finite and strictly increasing."""
    return _validate.increasing_grid(name, value)


def _values(value: Any, shape: tuple[int, ...]) -> np.ndarray:
    """Return ``value`` as a finite float array of ``shape``, or raise naming ``values``."""
    try:
        values = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"values must be an array of real numbers, got {value!r}") from None
    if values.size == 0:
        raise ValueError(f"values must not be empty, got shape {values.shape}")
    if values.shape != shape:
        raise ValueError(f"values must have shape {shape} to match the grid, got {values.shape}")
    if not np.isfinite(values).all():
        raise ValueError(
            f"values must be finite, got {np.count_nonzero(~np.isfinite(values))} "
            "NaN or infinite entries"
        )
    return values


def _vertex_1d(x: np.ndarray, y: np.ndarray) -> float:
    """Vertex of the parabola through three points with ``y[1]`` the largest, clipped."""
    x0, x1, x2 = (float(v) for v in x)
    y0, y1, y2 = (float(v) for v in y)
    # Lagrange form of the vertex, valid for unequal spacing.
    numerator = (x1 - x0) ** 2 * (y1 - y2) - (x1 - x2) ** 2 * (y1 - y0)
    denominator = (x1 - x0) * (y1 - y2) - (x1 - x2) * (y1 - y0)
    if denominator == 0.0:
        # Three equal values: no curvature, nothing better than the argmax itself.
        return x1
    vertex = x1 - 0.5 * numerator / denominator
    # With y1 >= both neighbours the vertex already lies in [x0, x2]; the clip only
    # guards rounding.
    return float(min(max(vertex, x0), x2))


def refine_1d(grid: ArrayLike, values: ArrayLike) -> float:
    """Sub-grid argmax of a 1-D value table, e.g. V_1 over τ (Tables 4.1, 4.2).

    A parabola through the grid argmax and its two neighbours; its vertex, clipped to
    the neighbours' interval, is the estimate. The grid may be non-uniform.

    Parameters
    ----------
    grid : array_like, shape (n,)
        Strictly increasing, finite grid of the parameter (τ in s for FODL).
    values : array_like, shape (n,)
        Finite value of each grid point.

    Returns
    -------
    float
        The parabola's vertex; the grid point itself when the argmax is at an edge of the
        grid (the maximum may lie beyond it, where the table says nothing) or the grid has
        fewer than three points. Ties go to the first maximum, as ``numpy.argmax``.

    Raises
    ------
    ValueError
        If ``grid`` is not strictly increasing and finite, or ``values`` is empty, holds
        NaN or infinity, or does not match ``grid``.

    Examples
    --------
    >>> refine_1d([0.1, 0.2, 0.3], [-2.0, -1.0, -1.5])
    0.21666666666666667
    """
    x = _grid("grid", grid)
    v = _values(values, x.shape)
    i = int(np.argmax(v))
    if i == 0 or i == x.size - 1:
        return float(x[i])
    return _vertex_1d(x[i - 1 : i + 2], v[i - 1 : i + 2])


def refine_2d(grid_x: ArrayLike, grid_y: ArrayLike, values: ArrayLike) -> tuple[float, float]:
    """Sub-grid argmax of a 2-D value table, e.g. V_2 over (ω_n, ζ) (Tables 4.3–4.6).

    Around the grid argmax ``(i, j)`` the nine values of the 3×3 neighbourhood are fitted
    by least squares with the six-coefficient quadratic surface

    ``q(u, v) = c0 + c1 u + c2 v + c3 u² + c4 u v + c5 v²``,

    ``u, v`` the offsets from the argmax scaled by the neighbourhood's half-widths. If the
    surface is concave (negative-definite Hessian) and its vertex lies in the box
    ``[x_{i-1}, x_{i+1}] × [y_{j-1}, y_{j+1}]`` the vertex is the estimate. Otherwise (a
    saddle, a ridge, or a vertex outside the box, where the fit is an extrapolation) it
    falls back to separable 1-D refinements: :func:`refine_1d` along row ``j`` for x and
    along column ``i`` for y. An argmax on an edge of the grid also takes the separable
    path, which keeps the edge coordinate, as in 1-D.

    Parameters
    ----------
    grid_x, grid_y : array_like, shapes (nx,) and (ny,)
        Strictly increasing, finite grids (ω_n in rad/s and ζ for SODL).
    values : array_like, shape (nx, ny)
        Finite value of each grid pair, ``values[i, j]`` at ``(grid_x[i], grid_y[j])``.

    Returns
    -------
    (float, float)
        The estimate ``(x, y)``.

    Raises
    ------
    ValueError
        If a grid is not strictly increasing and finite, or ``values`` is empty, holds NaN
        or infinity, or is not ``(nx, ny)``.
    """
    gx = _grid("grid_x", grid_x)
    gy = _grid("grid_y", grid_y)
    v = _values(values, (gx.size, gy.size))
    i, j = (int(k) for k in np.unravel_index(int(np.argmax(v)), v.shape))
    interior = 0 < i < gx.size - 1 and 0 < j < gy.size - 1
    if interior:
        vertex = _vertex_2d(gx[i - 1 : i + 2], gy[j - 1 : j + 2], v[i - 1 : i + 2, j - 1 : j + 2])
        if vertex is not None:
            return vertex
    return refine_1d(gx, v[:, j]), refine_1d(gy, v[i, :])


def _vertex_2d(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> tuple[float, float] | None:
    """Vertex of the least-squares quadratic surface on a 3×3 patch, or None if unusable."""
    # Scaled offsets keep the 9 × 6 design matrix well conditioned whatever the units.
    half_x = 0.5 * float(x[2] - x[0])
    half_y = 0.5 * float(y[2] - y[0])
    u, w = np.meshgrid((x - x[1]) / half_x, (y - y[1]) / half_y, indexing="ij")
    u, w, target = u.ravel(), w.ravel(), z.ravel()
    design = np.column_stack([np.ones_like(u), u, w, u * u, u * w, w * w])
    coef, *_ = np.linalg.lstsq(design, target, rcond=None)
    _, c1, c2, c3, c4, c5 = (float(c) for c in coef)
    hessian = np.array([[2.0 * c3, c4], [c4, 2.0 * c5]])
    det = float(np.linalg.det(hessian))
    if not (hessian[0, 0] < 0.0 and det > 0.0):
        return None
    du, dw = np.linalg.solve(hessian, [-c1, -c2])
    # The box in scaled offsets is [u_lo, u_hi] × [w_lo, w_hi] (asymmetric when the grid
    # is non-uniform).
    u_lo, u_hi = float(u.min()), float(u.max())
    w_lo, w_hi = float(w.min()), float(w.max())
    if not (u_lo <= du <= u_hi and w_lo <= dw <= w_hi):
        return None
    return float(x[1] + du * half_x), float(y[1] + dw * half_y)
