"""``sdql bench``: throughput of the compiled SDQL loop on the pendulum.

Baselines, each measured in the same run and reported as a ratio:

* ``ceiling_*``: Eq. 3.39 integrated by a scalar RK4 with no arrays and no learning
  (:mod:`sdql.bench.profile`), the fastest any loop could take its RK4 steps;
  ``train_to_ceiling`` is the training loop's RK4 steps per second (the best of three fresh
  learners, as the ceiling is the best of three runs) over it, and
  ``breakdown_ns`` times each part of one decision.
* ``rk4_only_*``: the loop's own array-based hold of T, with no learning.
* ``python_loop_*``: :class:`~sdql.learn.GymSDQL`, the same algorithm as a Python
  loop over the Gymnasium environment (which itself steps the compiled plant), on the
  same episodes; ``plain_python_*``: :mod:`sdql.bench.reference_loop`, the algorithm
  as plain Python with a Python RK4.
* ``gym_twins``: per shipped Gymnasium config with a compiled twin (CartPole-v1,
  MountainCar-v0, Acrobot-v1), episodes and environment steps per second of training
  through the Python path (GymSDQL on the installed environment) and through the twin
  (``system.compiled = true``), the same episodes and seed, and their ratio; see
  :func:`gym_twins`.
* ``compile_time_s``: fresh processes' compile times split by part (the layer bound to
  the plant and task, the shared loop's training and rollout entries): on an empty
  numba cache (``cold``), a new (plant, task) pair once the shared loop is cached
  (``new_pair``), and the first config again (``warm``); see :func:`compile_times`.

Nothing is asserted, because shared machines are noisy. Compilation is done by a
warm-up call and kept out of the timings.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from typing import Any

import numpy as np

from sdql.bench import profile
from sdql.integrate import DEFAULT_STEP, hold_for, work_array
from sdql.learn.records import PLANT_STEPS
from sdql.systems import CartPoleParams

#: The workload: the dissertation's pendulum SDQL (Table 3.3's config).
CONFIG = "pendulum-quadratic"


def _rk4_only(steps: int) -> float:
    """RK4 steps per second of the same plant and integrator, with no learning."""
    plant = CartPoleParams()
    state = np.array([0.0, 0.0, 0.1, 0.0])
    u = np.array([0.0])
    params = plant.as_array()
    work = work_array(4)
    hold = hold_for(plant)
    hold(state, u, params, 10 * DEFAULT_STEP, DEFAULT_STEP, work)
    began = time.perf_counter()
    hold(state, u, params, steps * DEFAULT_STEP, DEFAULT_STEP, work)
    return steps / (time.perf_counter() - began)


_COMPILE_CHILD = """
import json, time
began = time.perf_counter()
from sdql.experiments import config as cfg
from sdql.tasks import pair
imported = time.perf_counter()
learner = cfg.build_learner(cfg.load({config!r}))
pair.pair_addresses(learner.plant, learner.task, learner.hold)
bound = time.perf_counter()
learner.learn(0)
trained = time.perf_counter()
learner.evaluate(1)
done = time.perf_counter()
print(json.dumps({{"import_s": imported - began, "pair_s": bound - imported,
                   "shared_train_s": trained - bound, "shared_rollouts_s": done - trained,
                   "compile_time_s": learner.compile_time_s_, "process_s": done - began}}))
"""

#: The second (plant, task) pair of :func:`compile_times`: a plant and task the first
#: config does not use, so only its bound layer is new.
OTHER_CONFIG = "robot-sdql"


def compile_times(config: str = CONFIG, other: str = OTHER_CONFIG) -> dict[str, Any]:
    """Fresh processes' compile times by part, on one empty numba cache in turn.

    ``cold``: ``config`` on the empty cache; ``new_pair``: then ``other``, a new (plant,
    task) pair whose shared loop is cached; ``warm``: ``config`` again. Each part is a
    wall time in s: ``pair_s`` the layer bound to the plant and task (with the user's
    kernels), ``shared_train_s`` and ``shared_rollouts_s`` the loop every pair shares
    (training, then greedy rollouts), ``import_s`` importing sdql; ``process_s`` is the
    whole process to one rollout and ``compile_time_s`` the learner's own measure.
    """
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        for label, name in (("cold", config), ("new_pair", other), ("warm", config)):
            done = subprocess.run(
                [sys.executable, "-c", _COMPILE_CHILD.format(config=name)],
                env=env,
                capture_output=True,
                text=True,
                check=True,
            )
            out[label] = {"config": name, **json.loads(done.stdout.strip().splitlines()[-1])}
    return out


def run(quick: bool = False, progress: bool = True) -> dict[str, Any]:
    """Measure and return the benchmark figures (see the module docstring)."""
    import gymnasium as gym

    from sdql.experiments import config as cfg
    from sdql.learn.gym_loop import GymSDQL

    episodes = 1_000 if quick else 10_000
    python_episodes = 100 if quick else 300
    config = cfg.load(CONFIG)

    warm = cfg.build_learner(config)
    warm.learn(5)  # compiles the loop for this plant and task
    # The best of three fresh learners (the same episodes each), as the ceiling is the
    # best of three of its runs: one slow run on a shared machine is not the loop's speed.
    runs = []
    for _ in range(3):
        learner = cfg.build_learner(config)
        began = time.perf_counter()
        learner.learn(episodes)
        runs.append(time.perf_counter() - began)
    train_s = min(runs)

    rk4_steps = 2_000_000 if quick else 10_000_000
    rk4_only = _rk4_only(rk4_steps)
    ceiling = profile.ceiling(learner.plant.as_array(), rk4_steps)
    parts = profile.breakdown(learner, 100_000 if quick else 300_000)
    train_rate = learner.rk4_steps_ / train_s
    per_decision = 1e9 * train_s / learner.decisions_
    # What the loop spends beyond its measured parts: bookkeeping, episode starts, the
    # choice of T, and the parts' interplay (caches, branches) in the real loop.
    parts["rest"] = per_decision - sum(parts.values())

    def python_learner() -> GymSDQL:
        env = gym.make("sdql/CartPole-v0", params=learner.plant, task=learner.task, h=learner.h)
        return GymSDQL(env, **learner.shared_settings())  # the grid is a common setting

    python_learner().learn(2)  # compiles the shared update functions for Python calls
    python = python_learner()
    began = time.perf_counter()
    python.learn(python_episodes)
    python_s = time.perf_counter() - began
    python_decisions = python.decisions_
    # The same episodes, seed and hyper-parameters through the compiled loop; the best of
    # three fresh learners, so a one-off dispatch cost does not count against it.
    same_s = np.inf
    for _ in range(3):
        same = cfg.build_learner(config)
        began = time.perf_counter()
        same.learn(python_episodes)
        same_s = min(same_s, time.perf_counter() - began)
    compiled_rate = same.decisions_ / same_s
    from sdql.bench.reference_loop import pendulum_sdql

    plain = pendulum_sdql(learner, python_episodes, seed=config["run"]["seed"])
    python_rate = python_decisions / python_s
    return {
        "config": CONFIG,
        "episodes": episodes,
        "episodes_per_s": episodes / train_s,
        "decisions_per_s": learner.decisions_ / train_s,
        "train_rk4_steps_per_s": train_rate,
        "ceiling_rk4_steps_per_s": ceiling,
        "train_to_ceiling": train_rate / ceiling,
        "rk4_only_steps_per_s": rk4_only,
        "rk4_only_to_ceiling": rk4_only / ceiling,
        "train_to_rk4_only": train_rate / rk4_only,
        "rk4_steps_per_decision": learner.rk4_steps_ / learner.decisions_,
        "ns_per_decision": per_decision,
        "breakdown_ns": parts,
        "compile_time_s": compile_times(),
        "gym_twins": gym_twins(quick),
        "train_wall_time_s": train_s,
        "train_wall_time_s_of_each_run": runs,
        "python_loop_episodes": python_episodes,
        "python_loop_decisions_per_s": python_rate,
        "compiled_decisions_per_s_same_episodes": compiled_rate,
        "python_loop_speedup": compiled_rate / python_rate,
        "plain_python_decisions_per_s": plain["decisions_per_s"],
        "plain_python_rk4_steps_per_s": plain["rk4_steps_per_s"],
        "plain_python_speedup": compiled_rate / plain["decisions_per_s"],
    }


#: The configs :func:`gym_twins` times, and the fixed T (their env steps) it trains at.
TWIN_CONFIGS = {"cartpole-v1": 0.02, "mountaincar-v0": 8.0, "acrobot-v1": 0.2}


def gym_twins(quick: bool = False) -> dict[str, Any]:
    """Training speed of each Gymnasium twin against the Python path, measured here.

    Both learners of a config train the same episodes from the same seed at one fixed T
    (:data:`TWIN_CONFIGS`), after a warm-up that compiles what they run; the twin's time
    is the best of three fresh learners, so a one-off dispatch does not count against it.
    Their episodes differ in their initial states (the environment's generator against
    the learner's), so the ratio is taken per environment step as well as per episode.
    """
    from sdql.experiments import config as cfg

    episodes = 20 if quick else 200
    out: dict[str, Any] = {"episodes": episodes}
    for name, sample_time in TWIN_CONFIGS.items():
        sets = [f"sdql.sample_times=[{sample_time:g}]", "sdql.selection=value"]
        rates: dict[str, dict[str, float]] = {}
        for label, extra in (("python", []), ("twin", ["system.compiled=true"])):
            config = cfg.load(name, [*sets, *extra])
            cfg.build_learner(config).learn(2)  # compile outside the timing
            best: dict[str, float] = {}
            for _ in range(1 if label == "python" else 3):
                learner = cfg.build_learner(config)
                began = time.perf_counter()
                learner.learn(episodes)
                seconds = time.perf_counter() - began
                steps = int(learner.counters_[PLANT_STEPS])
                if not best or seconds < best["seconds"]:
                    best = {"seconds": seconds, "episodes_per_s": episodes / seconds,
                            "env_steps_per_s": steps / seconds}  # fmt: skip
            rates[label] = best
        out[name] = {
            **{f"{label}_{k}": v for label, r in rates.items() for k, v in r.items() if k != "seconds"},
            "episodes_speedup": rates["twin"]["episodes_per_s"] / rates["python"]["episodes_per_s"],
            "env_steps_speedup": rates["twin"]["env_steps_per_s"] / rates["python"]["env_steps_per_s"],
        }  # fmt: skip
    return out


def dynamics_overhead(quick: bool = False) -> dict[str, Any]:
    """Time of SDQL with FODL/SODL against the same SDQL run without them.

    The dynamics draw from their own generator, so both runs play exactly the same
    episodes (the same Q and V_T at the end) and the time ratio is the overhead.
    """
    from sdql.experiments import config as cfg

    episodes = 1_000 if quick else 5_000
    out: dict[str, Any] = {"episodes": episodes}
    for name in ("robot-fodl-tau0.2", "robot-sodl-6-0.8", "robot-multistate"):
        with_dyn = cfg.load(name)
        without = {k: v for k, v in with_dyn.items() if k != "dynamics"}
        for config in (without, with_dyn):
            cfg.build_learner(config).learn(3)  # compile outside the timing
        # Alternate the two and keep each one's best of three: the machine is shared.
        rates: dict[str, dict[str, float]] = {}
        for _ in range(3):
            for label, config in (("without", without), ("with", with_dyn)):
                learner = cfg.build_learner(config)
                began = time.perf_counter()
                learner.learn(episodes)
                seconds = time.perf_counter() - began
                if label not in rates or seconds < rates[label]["seconds"]:
                    rates[label] = {
                        "seconds": seconds,
                        "us_per_decision": 1e6 * seconds / learner.decisions_,
                    }
        ratio = rates["with"]["us_per_decision"] / rates["without"]["us_per_decision"]
        out[name] = {
            **{f"{k}_us_per_decision": v["us_per_decision"] for k, v in rates.items()},
            "overhead": ratio - 1.0,
        }
    return out


def _flat(result: dict[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    rows: list[tuple[str, Any]] = []
    for key, value in result.items():
        if isinstance(value, dict):
            rows.extend(_flat(value, f"{prefix}{key}."))
        elif value is not None:
            rows.append((f"{prefix}{key}", value))
    return rows


def format_table(result: dict[str, Any]) -> str:
    """The figures as aligned ``name  value`` lines (nested ones as ``a.b``)."""
    rows = _flat({k: v for k, v in result.items() if k != "dynamics_overhead"})
    width = max(len(k) for k, _ in rows)
    return "\n".join(
        f"{k:<{width}}  {v:,.3f}" if isinstance(v, float) else f"{k:<{width}}  {v}" for k, v in rows
    )
