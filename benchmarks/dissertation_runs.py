"""Run the Chapter 2-3 experiments over several seeds and print the figures the
closing notes and the reproduction report quote.

    python benchmarks/dissertation_runs.py --seeds 5 --out runs/chapter3

Each run is an ordinary ``sdql train`` run folder; this script only loops seeds and
shapings and collects their ``summary.json``. Its output is JSON on stdout.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from sdql.experiments import config as cfg
from sdql.experiments import runner

EXPERIMENTS = ["pendulum-constant", "pendulum-quadratic", "robot-sdql", "robot-qlearning-0.05"]
SHAPINGS = ["none", "linear", "square", "cube", "exp"]


def _run(name: str, seed: int, out: Path, overrides: list[str]) -> tuple[dict, object]:
    config = cfg.load(name, [f"run.seed={seed}", *overrides])
    folder = out / f"{config['name']}{''.join('-' + o.split('=')[1] for o in overrides)}-seed{seed}"
    if (folder / runner.SUMMARY_FILE).is_file():
        learner, _ = runner.load_run(folder)
        return json.loads((folder / runner.SUMMARY_FILE).read_text()), learner
    if folder.exists():
        summary = runner.train(config, folder, resume=True, progress=False)
    else:
        summary = runner.train(config, folder, progress=False)
    learner, _ = runner.load_run(folder)
    return summary, learner


def pendulum_balance(learner) -> dict:
    """Greedy balance from θ0 = −10°, cart at rest, over 10 s (Figures 3.3 and 3.6)."""
    task = dataclasses.replace(learner.task, initial_theta_deg=(-10.0, -10.0), max_time=10.0)
    probe = type(learner).from_params(
        {
            **learner.get_params(),
            "task": {
                "type": "BalanceTask",
                "fields": {
                    f.name: getattr(task, f.name) for f in dataclasses.fields(task) if f.init
                },
            },
        }
    )
    probe.set_state_arrays(learner.state_arrays())
    ev = probe.evaluate(1, keep=1)
    states = ev.trajectories[0][0]
    theta = np.degrees(states[:, 2])
    last_s = round(1.0 / ev.sample_time)
    return {
        "sample_time": ev.sample_time,
        "survived_10s": bool(ev.success_rate == 1.0),
        "final_theta_deg": float(theta[-1]),
        "max_abs_theta_last_1s_deg": float(np.abs(theta[-last_s:]).max()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--out", type=Path, default=Path("runs/chapter3"))
    args = parser.parse_args()
    results: dict = {}
    for name in EXPERIMENTS:
        rows = []
        for seed in range(args.seeds):
            summary, learner = _run(name, seed, args.out, [])
            row = {
                "seed": seed,
                "best_T": summary["best_sample_time"],
                "V_T": summary["sample_time_values"],
                "evaluation": summary["evaluation"],
                "wall_time_s": summary["wall_time_s"],
            }
            if name.startswith("pendulum"):
                row["balance_from_-10deg"] = pendulum_balance(learner)
            rows.append(row)
        results[name] = rows
    study = {}
    for shaping in SHAPINGS:
        rows = []
        for seed in range(args.seeds):
            summary, _ = _run("reward-shaping-study", seed, args.out, [f"sdql.shaping={shaping}"])
            by_t = summary["evaluation"]["by_sample_time"]
            rows.append(
                {
                    "seed": seed,
                    "best_T": summary["best_sample_time"],
                    "success_by_T": {t: v["success_rate"] for t, v in by_t.items()},
                }
            )
        study[shaping] = rows
    results["reward-shaping-study"] = study
    print(
        json.dumps(
            results,
            indent=1,
            default=lambda o: None if isinstance(o, float) and math.isnan(o) else o,
        )
    )


if __name__ == "__main__":
    main()
