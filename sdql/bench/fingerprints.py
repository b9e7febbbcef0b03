"""Fingerprints of what training learns, to compare two versions of the loop bit for bit.

``python -m sdql.bench.fingerprints [CASE ...]`` trains each case (a shipped config with
overrides and an episode count), evaluates it, and prints one JSON line: per case, a hash
of every learned array (Q, V_T, visits, curves, counters, generator states, dynamics;
wall and compile times left out) and of the evaluation's outcomes, steps and returns,
and the greedy success. Run it under two versions, each with its own fresh
``NUMBA_CACHE_DIR``: a change that keeps results must print the same line.
"""

from __future__ import annotations

import hashlib
import json
import sys
from typing import Any

import numpy as np

#: name -> (config, overrides, episodes).
CASES: dict[str, tuple[str, list[str], int]] = {
    "pendulum-constant": ("pendulum-constant", [], 300),
    "pendulum-quadratic": ("pendulum-quadratic", [], 300),
    "robot-sdql": ("robot-sdql", [], 300),
    "robot-fodl-tau0.2": ("robot-fodl-tau0.2", [], 200),
    "robot-multistate": ("robot-multistate", [], 200),
    "pendulum-adaptive": (
        "pendulum-constant",
        ["sdql.sample_times=[0.01,0.02,0.04]", "sdql.selection=adaptive"],
        200,
    ),
    "pendulum-temporl": (
        "pendulum-constant",
        ["sdql.sample_times=[0.01,0.02,0.04]", "sdql.selection=temporl"],
        200,
    ),
    "pendulum-workable": ("pendulum-workable", [], 300),
    "pendulum-k3": ("pendulum-constant", ["learning.k=3"], 200),
}


def fingerprint(learner: Any, evaluation: Any) -> str:
    """A hash of the learner's learned arrays and of an evaluation's per-episode results."""
    digest = hashlib.sha256()
    arrays = learner.state_arrays()
    for name in sorted(arrays):
        if name.endswith("_s"):  # wall and compile times
            continue
        digest.update(name.encode())
        digest.update(np.ascontiguousarray(arrays[name]).tobytes())
    for name in ("outcomes", "steps", "primitive_steps", "returns"):
        digest.update(name.encode())
        digest.update(np.ascontiguousarray(getattr(evaluation, name)).tobytes())
    return digest.hexdigest()[:16]


def run(names: list[str]) -> dict[str, Any]:
    """Each case's ``[fingerprint, greedy success]`` (30 evaluation episodes)."""
    from sdql.experiments import config as cfg

    out: dict[str, Any] = {}
    for name in names or list(CASES):
        config, sets, episodes = CASES[name]
        learner = cfg.build_learner(cfg.load(config, sets))
        learner.learn(episodes)
        evaluation = learner.evaluate(30)
        out[name] = [fingerprint(learner, evaluation), float(evaluation.success_rate)]
    return out


if __name__ == "__main__":
    print(json.dumps(run(sys.argv[1:])))
