"""``sdql sweep``: one config over the cartesian product of parameter grids × seeds.

A sweep is a list of :class:`RunSpec` (a resolved config and a run folder each), run
on a :mod:`sdql.distribute` backend. Every config is resolved before anything runs, so
a bad grid value stops the sweep with nothing written. The sweep folder holds one run
folder per run, and ``sweep.csv`` / ``sweep.json`` with one row per run: its grid values,
seed, status and the main figures of its summary.

Seeds: ``--seeds N`` gives run ``i`` the ``i``-th seed of ``SeedSequence(root).spawn(N)``,
with ``root`` the config's ``run.seed``; the same seeds serve every grid point, so grid
points are compared on the same random streams. A grid over ``run.seed`` sets the seeds
by hand instead.

Running the same sweep again resumes it: finished runs are read back, interrupted ones
resume from their checkpoints and runs that failed are tried again.
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sdql import _io, interrupts
from sdql import progress as _progress
from sdql._io import read_toml_file
from sdql.distribute import (
    STOP_GRACE_S,
    Backend,
    Progress,
    SerialBackend,
    make_backend,
    spawn_seeds,
)
from sdql.errors import ConfigError, WriteFailed
from sdql.experiments import config as cfg
from sdql.experiments import runner, toml_out

TABLE_CSV = "sweep.csv"
TABLE_JSON = "sweep.json"
#: Version of the ``sweep.json`` layout.
TABLE_VERSION = 1
SEED_KEY = "run.seed"

#: One grid: a dotted config key and the values it takes.
Grid = list[tuple[str, list[Any]]]


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: where it goes, what it trains, and what it stands for."""

    name: str  # the run folder, relative to the sweep folder
    config: dict[str, Any]  # resolved
    labels: dict[str, Any]  # the grid values by key, and the seed index
    root: str  # the sweep folder
    evaluate: bool = True
    figures: bool = True
    extra: dict[str, Any] = field(default_factory=dict)  # for callers, e.g. reproduce

    @property
    def folder(self) -> Path:
        return Path(self.root) / self.name


# ------------------------------------------------------------------ planning
def split_values(text: str) -> list[str]:
    """Split ``v1,v2,...`` at the commas outside brackets, braces and quotes."""
    parts: list[str] = []
    current: list[str] = []
    depth, quote = 0, ""
    for char in text:
        if quote:
            quote = "" if char == quote else quote
        elif char in "\"'":
            quote = char
        elif char in "[{":
            depth += 1
        elif char in "]}":
            depth -= 1
        elif char == "," and depth == 0:
            parts.append("".join(current))
            current = []
            continue
        current.append(char)
    parts.append("".join(current))
    return [p.strip() for p in parts]


def parse_grid(items: list[str]) -> Grid:
    """``--grid key=v1,v2,...`` items as (key, values); each value is read as TOML."""
    grid: Grid = []
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--grid takes key=v1,v2,..., got {item!r}")
        key, text = (part.strip() for part in item.split("=", 1))
        if not all(key.split(".")):
            raise ConfigError(f"--grid key must be section.key, got {key!r}")
        if any(key == k for k, _ in grid):
            raise ConfigError(f"--grid {key} is given twice; list all its values in one --grid")
        texts = split_values(text)
        if not text or any(not t for t in texts):
            raise ConfigError(f"--grid {key} has an empty value; give key=v1,v2,...")
        values = [cfg.parse_override(f"{key}={t}")[1] for t in texts]
        seen = [toml_out.value(v) for v in values]
        if len(set(seen)) != len(seen):
            raise ConfigError(f"--grid {key} lists a value twice: {text}")
        grid.append((key, values))
    return grid


def _slug(value: Any) -> str:
    text = value if isinstance(value, str) else toml_out.value(value)
    return re.sub(r"_+", "_", re.sub(r"[^A-Za-z0-9.+=-]", "_", text)).strip("_") or "_"


def run_name(labels: dict[str, Any]) -> str:
    """The run folder's name: ``key=value`` pairs joined by commas."""
    parts = [
        f"seed{value}" if key == "seed" else f"{key}={_slug(value)}"
        for key, value in labels.items()
    ]
    return ",".join(parts) or "run"


def plan(
    source: str,
    grid: Grid,
    seeds: int | None,
    overrides: list[str],
    out: Path,
    prefix: str = "",
    evaluate: bool = True,
    figures: bool = True,
    extra: dict[str, Any] | None = None,
) -> list[RunSpec]:
    """Every run of a sweep, resolved and validated; :class:`ConfigError` if any is invalid."""
    raw = cfg.apply_overrides(cfg.load_raw(source), overrides)
    base = cfg.resolve(raw)  # the base config alone first: its errors name no grid point
    keys = [key for key, _ in grid]
    if seeds is not None and (isinstance(seeds, bool) or seeds < 1):
        raise ConfigError(f"--seeds must be an integer >= 1, got {seeds}")
    if SEED_KEY in keys and seeds is not None:
        raise ConfigError(f"give --seeds or a --grid over {SEED_KEY}, not both")
    seed_runs: list[tuple[int | None, int | None]] = (
        [(None, None)]
        if SEED_KEY in keys
        else list(enumerate(spawn_seeds(base["run"]["seed"], seeds or 1)))
    )
    specs = []
    for combo in itertools.product(*(values for _, values in grid)):
        point = dict(zip(keys, combo, strict=True))
        point_overrides = [f"{key}={toml_out.value(value)}" for key, value in point.items()]
        for index, seed in seed_runs:
            labels = dict(point)
            run_overrides = list(point_overrides)
            if index is not None:
                labels["seed"] = index
                run_overrides.append(f"{SEED_KEY}={seed}")
            try:
                config = cfg.resolve(cfg.apply_overrides(raw, run_overrides))
            except ConfigError as error:
                where = ", ".join(f"{k}={toml_out.value(v)}" for k, v in point.items())
                raise ConfigError(f"grid point {where}: {error}") from None
            specs.append(
                RunSpec(
                    prefix + run_name(labels),
                    config,
                    labels,
                    str(out),
                    evaluate,
                    figures,
                    dict(extra or {}),
                )
            )
    names = [s.name for s in specs]
    if len(set(names)) != len(names):
        raise ConfigError("two grid points give the same run folder name; make the values differ")
    return specs


def check_folders(specs: list[RunSpec]) -> None:
    """Refuse, before anything is written, run folders that hold a different run."""
    for spec in specs:
        folder = spec.folder
        if folder.exists() and not folder.is_dir():
            raise ConfigError(f"{folder} is a file, where the sweep puts a run folder")
        stored_path = folder / runner.CONFIG_FILE
        if not stored_path.is_file():
            continue
        stored = cfg.resolve(read_toml_file(stored_path, "run config"))
        stored = cfg.unstated(stored, spec.config)  # the rule "auto" chose, as "auto"
        difference = runner.config_difference(stored, spec.config)
        if difference is not None:
            raise ConfigError(
                f"{folder} holds a run whose config differs at {difference}; "
                "rerun the sweep with the same settings or choose another --out"
            )
        try:
            done = json.loads((folder / runner.SUMMARY_FILE).read_text("utf-8"))["episodes"]
        except (OSError, ValueError, KeyError, TypeError):
            continue  # no finished run yet: the checkpoint, if any, is checked on resume
        # A workable search may use several times learning.episodes (its budget per
        # candidate); only a fixed budget can be below what was run.
        if (
            spec.config["sdql"]["selection"] == "value"
            and done > spec.config["learning"]["episodes"]
        ):
            raise ConfigError(
                f"{folder} has run {done} episodes; learning.episodes must be >= {done}"
            )


# ------------------------------------------------------------------ running
def execute(spec: RunSpec) -> dict[str, Any]:
    """Train (or finish) one run and return its figures; runs in a worker."""
    summary = runner.train_or_resume(
        spec.config, spec.folder, evaluate=spec.evaluate, figures=spec.figures
    )
    return figures_of(summary)


def figures_of(summary: dict[str, Any]) -> dict[str, Any]:
    """The main figures of a run summary, flat, for one table row."""
    best = summary["best_sample_time"]
    row: dict[str, Any] = {
        "episodes": summary["episodes"],
        "best_sample_time": best,
        "selection": summary.get("selection", {}).get("rule", "value"),
        "best_value": summary["sample_time_values"].get(f"{best:g}"),
    }
    evaluation = summary.get("evaluation", {}).get("best")
    if evaluation:
        row["success_rate"] = evaluation["success_rate"]
        row["success_ci95_low"], row["success_ci95_high"] = evaluation["success_ci95"]
    for state, result in summary.get("dynamics", {}).items():
        if state == "modes":  # a list, fastest first: one column per mode parameter
            for i, mode in enumerate(result):
                for key in ("omega_n", "zeta", "tau"):
                    if key in mode:
                        row[f"modes.{i}.{key}"] = mode[key]
            continue
        for key, value in result.items():
            if key.endswith("_hat"):
                row[f"{state}.{key}"] = value
        for key, value in result.get("refined", {}).items():
            row[f"{state}.refined_{key}"] = value
    return row


def compile_ahead(configs: list[dict[str, Any]]) -> None:
    """Compile (or load) the loops these configs need, once each, in this process.

    The compiled loops land in numba's disk cache (see :mod:`sdql.compiled`), so the
    workers, forked, spawned or Ray's on this machine, load them instead of each
    compiling the same code at the same time. Nothing is written besides the cache.
    Each loop is a line of progress (a compile can take a minute).
    """
    done: set[tuple[int, ...]] = set()
    learners = []
    for config in configs:
        learner = cfg.build_learner(config)
        # Pairs share the loop itself; what tells two configs' code apart is the set.
        functions = tuple(id(f) for f in learner.compiled_functions())
        if functions not in done:
            done.add(functions)
            learners.append((config["name"], learner))
    _progress.note(
        f"compiling or loading {_progress.plural(len(learners), 'training loop')} "
        "before the runs fan out"
    )
    for n, (name, learner) in enumerate(learners, start=1):
        began = time.perf_counter()
        with _progress.ticking(f"compiling or loading training loop {n}/{len(learners)} ({name})"):
            learner.learn(0)
            learner.evaluate(1)
        seconds = time.perf_counter() - began
        _progress.note(
            f"training loop {n}/{len(learners)} ({name}) ready in {_progress.duration(seconds)}"
        )


def run(
    specs: list[RunSpec],
    out: Path,
    backend: Backend | None = None,
    progress: Progress | None = None,
    meta: dict[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """Run the specs (skipping finished ones), write the tables, return their rows.

    ``progress(done, total, failed)`` follows the runs (by default the command's
    reporter, :func:`sdql.progress.current`). A run that fails, a write refused by the
    system included, is a failed row with its error; a run interrupted by a signal to
    its worker is an ``interrupted`` row; running the sweep again resumes both.
    """
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file; give a folder path")
    check_folders(specs)
    backend = backend or SerialBackend()
    report = progress if progress is not None else _progress.current()
    began = time.perf_counter()
    _io.make_folder(out)
    figures: dict[str, dict[str, Any]] = {}
    errors: dict[str, str] = {}
    interrupted: set[str] = set()
    for spec in specs:
        summary = runner.finished_summary(spec.config, spec.folder)
        if summary is not None:
            figures[spec.name] = figures_of(summary)
    todo = [s for s in specs if s.name not in figures]
    skipped = len(specs) - len(todo)
    if report:
        report(skipped, len(specs), 0)
    if not isinstance(backend, SerialBackend) and len(todo) > 1:
        compile_ahead([spec.config for spec in todo])
    if isinstance(report, _progress.Reporter):  # the ETA counts from here: runs, not compiles
        report.restart()

    def step(done: int, _total: int, failed: int) -> None:
        if report:
            report(skipped + done, len(specs), failed)

    try:
        outcomes = backend.map(execute, todo, step)
    except KeyboardInterrupt:
        # The workers stop at the end of a chunk with a checkpoint; a backend that
        # returns before they have (Ray's cancelled tasks run on) is waited for here.
        with interrupts.deferred():
            runner.wait_for_writers([spec.folder for spec in todo], STOP_GRACE_S)
        raise
    for spec, outcome in zip(todo, outcomes, strict=True):
        if outcome.ok:
            figures[spec.name] = outcome.value
        else:
            errors[spec.name] = outcome.error or "failed"
            if outcome.interrupted:
                interrupted.add(spec.name)
    rows = [
        _row(spec, figures.get(spec.name), errors.get(spec.name), spec.name in interrupted)
        for spec in specs
    ]
    meta = {
        **(meta or {}),
        "backend": backend.describe(),
        "runs": len(specs),
        "skipped": skipped,
        "failed": len(errors),
        "wall_time_s": time.perf_counter() - began,
    }
    try:
        write_tables(rows, out, meta)
    except WriteFailed as error:
        raise error.but("every finished run is intact in its folder") from None
    return rows


def _row(
    spec: RunSpec, figures: dict[str, Any] | None, error: str | None, interrupted: bool = False
) -> dict[str, Any]:
    status = "ok" if error is None else "interrupted" if interrupted else "failed"
    return {
        "run": spec.name,
        **spec.labels,
        "run_seed": spec.config["run"]["seed"],
        "status": status,
        "error": error or "",
        **(figures or {}),
    }


def write_tables(rows: list[dict[str, Any]], out: Path, meta: dict[str, Any]) -> None:
    """``sweep.csv`` (the rows) and ``sweep.json`` (the rows and ``meta``), atomically.

    The rows hold no timings, so the same sweep gives the same tables on any backend;
    timings are in ``meta`` and in each run's ``summary.json``.
    """
    columns: list[str] = []
    for row in rows:
        columns.extend(key for key in row if key not in columns)
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, columns, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: _cell(v) for k, v in row.items()})
    _io.atomic_write_text(out / TABLE_CSV, buffer.getvalue())
    _io.atomic_write_json(
        out / TABLE_JSON, {"format_version": TABLE_VERSION, "meta": meta, "runs": rows}
    )


def _cell(value: Any) -> Any:
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, list | dict):
        return json.dumps(value)
    return value


def sweep(
    source: str,
    grid: Grid,
    seeds: int | None,
    overrides: list[str],
    out: Path,
    address: str | None = None,
    workers: int | None = None,
    backend: Backend | None = None,
    progress: Progress | None = None,
    evaluate: bool = True,
    figures: bool = True,
) -> list[dict[str, Any]]:
    """Plan and run a sweep into ``out``; return the table rows.

    The backend is ``backend``, or made from ``address`` and ``workers`` (see
    :func:`sdql.distribute.make_backend`) once every run is known to be valid.
    """
    specs = plan(source, grid, seeds, overrides, out, evaluate=evaluate, figures=figures)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file; give a folder path")
    check_folders(specs)
    meta = {"config": specs[0].config["name"], "grid": dict(grid), "seeds": seeds}
    meta["overrides"] = overrides
    if backend is not None:
        return run(specs, out, backend, progress, meta)
    with make_backend(address, workers) as made:
        return run(specs, out, made, progress, meta)


def format_rows(rows: list[dict[str, Any]]) -> str:
    """The rows as an aligned text table: run, status, best T, success."""
    lines = [("run", "status", "best T [s]", "success")]
    for row in rows:
        success = row.get("success_rate")
        lines.append(
            (
                row["run"],
                row["status"] if row["status"] == "ok" else f"{row['status']}: {row['error']}",
                f"{row['best_sample_time']:g}" if "best_sample_time" in row else "",
                f"{100 * success:.1f}%" if success is not None else "",
            )
        )
    widths = [max(len(line[i]) for line in lines) for i in range(3)]
    return "\n".join(
        "  ".join(cell.ljust(w) for cell, w in zip(line[:3], widths, strict=True)) + "  " + line[3]
        for line in lines
    )
