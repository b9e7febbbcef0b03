"""``sdql tune``: a hyperparameter search over one config with Optuna (``sdql[tune]``).

Each trial is a set of config overrides; its runs (one per seed, the seeds of
``SeedSequence(run.seed).spawn(K)``, the same for every trial, as in a sweep) go to a
:mod:`sdql.distribute` backend, and its objective is read from each run's
``summary.json``.

Objective
    The mean over the seeds of the greedy success rate of the final Monte Carlo
    evaluation (``evaluation.episodes`` rollouts at the T the config's rule reports:
    argmax V_T, the largest workable T, or the hold chosen per state). Ties between
    trials are broken by the mean return of those rollouts, then by the trial number,
    so the default (trial 0) wins a full tie. Optuna sees the success alone.

Search space
    Per learner kind, around the config's own values
    (:func:`~sdql.experiments.tune_space.default_space`); ``--space KEY=SPEC`` adds a
    key or replaces (``fixed``: removes) a default one. Every range must hold the
    config's value: trial 0 is the config itself (``enqueue_trial``), so "at least as
    good as the default" is measured in the same study.

Sampler and pruner
    Optuna's :class:`~optuna.samplers.TPESampler` seeded with ``--seed``, and a
    :class:`~optuna.pruners.MedianPruner` (5 startup trials): with K >= 2 seeds the first
    ceil(K/3) seeds of a trial run first, and a trial whose mean success over them is
    below the median of the completed trials' at that point is pruned (its other seeds
    never run). With one seed nothing is pruned.

Batches
    ``--batch B`` trials are asked at once (``study.ask``), their runs fan out together
    and they are told in trial order; so the trials depend on the seed, the settings and
    B, never on the backend, the number of workers or the order in which runs finish.

Resuming
    A study is replayed from its seed every time: running the same command again asks
    the same trials, whose finished runs are read back from their folders (interrupted
    ones resume from their checkpoints), and goes on from there; a larger ``--trials``
    extends it. A folder holding a tune of other settings is refused.
"""

from __future__ import annotations

import csv
import io
import json
import math
import signal
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sdql import _io, _validate, interrupts
from sdql import progress as _progress
from sdql.distribute import STOP_GRACE_S, Backend, Progress, SerialBackend, make_backend
from sdql.errors import ConfigError, Interrupted, RunsFailed
from sdql.experiments import config as cfg
from sdql.experiments import runner, toml_out
from sdql.experiments.sweep import RunSpec, check_folders, compile_ahead, plan
from sdql.experiments.tune_space import Dimension, build_space, overrides_for

#: The extra that installs Optuna.
EXTRA = "tune"
TUNE_CSV = "tune.csv"
TUNE_JSON = "tune.json"
BEST_TOML = "best.toml"
#: Version of the ``tune.json`` layout.
TABLE_VERSION = 1
DEFAULT_TRIALS = 20
DEFAULT_SEEDS = 3
DEFAULT_BATCH = 4
#: Completed trials the median pruner waits for before it prunes.
PRUNER_STARTUP = 5
#: The meta entries that must match for a tune folder to be continued.
_SETTINGS = ("config", "overrides", "episodes", "seeds", "seed", "batch", "space")


def optuna_module() -> Any:
    """The ``optuna`` module, quiet but for warnings; :class:`ConfigError` in one line
    naming the extra when it is not installed."""
    try:
        import optuna
    except ImportError:
        raise ConfigError(
            f"sdql tune needs Optuna, an optional extra: pip install 'sdql[{EXTRA}]'"
        ) from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


@dataclass
class TuneResult:
    """Every trial of a tune (``rows``, in trial order), the best and the default."""

    out: Path
    rows: list[dict[str, Any]]
    meta: dict[str, Any]
    best: dict[str, Any]
    default: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {
            "format_version": TABLE_VERSION,
            "meta": self.meta,
            "best": _brief(self.best),
            "default": _brief(self.default),
            "trials": self.rows,
        }

    def table(self) -> str:
        """An aligned text table: trial, state, mean success, mean return."""
        lines = [("trial", "state", "success", "return")]
        for row in self.rows:
            state = row["state"] if not row["error"] else f"{row['state']}: {row['error']}"
            success = row["objective"] if row["objective"] is not None else row["first_success"]
            ret = row["mean_return"]
            lines.append(
                (
                    str(row["trial"]),
                    state,
                    "" if success is None else _progress.percent(success),
                    "" if ret is None or not math.isfinite(ret) else f"{ret:.6g}",
                )
            )
        widths = [max(len(line[i]) for line in lines) for i in range(3)]
        return "\n".join(
            "  ".join(c.ljust(w) for c, w in zip(line[:3], widths, strict=True)) + "  " + line[3]
            for line in lines
        )

    def summary(self) -> str:
        """The last line of ``sdql tune``: the best trial's values and objective against
        the default's."""
        best, default = self.best, self.default
        changed = [
            f"{k}={_short(v)}" for k, v in best["params"].items() if v != default["params"][k]
        ]
        what = f"trial {best['trial']} ({', '.join(changed)})" if changed else "the default"
        seeds = _progress.plural(self.meta["seeds"], "seed")
        return (
            f"best: {what}: mean greedy success {_progress.percent(best['objective'])} over "
            f"{seeds}, mean return {_short(best['mean_return'])}; the default (trial 0): "
            f"{_progress.percent(default['objective'])}, {_short(default['mean_return'])}; "
            f"config: {self.out / BEST_TOML}"
        )


def _short(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return toml_out.value(value)


def _brief(row: dict[str, Any]) -> dict[str, Any]:
    keys = ("trial", "objective", "mean_return", "params", "overrides")
    return {k: row[k] for k in keys} if row else {}


def _execute(spec: RunSpec) -> dict[str, Any]:
    """Train (or finish) one run of a trial and return its figures; runs in a worker."""
    return _figures(runner.train_or_resume(spec.config, spec.folder, evaluate=True, figures=False))


def _figures(summary: dict[str, Any]) -> dict[str, Any]:
    best = summary["evaluation"]["best"]
    return {
        "success": best["success_rate"],
        "mean_return": best.get("mean_return", math.nan),
        "sample_time": summary["best_sample_time"],
    }


def _mean(values: Sequence[float]) -> float:
    return math.fsum(values) / len(values)


def _quiet(_done: int, _total: int, _failed: int) -> None:
    """Progress is reported per batch of trials, not per run."""


class _Runs:
    """Runs specs on a backend, reading finished runs back from their folders."""

    def __init__(self, backend: Backend):
        self.backend = backend
        self.skipped = 0

    def __call__(self, specs: list[RunSpec]) -> list[dict[str, Any] | str]:
        """Each spec's figures, or its error."""
        check_folders(specs)
        results: list[dict[str, Any] | str | None] = []
        for spec in specs:
            summary = runner.finished_summary(spec.config, spec.folder)
            results.append(None if summary is None else _figures(summary))
        todo = [i for i, r in enumerate(results) if r is None]
        self.skipped += len(specs) - len(todo)
        try:
            outcomes = self.backend.map(_execute, [specs[i] for i in todo], _quiet)
        except KeyboardInterrupt:
            with interrupts.deferred():
                runner.wait_for_writers([specs[i].folder for i in todo], STOP_GRACE_S)
            raise
        for i, outcome in zip(todo, outcomes, strict=True):
            if outcome.interrupted:  # a worker stopped by a signal: stop, replay resumes it
                raise Interrupted(interrupts.requested() or signal.SIGTERM)
            results[i] = outcome.value if outcome.ok else outcome.error or "failed"
        return [r if r is not None else "not run" for r in results]


def tune(
    source: str,
    trials: int = DEFAULT_TRIALS,
    seeds: int = DEFAULT_SEEDS,
    episodes: int | None = None,
    space: Sequence[str] = (),
    overrides: Sequence[str] = (),
    seed: int | None = None,
    out: Path = Path("runs/tune"),
    batch: int = DEFAULT_BATCH,
    address: str | None = None,
    workers: int | None = None,
    backend: Backend | None = None,
    progress: Progress | None = None,
) -> TuneResult:
    """Run (or continue) a tune into ``out``; write ``tune.csv``, ``tune.json`` and
    ``best.toml``, and return the trials.

    Parameters
    ----------
    source : str
        A shipped config name or a TOML file.
    trials : int
        Trials in all, the default (trial 0) included.
    seeds : int
        Runs per trial, seeded from ``SeedSequence(run.seed).spawn(seeds)``.
    episodes : int or None
        ``learning.episodes`` of every run (None: the config's).
    space : sequence of str
        ``KEY=SPEC`` items over the default space (the forms: :data:`~sdql.experiments.tune_space.FORMS`; the
        defaults: :func:`~sdql.experiments.tune_space.default_space`).
    overrides : sequence of str
        ``--set`` overrides of the config, before anything is searched.
    seed : int or None
        The sampler's seed (None: the config's ``run.seed``).
    out : Path
        The tune folder: one folder per trial, ``trialNNNN/seedI``, and the tables.
    batch : int
        Trials asked at once and run together.
    address, workers, backend
        Where the runs go (see :func:`sdql.distribute.make_backend`).
    progress : callable or None
        ``progress(done, total, failed)`` in trials, after each batch.
    """
    optuna = optuna_module()
    raw, base, dims, seed, chunk, meta = _plan(
        source, trials, seeds, episodes, space, overrides, seed, out, batch
    )
    _check_continues(out, meta)
    study = optuna.create_study(
        direction="maximize",
        sampler=optuna.samplers.TPESampler(seed=seed),
        pruner=optuna.pruners.MedianPruner(n_startup_trials=PRUNER_STARTUP),
    )
    study.enqueue_trial({d.key: d.internal(d.default) for d in dims})
    report = progress if progress is not None else _progress.current()
    began = time.perf_counter()
    rows: list[dict[str, Any]] = []
    made = backend is None
    backend = backend or make_backend(address, workers)
    try:
        _io.make_folder(out)
        if not isinstance(backend, SerialBackend):
            compile_ahead([base])
        if report:
            report(0, trials, 0)
        if isinstance(report, _progress.Reporter):  # the ETA counts runs, not compiles
            report.restart()
        runs = _Runs(backend)
        while len(rows) < trials:
            asked = [study.ask() for _ in range(min(batch, trials - len(rows)))]
            rows.extend(
                _run_batch(
                    study, asked, dims, base, source, meta["overrides"], out, seeds, chunk, runs
                )
            )
            meta.update(
                backend=backend.describe(),
                skipped_runs=runs.skipped,
                wall_time_s=time.perf_counter() - began,
            )
            result = _result(out, rows, meta)
            _io.atomic_write_text(out / TUNE_CSV, _csv(rows))
            _io.atomic_write_json(out / TUNE_JSON, result.to_dict())
            if report:
                report(len(rows), trials, sum(r["state"] == "failed" for r in rows))
    finally:
        if made:
            backend.close()
    if rows[0]["state"] != "complete":  # nothing to compare with
        failed = sum(r["state"] == "failed" for r in rows)
        first = f"the default (trial 0): {rows[0]['error']}"
        raise RunsFailed(failed, len(rows), first, str(out / TUNE_CSV))
    write_best(result, raw)
    return result


def _plan(
    source: str,
    trials: int,
    seeds: int,
    episodes: int | None,
    space: Sequence[str],
    overrides: Sequence[str],
    seed: int | None,
    out: Path,
    batch: int,
) -> tuple[dict[str, Any], dict[str, Any], list[Any], int, int, dict[str, Any]]:
    """A tune's arguments checked: the raw and resolved config, the space, the sampler's
    seed, the seeds a trial runs before the pruner looks, and what ``tune.json`` records
    of the settings (a resumed tune must have the same)."""
    _validate.positive_int("--trials", trials)
    _validate.positive_int("--seeds", seeds)
    _validate.positive_int("--batch", batch)
    base_overrides = list(overrides)
    if episodes is not None:
        _validate.positive_int("--episodes", episodes)
        base_overrides.append(f"learning.episodes={episodes}")
    raw = cfg.apply_overrides(cfg.load_raw(source), base_overrides)
    base = cfg.resolve(raw)
    dims = build_space(base, raw, space)
    seed = base["run"]["seed"] if seed is None else seed
    _validate.positive_int("--seed", seed, minimum=0)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file; give a folder path")
    chunk = math.ceil(seeds / 3) if seeds > 1 else seeds
    meta: dict[str, Any] = {
        "config": base["name"],
        "overrides": base_overrides,
        "episodes": base["learning"]["episodes"],
        "seeds": seeds,
        "seed": seed,
        "batch": batch,
        "space": [f"{d.key}={d.spec()}" for d in dims],
        "trials": trials,
        "objective": "mean over the seeds of the final evaluation's greedy success; "
        "ties: mean return, then trial number",
        "sampler": f"TPESampler(seed={seed})",
        "pruner": (
            f"MedianPruner(n_startup_trials={PRUNER_STARTUP}) on the mean success of "
            + ("the first seed" if chunk == 1 else f"the first {chunk} seeds")
            if chunk < seeds
            else "none (one seed a trial)"
        ),
    }
    return raw, base, dims, seed, chunk, meta


def _run_batch(
    study: Any,
    asked: list[Any],
    dims: list[Dimension],
    base: dict[str, Any],
    source: str,
    base_overrides: list[str],
    out: Path,
    seeds: int,
    chunk: int,
    runs: _Runs,
) -> list[dict[str, Any]]:
    """Run a batch of asked trials, prune after the first seeds, tell them in order."""
    from optuna.trial import TrialState

    rows, specs = [], []
    for trial in asked:
        params = {d.key: d.value(d.suggest(trial)) for d in dims}
        trial_overrides = overrides_for(base, dims, params)
        row: dict[str, Any] = {
            "trial": trial.number,
            "state": "running",
            "objective": None,
            "mean_return": None,
            "first_success": None,
            "seeds_run": 0,
            "params": params,
            "overrides": trial_overrides,
            "success": [],
            "returns": [],
            "sample_times": [],
            "error": "",
        }
        try:
            trial_specs = plan(
                source, [], seeds, base_overrides + trial_overrides, out,
                prefix=f"trial{trial.number:04d}/", figures=False,
            )  # fmt: skip
        except ConfigError as error:
            trial_specs = []
            row["error"] = str(error).splitlines()[0]
        rows.append(row)
        specs.append(trial_specs)

    def stage(first: int, last: int) -> None:
        live = [i for i, row in enumerate(rows) if row["state"] == "running" and not row["error"]]
        flat = [(i, spec) for i in live for spec in specs[i][first:last]]
        for (i, _), figures in zip(flat, runs([spec for _, spec in flat]), strict=True):
            row = rows[i]
            if isinstance(figures, str):
                row["error"] = row["error"] or figures
                continue
            row["seeds_run"] += 1
            row["success"].append(figures["success"])
            row["returns"].append(figures["mean_return"])
            row["sample_times"].append(figures["sample_time"])

    def fail(trial: Any, row: dict[str, Any]) -> None:
        row["state"] = "failed"
        study.tell(trial, state=TrialState.FAIL)

    stage(0, chunk)
    for trial, row in zip(asked, rows, strict=True):
        if row["error"]:
            fail(trial, row)
        elif chunk < seeds:
            row["first_success"] = _mean(row["success"])
            trial.report(row["first_success"], chunk)
            if trial.should_prune():
                row["state"] = "pruned"
                row["mean_return"] = _mean(row["returns"])
                study.tell(trial, state=TrialState.PRUNED)
    if chunk < seeds:
        stage(chunk, seeds)
    for trial, row in zip(asked, rows, strict=True):
        if row["state"] != "running":
            continue
        if row["error"]:
            fail(trial, row)
            continue
        row["state"] = "complete"
        row["objective"] = _mean(row["success"])
        row["mean_return"] = _mean(row["returns"])
        study.tell(trial, row["objective"])
    return rows


def _rank(row: dict[str, Any]) -> tuple[float, float, int]:
    ret = row["mean_return"]
    return (row["objective"], ret if math.isfinite(ret) else -math.inf, -row["trial"])


def _result(out: Path, rows: list[dict[str, Any]], meta: dict[str, Any]) -> TuneResult:
    complete = [r for r in rows if r["state"] == "complete"]
    best = max(complete, key=_rank) if complete else {}
    default = rows[0] if rows[0]["state"] == "complete" else {}
    return TuneResult(out, rows, dict(meta), best, default)


def _check_continues(out: Path, meta: dict[str, Any]) -> None:
    """Refuse a tune folder that holds a tune of other settings."""
    path = out / TUNE_JSON
    if not path.is_file():
        return
    try:
        stored = json.loads(path.read_text("utf-8"))
    except (OSError, ValueError):
        raise ConfigError(f"{path} cannot be read; move it away or choose another --out") from None
    old = stored.get("meta", {}) if isinstance(stored, dict) else {}
    for key in _SETTINGS:
        if old.get(key) != meta[key]:
            raise ConfigError(
                f"{out} holds a tune of other settings ({key}: {old.get(key)!r} there, "
                f"{meta[key]!r} now); rerun with the same settings (a larger --trials "
                "continues it) or choose another --out"
            )


def _csv(rows: list[dict[str, Any]]) -> str:
    columns = ["trial", "state", "objective", "mean_return", "first_success", "seeds_run"]
    params = [k for k in rows[0]["params"]] if rows else []
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow([*columns, *params, "error"])
    for row in rows:
        cells = [row[c] for c in columns] + [row["params"][k] for k in params] + [row["error"]]
        writer.writerow([_cell(c) for c in cells])
    return buffer.getvalue()


def _cell(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, list | dict):
        return toml_out.value(value)
    return value


def write_best(result: TuneResult, raw: dict[str, Any]) -> dict[str, Any]:
    """``best.toml``: the full resolved config of the best trial, loadable by
    ``sdql train``, named ``NAME-tuned``; return it."""
    best, default = result.best, result.default
    tuned = cfg.apply_overrides(raw, best["overrides"])
    name = f"{result.meta['config']}-tuned"
    tuned["name"] = name
    tuned["description"] = (
        f"{result.meta['config']} tuned by sdql tune (trial {best['trial']}): "
        + (raw.get("description", "") or "")
    ).strip()
    config = cfg.resolve(tuned)
    seeds = _progress.plural(result.meta["seeds"], "seed")
    header = [
        f"# sdql tune {result.meta['config']}: trial {best['trial']} of {len(result.rows)}, "
        f"mean greedy success {_progress.percent(best['objective'])} over {seeds} "
        f"(the default, trial 0: {_progress.percent(default['objective'])})",
        "# changed: " + (", ".join(best["overrides"]) or "nothing (the default is best)"),
    ]
    _io.atomic_write_text(result.out / BEST_TOML, "\n".join(header) + "\n" + toml_out.dumps(config))
    return config
