"""benchmarks/network_holds.py's protocol: a system's minimum episodes come before its
first check, and a system measured again another way keeps what it found before."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

BENCHMARK = Path(__file__).resolve().parents[1] / "benchmarks" / "network_holds.py"


@pytest.fixture()
def nh():
    spec = importlib.util.spec_from_file_location("network_holds", BENCHMARK)
    module = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
    sys.modules["network_holds"] = module
    try:
        spec.loader.exec_module(module)  # type: ignore[union-attr]
        yield module
    finally:
        del sys.modules["network_holds"]


class _Learner:
    """At the target at every evaluation; records the episodes of its checks."""

    def __init__(self) -> None:
        self.episodes_ = 0
        self.checked_at: list[int] = []

    def learn(self, episodes: int) -> _Learner:
        self.episodes_ += episodes
        return self

    def evaluate(self, n: int, seed: int | None = None) -> SimpleNamespace:
        if seed is not None:
            self.checked_at.append(self.episodes_)
        return SimpleNamespace(
            success_rate=1.0,
            successes=np.full(n, True),
            n=n,
            steps=np.full(n, 7),
            hold_counts=None,
            sample_time=0.2,
            to_dict=dict,
        )


def _spec() -> dict:
    return {"times": [0.2], "episodes": 100, "check": 10, "check_rollouts": 5, "rollouts": 8}


@pytest.mark.parametrize("min_episodes, first_check", [(0, 10), (40, 50)])
def test_a_run_checks_only_after_its_minimum_episodes(nh, monkeypatch, min_episodes, first_check):
    learner = _Learner()
    monkeypatch.setattr(nh, "load", lambda *a, **k: {})
    monkeypatch.setattr(nh, "build_learner", lambda config: learner)
    spec = {**_spec(), "min_episodes": min_episodes}
    run = nh.one_run("toy", spec, 0, [])
    assert learner.checked_at == [first_check]
    assert run["first_held"] == first_check == run["episodes"]


def _runs(success: float, decisions: int) -> list[dict]:
    return [
        {
            "seed": seed,
            "successes": round(200 * success),
            "rollouts": 200,
            "success": success,
            "decisions": [decisions] * 200,
            "primitive": [8 * decisions] * 200,
            "first_held": 50,
            "episodes": 50,
            "wall_s": 1.0,
            "holds": None,
        }
        for seed in range(2)
    ]


def _stored(times: list[float], min_episodes: int) -> dict:
    return {
        "system": "toy",
        "candidates": times,
        "seeds": 2,
        "target": 0.95,
        "spec": {"times": times, "episodes": 100, "min_episodes": min_episodes},
        "truth": 1.6,
        "per_state_gamma": 0.99,
        "fixed": {"1.6": _runs(1.0, 25)},
        "adaptive": {"4": _runs(1.0, 26)},
        "temporl": _runs(0.9, 40),
    }


@pytest.fixture()
def measured(nh, monkeypatch) -> list[list[str]]:
    """The settings of every method ``nh.measure`` runs (each run a stand-in: 25 decisions
    at a fixed T, 14 per state, at the target on every seed)."""
    calls: list[list[str]] = []

    def fake_runs(system, spec, seeds, sets, workers=1):
        calls.append(sets)
        return _runs(1.0, 25 if "sdql.selection=value" in sets else 14)

    monkeypatch.setattr(nh, "runs", fake_runs)
    monkeypatch.setattr(nh, "load", lambda *a, **k: {"learning": {"gamma": 0.99}})
    return calls


def test_a_system_measured_another_way_keeps_its_earlier_finding(nh, monkeypatch, measured):
    monkeypatch.setitem(
        nh.SYSTEMS, "toy", {**_spec(), "times": [1.6], "costs": [4.0], "min_episodes": 30}
    )
    earlier = _stored([1.6], 0)
    result = nh.measure("toy", 2, earlier)
    # Another protocol: every method ran again, and the earlier finding is kept.
    assert len(measured) == 1 + 2 + 1
    [finding] = result["earlier"]
    assert finding["min_episodes"] == 0
    assert finding["fewest"]["decisions"] == 26
    lines = nh.verdict(result)
    assert lines[-1] == (
        "toy: an earlier measurement (candidates 1.6 s, costs 4, checks from the first "
        "episodes on, per-state γ 0.99 per primitive step (matched: a second discounted as "
        "at the best fixed hold)) "
        "found the best fixed hold T = 1.6 with 25.0 decisions per episode at 100.0%, and "
        "adaptive, cost 4 with 26.0 at 100.0%: 1.04x; TempoRL's t-DQN made 40.0 at 90.0%, "
        "and of the costs at least as successful, adaptive, cost 4 the fewest, 26.0 at 100.0%."
    )
    assert "0.56x (meets the 0.7x target)" in lines[0]
    # Measured again the same way: nothing runs, and the finding is still there.
    measured.clear()
    again = nh.measure("toy", 2, result)
    assert measured == []
    assert again["earlier"] == result["earlier"]


def test_an_earlier_finding_without_a_cost_at_the_target_still_names_its_best_fixed_hold(nh):
    stored = _stored([1.6], 0)
    stored["adaptive"] = {"4": _runs(0.5, 10)}  # below the target on every seed
    line = nh.earlier_sentence("toy", nh.summary(stored))[0]
    assert line.endswith(
        "found the best fixed hold T = 1.6 with 25.0 decisions per episode at 100.0%, and "
        "no decision cost at the target on every seed; TempoRL's t-DQN made 40.0 at 90.0%, "
        "no decision cost reaching that success."
    )


def test_a_cost_whose_episodes_fail_early_is_flagged_and_one_that_flies_is_not(nh):
    stored = _stored([1.6], 0)
    stored["adaptive"] = {"0": _runs(0.9, 30), "2": _runs(0.1, 2), "4": _runs(0.5, 20)}
    lines = nh.ended_early("toy", stored, nh.rows(stored))
    # Cost 2: 16 primitive steps against the best fixed hold's 200; cost 4's 160 are more
    # than half of them, and cost 0 is not a decision cost.
    assert len(lines) == 1 and lines[0].startswith(
        "toy: adaptive, cost 2's episodes last 16.0 primitive steps on average (2.0 decisions)"
    )


def test_another_gamma_rule_reruns_only_the_per_state_methods_and_stacks_the_findings(
    nh, monkeypatch, measured
):
    spec = {**_spec(), "times": [0.2, 1.6], "costs": [4.0]}
    monkeypatch.setitem(nh.SYSTEMS, "toy", spec)
    stored = _stored([0.2, 1.6], 0) | {"spec": spec}
    stored["fixed"]["0.2"] = _runs(1.0, 200)
    stored["per_state_gamma"] = 0.99 ** (0.2 / 1.6)  # the matched rule's, stored before
    oldest = nh.summary(_stored([1.6], 0))
    stored["earlier"] = oldest  # one finding, unlisted, as results were stored before
    result = nh.measure("toy", 2, stored)
    # The fixed holds are kept; adaptive at costs 0 and 4 and TempoRL ran again at the
    # config's γ per primitive step.
    assert [s[0] for s in measured] == ["sdql.selection=adaptive"] * 2 + [
        "sdql.sample_times=[0.2, 1.6]"
    ]
    assert all("learning.gamma=0.99" in s for s in measured)
    assert result["fixed"] == stored["fixed"] and result["gamma_rule"] == "primitive"
    assert result["per_state_gamma"] == 0.99
    assert result["earlier"][0] == oldest
    assert result["earlier"][1]["gamma_rule"] == "matched"
    assert result["earlier"][1]["fewest"]["decisions"] == 26
    lines = nh.verdict(result)
    assert len([line for line in lines if "an earlier measurement" in line]) == 2
    assert "per-state γ 0.998744 per primitive step (matched: a second" in lines[-1]


def test_fewest_decisions_at_a_lower_success_name_the_fewest_at_a_success_no_lower(nh):
    stored = _stored([1.6], 0)
    stored["adaptive"] = {"2": _runs(1.0, 16), "4": _runs(0.99, 13)}
    lines = nh.verdict(stored)
    # Cost 4 has the fewest decisions at the target on every seed, but 396 of 400 against
    # the best fixed hold's 400 of 400: cost 2 is the fewest at a success no lower.
    assert lines[0].endswith("(lower: 396 of 400 rollouts against 400 of 400).")
    assert lines[1] == (
        "toy: at a pooled success no lower, the fewest decisions are adaptive, cost 2's, "
        "16.0 per episode at 100.0%: 0.64x (meets the 0.7x target)."
    )
    [over] = nh.targets([stored])[:1]
    assert "by a cost at the target on every seed, on 1 of 1 (toy)" in over
    # TempoRL (90% on each seed) is below the target: the page's rule compares nothing,
    # the looser one compares cost 4 (13 decisions at 99%) with its 40.
    assert "by the looser reading on 1 of 1 (toy)" in over
    assert over.endswith("which they do on none here.")
    stored["adaptive"] = {"4": _runs(0.99, 13)}
    assert nh.fewest_no_lower("toy", nh.rows(stored)) == [
        "toy: no decision cost at the target on every seed has a pooled success as high as "
        "the best fixed hold's 100.0%."
    ]
    assert "on 0 of 1." in nh.targets([stored])[0]


@pytest.mark.parametrize(
    "change, reruns",
    [({"episodes": 200}, 4), ({"rollouts": 16}, 4), ({"costs": [4.0, 8.0]}, 1)],
)
def test_a_changed_budget_reruns_every_method_and_a_longer_sweep_only_its_new_cost(
    nh, monkeypatch, measured, change, reruns
):
    spec = {**_spec(), "times": [1.6], "costs": [4.0]}
    stored = _stored([1.6], 0) | {"spec": spec, "gamma_rule": "primitive"}
    stored["adaptive"]["0"] = _runs(1.0, 20)
    monkeypatch.setitem(nh.SYSTEMS, "toy", spec | change)
    result = nh.measure("toy", 2, stored)
    assert len(measured) == reruns  # fixed, costs 0 and 4, TempoRL; or cost 8 alone
    assert ("earlier" in result) == (reruns > 1)
