"""What FODL, SODL and ``dynamics.modes`` learned, as python-control LTI objects.

FODL learns a time constant τ (Alg. 4.1, 4.2; the response of Eq. 4.13), SODL a natural
frequency ω_n and damping ratio ζ (Alg. 4.3, 4.4; the step response of Eq. 4.15), each
of a state s driven by its command s_c; ``dynamics.modes`` learns the N dominant modes
of a coupled plant (:mod:`sdql.learn.dynamics.modes`). This module turns those numbers
into python-control's ``TransferFunction`` and ``StateSpace``:

* :func:`first_order` and :func:`second_order` build the models from the numbers;
  :func:`transfer_function` and :func:`transfer_functions` read them from
  ``summary.json`` (``summary["dynamics"][state]``), so a run folder is enough;
* :func:`modes_state_space` and :func:`state_space` give the modes as a real modal
  (block-diagonal) ``StateSpace`` whose eigenvalues are the modes' poles
  (:func:`mode_poles`); with the recorded samples the modes were fitted on, its B and C
  come from the input weights that fit those samples (:func:`input_weights`).

python-control is the ``sysid`` extra and is imported inside these functions only, so
``import sdql`` works without it; a call without it raises one line naming the extra.
:class:`sdql.learn.dynamics.DynamicsResults` (what ``SDQL.dynamics_results()`` returns)
offers the same conversions as methods.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from sdql import _validate
from sdql.learn.dynamics.states import STATES

__all__ = [
    "MODE_ESTIMATES",
    "STATE_ESTIMATES",
    "first_order",
    "input_weights",
    "mode_poles",
    "modes_state_space",
    "require_control",
    "second_order",
    "state_space",
    "transfer_function",
    "transfer_functions",
]

#: Which estimate of a learned state to use: ``refined`` (between grid points,
#: :mod:`sdql.learn.dynamics.refine`), ``grid`` (the grid argmax, the dissertation's
#: answer: ``tau_hat``, ``omega_n_hat``, ``zeta_hat``) or ``least_squares`` (the
#: baseline fit, :mod:`sdql.learn.dynamics.identify`).
STATE_ESTIMATES = ("refined", "grid", "least_squares")
#: Which estimate of a learned mode to use: ``refined``, ``grid``, or the nearest mode
#: of the same kind that the ``era`` or ``n4sid`` baseline found.
MODE_ESTIMATES = ("refined", "grid", "era", "n4sid")

#: Relative distance below which two poles count as repeated (no residue exists).
_REPEATED = 1e-9


def require_control() -> Any:
    """python-control, or an ImportError whose one line names the extra that provides it.

    Returns
    -------
    module
        The ``control`` package.

    Raises
    ------
    ImportError
        If python-control is not installed.
    """
    try:
        import control
    except ImportError:
        raise ImportError(
            'python-control is needed for this; install it with: python -m pip install "sdql[sysid]"'
        ) from None
    return control


# ------------------------------------------------------- first and second order
def _labels(state: str | None) -> dict[str, Any]:
    """Input, output and system names of a learned state of ``STATES``, if it is one."""
    if state is None:
        return {}
    plant_state, _, command = STATES.get(state, (state, None, f"{state}_command"))
    return {"inputs": [command], "outputs": [plant_state], "name": state}


def first_order(tau: float, *, state: str | None = None) -> Any:
    """The first-order model FODL learns, with unit DC gain, as a ``TransferFunction``.

    FODL's response (Eq. 4.13) is that of ds/dt = (s_c − s)/τ: the state s follows its
    command s_c with time constant τ and no steady-state error, so

    .. math:: G(s) = \\frac{S(s)}{S_c(s)} = \\frac{1}{\\tau s + 1}

    with one pole at −1/τ.

    Parameters
    ----------
    tau : float
        Time constant τ in s (finite, > 0).
    state : str, optional
        A learned state's name (``heading``, ``speed``): names the system after it, its
        input after the command (``heading_command``) and its output after the plant
        state (``psi``).

    Returns
    -------
    control.TransferFunction
        The continuous-time, single-input single-output model.

    Raises
    ------
    ValueError
        If ``tau`` is not finite and > 0.
    ImportError
        If python-control (the ``sysid`` extra) is not installed.

    Examples
    --------
    >>> first_order(0.5).poles()  # doctest: +SKIP
    array([-2.+0.j])
    """
    tau = _validate.positive("tau", tau)
    return require_control().tf([1.0], [tau, 1.0], **_labels(state))


def second_order(omega_n: float, zeta: float, *, state: str | None = None) -> Any:
    """The second-order model SODL learns, with unit DC gain, as a ``TransferFunction``.

    SODL's response (the step response of Eq. 4.15) is that of
    s̈ + 2ζω_n ṡ + ω_n² s = ω_n² s_c, so

    .. math:: G(s) = \\frac{S(s)}{S_c(s)} = \\frac{\\omega_n^2}{s^2 + 2 \\zeta \\omega_n s + \\omega_n^2}

    with poles −ζω_n ± ω_n √(ζ² − 1).

    Parameters
    ----------
    omega_n : float
        Natural frequency ω_n in rad/s (finite, > 0).
    zeta : float
        Damping ratio ζ (finite, >= 0).
    state : str, optional
        A learned state's name, as in :func:`first_order`.

    Returns
    -------
    control.TransferFunction
        The continuous-time, single-input single-output model.

    Raises
    ------
    ValueError
        If ``omega_n`` is not finite and > 0 or ``zeta`` not finite and >= 0.
    ImportError
        If python-control (the ``sysid`` extra) is not installed.
    """
    omega_n = _validate.positive("omega_n", omega_n)
    zeta = _validate.non_negative("zeta", zeta)
    square = omega_n * omega_n
    return require_control().tf([square], [1.0, 2.0 * zeta * omega_n, square], **_labels(state))


def _dynamics(summary: Mapping[str, Any]) -> Mapping[str, Any]:
    """``summary["dynamics"]`` of a whole summary, or ``summary`` if it is that already."""
    if not isinstance(summary, Mapping):
        raise ValueError(f"summary must be a dict (summary.json), got {type(summary).__name__}")
    if "dynamics" in summary and isinstance(summary["dynamics"], Mapping):
        return summary["dynamics"]
    if "format_version" in summary:
        raise ValueError("this summary has no 'dynamics': the run learned no dynamics")
    return summary


def _finite(value: Any) -> float | None:
    """``value`` as a float if it is a finite real number, else None (missing, null, NaN)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return None
    number = float(value)
    return number if math.isfinite(number) else None


def _is_state(entry: Any) -> bool:
    return isinstance(entry, Mapping) and entry.get("order") in (1, 2)


def _state_values(entry: Mapping[str, Any], estimate: str, name: str) -> dict[str, Any]:
    """τ, or ω_n and ζ, of one learned state's summary entry under ``estimate``."""
    _validate.one_of("estimate", estimate, STATE_ESTIMATES)
    keys = ("tau",) if entry["order"] == 1 else ("omega_n", "zeta")
    if estimate == "refined":
        source = entry.get("refined") or {}
        values = {k: _finite(source.get(k)) for k in keys}
    else:
        source = entry if estimate == "grid" else (entry.get("least_squares") or {})
        values = {k: _finite(source.get(f"{k}_hat")) for k in keys}
    missing = [k for k, v in values.items() if v is None]
    if missing:
        why = (entry.get("least_squares") or {}).get("warning", "")
        raise ValueError(
            f"dynamics.{name} has no {estimate} estimate of {', '.join(missing)}"
            + (f" ({why})" if estimate == "least_squares" and why else "")
        )
    return values


def transfer_function(
    summary: Mapping[str, Any], state: str | None = None, *, estimate: str = "refined"
) -> Any:
    """One learned state's model as a ``TransferFunction``, read from a run's summary.

    Parameters
    ----------
    summary : dict
        A run's ``summary.json`` (as loaded), or its ``"dynamics"`` entry (what
        ``SDQL.dynamics_results()`` returns).
    state : str, optional
        The learned state (``heading``, ``speed``); may be left out when the run learned
        one.
    estimate : {"refined", "grid", "least_squares"}
        Which of the summary's estimates to use (see :data:`STATE_ESTIMATES`).

    Returns
    -------
    control.TransferFunction
        :func:`first_order` of τ (order 1) or :func:`second_order` of (ω_n, ζ) (order 2),
        both with unit DC gain from the command to the state.

    Raises
    ------
    ValueError
        If the summary has no such state, several and ``state`` is left out, or the
        estimate is missing or not finite (a least-squares fit that failed).
    ImportError
        If python-control (the ``sysid`` extra) is not installed.

    Examples
    --------
    >>> import json  # doctest: +SKIP
    >>> summary = json.load(open("runs/robot-sodl-6-0.8-seed0/summary.json"))  # doctest: +SKIP
    >>> transfer_function(summary, "heading").poles()  # doctest: +SKIP
    """
    dynamics = _dynamics(summary)
    names = [k for k, v in dynamics.items() if _is_state(v)]
    if state is None:
        if len(names) != 1:
            raise ValueError(
                f"name the state: this run learned {', '.join(names) or 'no state'}"
                if names
                else "this run learned no first- or second-order state"
            )
        state = names[0]
    if state not in names:
        raise ValueError(
            f"dynamics has no learned state {state!r}; it has {', '.join(names) or 'none'}"
        )
    entry = dynamics[state]
    values = _state_values(entry, estimate, state)
    if entry["order"] == 1:
        return first_order(values["tau"], state=state)
    return second_order(values["omega_n"], values["zeta"], state=state)


def transfer_functions(summary: Mapping[str, Any], *, estimate: str = "refined") -> dict[str, Any]:
    """Every learned state's model, ``{state name: TransferFunction}``.

    Parameters
    ----------
    summary : dict
        A run's ``summary.json`` or its ``"dynamics"`` entry.
    estimate : {"refined", "grid", "least_squares"}
        Which estimate to use (see :func:`transfer_function`).

    Returns
    -------
    dict of str to control.TransferFunction
        One entry per learned state, empty when the run learned only modes.
    """
    dynamics = _dynamics(summary)
    return {
        name: transfer_function(dynamics, name, estimate=estimate)
        for name, entry in dynamics.items()
        if _is_state(entry)
    }


# ------------------------------------------------------------------ modes
def _mode_values(mode: Mapping[str, Any], estimate: str, index: int) -> dict[str, Any]:
    """A mode of ``summary["dynamics"]["modes"]`` (or of ``fit_modes``) under ``estimate``."""
    _validate.one_of("estimate", estimate, MODE_ESTIMATES)
    kind = mode.get("kind")
    if kind not in ("real", "oscillatory"):
        raise ValueError(f"modes[{index}] must have kind 'real' or 'oscillatory', got {kind!r}")
    if estimate == "grid":
        source: Any = mode
    elif estimate == "refined":
        # A mode of fit_modes is its own refined value; one of a summary holds it apart.
        source = mode.get("refined", mode)
    else:
        source = mode.get(estimate)
    if not isinstance(source, Mapping):
        raise ValueError(f"modes[{index}] has no {estimate} estimate (none of its kind found)")
    keys = ("tau",) if kind == "real" else ("omega_n", "zeta")
    values = {k: _finite(source.get(k)) for k in keys}
    bad = [k for k, v in values.items() if v is None]
    if bad:
        raise ValueError(f"modes[{index}] has no finite {estimate} {', '.join(bad)}")
    if kind == "real":
        if values["tau"] == 0.0:
            raise ValueError(f"modes[{index}].tau must not be 0")
        return {"kind": kind, "tau": values["tau"]}
    # A baseline's mode may be unstable (ζ < 0): its poles are still what it found.
    return {
        "kind": kind,
        "omega_n": _validate.positive(f"modes[{index}].omega_n", values["omega_n"]),
        "zeta": values["zeta"],
    }


def _modes(modes: Sequence[Mapping[str, Any]], estimate: str) -> list[dict[str, Any]]:
    if isinstance(modes, Mapping) or not isinstance(modes, Sequence):
        raise ValueError(f"modes must be a list of modes, got {type(modes).__name__}")
    if not modes:
        raise ValueError("no modes were learned (see summary['dynamics']['modes_data']['note'])")
    return [_mode_values(m, estimate, i) for i, m in enumerate(modes)]


def _pole_groups(mode: Mapping[str, Any]) -> list[complex]:
    """A mode's poles in 1/s: −1/τ, or −ζω_n + iω_n√(1−ζ²) (upper one only) for ζ < 1,
    or two real poles −ζω_n ± ω_n√(ζ²−1) for ζ >= 1."""
    if mode["kind"] == "real":
        return [complex(-1.0 / mode["tau"])]
    omega, zeta = mode["omega_n"], mode["zeta"]
    if abs(zeta) < 1.0:
        return [complex(-zeta * omega, omega * math.sqrt(1.0 - zeta * zeta))]
    root = omega * math.sqrt(zeta * zeta - 1.0)
    return [complex(-zeta * omega + root), complex(-zeta * omega - root)]


def mode_poles(modes: Sequence[Mapping[str, Any]], *, estimate: str = "refined") -> np.ndarray:
    """The continuous-time poles of ``modes``, in 1/s, in their order.

    A real mode has one pole, −1/τ; an oscillatory one the roots of
    s² + 2ζω_n s + ω_n², the upper of a conjugate pair first.

    Parameters
    ----------
    modes : list of dict
        ``summary["dynamics"]["modes"]``, or the refined list of
        :func:`sdql.learn.dynamics.modes.fit_modes`.
    estimate : {"refined", "grid", "era", "n4sid"}
        Which estimate of each mode (see :data:`MODE_ESTIMATES`; a mode of ``fit_modes``
        is its own ``refined`` and ``grid`` value).

    Returns
    -------
    numpy.ndarray of complex
        One entry per pole, as many as the modes' order.
    """
    out: list[complex] = []
    for mode in _modes(modes, estimate):
        for pole in _pole_groups(mode):
            out.extend([pole, pole.conjugate()] if pole.imag != 0.0 else [pole])
    return np.array(out, dtype=complex)


def _unit_blocks(modes: list[dict[str, Any]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A, B (one input) and C (one output per mode) of the normalized modal realisation."""
    order = sum(1 if m["kind"] == "real" else 2 for m in modes)
    a, b, c = np.zeros((order, order)), np.zeros((order, 1)), np.zeros((len(modes), order))
    i = 0
    for row, mode in enumerate(modes):
        if mode["kind"] == "real":
            a[i, i] = -1.0 / mode["tau"]
            b[i, 0] = 1.0 / mode["tau"]
            c[row, i] = 1.0
            i += 1
            continue
        omega, zeta = mode["omega_n"], mode["zeta"]
        square = omega * omega
        if abs(zeta) < 1.0:
            # [[σ, ω_d], [−ω_d, σ]], B = [0, ω_n²/ω_d], C = [1, 0] give
            # C (sI − A)⁻¹ B = ω_d (ω_n²/ω_d) / ((s − σ)² + ω_d²) = ω_n²/(s² + 2ζω_n s + ω_n²).
            sigma, damped = -zeta * omega, omega * math.sqrt(1.0 - zeta * zeta)
            a[i : i + 2, i : i + 2] = [[sigma, damped], [-damped, sigma]]
            b[i + 1, 0] = square / damped
        else:
            # Two real poles: the companion block, which has the same transfer function.
            a[i : i + 2, i : i + 2] = [[0.0, 1.0], [-square, -2.0 * zeta * omega]]
            b[i + 1, 0] = square
        c[row, i] = 1.0
        i += 2
    return a, b, c


def input_weights(
    episodes: Sequence[tuple[np.ndarray, np.ndarray]],
    modes: Sequence[Mapping[str, Any]],
    sample_time: float,
    *,
    estimate: str = "refined",
) -> np.ndarray:
    """The input weights b that fit the recorded samples best for the given modes.

    The modes fix the sampled plant's characteristic polynomial
    p(z) = z^r + a_1 z^{r−1} + … + a_r (:mod:`sdql.learn.dynamics.modes`), and every state
    then obeys

    .. math:: x_j[k] + a_1 x_j[k-1] + … + a_r x_j[k-r] = \\sum_{l=1}^{r} b_{j,l}^T u[k-l]

    with p(z) = Π (z − e^{λT}) over the modes' poles λ. The weights b are fitted per
    state by linear least squares on every window of r + 1 samples of the recorded
    episodes, as :func:`sdql.learn.dynamics.modes.implied_response` fits them.

    Parameters
    ----------
    episodes : list of (x, u)
        Recorded episodes, x of shape (L + 1, n) and u of shape (L, m), at one sample
        time (:func:`sdql.learn.dynamics.modes.episodes_of`).
    modes : list of dict
        The modes (see :func:`mode_poles`).
    sample_time : float
        The held sample T in s of the episodes.
    estimate : {"refined", "grid", "era", "n4sid"}
        Which estimate of each mode.

    Returns
    -------
    numpy.ndarray, shape (n, r, m)
        ``b[j, l − 1]`` weighs ``u[k − l]`` in state j's equation.

    Raises
    ------
    ValueError
        If no episode is as long as the modes' order r.
    """
    sample_time = _validate.positive("sample_time", sample_time)
    poly = np.real(np.poly(np.exp(mode_poles(modes, estimate=estimate) * sample_time)))
    order = poly.size - 1
    usable = [(x, u) for x, u in episodes if u.shape[0] >= order]
    if not usable:
        raise ValueError(f"input_weights needs an episode of at least {order} samples")
    phi = np.concatenate(
        [np.hstack([u[order - 1 - i : len(u) - i] for i in range(order)]) for _, u in usable]
    )
    n = usable[0][0].shape[1]
    out = np.zeros((n, order, usable[0][1].shape[1]))
    for j in range(n):
        lhs = np.concatenate(
            [
                sum(poly[i] * x[order - i : len(u) + 1 - i, j] for i in range(order + 1))
                for x, u in usable
            ]
        )
        weights, *_ = np.linalg.lstsq(phi, lhs, rcond=None)
        out[j] = weights.reshape(order, -1)
    return out


def _fitted_blocks(
    poles: list[complex], weights: np.ndarray, sample_time: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A, B, C of the modal realisation whose zero-order-hold sampling is the fitted
    recurrence N(z)/p(z), N(z) = Σ_l b_l z^{r−l} (see :func:`modes_state_space`)."""
    continuous = [q for p in poles for q in ([p, p.conjugate()] if p.imag != 0.0 else [p])]
    discrete = np.exp(np.array(continuous) * sample_time)
    n, order, m = weights.shape
    scale = max(float(np.max(np.abs(discrete))), 1.0)
    a, b, c = np.zeros((order, order)), np.zeros((order, m)), np.zeros((n, order))
    i = 0
    for pole in poles:
        z = complex(np.exp(pole * sample_time))
        others = np.delete(discrete, i)
        gaps = z - others
        if np.any(np.abs(gaps) <= _REPEATED * scale):
            raise ValueError(
                f"the modes have a repeated pole at {pole:.6g} 1/s: no modal realisation "
                "with one state per pole fits their input weights"
            )
        # Residue of N(z)/p(z) at z (n × m), its best rank-one part γ βᵀ (exact for m = 1).
        residue = np.array(
            [[np.polyval(weights[j, :, k], z) for k in range(m)] for j in range(n)]
        ) / np.prod(gaps)
        left, values, right = np.linalg.svd(residue, full_matrices=False)
        gamma = left[:, 0] * math.sqrt(values[0])
        beta = math.sqrt(values[0]) * right[0, :]
        # Zero-order hold of ẋ = λ x + β_c u over T: β_d = (e^{λT} − 1)/λ β_c.
        beta = beta * pole / (z - 1.0)
        if pole.imag == 0.0:
            a[i, i] = pole.real
            b[i] = beta.real
            c[:, i] = gamma.real
            i += 1
        else:
            # x = x_r − i x_i in real coordinates: A = [[σ, ω], [−ω, σ]].
            sigma, omega = pole.real, pole.imag
            a[i : i + 2, i : i + 2] = [[sigma, omega], [-omega, sigma]]
            b[i], b[i + 1] = beta.real, -beta.imag
            c[:, i], c[:, i + 1] = 2.0 * gamma.real, 2.0 * gamma.imag
            i += 2
    return a, b, c


def modes_state_space(
    modes: Sequence[Mapping[str, Any]],
    *,
    estimate: str = "refined",
    episodes: Sequence[tuple[np.ndarray, np.ndarray]] | None = None,
    sample_time: float | None = None,
    state_names: Sequence[str] | None = None,
    input_names: Sequence[str] | None = None,
) -> Any:
    """Learned modes as a real modal (block-diagonal) ``StateSpace``.

    A is block-diagonal, one block per mode, fastest first as listed: −1/τ for a real
    mode, and for an oscillatory one with ζ < 1

    .. math:: \\begin{bmatrix} \\sigma & \\omega_d \\\\ -\\omega_d & \\sigma \\end{bmatrix},
              \\quad \\sigma = -\\zeta \\omega_n, \\; \\omega_d = \\omega_n \\sqrt{1 - \\zeta^2}

    (for ζ >= 1, two real poles: a companion block without episodes, two 1 × 1 blocks
    with them), so the eigenvalues of A are exactly the modes' poles
    (:func:`mode_poles`). B and C depend on what is known besides the modes:

    * **modes only** (a summary holds no input weights): one input ``u`` and one output
      per mode (``mode0``, ``mode1``, …), the first modal coordinate of its block, scaled
      so that output i's transfer from u is mode i's unit-DC-gain model, 1/(τs + 1) or
      ω_n²/(s² + 2ζω_n s + ω_n²). The system is then the modes side by side; it says
      nothing about how the plant's inputs excite them.
    * **with** ``episodes`` **and** ``sample_time`` (the samples the modes were fitted
      on): B and C come from the input weights that fit them
      (:func:`input_weights`). The outputs are the plant's recorded states (in their
      units) and the inputs its controls; the sampled recurrence N(z)/p(z) is split
      into partial fractions, each pole's residue (n × m) taken as γ βᵀ (its best
      rank-one part: exact for one control, and for several as good as the fitted
      residues are rank one, as a plant's with distinct poles are), γ as that pole's
      column of C, and β mapped back through the zero-order hold into B. Sampled with a
      hold at T, the system then reproduces
      :func:`sdql.learn.dynamics.modes.implied_response` (one control).

    D is zero in both.

    Parameters
    ----------
    modes : list of dict
        ``summary["dynamics"]["modes"]`` or the refined list of
        :func:`sdql.learn.dynamics.modes.fit_modes`.
    estimate : {"refined", "grid", "era", "n4sid"}
        Which estimate of each mode (see :data:`MODE_ESTIMATES`).
    episodes : list of (x, u), optional
        Recorded episodes (:func:`sdql.learn.dynamics.modes.episodes_of`).
    sample_time : float, optional
        Their sample time T in s; needed with ``episodes``.
    state_names, input_names : list of str, optional
        With ``episodes``: names of the recorded states (the outputs) and of the
        controls (the inputs); ``x0, x1, …`` and ``u0, u1, …`` by default.

    Returns
    -------
    control.StateSpace
        Continuous time, states named ``mode{i}`` (real) or ``mode{i}.a``, ``mode{i}.b``.

    Raises
    ------
    ValueError
        If there are no modes, an estimate is missing, ``episodes`` come without
        ``sample_time``, or (with episodes) two poles repeat.
    ImportError
        If python-control (the ``sysid`` extra) is not installed.
    """
    control = require_control()
    chosen = _modes(modes, estimate)
    states: list[str] = []
    for i, mode in enumerate(chosen):
        states += [f"mode{i}"] if mode["kind"] == "real" else [f"mode{i}.a", f"mode{i}.b"]
    if episodes is None:
        a, b, c = _unit_blocks(chosen)
        inputs, outputs = ["u"], [f"mode{i}" for i in range(len(chosen))]
    else:
        if sample_time is None:
            raise ValueError("modes_state_space needs the sample_time of the episodes")
        weights = input_weights(episodes, chosen, sample_time, estimate="refined")
        poles = [p for mode in chosen for p in _pole_groups(mode)]
        a, b, c = _fitted_blocks(poles, weights, float(sample_time))
        n, m = c.shape[0], b.shape[1]
        outputs = list(state_names) if state_names is not None else [f"x{j}" for j in range(n)]
        inputs = list(input_names) if input_names is not None else [f"u{k}" for k in range(m)]
        if len(outputs) != n or len(inputs) != m:
            raise ValueError(
                f"state_names and input_names must name {n} states and {m} controls, "
                f"got {len(outputs)} and {len(inputs)}"
            )
    d = np.zeros((c.shape[0], b.shape[1]))
    return control.ss(a, b, c, d, states=states, inputs=inputs, outputs=outputs, name="modes")


def state_space(summary: Mapping[str, Any], *, estimate: str = "refined") -> Any:
    """A run's learned modes as a ``StateSpace``, read from its summary.

    A summary holds the modes but not the input weights, so this is the modes-only
    realisation of :func:`modes_state_space` (one input, one unit-DC-gain output per
    mode). For B and C from the recorded samples, call
    :meth:`sdql.learn.dynamics.DynamicsResults.to_state_space` on the learner's
    ``dynamics_results()``, or :func:`modes_state_space` with the episodes.

    Parameters
    ----------
    summary : dict
        A run's ``summary.json`` or its ``"dynamics"`` entry.
    estimate : {"refined", "grid", "era", "n4sid"}
        Which estimate of each mode.

    Returns
    -------
    control.StateSpace
        Its eigenvalues are the learned modes' poles.

    Raises
    ------
    ValueError
        If the run learned no modes.
    """
    dynamics = _dynamics(summary)
    if "modes" not in dynamics:
        raise ValueError("this run learned no modes (dynamics.modes = 0)")
    return modes_state_space(dynamics["modes"], estimate=estimate)
