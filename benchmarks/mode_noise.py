"""Mode recovery against measurement noise and against a process disturbance.

On ``linear-two-modes`` (two oscillatory modes known by construction), for each level
and seed: SDQL with ``dynamics.modes = 2``; measurement noise is ``dynamics.noise`` (σ
on every recorded state, in its units), the process disturbance ``system.disturbance =
"white"`` with ``system.disturbance_std`` (σ of the force, N(0, σ²) per sample, unknown
to the identification). Writes per run the relative ω_n error and the absolute ζ error
of each mode for sdql, ERA and N4SID (None where a method found no mode of that kind).

Usage::

    python benchmarks/mode_noise.py --seeds 0 1 2 --out FILE.json

``docs/linear-and-modes.md`` renders its table and the sentences reading it (``BLOCKS``)
from ``python benchmarks/mode_noise.py --out docs/linear-and-modes/mode-noise.json``.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from sdql.experiments import config as cfg
from sdql.learn.dynamics.modes import match_modes, modes_of_eigenvalues

NOISE = (0.0, 0.0003, 0.001, 0.01)
DISTURBANCE = (0.1, 1.0)
PAIRS = ("fast pair", "slow pair")
METHODS = {"sdql": "sdql", "era": "ERA", "n4sid": "N4SID"}


def errors(mode: dict[str, Any] | None, truth: dict[str, Any]) -> dict[str, float] | None:
    if mode is None or mode["kind"] != truth["kind"]:
        return None
    return {
        "omega_rel": abs(mode["omega_n"] / truth["omega_n"] - 1),
        "zeta_abs": abs(mode["zeta"] - truth["zeta"]),
    }


def run(overrides: list[str], seed: int) -> list[dict[str, Any]]:
    config = cfg.load("linear-two-modes", [*overrides, f"run.seed={seed}"])
    learner = cfg.build_learner(config)
    learner.learn(config["learning"]["episodes"])
    truth = modes_of_eigenvalues(learner.plant.eigenvalues)
    result = learner.dynamics_results()
    learned = [{"kind": m["kind"], **m["refined"]} for m in result["modes"]]
    # Each method's modes are matched to the truth on their own (a baseline is not
    # judged through the kind sdql chose).
    matched = {
        "sdql": match_modes(truth, learned),
        "era": match_modes(truth, result["modes_data"]["era"]),
        "n4sid": match_modes(truth, result["modes_data"]["n4sid"]),
    }
    return [{k: errors(v[i], t) for k, v in matched.items()} for i, t in enumerate(truth)]


def summarize(rows: list[dict[str, Any]]) -> str:
    """Per level and method: median ω_n error (%) and ζ error of each mode over the seeds,
    and on how many seeds the method found a mode of the right kind."""
    levels = sorted({(r["noise"], r["disturbance"]) for r in rows})
    lines = [
        "| measurement σ | disturbance σ | method | fast mode: ω_n err, ζ err (found) | slow mode: ω_n err, ζ err (found) |",
        "|---|---|---|---|---|",
    ]
    for noise, dist in levels:
        runs = [r for r in rows if (r["noise"], r["disturbance"]) == (noise, dist)]
        for method in ("sdql", "era", "n4sid"):
            cells = []
            for i in range(2):
                found = [r["modes"][i][method] for r in runs if r["modes"][i][method] is not None]
                if not found:
                    cells.append(f"— (0/{len(runs)})")
                    continue
                w = 100 * float(np.median([f["omega_rel"] for f in found]))
                z = float(np.median([f["zeta_abs"] for f in found]))
                cells.append(f"{w:.3g}%, {z:.3g} ({len(found)}/{len(runs)})")
            label = METHODS[method]
            lines.append(f"| {noise:g} | {dist:g} | {label} | {cells[0]} | {cells[1]} |")
    return "\n".join(lines)


def _found(
    rows: list[dict[str, Any]], noise: float, dist: float, method: str, i: int
) -> tuple[list[dict[str, float]], int]:
    """``method``'s errors on mode ``i`` at one level, one per seed it found the mode on,
    and the number of seeds run there."""
    runs = [r for r in rows if (r["noise"], r["disturbance"]) == (noise, dist)]
    return [r["modes"][i][method] for r in runs if r["modes"][i][method] is not None], len(runs)


def reading(rows: list[dict[str, Any]]) -> str:
    """What the table says, computed from the rows: for each pair, the largest measurement
    σ up to which sdql found it on every seed (and its median error there) and the levels
    where it missed a seed; which methods found the slow pair under each disturbance."""
    noises = sorted({r["noise"] for r in rows if r["disturbance"] == 0})
    disturbances = sorted({r["disturbance"] for r in rows if r["disturbance"] > 0})
    parts = []
    for i, pair in enumerate(PAIRS):
        every = []
        for sigma in noises:
            found, n = _found(rows, sigma, 0.0, "sdql", i)
            if len(found) < n:
                break
            every.append((sigma, found))
        text = f"the {pair}"
        if every and every[-1][0] > 0:
            sigma, found = every[-1]
            w = 100 * float(np.median([f["omega_rel"] for f in found]))
            z = float(np.median([f["zeta_abs"] for f in found]))
            upto = "at every σ measured, up to" if sigma == noises[-1] else "up to σ ="
            text += (
                f" on every seed {upto} {sigma:g} (median error there {w:.2g}% in ω_n and "
                f"{z:.2g} in ζ)"
            )
        elif every:
            text += " on every seed noise free only"
        else:
            text += " on not every seed even noise free"
        missed = [
            f"{n - len(found)} of {n} at σ = {sigma:g}"
            for sigma in noises[len(every) :]
            for found, n in [_found(rows, sigma, 0.0, "sdql", i)]
            if len(found) < n
        ]
        if missed:
            text += ", and missed it on " + ", ".join(missed)
        parts.append(text)
    sentences = [f"With measurement noise, sdql found {parts[0]}; {parts[1]}."]
    if disturbances:
        cells = []
        for method, label in METHODS.items():
            counts = []
            for sigma in disturbances:
                found, n = _found(rows, 0.0, sigma, method, 1)
                counts.append(f"{len(found)} of {n} at {sigma:g} N")
            cells.append(f"{label} on " + ", ".join(counts))
        sentences.append(
            "Under the process disturbance, the slow pair was found by " + "; ".join(cells) + "."
        )
    seeds = len({r["seed"] for r in rows})
    sentences.append(
        f"{seeds} seed{'s' if seeds > 1 else ''} per level: indications, not distributions."
    )
    return " ".join(sentences)


def _block(root: Path) -> str:
    rows = json.loads((root / "docs/linear-and-modes/mode-noise.json").read_text("utf-8"))
    return f"\n\n{summarize(rows)}\n\n{reading(rows)}\n\n"


BLOCKS: dict[str, Callable[[Path], str]] = {"mode-noise:linear-two-modes": _block}


def _rows_of_log(path: Path) -> list[dict[str, Any]]:
    """The rows a (possibly unfinished) run printed, one Python literal per line."""
    return [
        eval(line, {"np": np}) for line in path.read_text().splitlines() if line.startswith("{")
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--out", type=Path)
    parser.add_argument("--summarize", type=Path, help="print the table of a run's printed log")
    args = parser.parse_args()
    if args.summarize:
        print(summarize(_rows_of_log(args.summarize)))
        return
    rows = []
    for sigma in NOISE:
        for seed in args.seeds:
            rows.append(
                {
                    "noise": sigma,
                    "disturbance": 0.0,
                    "seed": seed,
                    "modes": run([f"dynamics.noise={sigma}"], seed),
                }
            )
            print(rows[-1], flush=True)
    for sigma in DISTURBANCE:
        for seed in args.seeds:
            extra = ["system.disturbance=white", f"system.disturbance_std={sigma}"]
            rows.append(
                {"noise": 0.0, "disturbance": sigma, "seed": seed, "modes": run(extra, seed)}
            )
            print(rows[-1], flush=True)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(rows, indent=1, default=float) + "\n")
    print(summarize(rows))
    print(reading(rows))


if __name__ == "__main__":
    main()
