"""What one frame of ``sdql render`` draws, per kind of plant, and the strip of holds.

A scene owns some axes of a :class:`matplotlib.figure.Figure` and moves its artists to
sample ``k`` of a clip (:class:`sdql.plots.clips.Clip`): :meth:`Scene.start` at each
rollout, :meth:`Scene.show` at each frame. Nothing here steps a plant or writes a file.

=========================  =============================================================
plant                      scene
=========================  =============================================================
cart-pole (``cartpole``)   the cart on its track, the pole at θ, the force as an arrow
robots (planar, heading,   the path in the plane so far, an arrow along the heading ψ
speed-heading)             (the planar robot, which has none: along its motion), the
                           goal box and the arena
quadrotor                  the airframe in its x–z plane tilted by θ, its thrust axis,
                           the path so far, the hover box and the arena
linear (``LinearPlant``)   each output y = C x against time, the task's band on its own
any other plant            every state against time
Gymnasium, compiled twins  the environment's own ``render_mode="rgb_array"`` frame
=========================  =============================================================

Under every scene, :class:`HoldStrip` draws the rollout's timeline: one bar per
decision, as long as its hold and coloured by it, a tick where each decision was taken
and a cursor at the frame's time.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from matplotlib.artist import Artist
    from matplotlib.axes import Axes

    from sdql.plots.clips import Clip

#: Colours of the candidate holds, shortest first (matplotlib's tab10 without its red,
#: which the cursor uses).
HOLD_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f")
CURSOR = "#d62728"
_BOX = {"fc": "white", "ec": "none", "alpha": 0.8, "pad": 1.5}


def _span(values: np.ndarray, pad: float, least: float) -> tuple[float, float]:
    """``(low, high)`` around finite ``values`` with ``pad`` on each side, at least
    ``least`` wide (a flat or empty signal still gets a readable axis)."""
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return -least / 2, least / 2
    low, high = float(finite.min()) - pad, float(finite.max()) + pad
    if high - low < least:
        middle = 0.5 * (low + high)
        low, high = middle - least / 2, middle + least / 2
    return low, high


def _mark_decisions(marks: Any, clip: Clip, k: int) -> None:
    """Dots where the decisions up to sample ``k`` were taken, coloured by their hold."""
    taken = clip.decisions <= k
    where = clip.decisions[taken]
    marks.set_offsets(clip.rollout.states[where, :2])
    marks.set_facecolors([HOLD_COLOURS[i % len(HOLD_COLOURS)] for i in clip.hold_index[taken]])


class Scene:
    """Draws samples of a clip on its axes (see the module docstring).

    Attributes
    ----------
    moving : list of matplotlib.artist.Artist
        What :meth:`show` changes: only these are drawn again at each frame, over the
        rest drawn at :meth:`start` (blitting).
    """

    def __init__(self, axes: Sequence[Axes], clips: Sequence[Clip]) -> None:
        self.axes = list(axes)
        self.clips = clips
        #: The artists :meth:`show` moves; the rest is drawn once per rollout.
        self.moving: list[Artist] = []

    def start(self, clip: Clip) -> None:
        """A new rollout begins."""

    def show(self, clip: Clip, k: int) -> None:
        """Move the artists to sample ``k`` of ``clip``."""
        raise NotImplementedError


class CartScene(Scene):
    """The cart-pole: θ from the upward vertical, the tip at (x + L sin θ, L cos θ)
    above the cart's top (:class:`~sdql.systems.CartPoleParams`); ``forces``, the
    task's actions in N, as an arrow on the cart."""

    CART_WIDTH = 1.0  # m, drawn (the model's cart has no size)
    CART_HEIGHT = 0.4  # m, drawn

    def __init__(
        self,
        axes: Sequence[Axes],
        clips: Sequence[Clip],
        pole_length: float,
        forces: Sequence[float] | None = None,
    ) -> None:
        from matplotlib.patches import Rectangle

        super().__init__(axes, clips)
        ax = self.axes[0]
        self.length = float(pole_length)
        self.forces = None if forces is None else np.asarray(forces, dtype=np.float64)
        xs = np.concatenate([c.rollout.states[:, 0] for c in clips])
        low, high = _span(xs, self.length + self.CART_WIDTH, 2 * (self.length + 1.5))
        ax.set_xlim(low, high)
        ax.set_ylim(-0.6, self.CART_HEIGHT + self.length + 0.4)
        ax.set_aspect("equal")
        ax.axhline(0.0, color="0.3", lw=1)
        ax.set_xlabel("x [m]")
        ax.set_yticks([])
        self.cart = Rectangle((0, 0), self.CART_WIDTH, self.CART_HEIGHT, fc="0.55", ec="k")
        ax.add_patch(self.cart)
        (self.pole,) = ax.plot([], [], color="#8c564b", lw=4, solid_capstyle="round")
        (self.bob,) = ax.plot([], [], "o", color="#8c564b", ms=10)
        self.arrow = ax.quiver(
            [0.0], [0.0], [0.0], [0.0], angles="xy", scale_units="xy", scale=1, color=CURSOR
        )
        self.text = ax.text(0.02, 0.95, "", transform=ax.transAxes, va="top", fontsize=9, bbox=_BOX)
        self.moving = [self.cart, self.pole, self.bob, self.arrow, self.text]

    def show(self, clip: Clip, k: int) -> None:
        x, theta = float(clip.rollout.states[k, 0]), float(clip.rollout.states[k, 2])
        top = self.CART_HEIGHT
        self.cart.set_x(x - self.CART_WIDTH / 2)
        tip = (x + self.length * math.sin(theta), top + self.length * math.cos(theta))
        self.pole.set_data([x, tip[0]], [top, tip[1]])
        self.bob.set_data([tip[0]], [tip[1]])
        force = 0.0
        if self.forces is not None and clip.length:
            force = float(self.forces[clip.action(k)])
            biggest = float(np.max(np.abs(self.forces))) or 1.0
            self.arrow.set_offsets([[x, top / 2]])
            self.arrow.set_UVC([force / biggest * self.CART_WIDTH], [0.0])
        self.text.set_text(
            f"x = {x:+.2f} m, θ = {math.degrees(theta):+.1f}°"
            + (f", F = {force:+g} N" if self.forces is not None else "")
        )


class PlaneScene(Scene):
    """A robot in the plane: its path so far, an arrow along its heading ψ (state
    ``psi``; the planar robot, which has none, along its last motion), the arena
    ``±arena`` and the goal box ``goal ± goal_tolerance`` of its navigation task.
    Under a hold chosen per state a dot marks where each decision was taken, in the
    colour of its hold (as in the strip)."""

    def __init__(
        self,
        axes: Sequence[Axes],
        clips: Sequence[Clip],
        task: Any,
        per_state: bool,
    ) -> None:
        from matplotlib.patches import Rectangle

        super().__init__(axes, clips)
        ax = self.axes[0]
        names = clips[0].rollout.state_names
        self.psi = names.index("psi") if "psi" in names else None
        self.per_state = per_state
        arena = float(getattr(task, "arena", 0.0))
        if arena > 0:
            ax.add_patch(Rectangle((-arena, -arena), 2 * arena, 2 * arena, fill=False, ec="0.3"))
            reach = arena
        else:
            xy = np.concatenate([c.rollout.states[:, :2] for c in clips])
            reach = max(abs(v) for v in _span(xy.ravel(), 1.0, 2.0))
        goal = getattr(task, "goal", None)
        if goal is not None:
            tol = float(getattr(task, "goal_tolerance", 0.0))
            box = Rectangle((goal[0] - tol, goal[1] - tol), 2 * tol, 2 * tol, fc="#2ca02c")
            box.set_alpha(0.3)
            ax.add_patch(box)
            ax.plot([goal[0]], [goal[1]], "+", color="#2ca02c")
        self.arrow_length = 0.1 * reach
        margin = 0.05 * reach
        ax.set_xlim(-reach - margin, reach + margin)
        ax.set_ylim(-reach - margin, reach + margin)
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        (self.path,) = ax.plot([], [], color="#1f77b4", lw=1.2)
        self.marks = ax.scatter(np.zeros(0), np.zeros(0), s=7, zorder=3, lw=0)
        (self.origin,) = ax.plot([], [], "o", mfc="none", color="k")
        self.arrow = ax.quiver(
            [0.0], [0.0], [0.0], [0.0], angles="xy", scale_units="xy", scale=1, color=CURSOR
        )
        self.text = ax.text(0.02, 0.97, "", transform=ax.transAxes, va="top", fontsize=9, bbox=_BOX)
        self.heading = (0.0, 0.0)
        self.moving = [self.path, self.marks, self.arrow, self.text]

    def start(self, clip: Clip) -> None:
        states = clip.rollout.states
        self.origin.set_data([states[0, 0]], [states[0, 1]])
        self.heading = (0.0, 0.0)

    def _direction(self, states: np.ndarray, k: int) -> tuple[float, float]:
        if self.psi is not None:
            psi = float(states[k, self.psi])
            return math.cos(psi), math.sin(psi)
        step = states[min(k + 1, states.shape[0] - 1), :2] - states[max(k - 1, 0), :2]
        norm = float(np.hypot(step[0], step[1]))
        if norm > 1e-9:  # at rest the arrow keeps the last direction of motion
            self.heading = (float(step[0]) / norm, float(step[1]) / norm)
        return self.heading

    def show(self, clip: Clip, k: int) -> None:
        states = clip.rollout.states
        self.path.set_data(states[: k + 1, 0], states[: k + 1, 1])
        if self.per_state:
            _mark_decisions(self.marks, clip, k)
        x, y = float(states[k, 0]), float(states[k, 1])
        dx, dy = self._direction(states, k)
        self.arrow.set_offsets([[x, y]])
        self.arrow.set_UVC([dx * self.arrow_length], [dy * self.arrow_length])
        heading = (
            f", ψ = {math.degrees(float(states[k, self.psi])):+.0f}°"
            if self.psi is not None
            else ""
        )
        self.text.set_text(f"x = {x:+.2f} m, y = {y:+.2f} m{heading}")


class QuadrotorScene(Scene):
    """The planar quadrotor in its x–z plane: the airframe tilted by θ (positive toward
    +x), the thrust axis (sin θ, cos θ), the path so far, the hover box ``target ±
    position_tolerance`` and the arena ``target ± arena`` of its hover task; under a
    hold chosen per state, the decisions as dots in the colours of their holds."""

    def __init__(
        self, axes: Sequence[Axes], clips: Sequence[Clip], task: Any, per_state: bool
    ) -> None:
        from matplotlib.patches import Rectangle

        super().__init__(axes, clips)
        ax = self.axes[0]
        tx, tz = (float(v) for v in getattr(task, "target", (0.0, 1.0)))
        arena = float(getattr(task, "arena", 1.5))
        tol = float(getattr(task, "position_tolerance", 0.1))
        ax.add_patch(
            Rectangle((tx - arena, tz - arena), 2 * arena, 2 * arena, fill=False, ec="0.3")
        )
        box = Rectangle((tx - tol, tz - tol), 2 * tol, 2 * tol, fc="#2ca02c")
        box.set_alpha(0.3)
        ax.add_patch(box)
        margin = 0.05 * arena
        ax.set_xlim(tx - arena - margin, tx + arena + margin)
        ax.set_ylim(tz - arena - margin, tz + arena + margin)
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("z [m]")
        self.half_span = 0.08 * arena  # drawn, far larger than the 0.03 m arm to be seen
        self.per_state = per_state
        (self.path,) = ax.plot([], [], color="#1f77b4", lw=1.0)
        self.marks = ax.scatter(np.zeros(0), np.zeros(0), s=7, zorder=3, lw=0)
        (self.body,) = ax.plot([], [], color="k", lw=3, solid_capstyle="round")
        self.thrust = ax.quiver(
            [0.0], [0.0], [0.0], [0.0], angles="xy", scale_units="xy", scale=1, color=CURSOR
        )
        self.text = ax.text(0.02, 0.97, "", transform=ax.transAxes, va="top", fontsize=9, bbox=_BOX)
        self.moving = [self.path, self.marks, self.body, self.thrust, self.text]

    def show(self, clip: Clip, k: int) -> None:
        states = clip.rollout.states
        x, z, theta = (float(v) for v in states[k, :3])
        self.path.set_data(states[: k + 1, 0], states[: k + 1, 1])
        if self.per_state:
            _mark_decisions(self.marks, clip, k)
        across = (math.cos(theta) * self.half_span, -math.sin(theta) * self.half_span)
        self.body.set_data([x - across[0], x + across[0]], [z - across[1], z + across[1]])
        self.thrust.set_offsets([[x, z]])
        axis = 2 * self.half_span
        self.thrust.set_UVC([math.sin(theta) * axis], [math.cos(theta) * axis])
        self.text.set_text(f"x = {x:+.2f} m, z = {z:+.2f} m, θ = {math.degrees(theta):+.1f}°")


class SignalScene(Scene):
    """Signals against time, one axes each, drawn up to the frame's time: a linear
    plant's outputs y = C x (with its setpoint task's band ``target ± tolerance`` on the
    output it drives), or any plant's states."""

    def __init__(
        self,
        axes: Sequence[Axes],
        clips: Sequence[Clip],
        signals: Callable[[np.ndarray], np.ndarray],
        names: Sequence[str],
        band: tuple[int, float, float] | None = None,
    ) -> None:
        super().__init__(axes, clips)
        self.signals = signals
        every = np.concatenate([signals(c.rollout.states) for c in clips])
        self.current = every[:0]
        self.lines = []
        for i, ax in enumerate(self.axes):
            column = every[:, i]
            pad = 0.05 * float(np.ptp(column[np.isfinite(column)])) if column.size else 0.0
            low, high = _span(column, pad, 1e-3)
            if band is not None and band[0] == i:
                _, target, tol = band
                ax.axhspan(target - tol, target + tol, color="#2ca02c", alpha=0.25, lw=0)
                ax.axhline(target, color="#2ca02c", lw=0.8)
                low, high = min(low, target - 2 * tol), max(high, target + 2 * tol)
            ax.set_ylim(low, high)
            ax.set_ylabel(names[i], fontsize=8)
            ax.tick_params(labelbottom=False, labelsize=7)
            (line,) = ax.plot([], [], color="#1f77b4", lw=1.2)
            self.lines.append(line)
        self.moving = list(self.lines)

    def start(self, clip: Clip) -> None:
        self.current = self.signals(clip.rollout.states)

    def show(self, clip: Clip, k: int) -> None:
        t = clip.rollout.time
        for i, line in enumerate(self.lines):
            line.set_data(t[: k + 1], self.current[: k + 1, i])


class ImageScene(Scene):
    """An environment's own ``rgb_array`` frame of sample ``k`` (``frame(clip, k)``)."""

    def __init__(
        self,
        axes: Sequence[Axes],
        clips: Sequence[Clip],
        frame: Callable[[Clip, int], np.ndarray],
    ) -> None:
        super().__init__(axes, clips)
        self.frame = frame
        self.axes[0].set_axis_off()
        self.image = self.axes[0].imshow(frame(clips[0], 0), interpolation="antialiased")
        self.moving = [self.image]

    def show(self, clip: Clip, k: int) -> None:
        self.image.set_data(self.frame(clip, k))


class HoldStrip:
    """The timeline of holds under a scene: one bar per decision from the time it was
    taken for as long as it held (the last one cut where the rollout ended), coloured
    by its hold; a tick at each decision; a cursor at the frame's time.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        The strip's axes.
    holds : sequence of float
        The candidate holds in the clips' time unit, in the order of the clips' hold
        indices (one entry at a fixed T).
    label : callable
        A hold in words (``0.04 s``, ``2 steps``), for the legend.
    unit : str
        The time axis' unit (``s``, ``step``).
    """

    def __init__(
        self,
        ax: Axes,
        holds: Sequence[float],
        label: Callable[[float], str],
        unit: str,
    ) -> None:
        from matplotlib.patches import Patch

        self.ax = ax
        self.holds = [float(h) for h in holds]
        self.colours = [HOLD_COLOURS[i % len(HOLD_COLOURS)] for i in range(len(self.holds))]
        ax.set_ylim(0, 1)
        ax.set_yticks([])
        ax.set_xlabel("t [s]" if unit == "s" else "steps", fontsize=8)
        ax.tick_params(labelsize=7)
        fixed = len(self.holds) == 1
        ax.set_title(
            "decisions, each held for T" if fixed else "decisions, coloured by the hold chosen",
            loc="left",
            fontsize=8,
            pad=3,
        )
        handles = [
            Patch(color=c, label=label(h)) for c, h in zip(self.colours, self.holds, strict=True)
        ]
        ax.legend(
            handles=handles,
            fontsize=7,
            loc="lower right",
            bbox_to_anchor=(1.0, 1.0),
            ncol=len(handles),
            frameon=False,
            borderaxespad=0.0,
            handlelength=1.0,
            columnspacing=1.0,
        )
        self.artists: list[Any] = []
        self.cursor = ax.axvline(0.0, color=CURSOR, lw=1.5)
        self.moving: list[Artist] = [self.cursor]

    def start(self, clip: Clip) -> None:
        for artist in self.artists:
            artist.remove()
        t = clip.rollout.time
        end = float(t[-1])
        starts = t[clip.decisions]
        stops = np.append(starts[1:], end)
        bars = [(float(a), float(b - a)) for a, b in zip(starts, stops, strict=True)]
        colours = [self.colours[int(i)] for i in clip.hold_index]
        self.artists = [
            self.ax.broken_barh(bars, (0.0, 0.7), facecolors=colours, lw=0),
            self.ax.vlines(starts, 0.7, 1.0, colors="k", lw=0.5),
        ]
        self.ax.set_xlim(0.0, max(end, 1e-9))

    def show(self, clip: Clip, k: int) -> None:
        t = float(clip.rollout.time[k])
        self.cursor.set_xdata([t, t])
