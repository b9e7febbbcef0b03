"""Greedy rollouts of a run as clips to animate: states, decisions, frames.

The rollouts are those of ``learner.evaluate(episodes, keep=episodes, seed=seed)``, so
the same seed gives the same clips. Each becomes a :class:`Clip`: its states with the
decisions taken along it, every sample at a fixed T; under a hold chosen per state
(``sdql.selection = "adaptive"`` or ``"temporl"``) a decision spans several samples, and
where each began is recovered by replaying the evaluation with
:func:`sdql.learn.controller.evaluation_pair`, which repeats it rollout for rollout
(checked on every action).

A Gymnasium environment that is not a built-in plant is replayed on a copy made with
``render_mode="rgb_array"``, each decision's action held for its T / the environment's
step, one sample per environment step, and keeps the environment's own frames; the
replay is checked against every observation the evaluation kept.

A rollout of L samples is drawn at the samples :func:`frame_indices` picks: every
``stride``-th and the last, ``ceil(L / stride) + 1`` frames.
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sdql.learn.evaluation import Rollout
from sdql.learn.records import FIXED
from sdql.tasks.base import OUTCOME_NAMES

#: The frames an automatic stride keeps all rollouts within (a GIF of this many
#: 512 × 440 frames is a few MB).
MAX_FRAMES = 400


@dataclass(frozen=True, eq=False)  # compared by identity: its fields are arrays
class Clip:
    """One greedy rollout to animate.

    Attributes
    ----------
    rollout : Rollout
        Its samples: ``time`` in the clip's unit (s, or steps of an environment without
        a step length), the states (a Gymnasium environment's observations), the
        action held over each sample.
    decisions : numpy.ndarray of int
        The sample at which each decision was taken, in order (the first is 0).
    hold_index : numpy.ndarray of int
        Per decision, which candidate hold it chose (0 at a fixed T).
    outcome : str
        How the rollout ended (``goal``, ``boundary``, ``timeout``; "" if unknown).
    images : dict of int to numpy.ndarray
        The environment's own frames, by sample, for a Gymnasium environment.
    """

    rollout: Rollout
    decisions: np.ndarray
    hold_index: np.ndarray
    outcome: str = ""
    images: dict[int, np.ndarray] = field(default_factory=dict)

    @property
    def length(self) -> int:
        """L, the samples held (one fewer than the rows of states)."""
        return int(self.rollout.actions.shape[0])

    def action(self, k: int) -> int:
        """The action held from sample ``k`` (at the final sample, the last one held)."""
        return int(self.rollout.actions[min(k, self.length - 1)])


@dataclass(frozen=True)
class Timeline:
    """The time of a set of clips: the unit, one sample's length and the candidate holds.

    Attributes
    ----------
    unit : str
        ``"s"``, or ``"step"`` for an environment whose step has no length.
    sample : float
        One row of a clip, in ``unit``.
    holds : tuple of float
        The candidate holds in ``unit``, in the order of :attr:`Clip.hold_index`.
    """

    unit: str
    sample: float
    holds: tuple[float, ...]

    def text(self, value: float) -> str:
        """A hold in words: ``0.04 s``, ``2 steps``."""
        if self.unit == "s":
            return f"{value:g} s"
        return f"{value:g} step" + ("" if value == 1 else "s")

    def clock(self, value: float) -> str:
        """A time of a frame, in a fixed width: ``1.24 s``, ``step 62``."""
        return f"{value:.2f} s" if self.unit == "s" else f"step {round(value)}"


def frame_indices(length: int, stride: int) -> np.ndarray:
    """The samples drawn of a rollout of ``length`` samples: 0, stride, 2 stride, ...
    and the last one, ``length`` (``ceil(length / stride) + 1`` frames)."""
    return np.append(np.arange(0, length, stride), length)


def frame_count(lengths: Sequence[int], stride: int) -> int:
    """Frames of rollouts of ``lengths`` samples at ``stride``."""
    return sum(math.ceil(n / stride) + 1 for n in lengths)


def auto_stride(lengths: Sequence[int], sample: float | None, fps: float) -> int:
    """The stride playing the rollouts near real time at ``fps`` (1 for a clock in
    steps, ``sample`` None), raised until all of them fit in :data:`MAX_FRAMES`."""
    stride = 1 if sample is None else max(1, round(1.0 / (fps * sample)))
    longest = max(lengths, default=1)
    while stride < longest and frame_count(lengths, stride) > MAX_FRAMES:
        stride += 1
    return stride


def plant_task(learner: Any) -> tuple[Any, Any]:
    """The built-in plant and task a learner runs (a GymSDQL's on a SampledDataEnv);
    ``(None, None)`` for a Gymnasium environment of its own."""
    from sdql.envs.base import SampledDataEnv

    if hasattr(learner, "plant"):
        return learner.plant, learner.task
    base = getattr(getattr(learner, "env", None), "unwrapped", None)
    if isinstance(base, SampledDataEnv):
        return base.plant, base.task
    return None, None


@dataclass
class _Track:
    """One replayed rollout: a row per sample, the decisions, the frames kept."""

    rows: list[np.ndarray] = field(default_factory=list)
    actions: list[int] = field(default_factory=list)
    decisions: list[int] = field(default_factory=list)
    hold_steps: list[int] = field(default_factory=list)
    images: dict[int, np.ndarray] = field(default_factory=dict)


def _replay(
    env: Any,
    controller: Any,
    episodes: int,
    row: Callable[[Any], np.ndarray],
    stride: int | None = None,
    first_seed: int | None = None,
) -> list[_Track]:
    """``episodes`` rollouts of ``controller`` on ``env``, as the evaluation draws them
    (``deterministic=False``: greedy with its ties broken by the evaluation's stream),
    recording where each decision was taken; with ``stride``, ``env.render()`` at the
    samples :func:`frame_indices` draws."""
    tracks = []
    for episode in range(episodes):
        track = _Track()
        obs, _ = env.reset(seed=first_seed if episode == 0 else None)
        state: Any = None
        k = 0
        if stride is not None:
            track.images[0] = np.asarray(env.render())
        while True:
            track.rows.append(row(obs))
            fresh = state is None or k == 0 or int(state[0, 0]) <= 0
            action, state = controller.predict(obs, state, np.array([k == 0]), False)
            if fresh:
                track.decisions.append(k)
                track.hold_steps.append(int(state[0, 0]) + 1)
            track.actions.append(int(np.asarray(action).reshape(-1)[0]))
            obs, _, terminated, truncated, _ = env.step(action)
            k += 1
            done = bool(terminated) or bool(truncated)
            if stride is not None and (k % stride == 0 or done):
                track.images[k] = np.asarray(env.render())
            if done:
                track.rows.append(row(obs))
                break
        tracks.append(track)
    return tracks


def _hold_indices(hold_steps: Sequence[int], steps_per_hold: np.ndarray) -> np.ndarray:
    """Which candidate each decision's hold (in environment steps) is."""
    index = {int(s): i for i, s in reversed(list(enumerate(steps_per_hold)))}
    return np.array([index[int(s)] for s in hold_steps], dtype=np.int64)


def _outcomes(learner: Any, evaluation: Any) -> list[str]:
    from sdql.learn.gym_loop import GymSDQL
    from sdql.learn.sdql import SDQL

    if not isinstance(learner, SDQL | GymSDQL):  # its outcomes are in the order episodes end
        return [""] * len(evaluation.trajectories)
    return [OUTCOME_NAMES.get(int(o), "") for o in evaluation.outcomes[: evaluation.n]]


def plant_clips(learner: Any, episodes: int, seed: int) -> tuple[list[Clip], Timeline]:
    """The clips of ``episodes`` greedy rollouts of a built-in plant (or a compiled
    twin): ``learner.evaluate(episodes, keep=episodes, seed=seed)``'s trajectories,
    with the decisions of a hold chosen per state from its replay."""
    from sdql.learn.controller import evaluation_pair

    evaluation = learner.evaluate(episodes, keep=episodes, seed=seed)
    outcomes = _outcomes(learner, evaluation)
    rollouts = [evaluation.trajectory(i) for i in range(len(evaluation.trajectories))]
    unit = "step" if _steps_clock(learner) else "s"
    if learner.hold_rule == FIXED:
        timeline = Timeline(unit, evaluation.sample_time, (evaluation.sample_time,))
        clips = [
            Clip(r, np.arange(r.actions.shape[0]), np.zeros(r.actions.shape[0], np.int64), o)
            for r, o in zip(rollouts, outcomes, strict=True)
        ]
        return clips, timeline
    primitive = evaluation.sample_time
    timeline = Timeline(unit, primitive, tuple(evaluation.holds or (primitive,)))
    if evaluation.decisions is not None:  # the rollouts noted their decisions themselves
        clips = [
            Clip(rollout, steps_at, holds, outcome)
            for rollout, (steps_at, holds), outcome in zip(
                rollouts, evaluation.decisions, outcomes, strict=True
            )
        ]
        return clips, timeline
    env, controller = evaluation_pair(learner, seed=seed)
    tracks = _replay(env, controller, episodes, lambda obs: np.zeros(0))
    env.close()
    clips = []
    for i, (rollout, track) in enumerate(zip(rollouts, tracks, strict=True)):
        if track.actions != rollout.actions.tolist():
            raise RuntimeError(
                f"the replay of greedy rollout {i} took other actions than the evaluation's "
                "(sdql.learn.controller.evaluation_pair should repeat it exactly)"
            )
        hold_index = _hold_indices(track.hold_steps, controller.hold_steps_)
        clips.append(Clip(rollout, np.array(track.decisions), hold_index, outcomes[i]))
    return clips, timeline


def _steps_clock(learner: Any) -> bool:
    """Whether the sample times count steps, not seconds (a twin of an environment
    without a step length, MountainCar-v0's)."""
    from sdql.systems.gym_twins import TwinPlant

    plant, _ = plant_task(learner)
    return isinstance(plant, TwinPlant) and plant.env_dt is None


@contextlib.contextmanager
def offscreen() -> Iterator[None]:
    """Without a display, SDL (which Gymnasium's pygame renderers start) would print a
    warning about one for each process; ``rgb_array`` frames need none. The dummy driver
    is chosen only while no display exists and none was asked for, and only meanwhile."""
    headless = not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    if not headless or "SDL_VIDEODRIVER" in os.environ:
        yield
        return
    os.environ["SDL_VIDEODRIVER"] = "dummy"
    try:
        yield
    finally:
        os.environ.pop("SDL_VIDEODRIVER", None)


def _render_env(learner: Any) -> Any:
    """The learner's environment made again with ``render_mode="rgb_array"``."""
    from sdql.envs.spaces import remake
    from sdql.learn.gym_loop import rebuild_spec

    spec = rebuild_spec(learner.env)
    if spec is None:
        raise ValueError(
            "this run's environment cannot be made again with gymnasium.make (it was "
            "made without it, or wrapped in a wrapper that does not record its "
            "arguments), so it cannot be rendered"
        )
    env_id = spec["id"]
    modes = learner.env.metadata.get("render_modes", [])
    if "rgb_array" not in modes:
        raise ValueError(
            f"{env_id} cannot render frames: its render modes are "
            f"{', '.join(modes) or 'none'}, not rgb_array"
        )
    kwargs = {**spec["kwargs"], "render_mode": "rgb_array"}
    return remake(env_id, kwargs, spec["wrappers"])


def gym_clips(
    learner: Any, episodes: int, seed: int, fps: float, stride: int | None
) -> tuple[list[Clip], Timeline, int]:
    """The clips of ``episodes`` greedy rollouts of a GymSDQL on a Gymnasium
    environment, one sample per environment step, with its frames at the stride
    (given, or :func:`auto_stride`'s); returns the clips, their timeline and the stride.

    The rollouts replay ``learner.evaluate(episodes, keep=episodes, seed=seed)``
    exactly (checked on every observation the evaluation kept): the controller of
    :func:`~sdql.learn.controller.evaluation_pair`, on an environment made again with
    ``render_mode="rgb_array"``, its first reset seeded as the evaluation seeds it.
    """
    from sdql.learn import rng as _rng
    from sdql.learn import streams
    from sdql.learn.controller import HoldController
    from sdql.learn.gym_loop import env_step

    evaluation = learner.evaluate(episodes, keep=episodes, seed=seed)
    outcomes = _outcomes(learner, evaluation)
    # The environment's own step in s; without one, inner_dt counts its steps.
    own = env_step(learner.env, None)
    step = float(learner.inner_dt if learner.inner_dt is not None else own or 1.0)
    unit = "s" if own is not None else "step"

    def players() -> tuple[Any, HoldController, int]:
        stream = np.random.SeedSequence(seed)  # as evaluation_pair draws from it
        controller = HoldController(learner, None, epsilon=0.0, rng=_rng.new_state(stream))
        return _render_env(learner), controller, streams.seed_int(stream)

    def row(obs: Any) -> np.ndarray:
        return np.asarray(learner._observation_rows(obs)[0][0], dtype=np.float64)

    with offscreen():
        env, controller, first = players()
        try:
            # First without frames: the stride that fits them needs the rollouts' lengths.
            tracks = _replay(env, controller, episodes, row, None, first)
        finally:
            env.close()
        lengths = [len(t.actions) for t in tracks]
        if stride is None:
            stride = auto_stride(lengths, step if unit == "s" else None, fps)
        env, controller, first = players()
        try:
            tracks = _replay(env, controller, episodes, row, stride, first)
        finally:
            env.close()
    per_sample = round(evaluation.sample_time / step)
    clips = []
    for i, track in enumerate(tracks):
        rows = np.array(track.rows)
        kept = evaluation.trajectory(i).states
        drawn = rows[frame_indices(len(track.actions), per_sample)]
        if drawn.shape != kept.shape or not np.array_equal(drawn, kept):
            raise RuntimeError(
                f"the replay of greedy rollout {i} on a rendering copy of the environment "
                "differs from the evaluation's (does the environment draw from a "
                "generator other than its np_random?)"
            )
        length = len(track.actions)
        rollout = Rollout(
            time=np.arange(length + 1) * step,
            states=rows,
            actions=np.array(track.actions, dtype=np.int64),
            state_names=evaluation.state_names,
            sample_time=step,
        )
        hold_index = _hold_indices(track.hold_steps, controller.hold_steps_)
        clips.append(
            Clip(rollout, np.array(track.decisions), hold_index, outcomes[i], track.images)
        )
    holds = tuple(float(s) * step for s in controller.hold_steps_)
    if learner.hold_rule == FIXED:
        holds = holds[:1]
    return clips, Timeline(unit, step, holds), stride
