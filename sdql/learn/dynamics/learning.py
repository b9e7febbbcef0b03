"""Which plant states FODL and SODL learn, on which grids, and their results.

The compiled side is :mod:`sdql.learn.dynamics.kernels`; this module validates the
choices, packs them into the arrays the loop reads, and reads the learned values back.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sdql import _validate
from sdql.learn.dynamics.kernels import (
    RATE_SOURCES,
    SPEC_COLUMNS,
    SPEC_COMMAND,
    SPEC_ORDER,
    SPEC_RATE,
    SPEC_SOURCE,
    SPEC_STATE,
)
from sdql.learn.dynamics.states import STATES
from sdql.learn.schedules import EpsilonSchedule

#: τ grid of §4.3.1 in s.
DEFAULT_TAUS = tuple(round(0.1 * i, 10) for i in range(1, 21))
#: ω_n grid of §4.3.2 in rad/s.
DEFAULT_OMEGAS = (2.0, 4.0, 6.0, 8.0, 10.0)
#: ζ grid of §4.3.2.
DEFAULT_ZETAS = (0.4, 0.8, 1.2, 1.6, 2.0)


def _grid(name: str, values: Any, minimum_zero: bool = False) -> tuple[float, ...]:
    if isinstance(values, str) or not hasattr(values, "__len__") or len(values) == 0:
        raise ValueError(f"{name} must be a non-empty list of numbers, got {values!r}")
    check = _validate.non_negative if minimum_zero else _validate.positive
    grid = tuple(check(f"{name}[{i}]", v) for i, v in enumerate(values))
    if len(set(grid)) != len(grid):
        raise ValueError(f"{name} must not repeat a value, got {list(values)}")
    return grid


@dataclass(frozen=True)
class DynamicsState:
    """One state whose dynamics are learned.

    Parameters
    ----------
    name : str
        ``heading`` (ψ, commanded by ψ_c) or ``speed`` (V, commanded by V_c).
    order : int
        1 for FODL (a τ per candidate), 2 for SODL (an (ω_n, ζ) pair per candidate).
    taus : tuple of float
        FODL grid of τ in s (> 0).
    omegas, zetas : tuple of float
        SODL grids of ω_n in rad/s (> 0) and ζ (>= 0); the candidates are every pair.
    rate_source : str
        How SODL gets ṡ(0), which the RL state does not hold (see
        :data:`~sdql.learn.dynamics.kernels.RATE_SOURCES`).
    """

    name: str
    order: int
    taus: tuple[float, ...] = DEFAULT_TAUS
    omegas: tuple[float, ...] = DEFAULT_OMEGAS
    zetas: tuple[float, ...] = DEFAULT_ZETAS
    rate_source: str = "model"

    def __post_init__(self) -> None:
        _validate.one_of("dynamics.states.name", self.name, tuple(STATES))
        _validate.one_of(f"dynamics.states.{self.name}.order", self.order, (1, 2))
        prefix = f"dynamics.states.{self.name}"
        object.__setattr__(self, "taus", _grid(f"{prefix}.taus", self.taus))
        object.__setattr__(self, "omegas", _grid(f"{prefix}.omegas", self.omegas))
        object.__setattr__(self, "zetas", _grid(f"{prefix}.zetas", self.zetas, minimum_zero=True))
        _validate.one_of(f"{prefix}.rate_source", self.rate_source, RATE_SOURCES)

    @property
    def candidates(self) -> np.ndarray:
        """``(n, 2)``: (τ, 0) rows, or (ω_n, ζ) rows with ω_n varying slowest."""
        if self.order == 1:
            return np.array([[t, 0.0] for t in self.taus])
        return np.array([[w, z] for w in self.omegas for z in self.zetas])

    def to_config(self) -> dict[str, Any]:
        out: dict[str, Any] = {"name": self.name, "order": self.order}
        if self.order == 1:
            out["taus"] = list(self.taus)
        else:
            out.update(
                omegas=list(self.omegas), zetas=list(self.zetas), rate_source=self.rate_source
            )
        return out


def _require_sysid() -> None:
    """Refuse ``dynamics.modes`` before any work when its baselines cannot run."""
    from importlib.util import find_spec

    missing = [name for name in ("control", "nfoursid") if find_spec(name) is None]
    if missing:
        raise ValueError(
            f"dynamics.modes needs {' and '.join(missing)} for its ERA and N4SID baselines; "
            "install them with: pip install 'sdql[sysid]'"
        )


@dataclass(frozen=True)
class DynamicsLearning:
    """FODL/SODL settings of a run.

    Parameters
    ----------
    states : tuple of DynamicsState
        The learned states (at most one per name).
    epsilon : EpsilonSchedule or float
        ε for choosing a candidate at each sample step.
    alpha : float
        Step size of the per-episode local value V (Alg. 4.1), in (0, 1].
    noise : float
        Standard deviation σ of Gaussian measurement noise on the learned states, in
        their units (rad, m/s); the policy's observation is not affected.
    record : int
        Transitions kept per state for the least-squares baseline.
    modes : int
        The N dominant modes of the whole plant to learn from its recorded states and
        inputs (:mod:`sdql.learn.dynamics.modes`); 0: none. At most the plant's order.
    """

    states: tuple[DynamicsState, ...] = ()
    epsilon: EpsilonSchedule = field(default_factory=lambda: EpsilonSchedule(0.1, 0.1))
    alpha: float = 0.1
    noise: float = 0.0
    record: int = 20_000
    modes: int = 0

    def __post_init__(self) -> None:
        _validate.positive_int("dynamics.modes", self.modes, minimum=0)
        if self.modes:
            _require_sysid()
        if not self.states and self.modes == 0:
            raise ValueError("dynamics.states must list at least one state, or set dynamics.modes")
        names = [s.name for s in self.states]
        if len(set(names)) != len(names):
            raise ValueError(f"dynamics.states must name each state once, got {names}")
        object.__setattr__(self, "epsilon", EpsilonSchedule.parse(self.epsilon, "dynamics.epsilon"))
        _validate.in_range("dynamics.alpha", self.alpha, 0.0, 1.0, low_open=True)
        _validate.non_negative("dynamics.noise", self.noise)
        _validate.positive_int("dynamics.record", self.record, minimum=0)

    def spec(self, plant: Any) -> np.ndarray:
        """``(n, SPEC_COLUMNS)`` int64 rows, one per state, in the column order of
        :mod:`~sdql.learn.dynamics.kernels` (``SPEC_ORDER`` ... ``SPEC_SOURCE``).

        With ``modes``, order-0 rows follow: channels that only record, one per state
        (and per control, if there are more controls than states), so the transitions
        of every state and control are kept side by side, sample by sample.
        """
        names = tuple(plant.state_names)
        inputs = tuple(plant.input_names)
        rows = []
        if self.modes and self.record < 4 * len(names) * (len(names) + len(inputs)):
            raise ValueError(
                f"dynamics.record must be at least {4 * len(names) * (len(names) + len(inputs))} "
                f"with dynamics.modes (4 n (n + m) transitions for this plant), got {self.record}"
            )
        if self.modes > len(names):
            raise ValueError(
                f"dynamics.modes must be at most {len(names)}, the order of the system "
                f"(its states {', '.join(names)}), got {self.modes}"
            )
        for s in self.states:
            state_name, rate_name, command_name = STATES[s.name]
            if state_name not in names or command_name not in inputs:
                raise ValueError(
                    f"dynamics.states.{s.name} needs a plant with a {state_name} state and a "
                    f"{command_name} input; this plant has states {names}"
                )
            rate = names.index(rate_name) if rate_name in names else -1
            if s.order == 2 and s.rate_source == "state" and rate < 0:
                raise ValueError(
                    f"dynamics.states.{s.name}.rate_source = 'state' needs a rate state in the plant, "
                    f"which has {names}; use one of difference, model, zero"
                )
            rows.append(
                _spec_row(
                    s.order,
                    names.index(state_name),
                    rate,
                    inputs.index(command_name),
                    RATE_SOURCES.index(s.rate_source),
                )
            )
        if self.modes:
            controls = len(getattr(plant, "controls", inputs))
            for ch in range(max(len(names), controls)):
                rows.append(_spec_row(0, min(ch, len(names) - 1), -1, min(ch, controls - 1), 0))
        return np.array(rows, dtype=np.int64).reshape(len(rows), SPEC_COLUMNS)

    def n_recorders(self, plant: Any) -> int:
        """How many order-0 (recording) channels :meth:`spec` adds for ``plant``."""
        if not self.modes:
            return 0
        controls = len(getattr(plant, "controls", plant.input_names))
        return max(len(plant.state_names), controls)

    def candidate_arrays(self, plant: Any) -> tuple[np.ndarray, np.ndarray]:
        """``(candidates (n, max_c, 2), counts (n,))``; a recording channel has none."""
        recorders = self.n_recorders(plant)
        counts = np.array(
            [len(s.candidates) for s in self.states] + [1] * recorders, dtype=np.int64
        )
        out = np.zeros((len(counts), int(counts.max()), 2))
        for i, s in enumerate(self.states):
            out[i, : counts[i]] = s.candidates
        return out, counts

    def to_config(self) -> dict[str, Any]:
        return {
            "states": [s.to_config() for s in self.states],
            "epsilon": self.epsilon.to_config(),
            "alpha": self.alpha,
            "noise": self.noise,
            "record": self.record,
            "modes": self.modes,
        }

    @classmethod
    def from_config(cls, data: dict[str, Any]) -> DynamicsLearning:
        states = data.get("states")
        if states is None and data.get("modes"):
            states = []
        if not isinstance(states, list):
            raise ValueError("dynamics.states must be a list of tables {name, order, ...}")
        parsed = []
        for i, s in enumerate(states):
            if not isinstance(s, dict):
                raise ValueError(f"dynamics.states[{i}] must be a table, got {s!r}")
            allowed = {"name", "order", "taus", "omegas", "zetas", "rate_source"}
            unknown = sorted(set(s) - allowed)
            if unknown:
                raise ValueError(
                    f"unknown key dynamics.states[{i}].{unknown[0]}; allowed: {', '.join(sorted(allowed))}"
                )
            if "name" not in s or "order" not in s:
                raise ValueError(f"dynamics.states[{i}] needs a name and an order")
            fields: dict[str, Any] = {
                k: tuple(v) if isinstance(v, list) else v for k, v in s.items()
            }
            parsed.append(DynamicsState(**fields))
        return cls(
            states=tuple(parsed),
            epsilon=data.get("epsilon", 0.1),
            alpha=data.get("alpha", 0.1),
            noise=data.get("noise", 0.0),
            record=data.get("record", 20_000),
            modes=data.get("modes", 0),
        )


class DynamicsResults(dict[str, Any]):
    """``summary.json``'s ``dynamics``, with its learned models as python-control objects.

    A plain ``dict`` to everything that reads it (indexing, ``==``, JSON), as
    :func:`results` builds it: one entry per learned state (``order``, ``tau_hat`` or
    ``omega_n_hat``/``zeta_hat``, ``refined``, ``values``, ``least_squares``, …) and,
    with ``dynamics.modes``, ``modes`` and ``modes_data``. The methods convert with
    :mod:`sdql.learn.dynamics.lti` and need python-control (the ``sysid`` extra);
    nothing here imports it before they are called.

    Parameters
    ----------
    data : dict
        The entries (a summary's ``"dynamics"``, or a whole summary).
    episodes : list of (x, u), optional
        The recorded samples the modes were fitted on
        (:func:`sdql.learn.dynamics.modes.episodes_of`); :meth:`to_state_space` then
        fits B and C to them. Not part of the dict: a summary does not hold them.
    sample_time : float, optional
        The sample time T in s of ``episodes``.
    state_names, input_names : tuple of str
        The plant's states and controls, naming the outputs and inputs of
        :meth:`to_state_space` with ``episodes``.

    Examples
    --------
    >>> from sdql.experiments.config import build_learner, load  # doctest: +SKIP
    >>> learner = build_learner(load("robot-sodl-6-0.8")).learn(1)  # doctest: +SKIP
    >>> learner.dynamics_results().to_transfer_function("heading").poles()  # doctest: +SKIP
    """

    def __init__(
        self,
        data: Any = (),
        *,
        episodes: list[tuple[np.ndarray, np.ndarray]] | None = None,
        sample_time: float | None = None,
        state_names: tuple[str, ...] = (),
        input_names: tuple[str, ...] = (),
    ):
        if isinstance(data, dict) and isinstance(data.get("dynamics"), dict):
            data = data["dynamics"]
        super().__init__(data)
        self.episodes = episodes
        self.sample_time = sample_time
        self.state_names = state_names
        self.input_names = input_names

    def to_transfer_function(self, state: str | None = None, *, estimate: str = "refined") -> Any:
        """One learned state's model, with unit DC gain from its command.

        See :func:`sdql.learn.dynamics.lti.transfer_function`.

        Parameters
        ----------
        state : str, optional
            ``heading`` or ``speed``; may be left out when one state was learned.
        estimate : {"refined", "grid", "least_squares"}
            Which estimate of τ or (ω_n, ζ).

        Returns
        -------
        control.TransferFunction
            1/(τs + 1) for FODL, ω_n²/(s² + 2ζω_n s + ω_n²) for SODL.
        """
        from sdql.learn.dynamics import lti

        return lti.transfer_function(self, state, estimate=estimate)

    def to_transfer_functions(self, *, estimate: str = "refined") -> dict[str, Any]:
        """Every learned state's model, ``{state name: TransferFunction}``.

        Parameters
        ----------
        estimate : {"refined", "grid", "least_squares"}
            Which estimate of τ or (ω_n, ζ).

        Returns
        -------
        dict of str to control.TransferFunction
            See :func:`sdql.learn.dynamics.lti.transfer_functions`.
        """
        from sdql.learn.dynamics import lti

        return lti.transfer_functions(self, estimate=estimate)

    def to_state_space(self, *, estimate: str = "refined", fit_inputs: bool = True) -> Any:
        """The learned modes as a real modal ``StateSpace``: eigenvalues the modes' poles.

        See :func:`sdql.learn.dynamics.lti.modes_state_space`.

        Parameters
        ----------
        estimate : {"refined", "grid", "era", "n4sid"}
            Which estimate of each mode.
        fit_inputs : bool
            With the recorded samples at hand (a learner's results, not a loaded
            summary), B and C from the input weights that fit them: inputs the plant's
            controls, outputs its states. Otherwise, or with ``False``, one input and
            one unit-DC-gain output per mode.

        Returns
        -------
        control.StateSpace
            Continuous time, D = 0.

        Raises
        ------
        ValueError
            If the run learned no modes.
        """
        from sdql.learn.dynamics import lti

        if "modes" not in self:
            raise ValueError("this run learned no modes (dynamics.modes = 0)")
        if not fit_inputs or self.episodes is None or self.sample_time is None:
            return lti.modes_state_space(self["modes"], estimate=estimate)
        return lti.modes_state_space(
            self["modes"],
            estimate=estimate,
            episodes=self.episodes,
            sample_time=self.sample_time,
            state_names=self.state_names or None,
            input_names=self.input_names or None,
        )


def results(
    learning: DynamicsLearning,
    values: np.ndarray,
    transitions: np.ndarray,
    n_transitions: np.ndarray,
    plant: Any = None,
) -> DynamicsResults:
    """``summary.json``'s ``dynamics``: grid argmax, refined estimate, V table, LS fit;
    with ``modes``, ``"modes"``: the list of :func:`sdql.learn.dynamics.modes.learn_modes`.

    Returned as a :class:`DynamicsResults` (a dict), which with ``modes`` also keeps the
    recorded episodes its ``to_state_space`` fits B and C to."""
    from sdql.learn.dynamics import identify, refine

    out = DynamicsResults()
    if learning.modes:
        from sdql.learn.dynamics.modes import episodes_of, learn_modes

        first = len(learning.states)
        out.update(learn_modes(transitions[first:], n_transitions[first:], learning.modes, plant))
        if out["modes"]:
            states = tuple(plant.state_names)
            controls = tuple(getattr(plant, "controls", plant.input_names))
            out.episodes, out.sample_time = episodes_of(
                transitions[first:], n_transitions[first:], len(states), len(controls)
            )
            out.state_names, out.input_names = states, controls
    for i, s in enumerate(learning.states):
        n = len(s.candidates)
        v = values[i, :n]
        data = transitions[i, : n_transitions[i]]
        entry: dict[str, Any]
        if s.order == 1:
            best = int(np.argmax(v))
            entry = {
                "order": 1,
                "tau_hat": s.taus[best],
                "refined": {"tau": float(refine.refine_1d(np.array(s.taus), v))},
                "values": {"tau": list(s.taus), "V1": v.tolist()},
            }
            fit = identify.fit_first_order(data[:, :5]) if len(data) >= 2 else None
        else:
            table = v.reshape(len(s.omegas), len(s.zetas))
            wi, zi = np.unravel_index(int(np.argmax(table)), table.shape)
            rw, rz = refine.refine_2d(np.array(s.omegas), np.array(s.zetas), table)
            entry = {
                "order": 2,
                "omega_n_hat": s.omegas[wi],
                "zeta_hat": s.zetas[zi],
                "refined": {"omega_n": float(rw), "zeta": float(rz)},
                "values": {"omega_n": list(s.omegas), "zeta": list(s.zetas), "V2": table.tolist()},
                "rate_source": s.rate_source,
            }
            # The fit infers ṡ0 from the previous sample with its own trial (ω_n, ζ), as the
            # "model" rate source does; with another source it uses the recorded rates.
            if len(data) < 3:
                fit = None
            elif s.rate_source == "model":
                fit = identify.fit_second_order_implied_rate(data)
            else:
                fit = identify.fit_second_order(data[:, :5])
        entry["least_squares"] = (
            None
            if fit is None
            else {
                k: (float(x) if isinstance(x, float | np.floating) else x) for k, x in fit.items()
            }
        )
        entry["transitions"] = int(n_transitions[i])
        out[s.name] = entry
    return out


def _spec_row(order: int, state: int, rate: int, command: int, source: int) -> np.ndarray:
    """One row of :meth:`DynamicsLearning.spec`, by column name."""
    row = np.zeros(SPEC_COLUMNS, dtype=np.int64)
    row[SPEC_ORDER] = order
    row[SPEC_STATE] = state
    row[SPEC_RATE] = rate
    row[SPEC_COMMAND] = command
    row[SPEC_SOURCE] = source
    return row
