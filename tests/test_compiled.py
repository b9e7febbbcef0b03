"""Compiled specialisations cached on disk (``sdql.compiled``).

Covers: a second process loads each (plant, task) loop from numba's cache and both
plants give their own right results; the cache key follows edits to compiled code in
other files (a user plant's module here), so stale code cannot load; every function
that keeps numba's own ``cache=True`` reaches no compiled code outside its module; and
the template machinery's errors.
"""

from __future__ import annotations

import importlib
import json
import os
import pkgutil
import subprocess
import sys
import textwrap
import types
from pathlib import Path

import pytest
from numba.extending import is_jitted

import sdql
from sdql import compiled
from sdql.tasks import pair

# One process: train a few episodes of each named plant and report the cache counters
# and a checksum of what was learned.
CHILD = textwrap.dedent(
    """
    import json, sys
    import numpy as np
    from sdql import compiled
    from sdql.learn import SDQL, QGrid, kernels
    from sdql.systems import CartPoleParams, PlanarRobotParams
    from sdql.tasks import BalanceTask, PlanarGoalTask

    cases = {
        "cartpole": lambda: SDQL(
            CartPoleParams(), BalanceTask(),
            QGrid((-10.0, -0.21, -0.5), (10.0, 0.21, 0.5), (3, 7, 7)),
            sample_times=(0.02, 0.05), seed=1,
        ),
        "planar": lambda: SDQL(
            PlanarRobotParams(tau=0.01), PlanarGoalTask(step=5.0),
            QGrid((-10.0, -10.0), (10.0, 10.0), (5, 5)), sample_times=(0.05,), seed=1,
        ),
    }
    out = {}
    for name in sys.argv[1:]:
        learner = cases[name]().learn(40)
        fns = learner._loop()  # the variant this learner runs (no dynamics, k = 1)
        shared = [fns["train_episodes"], fns["greedy_rollouts"]]
        pair = [fns["pair_start"], fns["pair_step"]]
        out[name] = {
            **compiled.cache_stats(pair),
            "shared": compiled.cache_stats(shared),
            "q": float(np.abs(learner.q_table_).sum()),
            "decisions": learner.decisions_,
        }
    print(json.dumps(out))
    """
)


def run_child(cache: Path, *names: str, path: Path | None = None) -> dict:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    if path is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(path), env.get("PYTHONPATH", "")])
    code = CHILD if path is None else USER_CHILD
    done = subprocess.run(
        [sys.executable, "-c", code, *names], env=env, capture_output=True, text=True, check=False
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_a_second_process_loads_each_plant_from_the_cache(tmp_path):
    cache = tmp_path / "cache"
    first = run_child(cache, "cartpole")
    assert first["cartpole"]["hits"] == 0 and first["cartpole"]["misses"] >= 1
    assert first["cartpole"]["shared"]["misses"] >= 1
    second = run_child(cache, "planar", "cartpole")
    # The cart-pole comes from the cache; the planar robot, new here, compiles only the
    # layer bound to its plant and task: the loop they share loads from the cache.
    assert second["cartpole"]["hits"] >= 1 and second["cartpole"]["misses"] == 0
    assert second["planar"]["hits"] == 0 and second["planar"]["misses"] >= 1
    assert second["planar"]["shared"]["hits"] >= 1
    assert second["planar"]["shared"]["misses"] == 0
    # The cached code is the cart-pole's, not the planar robot's: the same result.
    assert second["cartpole"]["q"] == first["cartpole"]["q"]
    assert second["cartpole"]["decisions"] == first["cartpole"]["decisions"]
    assert second["planar"]["q"] != second["cartpole"]["q"]
    third = run_child(cache, "planar")
    assert third["planar"]["hits"] >= 1 and third["planar"]["misses"] == 0
    assert third["planar"]["q"] == second["planar"]["q"]


# A plant of the user's own, in a module outside sdql: ẋ = GAIN (u − x) on two axes,
# under the planar robot's goal task.
USER_PLANT = textwrap.dedent(
    """
    from dataclasses import dataclass
    from typing import ClassVar
    import numpy as np
    from numba import njit

    GAIN = {gain}

    @njit
    def derivative(state, u, params, out):
        out[0] = GAIN * (u[0] - state[0])
        out[1] = GAIN * (u[1] - state[1])

    @dataclass(frozen=True)
    class Follower:
        state_names: ClassVar[tuple] = ("x", "y")
        input_names: ClassVar[tuple] = ("x_command", "y_command")

        @property
        def derivative(self):
            return derivative

        def as_array(self):
            return np.zeros(1)
    """
)
USER_CHILD = textwrap.dedent(
    """
    import json
    import numpy as np
    from myplant import Follower
    from sdql import compiled
    from sdql.learn import SDQL, QGrid
    from sdql.tasks import PlanarGoalTask, pair

    learner = SDQL(
        Follower(), PlanarGoalTask(step=5.0), QGrid((-10.0, -10.0), (10.0, 10.0), (5, 5)),
        sample_times=(0.05,), seed=1,
    ).learn(30)
    fns = pair.pair_for(learner.plant, learner.task).values()
    print(json.dumps({**compiled.cache_stats(fns), "q": float(np.abs(learner.q_table_).sum())}))
    """
)


def test_an_edit_to_a_compiled_callee_in_another_file_misses_the_cache(tmp_path):
    cache, code = tmp_path / "cache", tmp_path / "code"
    code.mkdir()
    module = code / "myplant.py"
    module.write_text(USER_PLANT.format(gain=100.0), "utf-8")
    fast = run_child(cache, path=code)
    assert fast["misses"] >= 1
    again = run_child(cache, path=code)
    assert again["hits"] >= 1 and again["misses"] == 0 and again["q"] == fast["q"]
    # The loop's own file is untouched; only the plant's module changes.
    module.write_text(USER_PLANT.format(gain=1.0), "utf-8")
    slow = run_child(cache, path=code)
    assert slow["hits"] == 0 and slow["misses"] >= 1
    assert slow["q"] != fast["q"]  # the new derivative ran, not the cached one


def test_the_key_follows_the_loaded_code_not_the_file_on_disk(tmp_path, monkeypatch):
    from sdql.learn import kernels
    from sdql.tasks import PlanarGoalTask
    from sdql.tasks.base import problem_bindings

    module = tmp_path / "keyplant.py"
    module.write_text(USER_PLANT.format(gain=100.0), "utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    keyplant = importlib.import_module("keyplant")
    _, bindings = problem_bindings(keyplant.Follower(), PlanarGoalTask(step=5.0))
    entries = [pair.pair_step]
    bindings = {**bindings, "plant_hold": pair.advance_inplace}
    before = compiled._key(compiled._templates_reached(entries), bindings)
    # An edit on disk after the import: this process still runs the old code, so the key
    # it files its compiled code under must not change (or that code would be found
    # under the new source's key by the next process).
    module.write_text(USER_PLANT.format(gain=1.0), "utf-8")
    assert compiled._key(compiled._templates_reached(entries), bindings) == before
    # Once the new code is loaded, the key changes with it (GAIN is a frozen constant).
    reloaded = importlib.reload(keyplant)
    _, new_bindings = problem_bindings(reloaded.Follower(), PlanarGoalTask(step=5.0))
    new_bindings = {**new_bindings, "plant_hold": pair.advance_inplace}
    assert compiled._key(compiled._templates_reached(entries), new_bindings) != before


def test_the_key_covers_every_file_the_loop_reaches():
    from sdql.learn import kernels
    from sdql.systems import CartPoleParams
    from sdql.tasks import BalanceTask
    from sdql.tasks.base import problem_bindings

    _, bindings = problem_bindings(CartPoleParams(), BalanceTask())
    shared = kernels.DYNAMICS_BINDINGS[True].values()
    callbacks = [pair.pair_start, pair.pair_step, pair.advance_inplace]
    reached = compiled.reachable_sources(
        [kernels.train_episodes, *shared, *callbacks, *bindings.values()]
    )
    files = {"/".join(p.parts[-2:]) for p in reached}
    # The loop, the integrator, the lookup, the generator, the choice, the dynamics
    # kernels and their closed forms, the plant and the task with its helpers.
    assert {
        "learn/kernels.py",
        "sdql/integrate.py",
        "learn/qtable.py",
        "learn/rng.py",
        "learn/choice.py",
        "learn/schedules.py",
        "dynamics/kernels.py",
        "sdql/response.py",
        "systems/cartpole.py",
        "tasks/balance.py",
        "tasks/base.py",
        "tasks/pair.py",
        "tasks/shaping.py",
    } <= files


def _cached_dispatchers():
    for info in pkgutil.walk_packages(sdql.__path__, "sdql."):
        if info.name.endswith("__main__"):
            continue
        module = importlib.import_module(info.name)
        for name, obj in vars(module).items():
            if (
                is_jitted(obj)
                and obj.__module__ == module.__name__
                and type(obj._cache).__name__ != "NullCache"
            ):
                yield f"{module.__name__}.{name}", obj


def test_functions_cached_by_numba_itself_reach_no_other_module():
    # numba checks only the stamp of a cached function's own file: one that calls
    # compiled code in another file would load stale code after that file changed.
    offenders = {}
    for name, fn in _cached_dispatchers():
        own = Path(fn.py_func.__code__.co_filename).resolve()
        others = [p.name for p in compiled.reachable_sources([fn]) if p != own]
        if others:
            offenders[name] = others
    assert offenders == {}
    assert len(dict(_cached_dispatchers())) > 10  # the check looked at something


def test_specialise_refuses_a_missing_binding_and_a_plain_function():
    from sdql.learn import kernels

    with pytest.raises(
        ValueError,
        match="pair_step calls pair_n_states, plant_hold, task_command, task_evaluate, task_observe",
    ):
        compiled.specialise([pair.pair_step], {"derivative": object()}, "x")
    with pytest.raises(TypeError, match=r"not marked with sdql\.compiled\.template"):
        compiled.specialise([len], {}, "x")  # type: ignore[list-item]


def test_a_template_called_unspecialised_says_how_to_call_it():
    from sdql import integrate

    with pytest.raises(RuntimeError, match=r"bound per plant and task by sdql\.compiled"):
        integrate.derivative(None, None, None, None)


def _function(source: str, **names):
    namespace = dict(names)
    exec(source, namespace)  # a function defined outside any file, with these globals
    return namespace["f"]


def test_the_key_covers_defaults_closure_cells_and_module_arrays():
    import numpy as np

    def key(fn):
        return compiled._key([fn], {})

    def scaled(gain):
        def f(x):
            return x * gain

        return f

    reads_array = "def f(x):\n    return x * GAINS[0]\n"
    assert key(_function(reads_array, GAINS=np.array([1.0]))) != key(
        _function(reads_array, GAINS=np.array([2.0]))
    )
    assert key(_function("def f(x, g=1.0):\n    return x * g\n")) != key(
        _function("def f(x, g=2.0):\n    return x * g\n")
    )
    assert key(scaled(1.0)) != key(scaled(2.0))
    assert key(scaled(1.0)) == key(scaled(1.0))
    with pytest.raises(TypeError, match="its cell gain is a list, which compiled code freezes"):
        key(scaled([1.0]))


def test_a_callback_is_called_through_its_address_and_caches_its_caller(tmp_path):
    # The generic loop calls the layer bound to a plant and task through an address it
    # is handed at run time, so one compiled caller serves every callback.
    import numba
    import numpy as np
    from numba import types

    @compiled.template(allocates=False)
    def double(x_p, n):  # pragma: no cover - compiled
        x = numba.carray(x_p, n)
        for i in range(n):
            x[i] *= 2.0
        return n

    @numba.njit
    def caller(address, x):  # pragma: no cover - compiled
        return compiled.call_address(address, (x, x.shape[0]))

    signature = compiled.c_signature(types.float64[::1], types.int64)
    made = compiled.specialise([double], {}, "test", cache=False, signatures={"double": signature})
    x = np.arange(3.0)
    assert caller(made["double"].address, x) == 3
    assert x.tolist() == [0.0, 2.0, 4.0]
    with pytest.raises(TypeError, match="numbers and contiguous arrays"):
        compiled.c_signature(types.unicode_type)


def test_cache_info_and_clear_prune_older_specialisations(tmp_path, capsys, monkeypatch):
    from sdql import cli

    folder = tmp_path / "learn_0123"
    folder.mkdir()
    old, new = "0123456789abcdef", "fedcba9876543210"

    def entry(name, stamp):
        for suffix in (".py311.nbi", ".py311.1.nbc"):
            path = folder / f"{name}{suffix}"
            path.write_bytes(b"x" * 100)
            os.utime(path, (stamp, stamp))

    entry(f"kernels.pair_step__A_B_exact__{old}-60", 1_000)  # an older specialisation
    entry(f"kernels.pair_step__A_B_exact__{new}-60", 2_000)
    entry(f"kernels.pair_step__C_D_exact__{old}-60", 1_000)  # another pair: not stale
    entry("qtable.estimate-200", 1_000)  # the function moved to another line
    entry("qtable.estimate-210", 2_000)
    info = compiled.cache_info(tmp_path)
    assert (info["entries"], info["bytes"]) == (5, 1000)
    assert (info["stale_entries"], info["stale_bytes"]) == (2, 400)
    assert compiled.clear_cache(tmp_path) == {"removed_entries": 2, "freed_bytes": 400}
    left = sorted(p.name for p in folder.iterdir())
    assert f"kernels.pair_step__A_B_exact__{new}-60.py311.nbi" in left
    assert f"kernels.pair_step__A_B_exact__{old}-60.py311.nbi" not in left
    assert "qtable.estimate-200.py311.1.nbc" not in left and len(left) == 6
    # The command line reads NUMBA_CACHE_DIR as numba does.
    monkeypatch.setattr(compiled.numba.config, "CACHE_DIR", str(tmp_path))
    assert cli.main(["cache", "info"]) == 0
    assert "3 entries, 0.0 MB; stale" in capsys.readouterr().out
    assert cli.main(["cache", "clear", "--all"]) == 0
    assert "removed 3 entries" in capsys.readouterr().out
    assert list(folder.iterdir()) == []


def test_the_key_covers_how_a_template_is_compiled():
    # The same code compiled with reference counting, without it, or inlined into its
    # callers is different machine code: each must have its own cache entry.
    def body(x):  # pragma: no cover - compiled
        return x + 1

    def copy():
        return types.FunctionType(body.__code__, body.__globals__, "body")

    plain = compiled.template(copy())
    leaf = compiled.template(copy(), allocates=False)
    inlined = compiled.template(copy(), allocates=False, inline=True)
    keys = {compiled._key([fn], {}) for fn in (plain, leaf, inlined)}
    assert len(keys) == 3
    assert compiled._key([compiled.template(copy())], {}) == compiled._key([plain], {})


def test_a_pair_binds_its_state_count_once_per_count():
    from sdql.learn import kernels

    assert pair.state_count(4) is pair.state_count(4)
    assert pair.state_count(4)() == 4 and pair.state_count(6)() == 6
