"""The local pool's workers start safely after torch has run in the driver."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap

import pytest

pytest.importorskip("torch")

TASK = textwrap.dedent(
    """
    import torch

    def layer_sum(n):
        # What a network run's first step does: a layer made, a product taken.
        layer = torch.nn.Linear(128, 128)
        x = torch.randn(256, 128)
        return float(layer(x).shape[0] * n)

    def on_two_threads(n):
        from sdql.learn.network.torch_setup import threads

        with threads(2):
            return layer_sum(n)
    """
)

DRIVER = textwrap.dedent(
    """
    import torch
    from sdql import distribute
    import pool_task

    torch.set_num_threads({threads})
    x = torch.randn(512, 512)
    (x @ x).sum()  # the driver's OpenMP team has run
    torch.set_num_threads({then})
    pool = distribute.PoolBackend(workers=2)
    outcomes = pool.map(pool_task.{task}, [1, 2, 3])
    print(pool._context().get_start_method())
    print([o.value for o in outcomes], [o.error for o in outcomes])
    """
)


def _drive(tmp_path, threads, then, task="layer_sum"):
    """The driver's two printed lines: the start method, and the outcomes."""
    (tmp_path / "pool_task.py").write_text(TASK)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), *sys.path])}
    # A session of its own: on a hang, the driver and its workers are killed together.
    driver = subprocess.Popen(
        [sys.executable, "-c", DRIVER.format(threads=threads, then=then, task=task)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        start_new_session=True,
    )
    try:
        out, err = driver.communicate(timeout=90)
    except subprocess.TimeoutExpired:
        os.killpg(driver.pid, signal.SIGKILL)
        driver.communicate()
        pytest.fail("the pool's workers hung on their first torch operation")
    assert driver.returncode == 0, err
    return out.split("\n")[:2]


@pytest.mark.parametrize(
    ("threads", "then", "method"), [(2, 2, "forkserver"), (2, 1, "fork"), (1, 1, "fork")]
)
def test_pool_workers_finish_a_torch_task_after_the_driver_ran_torch(
    tmp_path, threads, then, method
):
    """Forked while torch runs on several threads, a worker hangs in its first parallel
    operation: the pool starts it from a fork server then, and forks it otherwise."""
    assert _drive(tmp_path, threads, then) == [
        method,
        "[256.0, 512.0, 768.0] [None, None, None]",
    ]


def test_a_forked_worker_refuses_more_torch_threads_in_one_line(tmp_path):
    """Forked after the driver ran torch on two threads and went back to one, a worker on
    two threads could hang: it is refused, naming the setting and the way out."""
    method, outcomes = _drive(tmp_path, 2, 1, task="on_two_threads")
    assert method == "fork"
    assert outcomes.count("network.threads = 2 in a pool worker forked") == 3
    assert "SDQL_START_METHOD=forkserver" in outcomes


def test_an_unknown_start_method_in_the_environment_is_refused_in_one_line(monkeypatch):
    from sdql import distribute
    from sdql.errors import ConfigError

    monkeypatch.setenv(distribute.START_METHOD_VARIABLE, "telepathy")
    with pytest.raises(ConfigError, match=r"^SDQL_START_METHOD must be one of .*fork") as caught:
        distribute.PoolBackend(workers=1).map(abs, [-1])
    assert "\n" not in str(caught.value)
