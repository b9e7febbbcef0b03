"""Output that says what happened: holds of whole environment steps print as steps
(with seconds where the environment has a dt), counts agree with their nouns, and a
Python-stepped (Gymnasium) run does not claim to compile its loop."""

from __future__ import annotations

from sdql import cli
from sdql.experiments import config as cfg
from sdql.experiments.runner import _Progress


def test_holds_print_in_the_units_of_the_system():
    # MountainCar-v0 has no dt: its config's inner_dt = 1 counts environment steps.
    assert cli.hold_text(cfg.load("mountaincar-v0"))(32.0) == "32 steps"
    assert cli.hold_text(cfg.load("mountaincar-v0"))(1.0) == "1 step"
    # CartPole-v1 steps 0.02 s (its tau): seconds, and the steps they hold.
    assert cli.hold_text(cfg.load("cartpole-v1"))(0.1) == "0.1 s (5 steps)"
    # sdql's own plants integrate in seconds.
    assert cli.hold_text(cfg.load("robot-sdql"))(0.8) == "0.8 s"


def test_counts_agree_with_their_nouns():
    assert cli.plural(1, "seed") == "1 seed"
    assert cli.plural(3, "seed") == "3 seeds"
    assert cli.plural(3000, "episode") == "3,000 episodes"


def test_a_python_stepped_loop_does_not_claim_to_compile(capsys):
    from sdql import logs

    # The runner logs; the CLI prints the records on stderr (logs.echo_to_stderr).
    with logs.echo_to_stderr():
        bar = _Progress("lines", "cartpole-v1", 10, 0)
        bar.compiling(python_stepped=True)
        bar.compiled(0.0, {"hits": 0, "misses": 0})
    err = capsys.readouterr().err
    assert "compil" not in err and "training loop" not in err
    assert "the environment steps in Python (Gymnasium)" in err
    with logs.echo_to_stderr():
        compiled = _Progress("lines", "pendulum-constant", 10, 0)
        compiled.compiling()
        compiled.compiled(2.0, {"hits": 0, "misses": 2})
    err = capsys.readouterr().err
    assert "compiling or loading the training loop" in err
    assert "compiling or loading the training loop... compiled in 2.0 s" in err


def test_grid_suggest_rolls_out_at_the_smallest_candidate():
    # docs/your-own-system.md, section 7.
    from sdql.experiments.grids import _environment

    config = cfg.load("pendulum-constant", ["sdql.sample_times=[0.05, 0.02, 0.1]"])
    assert _environment(config).sample_time == 0.02
