"""Mode learning over seeds: truth (eigenvalues of A), sdql's refined modes, ERA and N4SID.

Each seed trains the config (SDQL with ``dynamics.modes``) in this process and writes,
per mode (fastest first), the truth, sdql's grid and refined estimates, ERA's and
N4SID's on the same transitions, and the run's greedy success. With ``--frozen N`` each
seed then learns the modes again over N episodes under that run's frozen greedy policy
(``dynamics.policy``, ε = 0), as Alg. 4.1/4.3 do. Whether an estimate meets the issue's
target (fast pair: 5% ω_n, 10% ζ; slow pair: 10% ω_n, 0.02 ζ absolute) is judged when
the JSON is rendered, by ``sdql.reproduction.beyond_modes.meets``.

Usage::

    python benchmarks/mode_runs.py CONFIG --seeds 0 1 2 3 4 [--set KEY=VALUE ...] \\
        [--names FAST SLOW] [--frozen EPISODES] --out FILE.json

The stored runs of ``docs/linear-and-modes.md`` (``BLOCKS`` render its blocks from them)::

    python benchmarks/mode_runs.py aircraft-pitch --names "short period" phugoid \\
        --frozen 400 --out docs/linear-and-modes/aircraft-pitch.json
    python benchmarks/mode_runs.py aircraft-pitch --names "short period" phugoid \\
        --set dynamics.noise=0.0001 --out docs/linear-and-modes/aircraft-pitch-noise.json
"""

from __future__ import annotations

import argparse
import json
import math
import shlex
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from sdql.experiments import config as cfg
from sdql.learn.dynamics.modes import match_modes, modes_of_eigenvalues
from sdql.reproduction import beyond_modes as bm

METHODS = {"sdql": "sdql", "era": "ERA", "n4sid": "N4SID"}


def truth_modes(plant: Any) -> list[dict[str, Any]]:
    """Modes of A's eigenvalues, fastest first (oscillatory pairs and real poles)."""
    return modes_of_eigenvalues(plant.eigenvalues)


def meets(mode: dict[str, Any] | None, truth: dict[str, Any], fast: bool) -> bool | None:
    """The issue's aircraft target (None where the method found no mode of the kind)."""
    return None if mode is None else bm.meets(mode, truth, fast)


def learned_modes(learner: Any) -> dict[str, Any]:
    """Per mode of the truth (fastest first), the truth and sdql's grid and refined
    estimates in that slot; with the transitions used and every mode ERA and N4SID found."""
    result = learner.dynamics_results()
    truth = truth_modes(learner.plant)
    rows = []
    for i, mode in enumerate(result["modes"]):
        rows.append(
            {
                "truth": truth[i] if i < len(truth) else None,
                "grid": {k: v for k, v in mode.items() if k not in ("refined", "era", "n4sid")},
                "sdql": {"kind": mode["kind"], **mode["refined"]},
                "era": mode["era"],
                "n4sid": mode["n4sid"],
            }
        )
    return {"modes": rows, "data": result["modes_data"]}


def run(name: str, seed: int, overrides: list[str], frozen: int | None = None) -> dict[str, Any]:
    config = cfg.load(name, [*overrides, f"run.seed={seed}"])
    learner = cfg.build_learner(config)
    learner.learn(config["learning"]["episodes"])
    evaluation = learner.evaluate(config["evaluation"]["episodes"])
    out = {
        "seed": seed,
        **learned_modes(learner),
        "greedy_success": float(evaluation.success_rate),
    }
    if frozen is not None:
        with tempfile.TemporaryDirectory() as folder:
            learner.save(Path(folder) / "checkpoint.npz")
            settings = [f"dynamics.policy={folder}", f"learning.episodes={frozen}"]
            config = cfg.load(name, [*overrides, f"run.seed={seed}", *settings])
            follower = cfg.build_learner(config)
            follower.learn(frozen)
        out["frozen"] = {"episodes": frozen, **learned_modes(follower)}
    return out


# ----------------------------------------------------------------- rendering
def matched(part: dict[str, Any], method: str) -> list[dict[str, Any] | None]:
    """A method's estimate of each mode of the truth: sdql's in its slot; ERA's and
    N4SID's matched to the truth on their own (the nearest of its kind, each used once),
    so a baseline is not judged through the kind sdql chose."""
    if method == "sdql":
        return [m["sdql"] for m in part["modes"]]
    truth = [m["truth"] for m in part["modes"]]
    return match_modes(truth, part["data"][method])


def met(part: dict[str, Any], method: str) -> list[bool]:
    """Per mode of the truth, whether ``method``'s estimate meets the issue's target."""
    found = matched(part, method) if method != "grid" else [m["grid"] for m in part["modes"]]
    return [
        bool(meets(f, m["truth"], fast=i == 0))
        for i, (f, m) in enumerate(zip(found, part["modes"], strict=True))
    ]


def count(parts: list[dict[str, Any]], method: str) -> list[int]:
    """Per mode of the truth, on how many runs ``method`` meets the target."""
    return [sum(col) for col in zip(*(met(p, method) for p in parts), strict=True)]


def _pair(mode: dict[str, Any] | None, digits: int = 4) -> str:
    if mode is None:
        return "none of this kind left"
    if mode["kind"] == "real":
        return f"τ {mode['tau']:.{digits}g}"
    return f"{mode['omega_n']:.{digits}g}, {mode['zeta']:.{digits}g}"


def _listed(items: list[str]) -> str:
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def _modes(modes: list[dict[str, Any]]) -> str:
    """Modes in prose: ``(ω_n, ζ)`` for each pair, then the real poles' τ."""
    pairs = [f"({m['omega_n']:.5g}, {m['zeta']:.5g})" for m in modes if m["kind"] != "real"]
    taus = [f"{m['tau']:.3g} s" for m in modes if m["kind"] == "real"]
    if taus:
        pairs.append(("real poles of τ " if len(taus) > 1 else "a real pole of τ ") + _listed(taus))
    return _listed(pairs) if pairs else "no mode"


def target(names: list[str]) -> str:
    """The issue's target for the fast and the slow pair, in the doc's words."""
    (w_fast, z_fast), (w_slow, z_slow) = bm.FAST_TARGET, bm.SLOW_TARGET
    return (
        f"The target: the {names[0]} within {w_fast:.0%} in ω_n and {z_fast:.0%} in ζ, "
        f"the {names[1]} within {w_slow:.0%} in ω_n and {z_slow:g} in ζ (absolute)."
    )


def counts(parts: list[dict[str, Any]], names: list[str], methods: list[str]) -> list[str]:
    """One line per method: on how many of the runs it meets the target, per mode."""
    lines = []
    for method in methods:
        label = "sdql's grid answer" if method == "grid" else METHODS[method]
        cells = ", ".join(
            f"{n} {c} of {len(parts)}" for n, c in zip(names, count(parts, method), strict=True)
        )
        lines.append(f"- {label} meets the target on: {cells} seeds.")
    return lines


def markdown(data: dict[str, Any], define: bool = True) -> str:
    """The per-seed table and the count of seeds each method meets the target on (and,
    with ``define``, the target)."""
    runs, names = data["runs"], data["names"]
    lines = [
        "| seed | mode | truth ω_n, ζ | sdql refined | sdql grid | ERA | N4SID | greedy success |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in runs:
        era, n4sid = matched(r, "era"), matched(r, "n4sid")
        for i, m in enumerate(r["modes"]):
            success = f"{100 * r['greedy_success']:.1f}%" if i == 0 else ""
            name = names[i] if i < len(names) else f"mode {i + 1}"
            lines.append(
                f"| {r['seed']} | {name} | {_pair(m['truth'], 5)} | {_pair(m['sdql'], 5)} | "
                f"{_pair(m['grid'])} | {_pair(era[i])} | {_pair(n4sid[i])} | {success} |"
            )
    lines += ["", *counts(runs, names, ["sdql", "grid", "era", "n4sid"])]
    notes = [target(names)] if define else []
    if "none of this kind left" in "\n".join(lines):
        notes.append(
            '"None of this kind left": every mode of that kind the baseline found went to '
            "a faster mode of the truth."
        )
    return "\n".join(lines) + ("\n\n" + " ".join(notes) if notes else "")


def period(mode: dict[str, Any]) -> float:
    """The period 2π/ω_d of an oscillatory mode (s)."""
    return 2 * math.pi / (mode["omega_n"] * math.sqrt(1 - mode["zeta"] ** 2))


def frozen(data: dict[str, Any]) -> str:
    """The modes learned under each seed's frozen greedy policy, in a paragraph."""
    runs, names = data["runs"], data["names"]
    parts = [r["frozen"] for r in runs]
    slow = runs[0]["modes"][1]["truth"]
    longer = "longer" if period(slow) > data["max_time"] else "no longer"
    episodes = [p["data"]["episodes"] for p in parts]
    seconds = [
        p["data"]["transitions"] * p["data"]["sample_time"] / n
        for p, n in zip(parts, episodes, strict=True)
    ]
    met_by = "; ".join(
        f"{METHODS[m]} on "
        + ", ".join(f"{n} {c} of {len(parts)}" for n, c in zip(names, count(parts, m), strict=True))
        for m in METHODS
    )
    first = parts[0]
    found = {m: _modes(first["data"][m]) for m in ("era", "n4sid")}
    every = all(all(met(p, "sdql")) for p in parts)
    close = (
        "Noise free, the length of an episode did not stop sdql: every window of r + 1 "
        "samples is an exact equation."
        if every
        else "Even noise free, sdql did not meet the target on every seed under the "
        "frozen policy's short episodes."
    )
    return (
        f"The {names[1]}'s period ({period(slow):.0f} s) is {longer} than "
        f"an episode may last (`task.max_time`, {data['max_time']:g} s). Under each seed's "
        f"frozen greedy policy (`dynamics.policy`, ε = 0, {parts[0]['episodes']:,} episodes; "
        f"the first {parts[0]['data']['transitions']:,} samples held a median over the seeds "
        f"of {np.median(episodes):.0f} [{min(episodes)}, {max(episodes)}] episodes, of about "
        f"{np.median(seconds):.2g} s each), the target was met "
        f"by {met_by} seeds. On seed {runs[0]['seed']} sdql found "
        f"{_modes([m['sdql'] for m in first['modes']])}; ERA found {found['era']}; N4SID "
        f"{found['n4sid']}. {close}"
    )


def noisy(data: dict[str, Any], clean: dict[str, Any], stored_as: str) -> str:
    """The runs with measurement noise: the setting, the table, and what the noise cost
    the slow mode against the noise-free runs."""
    sigma = next(float(s.split("=", 1)[1]) for s in data["set"] if s.startswith("dynamics.noise="))
    names, runs = data["names"], data["runs"]
    seeds = [r["seed"] for r in runs]
    command = ["python", "benchmarks/mode_runs.py", data["config"], "--names", *names]
    for setting in data["set"]:
        command += ["--set", setting]
    command += ["--out", stored_as]
    slow = [c[1] for c in (count(runs, m) for m in METHODS)]
    clean_slow = count(clean["runs"], "sdql")[1]
    by = ", ".join(f"{METHODS[m]} on {c}" for m, c in zip(METHODS, slow, strict=True))
    return (
        f"`{shlex.join(command)}` (seeds {seeds[0]}–{seeds[-1]}; the settings of section 4, "
        f"with measurement noise of σ = {sigma:g} on every recorded state, in its units):\n\n"
        f"{markdown(data, define=False)}\n\n"
        f"The {names[1]}'s target, met noise free by sdql on {clean_slow} of "
        f"{len(clean['runs'])} seeds, is met at σ = {sigma:g} by {by} of {len(runs)}."
    )


def grid_steps(_root: Path) -> str:
    """The steps of sdql's (ω_n, ζ) grid (``sdql.learn.dynamics.modes``)."""
    from sdql.learn.dynamics import modes

    ratio = 10 ** (modes.GRID_DECADES / (modes.N_OMEGAS - 1)) - 1
    return f"ω_n steps of {ratio:.0%}, ζ steps of {0.98 / (modes.N_ZETAS - 1):.2g}"


def _stored(root: Path, name: str) -> dict[str, Any]:
    return json.loads((root / "docs" / "linear-and-modes" / name).read_text("utf-8"))


def _summary_example(root: Path) -> str:
    """``summary.json``'s first mode as the aircraft's seed 0 recorded it."""
    m = _stored(root, "aircraft-pitch.json")["runs"][0]["modes"][0]
    g, r = m["grid"], m["sdql"]

    def baseline(mode: dict[str, Any] | None) -> str:
        if mode is None:
            return "null"
        if mode["kind"] == "real":
            return f'{{"kind": "real", "tau": {mode["tau"]:.4g}}}'
        return f'{{"kind": "oscillatory", "omega_n": {mode["omega_n"]:.4g}, "zeta": {mode["zeta"]:.4g}}}'

    return (
        "\n```json\n"
        f'{{"kind": "{g["kind"]}", "omega_n": {g["omega_n"]:.4g}, "zeta": {g["zeta"]:.4g},\n'
        f' "refined": {{"omega_n": {r["omega_n"]:.5g}, "zeta": {r["zeta"]:.5g}}},\n'
        f' "era": {baseline(m["era"])},\n'
        f' "n4sid": {baseline(m["n4sid"])}}}\n'
        "```\n"
    )


BLOCKS: dict[str, Callable[[Path], str]] = {
    "mode-runs:summary-example": _summary_example,
    "mode-runs:aircraft-pitch": lambda root: (
        "\n\n" + markdown(_stored(root, "aircraft-pitch.json")) + "\n\n"
    ),
    "mode-runs:aircraft-pitch-slow-period": lambda root: (
        f"{period(_stored(root, 'aircraft-pitch.json')['runs'][0]['modes'][1]['truth']):.0f}"
    ),
    "mode-runs:aircraft-pitch-frozen": lambda root: frozen(_stored(root, "aircraft-pitch.json")),
    "mode-runs:grid-steps": grid_steps,
    "mode-runs:aircraft-pitch-noise": lambda root: (
        "\n\n"
        + noisy(
            _stored(root, "aircraft-pitch-noise.json"),
            _stored(root, "aircraft-pitch.json"),
            "docs/linear-and-modes/aircraft-pitch-noise.json",
        )
        + "\n\n"
    ),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("config")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument(
        "--names", nargs="+", default=["fast mode", "slow mode"], help="mode names, fastest first"
    )
    parser.add_argument(
        "--frozen", type=int, metavar="EPISODES", help="then learn under each run's greedy policy"
    )
    args = parser.parse_args()
    max_time = float(cfg.load(args.config, args.overrides)["task"]["max_time"])
    runs = [run(args.config, seed, args.overrides, args.frozen) for seed in args.seeds]
    data = {
        "config": args.config,
        "set": args.overrides,
        "names": args.names,
        "max_time": max_time,
        "runs": runs,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(data, indent=1, default=float) + "\n")
    for r in runs:
        cells = []
        for m in r["modes"]:
            s = m["sdql"]
            cells.append(
                f"{s['kind'][:3]} ω={s.get('omega_n', np.nan):.4g} ζ={s.get('zeta', np.nan):.4g}"
            )
        print(f"seed {r['seed']}: success {r['greedy_success']:.3f} | " + " | ".join(cells))
    print(markdown(data))
    if args.frozen is not None:
        print(frozen(data))


if __name__ == "__main__":
    main()
