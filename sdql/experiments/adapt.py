"""A new query served from what a run learned: ``sdql adapt RUN --set task.goal=…``.

A run that learned its dynamics (FODL's τ, SODL's (ω_n, ζ), a linear plant's modes)
knows more than its one query: its model answers a new goal, new starts or a new target
with no real episode, by planning (:mod:`sdql.learn.planning`). A new query is the run's
config with the overrides given, learned at the run's chosen T by fixed-T Q-learning
(the dynamics learning and the choice of T are done). Its Q table starts from one of:

* ``"plan"``: a plan on the model, the plant with the run's learned dynamics
  (``model = "learned"``) or with its true ones (``"true"``, the ceiling): value
  iteration on the Q grid where a grid point is a state (the robots), else Q-learning
  from the run's table on ``model_episodes`` episodes of the model (the 747's pitch);
* ``"warm"``: the run's own Q table at its T (transfer as a warm start; on another
  grid each grid point takes the values of the run's nearest one);
* ``"scratch"``: zeros, as a new run would start.

``episodes`` real episodes of Q-learning then follow (0: zero-shot), and the greedy
policy is evaluated on the true plant. The same run, overrides and seed give the same
result.
"""

from __future__ import annotations

import copy
import dataclasses
import time
from pathlib import Path
from typing import Any

import numpy as np

from sdql import _io
from sdql.errors import ConfigError
from sdql.experiments import config as cfg
from sdql.experiments import toml_out
from sdql.experiments.runner import CHECKPOINT_FILE, CONFIG_FILE, check_out_dir, load_run
from sdql.learn import planning
from sdql.learn.sdql import SDQL
from sdql.systems.linear import LinearPlant
from sdql.tasks.shaping import form_code, shaping_code, shaping_factor

#: How a new query's Q table starts.
METHODS = ("plan", "warm", "scratch")
#: Which plant ``"plan"`` plans on.
MODELS = ("learned", "true")
SUMMARY_FILE = "adapt.json"
#: Entries of a learned B this small against its largest are a zero the fit rounded.
STRUCTURAL_ZERO = 1e-9
#: Settings adapt sets itself (the run's T, the value rule, the real episodes, the seed).
FIXED_BY_ADAPT = ("sdql.sample_times", "sdql.selection", "learning.episodes", "run.seed")


def learned_plant(plant: Any, dynamics: Any) -> Any:
    """``plant`` with every parameter its run learned in place of the true one: the
    heading's τ_ψ (order 1) or (ω_n, ζ) (order 2), the speed's τ_V; a linear plant's
    A and B from its learned modes (:func:`modal_plant`); refined estimates."""
    if "modes" in dynamics:
        return modal_plant(plant, dynamics)
    changes: dict[str, float] = {}
    for name, entry in dynamics.items():
        if name == "modes" or not isinstance(entry, dict) or "refined" not in entry:
            continue
        refined = entry["refined"]
        if name == "heading" and entry["order"] == 1:
            changes["tau_heading"] = refined["tau"]
        elif name == "heading":
            changes["omega_heading"], changes["zeta_heading"] = (
                refined["omega_n"],
                refined["zeta"],
            )
        elif name == "speed" and entry["order"] == 1:
            changes["tau_speed"] = refined["tau"]
        else:
            raise ConfigError(f"adapt cannot plan on the learned dynamics of {name!r} yet")
    unknown = [k for k in changes if not hasattr(plant, k)]
    if unknown:
        raise ConfigError(f"the run's plant {type(plant).__name__} has no {', '.join(unknown)}")
    return dataclasses.replace(plant, **changes)


def modal_plant(plant: Any, dynamics: Any) -> Any:
    """The linear ``plant`` with A and B of its learned modes, in its own coordinates.

    The modal realisation (:meth:`~sdql.learn.dynamics.DynamicsResults.to_state_space`,
    B and C fitted on the recorded samples) has the modes' poles as eigenvalues and the
    plant's recorded states as outputs, x = C z; where the modes hold as many states as
    the plant (C square and invertible), the plant's coordinates give A = C A_z C⁻¹ and
    B = C B_z."""
    if not isinstance(plant, LinearPlant) or plant.C:
        raise ConfigError(
            "adapt plans on learned modes only for a linear plant that observes its states"
        )
    if getattr(dynamics, "episodes", None) is None:
        raise ConfigError("the run's checkpoint keeps no recorded samples: its modes give no B")
    space = dynamics.to_state_space()
    c = np.asarray(space.C, dtype=float)
    n, m = len(plant.state_names), len(plant.input_names)
    if c.shape != (n, n) or np.asarray(space.B).shape[1] != m:
        raise ConfigError(
            f"the run's modes hold {c.shape[1]} states of its plant's {n} (and "
            f"{np.asarray(space.B).shape[1]} of its {m} inputs): no model in the plant's "
            "coordinates; learn dynamics.modes covering every state"
        )
    a = c @ np.asarray(space.A, dtype=float) @ np.linalg.inv(c)
    b = c @ np.asarray(space.B, dtype=float)
    # A structural zero of B (θ̇ = q: the elevator does not move θ directly) comes out of
    # the fit as rounding (8e-11 of 17.9 on the aircraft); a task's rate rule needs it 0.
    b[np.abs(b) <= STRUCTURAL_ZERO * np.max(np.abs(b))] = 0.0
    return dataclasses.replace(plant, A=_rows(a), B=_rows(b))


def _rows(matrix: np.ndarray) -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(float(v) for v in row) for row in matrix)


def query_config(run_config: dict[str, Any], run_dir: Path, overrides: list[str],
                 sample_time: float, episodes: int, seed: int) -> dict[str, Any]:  # fmt: skip
    """The new query's config: the run's with ``overrides``, fixed-T Q-learning at the
    run's T, no dynamics learning."""
    sets = [
        *overrides,
        f"sdql.sample_times=[{sample_time!r}]",
        "sdql.selection=value",
        f"run.seed={seed}",
        # learning.episodes must be >= 1; a zero-shot query keeps the run's (adapt.json
        # says how many real episodes ran)
        *([f"learning.episodes={episodes}"] if episodes else []),
    ]
    config = cfg.load(str(run_dir / CONFIG_FILE), sets)
    config = copy.deepcopy(config)
    config.pop("dynamics", None)
    config["name"] = f"{run_config['name']}-adapted"
    return config


def adapt(
    run_dir: str | Path,
    overrides: list[str] | None = None,
    method: str = "plan",
    model: str = "learned",
    episodes: int = 0,
    seed: int = 0,
    evaluation_episodes: int | None = None,
    model_plant: Any = None,
    evaluate: bool = True,
    model_episodes: int | None = None,
    starts_per_cell: int = planning.SAMPLES_PER_CELL,
) -> tuple[SDQL, dict[str, Any], dict[str, Any]]:
    """Serve a new query from run ``run_dir`` (see the module docstring): the learner of
    the new query, its config and what it measured (``adapt.json``).

    ``model_episodes``: where a grid point is not a state, the episodes of the model the
    plan runs (default: as many as the run learned on the plant). ``starts_per_cell``:
    where it is, the states of a cell each (cell, action) transition of value iteration
    starts from (more see more of a cell's edge, an obstacle's, at a cost linear in them).

    ``model_plant`` plans on that plant instead (``model = "given"``: the supervisor's
    model of an agent, its learned dynamics over all its runs); without ``evaluate``
    nothing is evaluated (``zero_shot`` and ``final`` are None)."""
    if method not in METHODS:
        raise ConfigError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    if model not in MODELS:
        raise ConfigError(f"model must be one of {', '.join(MODELS)}, got {model!r}")
    _whole("episodes", episodes, 0)
    if model_episodes is not None:
        _whole("model_episodes", model_episodes, 1)
    _whole("starts_per_cell", starts_per_cell, 1)
    for item in overrides or []:
        key = item.split("=", 1)[0].strip()
        if key in FIXED_BY_ADAPT or key.startswith("dynamics"):
            raise ConfigError(
                f"--set {key}: adapt serves the new query at the run's T with fixed-T "
                "Q-learning and no dynamics learning; give the query (task.*, learning.grid, "
                "...), the real episodes with --episodes and the seed with --seed"
            )
    run_dir = Path(run_dir)
    run, run_config = load_run(run_dir)
    if not isinstance(run, SDQL):
        raise ConfigError(f"{run_dir} is not a run of a built-in plant; adapt plans on one")
    if model_plant is not None:
        model = "given"
    elif method == "plan" and model == "learned" and run.dynamics is None:
        raise ConfigError(
            f"{run_dir} learned no dynamics (its config has no [dynamics] section); "
            "plan on them needs a run with FODL or SODL, or use --model true"
        )
    sample_time = run.best_sample_time_
    config = query_config(run_config, run_dir, overrides or [], sample_time, episodes, seed)
    learner = cfg.build_learner(config)
    began = time.perf_counter()
    start: dict[str, Any] = {"method": method, "run": str(run_dir), "sample_time": sample_time}
    if method == "plan":
        if model == "given":
            plant = model_plant
        elif model == "learned":
            plant = learned_plant(learner.plant, run.dynamics_results())
        else:
            plant = learner.plant
        runs_own = int(run_config["learning"]["episodes"])
        start["model"] = model
        start.update(
            _plan(learner, plant, run, sample_time, model_episodes or runs_own, starts_per_cell)
        )
    elif method == "warm":
        learner.q_table_[0] = _run_table(run, learner, sample_time)
    start["seconds"] = time.perf_counter() - began
    n = evaluation_episodes or int(config["evaluation"]["episodes"])
    zero = learner.evaluate(n).to_dict() if evaluate else None
    if episodes:
        learner.learn(episodes)
    final = learner.evaluate(n).to_dict() if evaluate and episodes else zero
    report = {
        "start": start,
        "overrides": list(overrides or []),
        "seed": seed,
        "real_episodes": learner.episodes_,
        "zero_shot": zero,
        "final": final,
    }
    return learner, config, report


def _plan(learner: SDQL, plant: Any, run: SDQL, sample_time: float, model_episodes: int,
          starts_per_cell: int) -> dict[str, Any]:  # fmt: skip
    """Start ``learner``'s table by a plan on ``plant``; what it did, for adapt.json."""
    done: dict[str, Any] = {
        "plant": {k: float(v) for k, v in dataclasses.asdict(plant).items()
                  if isinstance(v, int | float) and not isinstance(v, bool)},
    }  # fmt: skip
    if isinstance(plant, LinearPlant):
        done["plant"].update({"A": [list(r) for r in plant.A], "B": [list(r) for r in plant.B]})
    if planning.has_state_per_point(learner.task):
        factor = shaping_factor(shaping_code(learner.shaping), sample_time)
        transitions = planning.cell_transitions(
            plant, learner.task, learner.grid, sample_time, float(learner.gamma), factor,
            form_code(learner.shaping_form), float(learner.h), samples_per_cell=starts_per_cell,
        )  # fmt: skip
        learner.q_table_[0], done["sweeps"] = planning.value_iteration(transitions)
        done["mean_samples_per_transition"] = float(np.mean(transitions.samples))
        done["starts_per_cell"] = starts_per_cell
    else:
        # Dyna's planning updates go to the agent's own Q: the run's table is where they
        # start (the 747 trained to one attitude knows how to pitch).
        done["model_episodes"] = model_episodes
        learner.q_table_[0] = planning.model_episodes(
            learner, plant, model_episodes, _run_table(run, learner, sample_time)
        )
    return done


def _run_table(run: SDQL, learner: SDQL, sample_time: float) -> np.ndarray:
    """The run's Q table at ``sample_time`` on the new query's grid (each new grid point
    takes its nearest old one's values)."""
    q = run.q_table_[run.sample_time_index(sample_time)]
    if learner.grid != run.grid:
        q = q[[int(run.grid.lookup(point)[0]) for point in learner.grid.points()]]
    return q


def _whole(name: str, value: Any, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ConfigError(f"{name} must be a whole number >= {minimum}, got {value!r}")


def write(out: Path, learner: SDQL, config: dict[str, Any], report: dict[str, Any]) -> None:
    """The new query's folder: its config, checkpoint and ``adapt.json``."""
    _io.make_folder(out)
    _io.atomic_write_text(out / CONFIG_FILE, toml_out.dumps(config))
    learner.save(out / CHECKPOINT_FILE)
    _io.atomic_write_json(out / SUMMARY_FILE, report)


def answer_line(report: dict[str, Any]) -> str:
    """What ``sdql adapt`` prints."""
    start, zero, final = report["start"], report["zero_shot"], report["final"]
    how = {
        "plan": f"value iteration on the {start.get('model')} model "
        f"({start.get('sweeps')} sweeps, {start['seconds']:.1f} s)"
        if "model_episodes" not in start
        else f"{start['model_episodes']:,} episodes of Q-learning on the {start.get('model')} "
        f"model ({start['seconds']:.1f} s)",
        "warm": "the run's Q table at its T",
        "scratch": "zeros",
    }[start["method"]]
    text = (
        f"new query at T = {start['sample_time']:g} s from {how}: greedy success "
        f"{zero['success_rate']:.1%} with 0 real episodes"
    )
    if report["real_episodes"]:
        text += f", {final['success_rate']:.1%} after {report['real_episodes']:,} real episodes"
    return text


def run_cli(run_dir: str, overrides: list[str], method: str, model: str, episodes: int,
            seed: int, out: str | None, model_episodes: int | None = None,
            starts_per_cell: int = planning.SAMPLES_PER_CELL) -> str:  # fmt: skip
    """``sdql adapt``: adapt, write the folder, return the line to print."""
    target = Path(out) if out else Path(run_dir).with_name(Path(run_dir).name + "-adapted")
    check_out_dir(target, resume=False)
    learner, config, report = adapt(
        run_dir,
        overrides,
        method,
        model,
        episodes,
        seed,
        model_episodes=model_episodes,
        starts_per_cell=starts_per_cell,
    )
    write(target, learner, config, report)
    return f"{answer_line(report)}\nfolder: {target} ({CONFIG_FILE}, {CHECKPOINT_FILE}, {SUMMARY_FILE})"
