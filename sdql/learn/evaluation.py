"""Monte Carlo evaluation results: success rate with a Wilson interval, and trajectories."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sdql._figure import subplots
from sdql.tasks.base import OUTCOME_NAMES

_Z95 = 1.959963984540054  # two-sided 95% normal quantile


def wilson_interval(successes: int, n: int, z: float = _Z95) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion (95% by default).

    >>> [round(v, 4) for v in wilson_interval(85, 100)]
    [0.7672, 0.9069]
    """
    if n <= 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 1.0 + z * z / n
    center = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    # The bounds at 0/n and n/n are exactly 0 and 1; rounding must not exclude them.
    low = 0.0 if successes == 0 else max(0.0, center - half)
    high = 1.0 if successes == n else min(1.0, center + half)
    return (low, high)


@dataclass
class Evaluation:
    """Greedy rollouts of a learned policy at one sample time.

    Attributes
    ----------
    sample_time : float
        T in s at which the policy ran.
    outcomes : numpy.ndarray
        Final status of each rollout (see :mod:`sdql.tasks.base`).
    successes : numpy.ndarray of bool
        Whether each rollout counts as a success for the task.
    steps, returns : numpy.ndarray
        Decisions and total shaped reward of each rollout.
    trajectories : list of tuple
        Each (states, actions) of the first rollouts: states one row per sample (the last
        after the final step), in the plant's state order, and the actions.
    state_names : tuple of str
        Names of the state columns.
    policy_sample_time : float or None
        T of the Q slice that acted (it differs from ``sample_time`` when a policy
        learned at one T runs the plant at another).
    primitive_steps : numpy.ndarray or None
        Primitive steps of each rollout: steps of ``sample_time``, one per decision at a
        fixed T, ``hold / sample_time`` per decision under a hold chosen per state.
    hold_counts : numpy.ndarray or None
        Under a hold chosen per state: the decisions that chose each candidate hold, over
        all rollouts (``None`` at a fixed T).
    holds : tuple of float or None
        The candidate holds in s, in the order of ``hold_counts``.
    decisions : list of tuple or None
        Under a hold chosen per state, for each trajectory: the steps (rows of its
        actions) at which a decision was taken, and the candidate each chose; None
        where the rollouts can be replayed to recover them instead (a table learner's,
        :func:`sdql.learn.controller.evaluation_pair`).
    """

    sample_time: float
    outcomes: np.ndarray
    successes: np.ndarray
    steps: np.ndarray
    returns: np.ndarray
    trajectories: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)
    state_names: tuple[str, ...] = ()
    policy_sample_time: float | None = None
    primitive_steps: np.ndarray | None = None
    hold_counts: np.ndarray | None = None
    holds: tuple[float, ...] | None = None
    decisions: list[tuple[np.ndarray, np.ndarray]] | None = None

    @classmethod
    def concatenate(cls, parts: list[Evaluation]) -> Evaluation:
        """One evaluation from blocks of rollouts at the same T, in block order."""
        if not parts:
            raise ValueError("concatenate needs at least one evaluation")
        first = parts[0]
        if any(p.sample_time != first.sample_time for p in parts):
            raise ValueError("cannot concatenate evaluations at different sample times")
        if len(parts) == 1:
            return first
        return cls(
            first.sample_time,
            np.concatenate([p.outcomes for p in parts]),
            np.concatenate([p.successes for p in parts]),
            np.concatenate([p.steps for p in parts]),
            np.concatenate([p.returns for p in parts]),
            [t for p in parts for t in p.trajectories],
            first.state_names,
            first.policy_sample_time,
            None
            if first.primitive_steps is None
            else np.concatenate([p.primitive_steps for p in parts]),
            None
            if first.hold_counts is None
            else np.sum([p.hold_counts for p in parts if p.hold_counts is not None], axis=0),
            first.holds,
            None if first.decisions is None else [d for p in parts for d in p.decisions or []],
        )

    @property
    def n(self) -> int:
        return int(self.outcomes.shape[0])

    @property
    def success_rate(self) -> float:
        return float(self.successes.mean()) if self.n else 0.0

    @property
    def interval(self) -> tuple[float, float]:
        return wilson_interval(int(self.successes.sum()), self.n)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (no trajectories)."""
        low, high = self.interval
        counts = {
            name: int((self.outcomes == code).sum())
            for code, name in OUTCOME_NAMES.items()
            if code != 0
        }
        return {
            "sample_time": self.sample_time,
            "policy_sample_time": self.policy_sample_time,
            "episodes": self.n,
            "success_rate": self.success_rate,
            "success_ci95": [low, high],
            "outcomes": counts,
            "mean_steps": float(self.steps.mean()) if self.n else 0.0,
            "mean_return": float(self.returns.mean()) if self.n else 0.0,
            **self.hold_summary(),
        }

    def hold_summary(self) -> dict[str, Any]:
        """Under a hold chosen per state: decisions per episode (median too), primitive
        steps and simulated time per episode, and the decisions per candidate hold."""
        if self.hold_counts is None or self.primitive_steps is None or self.holds is None:
            return {}
        primitive = self.primitive_steps
        return {
            "median_steps": float(np.median(self.steps)) if self.n else 0.0,
            "mean_primitive_steps": float(primitive.mean()) if self.n else 0.0,
            "mean_time_s": float(primitive.mean()) * self.sample_time if self.n else 0.0,
            "hold_histogram": {
                f"{hold:g}": int(count)
                for hold, count in zip(self.holds, self.hold_counts, strict=True)
            },
        }

    def plot(self, max_paths: int = 8) -> Any:
        """Draw the kept trajectories: state histories, or x–y paths for the robots."""
        names = self.state_names
        paths = self.trajectories[:max_paths]
        if names[:2] == ("x", "y"):
            fig, ax = subplots(figsize=(5, 5))
            for states, _ in paths:
                ax.plot(states[:, 0], states[:, 1], lw=1)
                ax.plot(states[0, 0], states[0, 1], "o", mfc="none", color="k")
                ax.plot(states[-1, 0], states[-1, 1], "*", color="k")
            ax.set_xlabel("x [m]")
            ax.set_ylabel("y [m]")
            ax.set_aspect("equal")
            ax.set_title(f"Greedy paths at T = {self.sample_time:g} s")
            return fig
        fig, axes = subplots(len(names), 1, figsize=(6, 1.8 * len(names)), sharex=True)
        for states, _ in paths:
            t = np.arange(states.shape[0]) * self.sample_time
            for i, ax in enumerate(np.atleast_1d(axes)):
                values = states[:, i]
                if names[i].startswith("theta"):
                    values = np.degrees(values)
                ax.plot(t, values, lw=1)
        for i, ax in enumerate(np.atleast_1d(axes)):
            unit = " [deg]" if names[i].startswith("theta") else ""
            ax.set_ylabel(names[i] + unit)
        np.atleast_1d(axes)[-1].set_xlabel("t [s]")
        fig.suptitle(f"Greedy rollouts at T = {self.sample_time:g} s")
        return fig

    def trajectory(self, index: int = 0) -> Rollout:
        """Kept rollout ``index`` with its time vector.

        Parameters
        ----------
        index : int
            Which of :attr:`trajectories` (the first ``keep`` rollouts, in order).

        Returns
        -------
        Rollout
            Its states and actions, with ``time[k] = k · sample_time`` in s.

        Raises
        ------
        IndexError
            If fewer rollouts were kept (``evaluate(..., keep=)``).
        """
        if not -len(self.trajectories) <= index < len(self.trajectories):
            raise IndexError(
                f"rollout {index} was not kept: this evaluation kept {len(self.trajectories)} "
                "(evaluate(..., keep=N) keeps the first N)"
            )
        states, actions = self.trajectories[index]
        return Rollout(
            time=np.arange(states.shape[0]) * self.sample_time,
            states=states,
            actions=actions,
            state_names=self.state_names,
            sample_time=self.sample_time,
        )

    def time_response(self, index: int = 0) -> Any:
        """Kept rollout ``index`` as a python-control ``TimeResponseData``.

        Shorthand for ``self.trajectory(index).to_control()`` (see
        :meth:`Rollout.to_control`); needs the ``sysid`` extra.

        Parameters
        ----------
        index : int
            Which kept rollout.

        Returns
        -------
        control.TimeResponseData
            Time in s, the states as outputs and states, the action as input.
        """
        return self.trajectory(index).to_control()


@dataclass(frozen=True)
class Rollout:
    """One kept greedy rollout, sampled at the primitive step ``sample_time``.

    A rollout is recorded once per primitive step of the hold, not per RK4 step: row k
    of ``states`` is the plant state at ``time[k] = k · sample_time`` (the RK4 steps of
    at most h inside each hold are not kept), and ``actions[k]`` the action held from
    ``time[k]`` to ``time[k + 1]``. At a fixed T a primitive step is a decision; under a
    hold chosen per state a decision spans several primitive steps, each recorded with
    the action of its decision. The last row is the state after the final step.

    Attributes
    ----------
    time : numpy.ndarray, shape (L + 1,)
        Sample times in s from the rollout's start.
    states : numpy.ndarray, shape (L + 1, n)
        The plant state at each sample, in the order of ``state_names`` (the
        observation, for a Gymnasium environment that is not a sampled-data plant).
    actions : numpy.ndarray of int, shape (L,)
        The discrete action index held over each sample (the learner's action; its
        plant input depends on the task, see the task's ``command``).
    state_names : tuple of str
        Names of the state columns.
    sample_time : float
        The primitive step T in s.
    """

    time: np.ndarray
    states: np.ndarray
    actions: np.ndarray
    state_names: tuple[str, ...]
    sample_time: float

    def to_control(self) -> Any:
        """This rollout as a python-control ``TimeResponseData`` (needs ``sysid``).

        Outputs and states are both the recorded plant states (every state is measured);
        the one input is the action index, whose last entry, at the final sample where no
        action is taken, is NaN.

        Returns
        -------
        control.TimeResponseData
            ``time`` (L + 1,), ``outputs`` and ``states`` (n, L + 1), ``inputs`` (L + 1,).

        Raises
        ------
        ImportError
            If python-control (the ``sysid`` extra) is not installed.
        """
        from sdql.learn.dynamics.lti import require_control

        control = require_control()
        inputs = np.full(self.time.shape[0], np.nan)
        inputs[: self.actions.shape[0]] = self.actions
        names = list(self.state_names) or [f"x{i}" for i in range(self.states.shape[1])]
        return control.TimeResponseData(
            self.time,
            self.states.T,
            states=self.states.T,
            inputs=inputs,
            output_labels=names,
            state_labels=names,
            input_labels=["action"],
            title=f"Greedy rollout at T = {self.sample_time:g} s",
        )
