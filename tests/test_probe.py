"""A kernel of a user's own that indexes past an array sdql gives it is refused before
anything compiles, and a start distribution that ignores its draws is warned about.

Compiled code checks no index: before :mod:`sdql.tasks.probe`, a ``reset`` that read
one uniform too many trained with whatever memory followed the array (every start
velocity −0.01 m/s on a user's maglev plant), and wrote past ``obs`` silently.
"""

from __future__ import annotations

import warnings

import pytest
from test_user_code import _learner, _module, user_config

from sdql import cli
from sdql.errors import UserCodeError, UserCodeWarning

CASES = {
    # reset reads a second uniform of a task that asks for one.
    "uniforms": (
        "@njit\ndef reset(uniforms, tp, state, ctrl):\n"
        "    state[0] = 2.0 * uniforms[0] - 1.0\n    state[1] = uniforms[1] - 0.5\n",
        "reset kernel reset indexes uniforms[1], past its end (1 entry)",
    ),
    # observe writes a third observation of two.
    "obs": (
        "@njit\ndef observe(state, prev_state, ctrl, sample_time, tp, obs):\n"
        "    obs[0] = state[0]\n    obs[1] = state[1]\n    obs[2] = sample_time\n",
        "observe kernel observe indexes obs[2], past its end (2 entries)",
    ),
    # command reads a task parameter the task does not have (tp holds max_time only).
    "tp": (
        "@njit\ndef command(action, state, ctrl, tp, u):\n    u[0] = (action - 1.0) * tp[1]\n",
        "command kernel command indexes tp[1], past its end (1 entry)",
    ),
    # the plant's derivative writes a third rate of two states.
    "out": (
        "@njit\ndef push(state, u, params, out):\n"
        "    out[0] = state[1]\n    out[1] = u[0] / params[0]\n    out[2] = 0.0\n",
        "derivative kernel push indexes out[2], past its end (2 entries)",
    ),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_an_index_past_an_array_is_refused_in_one_line(tmp_path, monkeypatch, case):
    replace, words = CASES[case]
    module, _ = _module(tmp_path, monkeypatch, f"past_{case}", replace, "max_time: float = 5.0")
    with pytest.raises(UserCodeError) as caught:
        _learner(module)
    message = str(caught.value)
    assert "\n" not in message
    assert words in message, message


def test_an_index_past_an_array_exits_2_from_the_cli_with_nothing_written(
    tmp_path, monkeypatch, capsys
):
    replace, words = CASES["uniforms"]
    _, name = _module(tmp_path, monkeypatch, "past_cli", replace, "max_time: float = 5.0")
    out = tmp_path / "run"
    assert cli.main(["train", user_config(tmp_path, name), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("sdql: error:") and words in err
    assert not out.exists()


IGNORES_ITS_DRAWS = (
    "@njit\ndef reset(uniforms, tp, state, ctrl):\n    state[0] = 0.5\n    state[1] = 0.0\n"
)


def test_a_reset_that_ignores_its_draws_is_warned_about(tmp_path, monkeypatch):
    module, _ = _module(
        tmp_path, monkeypatch, "same_start", IGNORES_ITS_DRAWS, "max_time: float = 5.0"
    )
    with pytest.warns(UserCodeWarning) as caught:
        _learner(module)
    message = str(caught[0].message)
    assert "\n" not in message
    assert "reset kernel reset gives the same start for 8 different draws" in message


def test_the_warning_is_one_line_on_the_cli_and_the_run_goes_on(tmp_path, monkeypatch, capsys):
    _, name = _module(tmp_path, monkeypatch, "same_cli", IGNORES_ITS_DRAWS, "max_time: float = 5.0")
    out = tmp_path / "run"
    with warnings.catch_warnings():
        warnings.simplefilter("default")
        assert cli.main(["train", user_config(tmp_path, name), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    shown = [line for line in err.splitlines() if "same start" in line]
    assert len(shown) == 1 and shown[0].startswith("sdql: warning: TaskSameCli: its reset")


def test_a_task_that_reads_what_it_is_given_trains(tmp_path, monkeypatch):
    module, _ = _module(tmp_path, monkeypatch, "fits", "", "max_time: float = 5.0")
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserCodeWarning)
        learner = _learner(module).learn(3)
    assert learner.episodes_ == 3
