"""Compiled code that two processes cached at once (the crash of SODL runs in a pool).

``sdql reproduce --quick`` from a fresh cache lost every SODL run to workers that died
of SIGSEGV at address 0. The least-squares fit of SODL called a numba ``guvectorize``
cached in two entries, the kernel and a loop wrapper that calls the kernel by a symbol
numbered per process; two workers built it at once, one loaded the other's wrapper
beside its own kernel, found no symbol of its own number and called address 0, and
the pair it left in the cache crashed every later process. :mod:`tests._cache_mix`
makes every such mix of two processes' entries on purpose; before the fix, the mix of
``response._second_order_element`` died of SIGSEGV here.

Also: numba's cache index, read, changed and written back by each process that saves an
entry, is locked across processes (two signatures saved at once each keep their own
data file), and an address of zero never reaches the compiled loop.
"""

from __future__ import annotations

import multiprocessing
import pickle
from typing import Any

import pytest

from sdql import compiled
from sdql.errors import NullAddressError
from tests._cache_mix import assert_every_mix_works

RESPONSES = """
import numpy as np
from sdql.response import first_order, second_order
t = np.linspace(0.0, 1.0, 5)
print(first_order(1.0, 0.0, t, 0.2).tolist())
print([x.tolist() for x in second_order(1.0, 0.5, 0.0, t, 6.0, np.array([[0.5], [1.0], [1.2]]))])
"""


def test_every_mix_of_two_processes_cached_responses_works(tmp_path):
    mixed = assert_every_mix_works(RESPONSES, tmp_path)
    assert mixed >= 2  # the first- and the second-order loop at least


# A run end to end, as a pool worker runs one: training, evaluation, and (with FODL or
# SODL) the least-squares fits and refined estimates of its summary.
A_RUN = """
import json
from sdql.experiments import config
cfg = config.load({name!r}, {overrides!r})
learner = config.build_learner(cfg).learn({episodes})
evaluation = learner.evaluate(20)
results = learner.dynamics_results() if hasattr(learner, "dynamics_results") else {{}}
def timeless(value):  # what the fits took varies from run to run; what they found may not
    if isinstance(value, dict):
        return {{k: timeless(v) for k, v in value.items() if k != "seconds"}}
    return value
print(learner.best_sample_time_, evaluation.success_rate)
print(json.dumps(timeless(results), sort_keys=True, default=str))
"""

RUNS = {
    "sodl": ("robot-sodl-6-0.8", [], 40),
    "fodl-and-sodl": ("robot-multistate", [], 40),
    "adaptive": (
        "robot-sdql",
        ["sdql.selection=adaptive", "sdql.sample_times=[0.2, 0.4, 0.8]", "sdql.decision_cost=1"],
        200,
    ),
    "twin": ("cartpole-v1", ["system.compiled=true"], 50),
}


@pytest.mark.expensive
@pytest.mark.parametrize("kind", list(RUNS))
def test_every_mix_of_two_processes_cached_a_run_works(tmp_path, kind):
    name, overrides, episodes = RUNS[kind]
    code = A_RUN.format(name=name, overrides=overrides, episodes=episodes)
    assert assert_every_mix_works(code, tmp_path) >= 10


# ---------------------------------------------------------------- the index lock
def _save(folder: str, key: str, started: Any, saved: Any) -> None:
    """Save ``key`` into one index. The saver of "a" holds the index between reading
    and writing it until the saver of "b" has saved, or for 2 s if it cannot."""
    from numba.core.caching import IndexDataCacheFile

    compiled.lock_numba_cache_index()  # what importing sdql.compiled did already
    cache_file = IndexDataCacheFile(folder, "f-1.py311", source_stamp=(1.0, 1))
    if key == "a":
        read = cache_file._load_index

        def slow_read() -> dict:
            overloads = read()
            started.set()
            saved.wait(timeout=2.0)
            return overloads

        cache_file._load_index = slow_read  # type: ignore[method-assign]
        cache_file.save(key, f"data of {key}")
    else:
        started.wait(timeout=30.0)
        cache_file.save(key, f"data of {key}")
        saved.set()


def test_two_signatures_saved_at_once_keep_their_own_data(tmp_path):
    context = multiprocessing.get_context("fork")
    started, saved = context.Event(), context.Event()
    savers = [
        context.Process(target=_save, args=(str(tmp_path), key, started, saved))
        for key in ("a", "b")
    ]
    for saver in savers:
        saver.start()
    for saver in savers:
        saver.join(timeout=60)
    assert [saver.exitcode for saver in savers] == [0, 0]
    from numba.core.caching import IndexDataCacheFile

    cache_file = IndexDataCacheFile(str(tmp_path), "f-1.py311", source_stamp=(1.0, 1))
    # Unlocked, "b" read the index while "a" held it: both took data file 1, and "a"
    # wrote back an index without "b".
    loaded = {key: cache_file.load(key) for key in ("a", "b")}
    assert loaded == {"a": "data of a", "b": "data of b"}


# ---------------------------------------------------------------- null addresses
def _null_step_address(monkeypatch: Any) -> None:
    """The pair_step callback of CartPole's balance task, with no machine address."""
    from sdql.tasks import pair
    from sdql.systems import CartPoleParams
    from sdql.tasks import BalanceTask

    step = pair.pair_for(CartPoleParams(), BalanceTask(), "exact")["pair_step"]
    step.address  # noqa: B018 - compiled (or loaded) now
    monkeypatch.setattr(step._compiled, "_wrapper_address", 0)


def test_a_callback_without_an_address_is_refused_in_one_line(monkeypatch):
    from sdql.tasks import pair
    from sdql.systems import CartPoleParams
    from sdql.tasks import BalanceTask

    _null_step_address(monkeypatch)
    with pytest.raises(NullAddressError) as caught:
        pair.pair_addresses(CartPoleParams(), BalanceTask(), "exact")
    message = str(caught.value)
    assert "\n" not in message
    assert "pair_step of CartPoleParams_BalanceTask_exact" in message


def test_a_null_address_never_reaches_the_loop(monkeypatch):
    from sdql.learn import SDQL, QGrid
    from sdql.systems import CartPoleParams
    from sdql.tasks import BalanceTask

    grid = QGrid((-10.0, -0.21, -0.5), (10.0, 0.21, 0.5), (3, 7, 7))
    learner = SDQL(CartPoleParams(), BalanceTask(), grid, sample_times=(0.02,), seed=0)
    _null_step_address(monkeypatch)
    with pytest.raises(NullAddressError, match="pair_step"):
        learner.learn(5)
    assert learner.episodes_ == 0 and not learner.q_table_.any()
    with pytest.raises(NullAddressError, match="pair_step"):
        learner.evaluate(5)


def test_a_null_address_is_one_line_and_exit_1_on_the_command_line(monkeypatch, tmp_path, capsys):
    from sdql.cli import main

    _null_step_address(monkeypatch)
    out = tmp_path / "run"
    assert main(["train", "pendulum-constant", "--episodes", "5", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err  # the progress line, then the one line of the error
    assert err.splitlines()[-1].startswith("sdql: error: the compiled callback pair_step")


def test_the_null_address_error_pickles_for_a_pool():
    error = NullAddressError("the compiled callback pair_step of X has no address")
    assert str(pickle.loads(pickle.dumps(error))) == str(error)
