"""Sub-grid refinement of value tables (sdql.learn.dynamics.refine) and the Chapter 4 figures
(sdql.plots.dynamics).

Refinement is tested on the dissertation's grids, τ ∈ {0.1, …, 2.0} s for FODL and
ω_n ∈ {2, 4, 6, 8, 10} rad/s × ζ ∈ {0.4, 0.8, 1.2, 1.6, 2.0} for SODL, with smooth
concave functions whose true maximum lies between grid points, with exact quadratics,
at the grid edges and on the learned tables 4.1–4.3. The figures are checked for their
axes and lines and for saving to PNG.
"""

from __future__ import annotations

import math

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg", force=False)
import matplotlib.pyplot as plt

from sdql.learn.dynamics.refine import refine_1d, refine_2d
from sdql.plots.dynamics import (
    plot_marginal_history,
    plot_marginals,
    plot_value_1d,
    plot_value_2d,
    plot_value_history,
)

TAU_GRID = np.round(np.arange(1, 21) * 0.1, 10)
OMEGA_GRID = np.array([2.0, 4.0, 6.0, 8.0, 10.0])
ZETA_GRID = np.array([0.4, 0.8, 1.2, 1.6, 2.0])

# Table 4.1 (τ = 0.2 s) and Table 4.2 (τ = 1 s): V_1 after 10,000 episodes.
TABLE_4_1 = 1e4 * np.array(
    [-1.79, -0.65, -1.12, -1.44, -1.49, -1.68, -1.75, -1.86, -1.94, -2.03,
     -2.05, -2.03, -2.07, -2.26, -2.22, -2.14, -2.11, -2.27, -2.19, -2.19]
)  # fmt: skip
TABLE_4_2 = 1e3 * np.array(
    [-30.38, -18.48, -13.20, -10.41, -7.36, -6.04, -5.27, -4.42, -3.69, -3.15,
     -3.90, -4.59, -4.63, -4.33, -4.96, -5.53, -5.78, -5.65, -5.80, -5.08]
)  # fmt: skip
# Table 4.3, (ω_n, ζ) = (6, 0.8): V_2 after 10,000 episodes, transposed to [ω_n, ζ]
# (the table puts ζ on the rows).
TABLE_4_3 = np.array(
    [
        [-3220, -3107, -2412, -2671, -5130],
        [-3450, -2610, -1466, -2606, -4110],
        [-3283, -2883, -2393, -2323, -4092],
        [-3008, -2855, -3180, -2940, -3155],
        [-3240, -3602, -2795, -2576, -3484],
    ],
    dtype=float,
).T


def log_concave(grid: np.ndarray, peak: float) -> np.ndarray:
    """-(r - 1 - ln r), r = grid / peak: smooth, concave, asymmetric, maximum 0 at peak."""
    ratio = grid / peak
    return -(ratio - 1.0 - np.log(ratio))


def quartic(grid: np.ndarray, peak: float) -> np.ndarray:
    return -((grid - peak) ** 2) - 3.0 * (grid - peak) ** 4


def sodl_surface(peak: tuple[float, float], coupling: float) -> np.ndarray:
    """A smooth concave V_2 stand-in on the SODL grid with its maximum at ``peak``."""
    omega, zeta = np.meshgrid(OMEGA_GRID, ZETA_GRID, indexing="ij")
    du, dv = omega / peak[0] - 1.0, zeta / peak[1] - 1.0
    return log_concave(omega, peak[0]) + log_concave(zeta, peak[1]) - coupling * du * dv


# Peaks a quarter of a spacing from the nearest grid point, so the grid argmax is clearly
# off, and with an interior argmax: τ from 0.175 s to 1.875 s in steps of 0.05 s.
TAU_PEAKS = np.round(np.arange(0.175, 1.9, 0.05), 10)


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


# ---------------------------------------------------------------------------------------
# refine_1d
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("shape", [log_concave, quartic])
def test_refine_1d_beats_the_grid_argmax_between_grid_points(shape):
    for peak in TAU_PEAKS:
        values = shape(TAU_GRID, peak)
        grid_best = TAU_GRID[np.argmax(values)]
        refined = refine_1d(TAU_GRID, values)
        assert abs(refined - peak) < abs(grid_best - peak), peak
        # Still inside the neighbours' interval of the argmax.
        assert abs(refined - grid_best) <= 0.1 + 1e-12


@pytest.mark.parametrize("seed", range(5))
def test_refine_1d_exact_for_a_parabola(seed):
    rng = np.random.default_rng(seed)
    # A non-uniform grid (spacing 0.05–0.3) and a parabola peaking inside it.
    grid = np.cumsum(rng.uniform(0.05, 0.3, 15))
    peak = rng.uniform(grid[2], grid[-3])
    values = -rng.uniform(0.5, 5.0) * (grid - peak) ** 2 + rng.normal()
    assert refine_1d(grid, values) == pytest.approx(peak, abs=1e-12)
    # Also on the τ grid.
    assert refine_1d(TAU_GRID, -((TAU_GRID - 1.234) ** 2)) == pytest.approx(1.234, abs=1e-12)


def test_refine_1d_edges_return_the_edge():
    assert refine_1d(TAU_GRID, -TAU_GRID) == 0.1
    assert refine_1d(TAU_GRID, TAU_GRID) == 2.0
    # A true maximum beyond the grid: the table cannot see past its edge.
    assert refine_1d(TAU_GRID, quartic(TAU_GRID, 2.3)) == 2.0
    assert refine_1d([0.5], [3.0]) == 0.5
    assert refine_1d([0.1, 0.2], [1.0, 0.0]) == 0.1
    # A flat table: the first maximum is the edge.
    assert refine_1d(TAU_GRID, np.zeros(20)) == 0.1


def test_refine_1d_plateau_and_flat_neighbourhood():
    # Two equal maxima: the parabola through (0, 0), (1, 1), (2, 1) peaks at 1.5.
    assert refine_1d([0.0, 1.0, 2.0, 3.0], [0.0, 1.0, 1.0, 0.0]) == pytest.approx(1.5)
    # A wider plateau: the first maximum and its neighbours, so halfway to the second.
    assert refine_1d([0.0, 1.0, 2.0, 3.0, 4.0], [0.0, 1.0, 1.0, 1.0, 0.0]) == pytest.approx(1.5)


def test_refine_1d_on_tables_4_1_and_4_2():
    # Table 4.1 peaks sharply at 0.2 and leans towards 0.3; Table 4.2 at 1.0.
    first = refine_1d(TAU_GRID, TABLE_4_1)
    second = refine_1d(TAU_GRID, TABLE_4_2)
    assert 0.2 < first < 0.25
    assert 0.95 < second < 1.05
    assert isinstance(first, float)


@pytest.mark.parametrize(
    "values",
    [
        [1.0, math.nan, 0.0],
        [1.0, math.inf, 0.0],
        [1.0, 2.0],
        [[1.0, 2.0, 3.0]],
        ["a", "b", "c"],
    ],
    ids=["nan", "inf", "short", "2-D", "strings"],
)
def test_refine_1d_bad_values_raise(values):
    with pytest.raises(ValueError, match="values"):
        refine_1d([0.1, 0.2, 0.3], values)


def test_refine_1d_empty_values_name_values():
    with pytest.raises(ValueError, match="values"):
        refine_1d([0.1, 0.2, 0.3], np.zeros(0))


@pytest.mark.parametrize(
    "grid", [[0.1, 0.3, 0.2], [0.1, 0.1, 0.2], [0.1, math.nan, 0.3], [[0.1, 0.2, 0.3]]]
)
def test_refine_1d_bad_grid_raises(grid):
    with pytest.raises(ValueError, match="grid"):
        refine_1d(grid, [0.0, 1.0, 0.0])


# ---------------------------------------------------------------------------------------
# refine_2d
# ---------------------------------------------------------------------------------------

SODL_PEAKS = [(6.7, 0.93), (5.1, 1.43), (7.6, 0.61), (3.3, 1.77), (8.9, 1.05), (4.6, 1.1)]


def _scaled_error(point: tuple[float, float], peak: tuple[float, float]) -> float:
    # In grid spacings, so ω_n (2 rad/s apart) and ζ (0.4 apart) weigh alike.
    return math.hypot((point[0] - peak[0]) / 2.0, (point[1] - peak[1]) / 0.4)


@pytest.mark.parametrize("coupling", [0.0, 0.3, -0.3])
@pytest.mark.parametrize("peak", SODL_PEAKS)
def test_refine_2d_beats_the_grid_argmax_between_grid_points(peak, coupling):
    values = sodl_surface(peak, coupling)
    i, j = np.unravel_index(np.argmax(values), values.shape)
    grid_best = (OMEGA_GRID[i], ZETA_GRID[j])
    refined = refine_2d(OMEGA_GRID, ZETA_GRID, values)
    assert _scaled_error(refined, peak) < _scaled_error(grid_best, peak)
    assert abs(refined[0] - grid_best[0]) <= 2.0 and abs(refined[1] - grid_best[1]) <= 0.4


def test_refine_2d_mean_error_over_a_sweep():
    # Peaks a fifth of a spacing or more off the grid in both axes, inside its interior.
    grid_errors, refined_errors = [], []
    for w in np.arange(2.5, 9.6, 0.25):
        for z in np.arange(0.45, 1.96, 0.05):
            values = sodl_surface((w, z), 0.3)
            i, j = np.unravel_index(np.argmax(values), values.shape)
            off = (abs(OMEGA_GRID[i] - w) / 2.0, abs(ZETA_GRID[j] - z) / 0.4)
            if not (0 < i < 4 and 0 < j < 4) or min(off) < 0.2:
                continue
            grid_errors.append(_scaled_error((OMEGA_GRID[i], ZETA_GRID[j]), (w, z)))
            refined_errors.append(_scaled_error(refine_2d(OMEGA_GRID, ZETA_GRID, values), (w, z)))
    assert len(grid_errors) > 100
    # Measured 0.55 grid spacings for the argmax against 0.11 refined.
    assert np.mean(refined_errors) < 0.3 * np.mean(grid_errors)


@pytest.mark.parametrize(
    ("grid_x", "grid_y"),
    [
        (OMEGA_GRID, ZETA_GRID),
        (np.array([1.0, 1.5, 3.0, 3.2, 5.0]), np.array([0.0, 0.1, 0.5, 0.6])),
    ],
    ids=["sodl", "non-uniform"],
)
def test_refine_2d_exact_for_a_concave_quadratic(grid_x, grid_y):
    x, y = np.meshgrid(grid_x, grid_y, indexing="ij")
    # Pick the vertex inside the 3x3 box of an interior grid point.
    cx, cy = grid_x[2], grid_y[1]
    peak = (cx + 0.3 * (grid_x[3] - cx), cy - 0.4 * (cy - grid_y[0]))
    dx = (x - peak[0]) / np.ptp(grid_x)
    dy = (y - peak[1]) / np.ptp(grid_y)
    values = 7.0 - 3.0 * dx**2 - 2.0 * dy**2 - 1.5 * dx * dy
    refined = refine_2d(grid_x, grid_y, values)
    assert refined == pytest.approx(peak, abs=1e-10)


def _embedded(patch: list[list[float]]) -> np.ndarray:
    """A 5x5 SODL table that is ``patch`` around (6, 1.2) and far lower elsewhere."""
    values = np.full((5, 5), -10.0)
    values[1:4, 1:4] = patch
    return values


def _separable(values: np.ndarray) -> tuple[float, float]:
    i, j = np.unravel_index(np.argmax(values), values.shape)
    return refine_1d(OMEGA_GRID, values[:, j]), refine_1d(ZETA_GRID, values[i, :])


def _patch_fit(patch: list[list[float]]) -> tuple[np.ndarray, np.ndarray]:
    """Hessian and gradient at the centre (in grid spacings) of the 6-coefficient fit."""
    u, v = (a.ravel() for a in np.meshgrid([-1.0, 0.0, 1.0], [-1.0, 0.0, 1.0], indexing="ij"))
    design = np.column_stack([np.ones(9), u, v, u * u, u * v, v * v])
    c = np.linalg.lstsq(design, np.ravel(patch), rcond=None)[0]
    return np.array([[2 * c[3], c[4]], [c[4], 2 * c[5]]]), c[1:3]


def test_refine_2d_falls_back_when_the_fit_is_not_concave():
    # A cross: the edge-neighbours are low, the corners high, so the rows and columns
    # average alike and the fit has no curvature along u or v.
    patch = [[0.5, 0.0, 0.5], [0.0, 1.0, 0.0], [0.5, 0.0, 0.5]]
    hessian, _ = _patch_fit(patch)
    assert not (hessian[0, 0] < 0 and np.linalg.det(hessian) > 0)
    values = _embedded(patch)
    assert refine_2d(OMEGA_GRID, ZETA_GRID, values) == _separable(values)


def test_refine_2d_falls_back_when_the_vertex_is_outside_the_box():
    # A rough patch whose concave fit peaks beyond the neighbourhood (found by search).
    patch = [[-1.4, 0.5, 0.99], [-0.16, 1.0, 0.87], [-1.28, -0.71, 0.62]]
    hessian, gradient = _patch_fit(patch)
    assert hessian[0, 0] < 0 and np.linalg.det(hessian) > 0
    assert np.abs(np.linalg.solve(hessian, -gradient)).max() > 1.0
    values = _embedded(patch)
    refined = refine_2d(OMEGA_GRID, ZETA_GRID, values)
    assert refined == _separable(values)
    assert 4.0 <= refined[0] <= 8.0 and 0.8 <= refined[1] <= 1.6


def test_refine_2d_edges():
    omega, zeta = np.meshgrid(OMEGA_GRID, ZETA_GRID, indexing="ij")
    # ω_n peak beyond the grid, ζ inside: ω_n stays on the edge, ζ is refined.
    values = -((omega - 11.0) ** 2) - (zeta - 1.1) ** 2
    assert refine_2d(OMEGA_GRID, ZETA_GRID, values) == pytest.approx((10.0, 1.1), abs=1e-12)
    # A corner.
    values = -((omega - 1.0) ** 2) - (zeta - 2.5) ** 2
    assert refine_2d(OMEGA_GRID, ZETA_GRID, values) == (2.0, 2.0)
    # Fewer than three points along an axis.
    values = -((omega[:2] - 3.0) ** 2) - (zeta[:2] - 1.1) ** 2
    assert refine_2d(OMEGA_GRID[:2], ZETA_GRID, values) == pytest.approx((2.0, 1.1), abs=1e-12)
    assert refine_2d([1.0], [2.0], [[5.0]]) == (1.0, 2.0)


def test_refine_2d_on_table_4_3():
    x, y = refine_2d(OMEGA_GRID, ZETA_GRID, TABLE_4_3)
    assert 4.0 <= x <= 8.0 and 0.4 <= y <= 1.2
    assert isinstance(x, float) and isinstance(y, float)


@pytest.mark.parametrize(
    "values",
    [np.zeros((0, 0)), np.zeros((5, 4)), np.zeros(25), np.full((5, 5), math.nan)],
    ids=["empty", "shape", "flat", "nan"],
)
def test_refine_2d_bad_values_raise(values):
    with pytest.raises(ValueError, match="values"):
        refine_2d(OMEGA_GRID, ZETA_GRID, values)


def test_refine_2d_one_nan_and_bad_grids_raise():
    values = sodl_surface((6.7, 0.93), 0.0)
    values[0, 4] = math.nan
    with pytest.raises(ValueError, match="values"):
        refine_2d(OMEGA_GRID, ZETA_GRID, values)
    with pytest.raises(ValueError, match="grid_x"):
        refine_2d(OMEGA_GRID[::-1], ZETA_GRID, TABLE_4_3)
    with pytest.raises(ValueError, match="grid_y"):
        refine_2d(OMEGA_GRID, [0.4, 0.8, 0.8, 1.6, 2.0], TABLE_4_3)


# ---------------------------------------------------------------------------------------
# Figures (sdql.plots.dynamics)
# ---------------------------------------------------------------------------------------


def _history(final: np.ndarray, episodes: int) -> np.ndarray:
    """A history approaching ``final`` from zero, one row per recorded episode."""
    weight = 1.0 - np.exp(-np.arange(episodes) / (episodes / 4.0))
    return weight.reshape((-1,) + (1,) * final.ndim) * final


def test_plot_value_1d(tmp_path):
    fig = plot_value_1d(TAU_GRID, TABLE_4_1, title="τ = 0.2: 10,000 episodes")
    assert len(fig.axes) == 1
    ax = fig.axes[0]
    assert len(ax.lines) == 2  # values, argmax
    assert ax.get_title() == "τ = 0.2: 10,000 episodes"
    star = ax.lines[1]
    assert star.get_xdata()[0] == pytest.approx(0.2)
    assert star.get_ydata()[0] == pytest.approx(TABLE_4_1.max())
    fig.savefig(tmp_path / "v1.png")
    assert (tmp_path / "v1.png").stat().st_size > 0

    fig = plot_value_1d(TAU_GRID, TABLE_4_2, true_value=1.0)
    assert len(fig.axes[0].lines) == 3  # values, argmax, true τ


def test_plot_value_2d(tmp_path):
    fig = plot_value_2d(OMEGA_GRID, ZETA_GRID, TABLE_4_3, title="V_2", true_value=(6.0, 0.8))
    assert len(fig.axes) == 2  # the map and its colour bar
    ax = fig.axes[0]
    assert len(ax.lines) == 2  # argmax, true pair
    assert (ax.lines[0].get_xdata()[0], ax.lines[0].get_ydata()[0]) == (6.0, 0.8)
    # The mesh carries the table with ω_n along x.
    np.testing.assert_array_equal(
        np.asarray(ax.collections[0].get_array()).reshape(5, 5), TABLE_4_3.T
    )
    fig.savefig(tmp_path / "v2.png")
    assert (tmp_path / "v2.png").stat().st_size > 0

    fig = plot_value_2d(OMEGA_GRID, ZETA_GRID, TABLE_4_3, kind="surface", true_value=(6, 0.8))
    assert len(fig.axes) == 1
    assert fig.axes[0].name == "3d"
    assert len(fig.axes[0].lines) == 2
    fig.savefig(tmp_path / "v2_surface.png")
    assert len(plot_value_2d(OMEGA_GRID, ZETA_GRID, TABLE_4_3).axes[0].lines) == 1


def test_plot_value_history(tmp_path):
    history = _history(TABLE_4_1, 50)
    fig = plot_value_history(TAU_GRID, history, title="History")
    assert len(fig.axes) == 1
    assert len(fig.axes[0].lines) == 20
    np.testing.assert_array_equal(fig.axes[0].lines[1].get_ydata(), history[:, 1])
    assert fig.axes[0].get_legend().get_texts()[0].get_text() == "τ = 0.1"
    fig.savefig(tmp_path / "history.png")

    episodes = np.arange(50) * 200
    fig = plot_value_history(["a", "b"], history[:, :2], episodes=episodes, parameter="T")
    np.testing.assert_array_equal(fig.axes[0].lines[0].get_xdata(), episodes)
    assert fig.axes[0].get_legend().get_texts()[1].get_text() == "T = b"


def test_plot_marginals(tmp_path):
    fig = plot_marginals(OMEGA_GRID, ZETA_GRID, TABLE_4_3, title="Averages")
    assert len(fig.axes) == 2
    omega_ax, zeta_ax = fig.axes
    assert len(omega_ax.lines) == 2 and len(zeta_ax.lines) == 2  # averages, argmax
    np.testing.assert_allclose(omega_ax.lines[0].get_ydata(), TABLE_4_3.mean(axis=1))
    np.testing.assert_allclose(zeta_ax.lines[0].get_ydata(), TABLE_4_3.mean(axis=0))
    # The averages of Table 4.3 pick the true (6, 0.8) too.
    assert omega_ax.lines[1].get_xdata()[0] == 6.0
    assert zeta_ax.lines[1].get_xdata()[0] == 0.8
    fig.savefig(tmp_path / "marginals.png")


def test_plot_marginal_history(tmp_path):
    history = _history(TABLE_4_3[:, :4], 30)
    fig = plot_marginal_history(OMEGA_GRID, ZETA_GRID[:4], history)
    assert len(fig.axes) == 2
    omega_ax, zeta_ax = fig.axes
    assert len(omega_ax.lines) == 5 and len(zeta_ax.lines) == 4
    np.testing.assert_allclose(omega_ax.lines[2].get_ydata(), history[:, 2, :].mean(axis=1))
    np.testing.assert_allclose(zeta_ax.lines[3].get_ydata(), history[:, :, 3].mean(axis=1))
    fig.savefig(tmp_path / "marginal_history.png")
    assert (tmp_path / "marginal_history.png").stat().st_size > 0


def test_plots_tolerate_unvisited_candidates():
    values = TABLE_4_1.copy()
    values[5:8] = math.nan
    fig = plot_value_1d(TAU_GRID, values)
    assert fig.axes[0].lines[1].get_xdata()[0] == pytest.approx(0.2)
    table = TABLE_4_3.copy()
    table[0, :] = math.nan
    fig = plot_marginals(OMEGA_GRID, ZETA_GRID, table)
    assert math.isnan(fig.axes[0].lines[0].get_ydata()[0])
    history = _history(TABLE_4_3, 4)
    history[0] = math.nan
    assert len(plot_marginal_history(OMEGA_GRID, ZETA_GRID, history).axes) == 2


@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda: plot_value_1d(TAU_GRID, TABLE_4_1[:5]), "values"),
        (lambda: plot_value_1d(TAU_GRID, np.full(20, math.nan)), "values"),
        (lambda: plot_value_1d(TAU_GRID[::-1], TABLE_4_1), "grid"),
        (lambda: plot_value_1d(TAU_GRID, TABLE_4_1, true_value=math.nan), "true_value"),
        (lambda: plot_value_2d(OMEGA_GRID, ZETA_GRID, TABLE_4_3[:, :4]), "values"),
        (lambda: plot_value_2d(OMEGA_GRID, ZETA_GRID, TABLE_4_3, kind="bars"), "kind"),
        (lambda: plot_value_2d(OMEGA_GRID, ZETA_GRID, TABLE_4_3, true_value=6.0), "true_value"),
        (lambda: plot_value_history(TAU_GRID, TABLE_4_1), "history"),
        (lambda: plot_value_history(TAU_GRID[:3], np.zeros((4, 5))), "history"),
        (lambda: plot_value_history(TAU_GRID[:3], np.zeros((4, 3)), episodes=[1, 2]), "episodes"),
        (lambda: plot_marginals(OMEGA_GRID, ZETA_GRID, TABLE_4_3.T[:4]), "values"),
        (lambda: plot_marginal_history(OMEGA_GRID, ZETA_GRID, TABLE_4_3), "history"),
        (lambda: plot_marginal_history(OMEGA_GRID, [0.4], np.zeros((3, 5, 2))), "history"),
    ],
)
def test_plots_bad_input_raise(call, name):
    with pytest.raises(ValueError, match=name):
        call()
