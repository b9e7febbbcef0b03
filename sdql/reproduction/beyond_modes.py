"""Beyond the dissertation: the modes of coupled linear plants (issue 24).

Four parts, each from runs this section plans (at its own small settings, stated in
the report, so the section costs a few minutes of CPU):

* **aircraft**: ``aircraft-pitch`` (Boeing 747) on every seed of the reproduction; per
  mode and seed, the truth (eigenvalues of A), sdql's grid and refined estimates, ERA and
  N4SID on the same transitions; and the θ step response the learned modes imply
  against the plant's own;
* **higher order**: ``linear-heading-lag`` over the actuator lag τ_a; one learned mode,
  scored on the heading alone and on every state, against the dominant pair and
  ``control.balred``; the heading's time into its goal band, predicted and true;
* **noise**: the same plant at τ_a = 0.1 s, both modes learned under measurement noise;
* **disturbance**: the largest workable T of ``linear-two-modes`` (``sdql range``'s
  confidence criterion) against the level of a white process disturbance.

Every sentence the report prints is computed here from the numbers it quotes.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from sdql import _io
from sdql.experiments import config as cfg
from sdql.experiments.sweep import RunSpec, plan
from sdql.reproduction.section import Collecting, Planning, seed_grid, summary_of

MODES = "modes"
AIRCRAFT, HEADING, COUPLED = "aircraft-pitch", "linear-heading-lag", "linear-two-modes"
#: Training episodes of every mode run: the modes use the first ``dynamics.record``
#: samples, which these episodes more than fill; the policy's success is reported too.
EPISODES = 300
#: Samples the modes and both baselines use (nfoursid's memory grows as its square).
RECORD = 4000
#: Seeds of the higher-order, noise and disturbance parts (the aircraft uses them all).
SUB_SEEDS = 3
#: The issue's bar on the aircraft: both modes within target on at least 4 of 5 seeds.
AIRCRAFT_SHARE = (4, 5)
#: Horizon (s) of the time into the goal band (:func:`band_times`).
BAND_HORIZON = 10.0
#: Actuator lags τ_a (s) of the higher-order sweep; the dominant pair is (6, 0.8).
LAGS = (0.01, 0.02, 0.05, 0.1, 0.2, 0.4)
#: Extra input lags of the one mode scored on ψ. Each lets one more sample of the fast
#: pole's response pass into the input weights instead of biasing the pair; 0 is the
#: plain recurrence of order 2 (the module docstring of sdql.learn.dynamics.modes).
OUTPUT_EXTRA_LAGS = (0, 2, 5)
#: The one-mode descriptions of the higher-order part: (key, table column, sentence subject).
MODELS = (
    *(
        (
            f"psi+{k}",
            f"one mode on ψ, +{k} input lags",
            f"One mode scored on ψ with {k} extra input lags",
        )
        for k in OUTPUT_EXTRA_LAGS
    ),
    ("all", "one mode on all states", "One mode scored on every state"),
    ("balred", "balred (order 2)", "balred's order-2 model"),
)
#: τ_a of the noise part (the shipped config's), and the measurement σ (its 0 is the sweep's run).
NOISE_LAG = 0.1
NOISE = (1e-4, 1e-3, 1e-2, 1e-1)
#: σ of the white force disturbance (N) and the candidates of the range studies.
DISTURBANCE = (0.0, 1.0, 2.0, 3.0)
DISTURBANCE_TIMES = (0.05, 0.1, 0.2, 0.3, 0.4, 0.6)
#: The issue's targets on the aircraft: fast pair (relative ω_n, relative ζ), slow pair
#: (relative ω_n, absolute ζ); and what makes a second-order description adequate.
FAST_TARGET = (0.05, 0.10)
SLOW_TARGET = (0.10, 0.02)
ADEQUATE = (0.10, 0.1)
METHODS = ("sdql", "era", "n4sid")


# ------------------------------------------------------------------ plants
def heading_matrices(lag: float) -> tuple[list[list[float]], list[list[float]]]:
    """A and B of ``linear-heading-lag`` with the actuator lag ``lag`` (s)."""
    omega, zeta = 6.0, 0.8
    a = [[0.0, 1.0, 0.0], [-(omega**2), -2 * zeta * omega, omega**2], [0.0, 0.0, -1.0 / lag]]
    return a, [[0.0], [0.0], [1.0 / lag]]


def truth_of(config: dict[str, Any]) -> list[dict[str, Any]]:
    """The plant's modes, fastest first, from the eigenvalues of its A."""
    from sdql.learn.dynamics.modes import modes_of_eigenvalues

    return modes_of_eigenvalues(np.linalg.eigvals(np.array(config["system"]["A"])))


def meets(mode: dict[str, Any] | None, truth: dict[str, Any], fast: bool) -> bool:
    """Whether an estimate meets the issue's aircraft target for that pair."""
    if mode is None or mode["kind"] != "oscillatory" or truth["kind"] != "oscillatory":
        return False
    omega = abs(mode["omega_n"] / truth["omega_n"] - 1)
    if fast:
        return omega < FAST_TARGET[0] and abs(mode["zeta"] / truth["zeta"] - 1) < FAST_TARGET[1]
    return omega < SLOW_TARGET[0] and abs(mode["zeta"] - truth["zeta"]) < SLOW_TARGET[1]


def errors(mode: dict[str, Any] | None, truth: dict[str, Any]) -> dict[str, float] | None:
    """Relative τ or ω_n error and absolute ζ error of an estimate (None: wrong kind)."""
    if mode is None or mode["kind"] != truth["kind"]:
        return None
    if truth["kind"] == "real":
        return {"tau": abs(mode["tau"] / truth["tau"] - 1)}
    return {
        "omega_n": abs(mode["omega_n"] / truth["omega_n"] - 1),
        "zeta": abs(mode["zeta"] - truth["zeta"]),
    }


def recorded_episodes(spec: RunSpec) -> tuple[list[Any], float]:
    """The episodes a finished mode run recorded (its checkpoint's channels)."""
    from sdql.learn.dynamics.modes import episodes_of

    system = spec.config["system"]
    n, m = len(system["A"]), len(system["B"][0])
    first = len(spec.config["dynamics"].get("states") or [])
    with np.load(spec.folder / "checkpoint.npz") as data:
        transitions, counts = data["transitions"][first:], data["n_transitions"][first:]
    return episodes_of(transitions, counts, n, m)


def sampled(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The exact zero-order-hold sampling of ẋ = A x + B u over ``dt``."""
    from scipy.linalg import expm

    n, m = b.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = a * dt, b * dt
    whole = expm(block)
    return whole[:n, :n], whole[:n, n:]


def step_samples(a: Any, b: Any, output: np.ndarray, step: float, dt: float, steps: int) -> Any:
    """``output @ x`` from rest under a held step ``step`` on the first input."""
    ad, bd = sampled(np.asarray(a, float), np.asarray(b, float), dt)
    x = np.zeros(ad.shape[0])
    u = np.zeros(bd.shape[1])
    u[0] = step
    out = [float(output @ x)]
    for _ in range(steps):
        x = ad @ x + bd @ u
        out.append(float(output @ x))
    return np.array(out)


# ------------------------------------------------------------------ plan
def plan_modes(planning: Planning) -> list[RunSpec]:
    """Every run of the four parts (the module docstring), at this section's settings
    whatever ``--quick`` says: they are small already."""
    if MODES not in planning.experiments:
        return []
    root = planning.out / "runs" / MODES
    base = [f"learning.episodes={EPISODES}", f"dynamics.record={RECORD}"]
    sub = [("run.seed", list(range(min(SUB_SEEDS, planning.seeds))))]
    specs = _plan(AIRCRAFT, [seed_grid(planning.seeds)], base, planning, "aircraft/", "aircraft")
    for lag in LAGS:
        a, b = heading_matrices(lag)
        overrides = [*base, f"system.A={a}", f"system.B={b}", "dynamics.modes=2"]
        specs += _plan(HEADING, sub, overrides, planning, f"heading/{lag:g}/", "heading", lag=lag)
    a, b = heading_matrices(NOISE_LAG)
    for sigma in NOISE:
        overrides = [*base, f"system.A={a}", f"system.B={b}", f"dynamics.noise={sigma}"]
        overrides.append("dynamics.modes=2")
        specs += _plan(HEADING, sub, overrides, planning, f"noise/{sigma:g}/", "noise", sigma=sigma)
    # The range studies learn no modes: the same plant without its [dynamics] table.
    source = root / f"{COUPLED}-without-dynamics.toml"
    _write_without_dynamics(COUPLED, source)
    times = [("sdql.sample_times", [[t] for t in DISTURBANCE_TIMES])]
    for sigma in DISTURBANCE:
        overrides = ["sdql.selection=value"]
        if sigma:
            overrides += ["system.disturbance=white", f"system.disturbance_std={sigma}"]
        # Seeds as ``sdql range`` spawns them (its rows are labelled by seed index).
        specs += _plan(
            str(source), times, overrides, planning, f"disturbance/{sigma:g}/", "disturbance",
            seeds=min(SUB_SEEDS, planning.seeds), sigma=sigma,
        )  # fmt: skip
    return specs


def _plan(
    source: str,
    grid: Any,
    overrides: list[str],
    planning: Planning,
    prefix: str,
    part: str,
    seeds: int | None = None,
    **extra: Any,
) -> list[RunSpec]:
    return plan(
        source,
        grid,
        seeds,
        overrides,
        planning.out,
        f"runs/{MODES}/{prefix}",
        figures=False,
        extra={"experiment": MODES, "part": part, **extra},
    )


def _write_without_dynamics(name: str, path: Path) -> None:
    from sdql.experiments import toml_out

    config = cfg.load(name)
    config.pop("dynamics", None)
    text = toml_out.dumps(config)
    if not path.is_file() or path.read_text("utf-8") != text:
        path.parent.mkdir(parents=True, exist_ok=True)
        _io.atomic_write_text(path, text)


# ------------------------------------------------------------------ collect
def collect_modes(collecting: Collecting) -> dict[str, Any]:
    if not collecting.specs:
        return {}

    def part(name: str) -> list[RunSpec]:
        return [s for s in collecting.specs if s.extra["part"] == name]

    heading = [heading_row(s) for s in part("heading")]
    noise = [noise_row(s, s.extra["sigma"]) for s in part("noise")]
    noise += [noise_row(s, 0.0) for s in part("heading") if s.extra["lag"] == NOISE_LAG]
    return {
        MODES: {
            "settings": {
                "episodes": EPISODES,
                "record": RECORD,
                "seeds": collecting.seeds,
                "sub_seeds": min(SUB_SEEDS, collecting.seeds),
                "noise_lag": NOISE_LAG,
                # Training episodes each part's runs used (from their configs).
                "episodes_by_part": {
                    name: sorted({int(s.config["learning"]["episodes"]) for s in part(name)})
                    for name in ("aircraft", "heading", "noise", "disturbance")
                },
            },
            "aircraft": collect_aircraft(part("aircraft")),
            "heading": heading,
            "noise": sorted(noise, key=lambda r: (r["sigma"], r["seed"])),
            "disturbance": collect_disturbance(part("disturbance")),
        }
    }


def collect_aircraft(specs: list[RunSpec]) -> dict[str, Any]:
    seeds = []
    for spec in specs:
        summary = summary_of(spec)
        truth = truth_of(spec.config)
        rows = []
        for i, mode in enumerate(summary["dynamics"]["modes"]):
            t = truth[i] if i < len(truth) else None
            estimates = {
                "grid": {k: v for k, v in mode.items() if k not in ("refined", "era", "n4sid")},
                "sdql": {"kind": mode["kind"], **mode["refined"]},
                "era": mode["era"],
                "n4sid": mode["n4sid"],
            }
            met = {m: t is not None and meets(estimates[m], t, fast=i == 0) for m in METHODS}
            rows.append({"truth": t, **estimates, "meets": met})
        seeds.append(
            {
                "seed": spec.labels["run.seed"],
                "modes": rows,
                "success": summary["evaluation"]["best"]["success_rate"],
                "episodes": summary["dynamics"]["modes_data"]["episodes"],
            }
        )
    return {"seeds": seeds, "response": aircraft_response(specs[0], seeds[0]) if specs else None}


def aircraft_response(spec: RunSpec, seed: dict[str, Any]) -> dict[str, Any]:
    """θ after an elevator step, from rest: the plant's, and what sdql's refined and grid
    modes imply (input weights fitted to the run's recorded episodes)."""
    from sdql.learn.dynamics.modes import implied_response

    system, task = spec.config["system"], spec.config["task"]
    episodes, sample_time = recorded_episodes(spec)
    state = system["state_names"].index(task["output"])
    step = -0.02  # rad of elevator, trailing edge up: nose up
    steps = round(300.0 / sample_time)
    output = np.eye(len(system["A"]))[state]
    true = step_samples(system["A"], system["B"], output, step, sample_time, steps)
    inputs = np.full((steps, 1), step)
    implied = {
        name: _rounded(
            implied_response(episodes, [m[name] for m in seed["modes"]], sample_time, state, inputs)
        )
        for name in ("sdql", "grid")
    }
    return {
        "sample_time": sample_time,
        "step": step,
        "output": task["output"],
        "true": _rounded(true),
        **implied,
    }


def _rounded(values: np.ndarray) -> list[float]:
    """Samples to 9 significant digits (a figure's data in results.json, kept small)."""
    return [float(f"{v:.9g}") for v in values]


def heading_row(spec: RunSpec) -> dict[str, Any]:
    """One lag and seed of the higher-order sweep, from its run folder."""
    summary = summary_of(spec)
    episodes, sample_time = recorded_episodes(spec)
    return heading_result(
        spec.config,
        spec.extra["lag"],
        [{"kind": m["kind"], **m["refined"]} for m in summary["dynamics"]["modes"]],
        episodes,
        sample_time,
        spec.labels["run.seed"],
        summary["evaluation"]["best"]["success_rate"],
    )


def heading_result(
    config: dict[str, Any],
    lag: float,
    two: list[dict[str, Any]],
    episodes: list[Any],
    sample_time: float,
    seed: int,
    success: float,
) -> dict[str, Any]:
    """The higher-order comparison of one run of ``linear-heading-lag`` (actuator lag
    ``lag`` in s): ``two`` are the
    modes it learned (the plant's full order); one mode is learned here from its
    recorded ``episodes``, scored on ψ alone (with each of ``OUTPUT_EXTRA_LAGS``) and on
    every state."""
    from sdql.learn.dynamics.modes import fit_modes

    truth = truth_of(config)
    pair = next(t for t in truth if t["kind"] == "oscillatory")
    n = len(config["system"]["A"])
    estimates = {
        f"psi+{k}": fit_modes(episodes, sample_time, n, 1, 1, scored=[0], extra_lags=k)[1][0]
        for k in OUTPUT_EXTRA_LAGS
    }
    estimates["all"] = fit_modes(episodes, sample_time, n, 1, 1)[1][0]
    estimates["balred"] = balred_modes(config)[0]
    return {
        "lag": lag,
        "seed": seed,
        "ratio": (1.0 / lag) / (pair["zeta"] * pair["omega_n"]),
        "pair": pair,
        "truth": truth,
        **estimates,
        "two": two,
        "errors": {k: errors(v, pair) for k, v in estimates.items()},
        "band_time": band_times(config, {"pair": pair, **estimates}),
        "success": success,
    }


def balred_modes(config: dict[str, Any]) -> list[dict[str, Any]]:
    """The modes of python-control's balanced reduction to order 2 of the output."""
    from sdql.learn.dynamics.modes import modes_of_eigenvalues
    from sdql.systems.linear import require_control

    control = require_control()
    a, b = np.array(config["system"]["A"]), np.array(config["system"]["B"])
    output = np.eye(len(a))[[0]]
    reduced = control.balred(control.ss(a, b, output, np.zeros((1, b.shape[1]))), 2)
    return modes_of_eigenvalues(np.linalg.eigvals(np.asarray(reduced.A)))


def band_times(config: dict[str, Any], modes: dict[str, dict[str, Any]]) -> dict[str, float | None]:
    """Seconds until the output enters its goal band for good, after a step of the command
    to the target from rest: the true plant's, and each (unit-gain) mode's prediction
    (None: not within the :data:`BAND_HORIZON`)."""
    task = config["task"]
    target, tolerance, horizon, dt = task["target"], task["tolerance"], BAND_HORIZON, 1e-3
    steps = int(horizon / dt)
    times = {
        "plant": _entry_time(
            step_samples(
                config["system"]["A"],
                config["system"]["B"],
                np.eye(len(config["system"]["A"]))[0],
                target,
                dt,
                steps,
            ),
            target,
            tolerance,
            dt,
        )
    }
    for name, mode in modes.items():
        if mode["kind"] == "real":
            a, b = [[-1.0 / mode["tau"]]], [[1.0 / mode["tau"]]]
        else:
            w, z = mode["omega_n"], mode["zeta"]
            a, b = [[0.0, 1.0], [-w * w, -2 * z * w]], [[0.0], [w * w]]
        y = step_samples(a, b, np.eye(len(a))[0], target, dt, steps)
        times[name] = _entry_time(y, target, tolerance, dt)
    return times


def _entry_time(y: np.ndarray, target: float, tolerance: float, dt: float) -> float | None:
    outside = np.flatnonzero(np.abs(y - target) > tolerance)
    if outside.size == 0:
        return 0.0
    if outside[-1] == len(y) - 1:
        return None  # not settled within the horizon
    return float((outside[-1] + 1) * dt)


def noise_row(spec: RunSpec, sigma: float) -> dict[str, Any]:
    from sdql.learn.dynamics.modes import match_modes

    summary = summary_of(spec)
    truth = truth_of(spec.config)
    modes, data = summary["dynamics"]["modes"], summary["dynamics"]["modes_data"]
    found = {
        "sdql": [{"kind": m["kind"], **m["refined"]} for m in modes],
        "era": data["era"],
        "n4sid": data["n4sid"],
    }
    return {
        "sigma": sigma,
        "seed": spec.labels["run.seed"],
        "truth": truth,
        "errors": {
            method: [errors(m, t) for m, t in zip(match_modes(truth, f), truth, strict=True)]
            for method, f in found.items()
        },
    }


def collect_disturbance(specs: list[RunSpec]) -> list[dict[str, Any]]:
    """One range study (``sdql range``'s rows and criterion) per disturbance level."""
    from sdql.experiments import range_study as rs

    out = []
    for sigma in DISTURBANCE:
        level = [s for s in specs if s.extra["sigma"] == sigma]
        if not level:
            continue
        study = rs.RangeStudy(
            COUPLED,
            list(DISTURBANCE_TIMES),
            len({s.labels["seed"] for s in level}),
            rs.DEFAULT_TARGET,
            level[0].config["learning"]["episodes"],
            confidence=level[0].config["sdql"]["confidence"],
        )
        study.rows.extend(rs.row_of(s) for s in level)
        out.append({"sigma": sigma, **study.to_dict()})
    return out
