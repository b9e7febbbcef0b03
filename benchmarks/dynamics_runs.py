"""Run the Chapter 4 experiments over several seeds and print their figures as JSON.

    python benchmarks/dynamics_runs.py --seeds 5 --out runs/chapter4 > chapter4.json

- FODL τ = 0.2 and 1 s, SODL (6, 0.8) and (10, 1.2), and both states at once, each an
  ordinary run folder (``sdql train`` of the shipped config and seed);
- the sample-time range studies of §4.4 (Tables 4.7–4.12), FODL with τ = 0.2 s and SODL
  with (6, 1.2), once with sdql's exact hold and once with a fixed-step simulator's
  rounded hold (``learning.hold = "rounded"``), to test whether h > T explains the
  dissertation's failures below T ≈ 0.007 s;
- FODL and the least-squares baseline under measurement noise σ;
- SODL's four ways of obtaining ṡ(0).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from sdql.experiments import config as cfg
from sdql.experiments import runner
from sdql.reproduction.chapter4 import FODL_TABLES, SODL_TABLES

MAIN = [
    "robot-fodl-tau0.2",
    "robot-fodl-tau1",
    "robot-sodl-6-0.8",
    "robot-sodl-10-1.2",
    "robot-multistate",
]
# The same sample-time lists as `sdql reproduce` (Tables 4.7–4.12).
FODL_TIMES = FODL_TABLES
SODL_TIMES = SODL_TABLES


def _estimate(learner) -> dict:
    out = {}
    for name, r in learner.dynamics_results().items():
        ls = r["least_squares"] or {}
        if r["order"] == 1:
            out[name] = {
                "grid": r["tau_hat"],
                "refined": r["refined"]["tau"],
                "least_squares": ls.get("tau_hat"),
            }
        else:
            out[name] = {
                "grid": [r["omega_n_hat"], r["zeta_hat"]],
                "refined": [r["refined"]["omega_n"], r["refined"]["zeta"]],
                "least_squares": [ls.get("omega_n_hat"), ls.get("zeta_hat")],
            }
    return out


def main_runs(seeds: int, out: Path) -> dict:
    results: dict = {}
    for name in MAIN:
        rows = []
        for seed in range(seeds):
            config = cfg.load(name, [f"run.seed={seed}"])
            folder = out / f"{name}-seed{seed}"
            if (folder / runner.SUMMARY_FILE).is_file():
                summary = json.loads((folder / runner.SUMMARY_FILE).read_text())
            else:
                summary = runner.train(config, folder, resume=folder.exists(), progress=False)
            rows.append(
                {
                    "seed": seed,
                    "best_T": summary["best_sample_time"],
                    "success": summary["evaluation"]["best"]["success_rate"],
                    "dynamics": {
                        k: {kk: v[kk] for kk in v if kk != "values"}
                        for k, v in summary["dynamics"].items()
                    },
                    "values": {k: v["values"] for k, v in summary["dynamics"].items()},
                    "wall_time_s": summary["wall_time_s"],
                }
            )
        results[name] = rows
    return results


def range_study(name: str, tables: dict, seeds: int, holds: list[str]) -> dict:
    results: dict = {}
    for hold in holds:
        for table, times in tables.items():
            rows = {}
            for t in times:
                rows[str(t)] = []
                for seed in range(seeds):
                    config = cfg.load(
                        name,
                        [f"sdql.sample_times=[{t}]", f"run.seed={seed}", f'learning.hold="{hold}"'],
                    )
                    learner = cfg.build_learner(config).learn(config["learning"]["episodes"])
                    rows[str(t)].append(_estimate(learner)["heading"])
            results[f"{hold}/{table}"] = rows
    return results


def noise_study(seeds: int) -> dict:
    out: dict = {}
    for name, sigmas in (
        ("fodl-sample-times", [0.0, 0.005, 0.01, 0.05]),
        ("sodl-sample-times", [0.0, 0.005, 0.01, 0.05]),
    ):
        for sigma in sigmas:
            rows = []
            for seed in range(seeds):
                config = cfg.load(name, [f"dynamics.noise={sigma}", f"run.seed={seed}"])
                learner = cfg.build_learner(config)
                began = time.perf_counter()
                learner.learn(config["learning"]["episodes"])
                est = _estimate(learner)["heading"]
                est["rl_seconds"] = time.perf_counter() - began
                rows.append(est)
            out[f"{name}/sigma={sigma}"] = rows
    return out


def rate_source_study(seeds: int) -> dict:
    out: dict = {}
    for source in ("model", "difference", "state", "zero"):
        rows = []
        for seed in range(seeds):
            states = '[{name="heading", order=2, rate_source="' + source + '"}]'
            config = cfg.load(
                "sodl-sample-times",
                [f"dynamics.states={states}", f"run.seed={seed}", "system.zeta_heading=0.8"],
            )
            rows.append(_estimate(cfg.build_learner(config).learn(500))["heading"])
        out[source] = rows
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--out", type=Path, default=Path("runs/chapter4"))
    parser.add_argument("--only", choices=["main", "ranges", "noise", "rate"], default=None)
    args = parser.parse_args()
    results: dict = {}
    if args.only in (None, "main"):
        results["main"] = main_runs(args.seeds, args.out)
    if args.only in (None, "ranges"):
        results["fodl_ranges"] = range_study(
            "fodl-sample-times", FODL_TIMES, args.seeds, ["exact", "rounded"]
        )
        results["sodl_ranges"] = range_study("sodl-sample-times", SODL_TIMES, args.seeds, ["exact"])
    if args.only in (None, "noise"):
        results["noise"] = noise_study(args.seeds)
    if args.only in (None, "rate"):
        results["rate_sources"] = rate_source_study(args.seeds)
    print(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
