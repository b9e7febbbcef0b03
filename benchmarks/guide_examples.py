"""The guide's double-integrator figures, measured by running its commands as written.

``docs/your-own-system.md`` quotes what three of its commands report on the worked
example (``examples/double_integrator.py``):

- section 2, ``python examples/double_integrator.py``: which candidate T the workable
  search found workable, the largest, the training episodes it took, the loaded
  learner's greedy success, and how long the script takes the first time (numba
  compiles) and later (it loads numba's cache);
- section 3, ``PYTHONPATH=examples sdql train examples/double_integrator.toml``: the T
  the command line chose (section 4 compares the range study with it);
- section 4, ``PYTHONPATH=examples sdql range examples/double_integrator.toml --seeds 3``:
  the median greedy success per candidate and the largest workable T by the range
  study's own criterion (the median over the seeds of the one-sided lower bound of the
  success reaches the target).

This runs each command from the project root as the guide writes it (through ``bash``,
with ``python`` this interpreter), the two ``sdql`` commands with ``--out`` in a scratch
folder, and stores what they report in ``docs/guide/double-integrator.json``: the
example's own result (it writes its search summary and evaluation as JSON when
``DOUBLE_INTEGRATOR_JSON`` names a file), the run's ``summary.json`` and the study's
``range.json``. :data:`BLOCKS` render the guide's sentences from that file.

Timing: the wall time of the example's process, from its launch (interpreter start-up
and imports included) to its exit. The first run has a ``NUMBA_CACHE_DIR`` that is
empty, as on a machine where sdql never ran: numba compiles sdql's loop and the
plant's functions and saves them there. Each later run (``--cached``, 3 by default)
uses the same folder and loads them; the median is quoted. Every run trains the same
seed, so all report the same result (checked). The ``sdql`` commands run after them,
in the same cache.

Usage::

    nice -n 5 python benchmarks/guide_examples.py [--out runs/guide-examples] [--docs docs]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import time
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

from sdql.reproduction.document import wrap

ROOT = Path(__file__).resolve().parents[1]
STORED = "docs/guide/double-integrator.json"
CONFIG = "examples/double_integrator.toml"

#: The guide's commands, as it writes them (``{out}``: its run folder under ``runs/``).
EXAMPLE = "python examples/double_integrator.py"
TRAIN = f"PYTHONPATH=examples sdql train {CONFIG} --out {{out}}"
RANGE = f"PYTHONPATH=examples sdql range {CONFIG} --seeds 3 --out {{out}}"
GUIDE_OUT = {"train": "runs/double-integrator", "range": "runs/range-double-integrator"}


# ------------------------------------------------------------------------ measuring
def environment(cache: Path, **extra: str) -> dict[str, str]:
    env = dict(os.environ)
    # `sdql` and `python` are the ones of this interpreter, as tests/test_guide.py runs them.
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    env.pop("PYTHONPATH", None)
    env["NUMBA_CACHE_DIR"] = str(cache)
    env.update(extra)
    return env


def timed(command: str, env: dict[str, str], log: Path) -> float:
    """Run ``command`` through bash from the project root; its wall time in s (from the
    launch of the process to its exit). Its output goes to ``log``; a failure stops."""
    if command.startswith("python "):
        command = f"{sys.executable} {command[len('python ') :]}"
    start = time.perf_counter()
    result = subprocess.run(
        ["bash", "-c", command], cwd=ROOT, env=env, capture_output=True, text=True
    )
    seconds = time.perf_counter() - start
    log.write_text(f"$ {command}\n{result.stdout}\n--- stderr\n{result.stderr}", "utf-8")
    if result.returncode != 0:
        raise SystemExit(f"{command} failed with status {result.returncode}; see {log}")
    print(f"{seconds:7.1f} s  {command}", flush=True)
    return seconds


def example_runs(out: Path, cache: Path, cached: int) -> dict[str, Any]:
    """The example script once with an empty numba cache, then ``cached`` times more."""
    seconds, results = [], []
    for i in range(1 + cached):
        result = out / f"example-{i}.json"
        env = environment(cache, DOUBLE_INTEGRATOR_JSON=str(result))
        seconds.append(timed(EXAMPLE, env, out / f"example-{i}.log"))
        results.append(json.loads(result.read_text("utf-8")))
    return {
        "command": EXAMPLE,
        "result": results[0],
        "identical_results": all(r == results[0] for r in results[1:]),
        "timing": {
            "measures": "wall time of the process, from its launch to its exit",
            "first_s": seconds[0],
            "first_cache": "an empty NUMBA_CACHE_DIR",
            "cached_s": seconds[1:],
            "cached_median_s": statistics.median(seconds[1:]) if cached else None,
        },
    }


def train_run(out: Path, cache: Path) -> dict[str, Any]:
    folder = out / "double-integrator"
    seconds = timed(TRAIN.format(out=folder), environment(cache), out / "train.log")
    summary = json.loads((folder / "summary.json").read_text("utf-8"))
    return {
        "command": TRAIN.format(out=GUIDE_OUT["train"]),
        "wall_time_s": seconds,
        "selection": summary["selection"],
        "episodes": summary["episodes"],
        "evaluation": summary["evaluation"]["best"],
    }


def range_run(out: Path, cache: Path) -> dict[str, Any]:
    folder = out / "range-double-integrator"
    seconds = timed(RANGE.format(out=folder), environment(cache), out / "range.log")
    return {
        "command": RANGE.format(out=GUIDE_OUT["range"]),
        "wall_time_s": seconds,
        "study": json.loads((folder / "range.json").read_text("utf-8")),
    }


def measure(out: Path, cached: int) -> dict[str, Any]:
    if out.exists():
        shutil.rmtree(out)
    cache = out / "numba-cache"
    cache.mkdir(parents=True)
    import numba

    config = tomllib.loads((ROOT / CONFIG).read_text("utf-8"))
    return {
        "machine": {
            "cpus": os.cpu_count(),
            "load_average_at_start": list(os.getloadavg()),
            "python": platform.python_version(),
            "numba": numba.__version__,
            "platform": platform.platform(),
        },
        "config": {"system": config["system"], "task": config["task"]},
        "example": example_runs(out, cache, cached),
        "train": train_run(out, cache),
        "range": range_run(out, cache),
    }


# ------------------------------------------------------------------------- rendering
def _pct(x: float) -> str:
    """A rate in percent, one decimal (``100%`` and ``0%`` without it)."""
    text = f"{100 * x:.1f}"
    return (text[:-2] if text in ("100.0", "0.0") else text) + "%"


def _level(x: float) -> str:
    """A setting in percent as given: 0.95 -> ``95%``."""
    return f"{round(100 * x, 6):g}%"


def _t(t: float | str) -> str:
    return f"{float(t):g}"


def _listed(items: list[str]) -> str:
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def _times(times: list[float | str]) -> str:
    """``0.05, 0.1 and 0.2 s``."""
    return _listed([_t(t) for t in times]) + " s"


def _seconds(x: float) -> str:
    return f"{x:.0f}" if x >= 1.5 else f"{x:.1f}"


def _machine(data: dict[str, Any]) -> str:
    machine = data["machine"]
    return (
        f"this machine has {machine['cpus']} cores, shared with other work: load average "
        f"{machine['load_average_at_start'][0]:.1f} when it started"
    )


def _stored(root: Path) -> dict[str, Any]:
    return json.loads((root / STORED).read_text("utf-8"))


def _not_workable(t: str, candidate: dict[str, Any]) -> str:
    status, episodes = candidate["status"], candidate["episodes"]
    if status == "unworkable":
        return f"{_t(t)} s is not (after its {episodes:,} episodes)"
    if status == "untried":
        return f"{_t(t)} s was not tried"
    return f"{_t(t)} s was {status} after {episodes:,} episodes"


def example_sentence(data: dict[str, Any]) -> str:
    """Section 2: what ``python examples/double_integrator.py`` reported, and its timings."""
    example = data["example"]
    result, timing = example["result"], example["timing"]
    selection, evaluation = result["selection"], result["evaluation"]
    candidates = selection["candidates"]
    workable = [t for t, c in candidates.items() if c["status"] == "workable"]
    others = [_not_workable(t, c) for t, c in candidates.items() if c["status"] != "workable"]
    criterion = (
        f"greedy success confirmed to reach {_level(selection['target'])} over "
        f"{selection['confirm_episodes']:,} fresh rollouts, at "
        f"{_level(selection['confidence'])} confidence"
    )
    if not workable:
        found = f"no T is workable (none has its {criterion})"
    else:
        verb = "is" if len(workable) == 1 else "are"
        found = f"T = {_times(workable)} {verb} workable (their {criterion})"
        if others:
            found += " and " + _listed(others)
    best = selection["largest_workable"]
    largest = (
        f"the largest workable T is {_t(best)} s"
        if best is not None
        else f"it reports the candidate measured best, {_t(result['best_sample_time'])} s"
    )
    low, high = evaluation["success_ci95"]
    measured = (
        f"On this machine it prints that {found}, so {largest}, reached after "
        f"{result['episodes']:,} episodes in all, and the loaded learner's greedy success "
        f"over {evaluation['episodes']:,} rollouts at {_t(evaluation['sample_time'])} s is "
        f"{_pct(evaluation['success_rate'])} (95% CI {_pct(low)[:-1]}–{_pct(high)})."
    )
    cached = timing["cached_s"]
    timings = (
        " The first run, with numba's cache empty, compiles the loop and the new plant's "
        f"functions (about {_seconds(timing['first_s'])} s from launch to exit)"
    )
    if cached:
        spread = f"{min(cached):.1f}–{max(cached):.1f} s" if len(cached) > 1 else ""
        timings += (
            "; later runs load them from numba's cache and take about "
            f"{_seconds(timing['cached_median_s'])} s (the median of {len(cached)} runs"
            + (f", {spread})" if spread else ")")
        )
    if not example["identical_results"]:
        timings += ", though not every run reported the same result"
    source = (
        " (Measured by `benchmarks/guide_examples.py`, which runs the command as written and "
        f"stores what it reports in `{STORED}`; {_machine(data)}.)"
    )
    return wrap(measured + timings + "." + source)


def range_sentence(data: dict[str, Any]) -> str:
    """Section 4: the range study's median success per T and its largest workable T,
    against the T the example (section 2) and ``sdql train`` (section 3) chose."""
    study = data["range"]["study"]
    times = study["sample_times"]
    rollouts = sorted({r["rollouts"] for r in study["runs"]})
    medians = [
        f"{_pct(m)} at {_t(t)} s" for t, m in zip(times, study["median_success"], strict=True)
    ]
    workable = [t for t, w in zip(times, study["workable"], strict=True) if w]
    unworkable = [t for t, w in zip(times, study["workable"], strict=True) if not w]
    if not workable:
        found = "no T is workable"
    elif not unworkable:
        found = f"every T is workable, and the largest is {_t(study['largest_workable'])} s"
    else:
        verb = ("is", "are")
        found = (
            f"T = {_times(workable)} {verb[len(workable) > 1]} workable and "
            f"{_times(unworkable)} {verb[len(unworkable) > 1]} not, so the largest workable T "
            f"is {_t(study['largest_workable'])} s"
        )
    truth = study["largest_workable"]
    chosen = {
        "section 2's script": data["example"]["result"]["selection"]["largest_workable"],
        "section 3's `sdql train`": data["train"]["selection"]["largest_workable"],
    }
    alike = "section 2's script and section 3's `sdql train` alike"
    if truth is not None and all(t == truth for t in chosen.values()):
        verdict = f"the one SDQL chose ({alike})"
    elif len(set(chosen.values())) == 1:
        t = next(iter(chosen.values()))
        verdict = f"while SDQL chose {'no T' if t is None else _t(t) + ' s'} ({alike})"
    else:
        verdict = "while SDQL chose " + _listed(
            [f"{'no T' if t is None else _t(t) + ' s'} ({who})" for who, t in chosen.items()]
        )
    text = (
        f"Measured ({study['seeds']} seeds, fixed-T runs of {study['episodes']:,} episodes "
        f"from scratch, each evaluated over {'/'.join(f'{n:,}' for n in rollouts)} greedy "
        f"rollouts): median greedy success {_listed(medians)}. A T is workable when the "
        f"median over the seeds of the one-sided {_level(study['confidence'])} lower bound "
        f"(Clopper–Pearson) of its success reaches the {_level(study['target'])} target: "
        f"{found}, {verdict}."
    )
    above = [t for t in unworkable if truth is not None and t > truth]
    if above:
        # How far one held push moves the mass from rest, against the goal's width.
        t, system, task = min(above), data["config"]["system"], data["config"]["task"]
        push = 0.5 * task["force"] / system["mass"] * t**2
        if push > 2 * task["tolerance"]:
            text += (
                f" (At {_t(t)} s a held push moves the mass {push:.2g} m, more than the "
                f"±{task['tolerance']:g} m goal is wide.)"
            )
    # Where section 2's search (one run, by its own test) judged a candidate otherwise
    # than the range study's median over the seeds.
    searched = data["example"]["result"]["selection"]["candidates"]
    by_search = {float(t) for t, c in searched.items() if c["status"] == "workable"}
    also = sorted(by_search - set(workable))
    missed = sorted(set(workable) & {float(t) for t in searched} - by_search)
    if also or missed:
        parts = [f"counted {_times(also)} workable as well"] if also else []
        parts += [f"did not count {_times(missed)} workable"] if missed else []
        text += f" Section 2's search (one run, its own test) {_listed(parts)}."
    text += (
        " `range.png` in the study folder plots success against T per seed (this study is "
        "run, as written, by `benchmarks/guide_examples.py`)."
    )
    return wrap(text)


#: The guide's double-integrator sentences, rendered from ``STORED`` under a root.
BLOCKS: dict[str, Callable[[Path], str]] = {
    "guide.double-integrator-example": lambda root: example_sentence(_stored(root)),
    "guide.double-integrator-range": lambda root: range_sentence(_stored(root)),
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "runs" / "guide-examples")
    parser.add_argument("--docs", type=Path, default=ROOT / "docs")
    parser.add_argument("--cached", type=int, default=3, help="runs after the first (default 3)")
    args = parser.parse_args(argv)
    data = measure(args.out.resolve(), args.cached)
    path = args.docs / "guide" / "double-integrator.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2) + "\n", "utf-8")
    print(f"wrote {path}")
    print(example_sentence(data))
    print(range_sentence(data))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
