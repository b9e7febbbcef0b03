"""``sdql render``: a run's greedy rollouts as an animation, a GIF (or an MP4 with ffmpeg).

The rollouts and their decisions are :mod:`sdql.plots.clips`'s (the same seed gives the
same rollouts, frames and file); what a frame shows per plant is
:mod:`sdql.plots.scenes`'s, and under it a strip of the rollout's holds. By default the
stride plays the rollouts near real time at ``fps`` frames per second, raised (faster)
so that all of them fit in :data:`~sdql.plots.clips.MAX_FRAMES` frames.

Drawing never touches pyplot (:mod:`sdql._figure`). Each rollout's still parts are
drawn once and each frame only what moves (blitting); a GIF is written with Pillow as
matplotlib's ``PillowWriter`` writes one, an MP4 with ffmpeg as its ``FFMpegWriter``
calls it, and the file is written atomically once complete
(:func:`sdql._io.atomic_write_bytes`).
"""

from __future__ import annotations

import io
import subprocess
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from sdql import _io, _validate
from sdql._figure import subplots
from sdql.learn.records import FIXED
from sdql.plots import scenes
from sdql.plots.clips import (
    Clip,
    Timeline,
    auto_stride,
    frame_indices,
    gym_clips,
    offscreen,
    plant_clips,
    plant_task,
)

#: The animation formats, by the suffix of ``--out``.
FORMATS = (".gif", ".mp4")
#: The file ``sdql render RUN`` writes into the run folder unless told otherwise.
DEFAULT_FILE = "render.gif"
DEFAULT_FPS = 20.0
#: A GIF's frame delay is in hundredths of a second, and viewers stretch delays below
#: 20 ms to 100 ms: above 50 fps a GIF plays slower, not faster.
MAX_GIF_FPS = 50.0
DPI = 80
# The layout in inches: 512 pixels wide at DPI.
WIDTH = 6.4
TOP = 0.45  # the title
GAP = 0.65  # below a scene: its x label, then the strip's title and legend
SHARED_GAP = 0.3  # between signals against time (no x labels between them)
STRIP = 0.35  # the strip of holds
BOTTOM = 0.45  # the strip's time axis
SCENE = 3.6  # a scene's axes
CART = 2.6  # the cart-pole's axes, wide and low
SIGNAL = 0.8  # the least height of one signal's axes


def _signal_rows(count: int) -> tuple[float, ...]:
    return (max(SCENE / max(count, 1), SIGNAL),) * count


@dataclass(frozen=True)
class Rendered:
    """What :func:`render` wrote."""

    path: Path
    frames: int
    episodes: int
    stride: int
    fps: float
    scene: str
    timeline: Timeline

    @property
    def speed(self) -> float | None:
        """Playback against real time (None for a clock in steps)."""
        if self.timeline.unit != "s":
            return None
        return self.stride * self.timeline.sample * self.fps

    def summary(self) -> str:
        """What was written, in one line."""
        sample = self.timeline.text(self.timeline.sample)
        pace = "" if self.speed is None else f", {self.speed:.3g}× real time"
        rollouts = "greedy rollout" if self.episodes == 1 else "greedy rollouts"
        return (
            f"render: {self.path} ({self.frames:,} frames of {self.episodes} {rollouts}, "
            f"{SCENE_NAMES[self.scene]}; a frame every {self.stride} × {sample} at "
            f"{self.fps:g} fps{pace})"
        )


#: The scenes of :func:`animate` in words.
SCENE_NAMES = {
    "cart-pole": "the cart and its pole",
    "plane": "the path and heading in the plane",
    "quadrotor": "the quadrotor in its x-z plane",
    "outputs": "the outputs against time",
    "states": "every state against time",
    "frames": "the environment's own frames",
}


def check_output(path: Path, fps: float, prefix: str = "") -> str:
    """The format of ``path`` (``.gif`` or ``.mp4``); ``ValueError`` in one line for
    another suffix, a folder, an MP4 without ffmpeg or a frame rate a GIF cannot play.
    ``prefix`` leads the names of ``out`` and ``fps`` in the messages (``--``)."""
    from matplotlib import animation

    out, rate = f"{prefix}out", f"{prefix}fps"
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise ValueError(f"{out} must end in .gif or .mp4, got {str(path)!r}")
    if path.is_dir():
        raise ValueError(f"{out} {path} is a folder; give a file name ending in {suffix}")
    _validate.positive(rate, fps)
    if suffix == ".gif" and fps > MAX_GIF_FPS:
        raise ValueError(
            f"{rate} must be at most {MAX_GIF_FPS:g} for a GIF (viewers slow shorter frame "
            f"delays down), got {fps:g}"
        )
    if suffix == ".mp4" and not animation.writers.is_available("ffmpeg"):
        raise ValueError(
            f"{out} {path} needs ffmpeg to write an MP4, and ffmpeg is not on PATH; "
            "install it or write a .gif"
        )
    return suffix


# ------------------------------------------------------------------- drawing
@dataclass(frozen=True)
class _Layout:
    name: str
    rows: tuple[float, ...]
    shares_time: bool
    build: Callable[[list[Any]], scenes.Scene]


def _layout(learner: Any, clips: list[Clip]) -> _Layout:
    """The scene for a learner's plant (see :mod:`sdql.plots.scenes`)."""
    from sdql.systems import (
        CartPoleParams,
        HeadingRobotParams,
        PlanarRobotParams,
        SpeedHeadingRobotParams,
    )
    from sdql.systems.gym_twins import TwinPlant
    from sdql.systems.linear import LinearPlant
    from sdql.systems.quadrotor import QuadrotorParams

    plant, task = plant_task(learner)
    per_state = learner.hold_rule != FIXED
    if plant is None:
        return _Layout(
            "frames", (SCENE,), False, lambda ax: scenes.ImageScene(ax, clips, _stored_frame)
        )
    if isinstance(plant, TwinPlant):
        return _Layout("frames", (SCENE,), False, lambda ax: _twin_scene(ax, clips, plant))
    if isinstance(plant, CartPoleParams):
        forces = getattr(task, "forces", None)
        return _Layout(
            "cart-pole",
            (CART,),
            False,
            lambda ax: scenes.CartScene(ax, clips, plant.pole_length, forces),
        )
    if isinstance(plant, PlanarRobotParams | HeadingRobotParams | SpeedHeadingRobotParams):
        return _Layout(
            "plane", (SCENE,), False, lambda ax: scenes.PlaneScene(ax, clips, task, per_state)
        )
    if isinstance(plant, QuadrotorParams):
        return _Layout(
            "quadrotor",
            (SCENE,),
            False,
            lambda ax: scenes.QuadrotorScene(ax, clips, task, per_state),
        )
    if isinstance(plant, LinearPlant):
        c = plant.c_matrix
        names = list(plant.output_names)
        wanted = getattr(task, "output", "") or names[0]
        band = None
        if wanted in names:
            band = (names.index(wanted), float(task.target), float(task.tolerance))
        return _Layout(
            "outputs",
            _signal_rows(len(names)),
            True,
            lambda ax: scenes.SignalScene(ax, clips, lambda s: s @ c.T, names, band),
        )
    names = list(clips[0].rollout.state_names)
    return _Layout(
        "states",
        _signal_rows(len(names)),
        True,
        lambda ax: scenes.SignalScene(ax, clips, lambda s: s, names),
    )


def _stored_frame(clip: Clip, k: int) -> np.ndarray:
    return clip.images[k]


def _twin_scene(axes: list[Any], clips: list[Clip], plant: Any) -> scenes.ImageScene:
    """A compiled twin drawn by its Gymnasium environment: the twin's state (the
    environment's own, then its counters) written into ``env.unwrapped.state``."""
    import gymnasium as gym

    with offscreen():
        env = gym.make(plant.env_id, render_mode="rgb_array")
        env.reset(seed=0)
        n = len(plant.env_state_names)

        def frame(clip: Clip, k: int) -> np.ndarray:
            env.unwrapped.state = np.array(clip.rollout.states[k, :n])  # type: ignore[attr-defined]
            return np.asarray(env.render())

        frame(clips[0], 0)  # SDL starts here, inside offscreen
    return scenes.ImageScene(axes, clips, frame)


def _action_label(learner: Any, action: int) -> str:
    _, task = plant_task(learner)
    labels = getattr(task, "action_labels", None)
    if labels is not None and 0 <= action < len(labels):
        return str(labels[action])
    return str(action)


class _GifSink:
    """Frames into a GIF, as matplotlib's ``PillowWriter`` writes one (Pillow, every
    frame ``1000 / fps`` ms, looping), each frame reduced to its own 256-colour palette
    as it comes so that a long animation does not hold every frame in RGBA."""

    def __init__(self, fps: float) -> None:
        self.duration = round(1000.0 / fps)
        self.frames: list[Any] = []

    def add(self, rgba: np.ndarray) -> None:
        from PIL import Image

        # Fast octree: a tenth of median cut's time, alike on a plot's few colours.
        frame = Image.fromarray(rgba[..., :3])
        self.frames.append(frame.quantize(256, method=Image.Quantize.FASTOCTREE))

    def finish(self) -> bytes:
        buffer = io.BytesIO()
        first, *rest = self.frames
        first.save(
            buffer, format="GIF", save_all=True, append_images=rest, duration=self.duration, loop=0
        )
        return buffer.getvalue()

    def abort(self) -> None:
        self.frames.clear()


class _Mp4Sink:
    """Frames into an H.264 MP4 through ffmpeg (``rcParams["animation.ffmpeg_path"]``),
    with the arguments of matplotlib's ``FFMpegWriter``, each frame piped as it comes."""

    def __init__(self, fps: float, width: int, height: int, folder: Path) -> None:
        import matplotlib

        self.path = folder / "render.mp4"
        command = [
            str(matplotlib.rcParams["animation.ffmpeg_path"]),
            *("-y", "-loglevel", "error", "-f", "rawvideo", "-vcodec", "rawvideo"),
            *("-s", f"{width}x{height}", "-pix_fmt", "rgba", "-framerate", f"{fps:g}"),
            *("-i", "pipe:", "-vcodec", "h264", "-pix_fmt", "yuv420p", str(self.path)),
        ]
        self.process = subprocess.Popen(
            command, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
        )

    def add(self, rgba: np.ndarray) -> None:
        assert self.process.stdin is not None
        try:
            self.process.stdin.write(np.ascontiguousarray(rgba).tobytes())
        except BrokenPipeError:  # ffmpeg stopped: say why, not that a reader left
            self.finish()
            raise OSError("ffmpeg stopped reading frames") from None

    def finish(self) -> bytes:
        _, errors = self.process.communicate()
        if self.process.returncode != 0:
            last = errors.decode(errors="replace").strip().splitlines()[-1:] or ["no message"]
            # An OSError: the command says it in one line, exit status 1.
            raise OSError(f"ffmpeg failed (exit {self.process.returncode}): {last[0]}")
        return self.path.read_bytes()

    def abort(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait()


def animate(
    learner: Any,
    clips: list[Clip],
    timeline: Timeline,
    out: Path,
    fps: float,
    stride: int,
    title: str = "",
    progress: Callable[[int, int], None] | None = None,
) -> tuple[int, str]:
    """Draw ``clips`` every ``stride`` samples and write them to ``out`` (``.gif`` or
    ``.mp4``); returns the frames written and the scene's name. ``progress(done,
    total)`` after each frame.

    Each rollout's still parts are drawn once and every frame draws only what moves
    over them (blitting on an Agg canvas of the figure's own): a whole redraw, as
    ``PillowWriter.grab_frame`` does, cost ten times as long, mostly in tick labels.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    suffix = check_output(out, fps)
    layout = _layout(learner, clips)
    heights = [*layout.rows, STRIP]
    # Between signals that share the strip's time axis, only the strip's title and legend.
    gap = SHARED_GAP if layout.shares_time else GAP
    inches = TOP + sum(heights) + gap * (len(heights) - 1) + BOTTOM
    inches = round(inches * DPI / 2) * 2 / DPI  # whole, even pixels (an MP4 needs them)
    fig, axes = subplots(
        len(heights),
        1,
        figsize=(WIDTH, inches),
        dpi=DPI,
        squeeze=False,
        sharex=layout.shares_time,
        gridspec_kw={"height_ratios": heights, "hspace": gap / float(np.mean(heights))},
    )
    axes = list(axes[:, 0])
    fig.subplots_adjust(left=0.12, right=0.96, top=1 - TOP / inches, bottom=BOTTOM / inches)
    scene = layout.build(axes[:-1])
    strip = scenes.HoldStrip(axes[-1], timeline.holds, timeline.text, timeline.unit)
    heading = fig.suptitle("", fontsize=10)
    moving = [*scene.moving, *strip.moving, heading]
    for artist in moving:
        artist.set_animated(True)
    canvas = FigureCanvasAgg(fig)
    width, tall = (round(v) for v in fig.bbox.size)
    counts = [frame_indices(c.length, stride) for c in clips]
    total = sum(len(f) for f in counts)
    done = 0
    _io.make_folder(out.parent)
    with tempfile.TemporaryDirectory(prefix="sdql-render-") as folder:
        sink = _GifSink(fps) if suffix == ".gif" else _Mp4Sink(fps, width, tall, Path(folder))
        try:
            for i, (clip, frames) in enumerate(zip(clips, counts, strict=True)):
                scene.start(clip)
                strip.start(clip)
                canvas.draw()
                still = canvas.copy_from_bbox(fig.bbox)
                lead = f"{title}: " if title else ""
                ended = f" ({clip.outcome})" if clip.outcome else ""
                for k in frames:
                    scene.show(clip, int(k))
                    strip.show(clip, int(k))
                    heading.set_text(
                        f"{lead}greedy rollout {i + 1}/{len(clips)}{ended}, "
                        f"{timeline.clock(float(clip.rollout.time[k]))}, "
                        f"action {_action_label(learner, clip.action(k))}"
                    )
                    canvas.restore_region(still)
                    for artist in moving:
                        fig.draw_artist(artist)
                    sink.add(np.asarray(canvas.buffer_rgba()))
                    done += 1
                    if progress is not None:
                        progress(done, total)
            data = sink.finish()
        except BaseException:
            sink.abort()
            raise
    _io.atomic_write_bytes(out, data)
    return total, layout.name


def render(
    learner: Any,
    out: Path,
    episodes: int = 3,
    seed: int = 0,
    fps: float = DEFAULT_FPS,
    stride: int | None = None,
    title: str = "",
    progress: Callable[[int, int], None] | None = None,
) -> Rendered:
    """Animate ``episodes`` greedy rollouts of a trained learner into ``out``.

    Parameters
    ----------
    learner : SDQL, GymSDQL or NetworkSDQL
        Trained (e.g. :func:`sdql.experiments.runner.load_run`'s).
    out : pathlib.Path
        ``.gif``, or ``.mp4`` when ffmpeg is installed.
    episodes : int
        Rollouts, one after the other.
    seed : int
        Seed of the rollouts (``learner.evaluate(..., seed=seed)``'s).
    fps : float
        Frames per second of the animation.
    stride : int or None
        Draw every ``stride``-th sample (and each rollout's last); ``None``: near real
        time, within :data:`~sdql.plots.clips.MAX_FRAMES` (:func:`auto_stride`).
    title : str
        What leads each frame's title (the run's name).
    progress : callable or None
        ``progress(frames done, frames in all)``.

    Returns
    -------
    Rendered
        The path, frames, stride and the scene drawn.
    """
    from sdql.learn.gym_loop import GymSDQL

    _validate.positive_int("episodes", episodes)
    _validate.positive_int("seed", seed, minimum=0)
    if stride is not None:
        _validate.positive_int("stride", stride)
    check_output(out, fps)
    plant, _ = plant_task(learner)
    try:
        if isinstance(learner, GymSDQL) and plant is None:
            clips, timeline, stride = gym_clips(learner, episodes, seed, fps, stride)
        else:
            clips, timeline = plant_clips(learner, episodes, seed)
            if stride is None:
                sample = None if timeline.unit != "s" else timeline.sample
                stride = auto_stride([c.length for c in clips], sample, fps)
        frames, scene = animate(learner, clips, timeline, out, fps, stride, title, progress)
    except gym.error.DependencyNotInstalled as missing:  # Gymnasium draws with pygame
        raise ValueError(
            f"the environment's own frames need what Gymnasium draws with ({missing}); "
            'python -m pip install "sdql[render]" installs pygame'
        ) from None
    return Rendered(out, frames, len(clips), stride, fps, scene, timeline)
