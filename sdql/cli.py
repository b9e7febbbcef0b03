"""The ``sdql`` command.

Every user mistake ends with one line ``sdql: error: ...`` naming the problem and
what is allowed, exit status 2, and nothing written. A runtime failure (a file the
system refuses to write, runs of a sweep that failed) is one line too, with exit
status 1; SIGINT or SIGTERM ends the current chunk of training, writes a checkpoint,
prints one line and exits with 130 or 143 (128 + the signal number).
"""

from __future__ import annotations

import argparse
import atexit
import contextlib
import json
import os
import signal
import sys
import traceback
import warnings
from pathlib import Path
from typing import Any

from sdql import interrupts, logs, progress
from sdql._version import __version__
from sdql.errors import (
    Interrupted,
    NullAddressError,
    RunsFailed,
    UserCodeError,
    UserCodeWarning,
    WriteFailed,
)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"sdql: error: {message}\n")


#: An environment variable that, set to 1, prints an error's whole traceback.
DEBUG_ENV = "SDQL_DEBUG"


#: ``"1 seed"``, ``"3 seeds"``: the count and its noun agree (one rule for all output).
plural = progress.plural


def hold_text(config: dict[str, Any]) -> Any:
    """How a config's sample times read: seconds, with the environment's steps for a
    Gymnasium env with a ``dt``; whole steps where the env has none (``inner_dt`` then
    counts its steps, e.g. MountainCar-v0)."""
    system = config["system"]
    if system.get("kind") != "gymnasium":
        return lambda t: f"{t:g} s"
    import gymnasium as gym

    env = gym.make(system["id"])
    own = [getattr(env.unwrapped, n, None) for n in ("dt", "tau")]
    env.close()
    env_dt = next((v for v in own if isinstance(v, (int, float)) and v > 0), None)
    step = system.get("inner_dt") or env_dt or 1.0
    if env_dt is None:
        return lambda t: plural(round(t / step), "step")
    return lambda t: f"{t:g} s ({plural(round(t / step), 'step')})"


def _fail(message: str) -> int:
    print(f"sdql: error: {message}", file=sys.stderr)
    return 2


def _add_config_arguments(parser: argparse.ArgumentParser, set_help: str) -> None:
    parser.add_argument(
        "config", metavar="NAME|FILE.toml", help="a shipped config name or a TOML file"
    )
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help=f"{set_help} (a TOML value; bare words are strings)",
    )


def _add_backend_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--address",
        metavar="ADDR",
        help="where runs go: local (a process pool, the default), local-ray (start a local "
        "Ray instance), auto or ray://HOST:PORT (join a Ray cluster; pip install 'sdql[ray]')",
    )
    parser.add_argument(
        "--workers", type=int, help="parallel workers (default: one per core; 1 = in-process)"
    )


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="sdql",
        description="Time-aware reinforcement-learning control: Sampled-Data Q-learning, "
        "dynamics learning and a hierarchical multiagent supervisor.",
    )
    parser.add_argument("--version", action="version", version=f"sdql {__version__}")
    parser.add_argument(
        "--debug",
        action="store_true",
        help=f"print the whole traceback of an error (also {DEBUG_ENV}=1)",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for add in (
        _add_learning_commands,
        _add_study_commands,
        _add_mission_command,
        _add_cache_command,
    ):
        add(sub)
    return parser


def _add_learning_commands(sub: Any) -> None:
    """train, evaluate, render, list, config show and bench."""
    train = sub.add_parser("train", help="train an experiment config into a run folder")
    _add_config_arguments(train, "override a config value, e.g. --set sdql.shaping=linear")
    train.add_argument("--episodes", type=int, help="override learning.episodes")
    train.add_argument("--seed", type=int, help="override run.seed")
    train.add_argument("--out", type=Path, help="run folder (default runs/NAME-seedSEED)")
    train.add_argument(
        "--resume", action="store_true", help="continue from the folder's checkpoint"
    )
    train.add_argument(
        "--no-eval", action="store_true", help="skip the final Monte Carlo evaluation"
    )

    evaluate = sub.add_parser("evaluate", help="Monte Carlo evaluation of a run folder")
    evaluate.add_argument("run_dir", type=Path, metavar="RUN_DIR")
    evaluate.add_argument("--episodes", type=int, help="rollouts (default evaluation.episodes)")
    evaluate.add_argument("--sample-time", type=float, help="sample the plant at this T (s)")
    evaluate.add_argument("--json", action="store_true", help="print JSON")
    _add_backend_arguments(evaluate)

    render = sub.add_parser("render", help="animate greedy rollouts of a run folder (GIF/MP4)")
    render.add_argument("run_dir", type=Path, metavar="RUN_DIR")
    render.add_argument("--episodes", type=int, default=3, help="rollouts (default 3)")
    render.add_argument("--seed", type=int, default=0, help="seed of the rollouts (default 0)")
    render.add_argument(
        "--out", type=Path, help="FILE.gif, or FILE.mp4 with ffmpeg (default RUN_DIR/render.gif)"
    )
    render.add_argument("--fps", type=float, default=20.0, help="frames per second (default 20)")
    render.add_argument(
        "--stride",
        type=int,
        help="a frame every N samples (default: near real time, at most 400 frames)",
    )

    sub.add_parser("list", help="list the shipped experiment configs")
    config = sub.add_parser("config", help="show a shipped config")
    config_sub = config.add_subparsers(
        dest="config_command", metavar="ACTION", parser_class=_Parser
    )
    show = config_sub.add_parser(
        "show", help="print a shipped config, then every setting with its meaning and range"
    )
    show.add_argument("name", metavar="NAME")

    bench = sub.add_parser("bench", help="measure training throughput (pendulum SDQL)")
    bench.add_argument("--quick", action="store_true", help="fewer episodes")
    bench.add_argument("--json", action="store_true", help="print JSON")
    bench.add_argument(
        "--dynamics", action="store_true", help="also measure what FODL/SODL add to an SDQL run"
    )


def _add_study_commands(sub: Any) -> None:
    """reproduce, sweep, range and grid suggest."""
    grid = sub.add_parser("grid", help="help choosing a Q grid")
    grid_sub = grid.add_subparsers(dest="grid_command", metavar="ACTION", parser_class=_Parser)
    suggest = grid_sub.add_parser(
        "suggest", help="propose learning.grid from random-policy rollouts of a config's system"
    )
    _add_config_arguments(suggest, "override a config value first")
    suggest.add_argument("--episodes", type=int, default=200, help="rollouts (default 200)")
    suggest.add_argument("--bins", type=int, default=9, help="bins per dimension (default 9)")
    suggest.add_argument("--seed", type=int, default=0, help="seed of the rollouts")
    repro = sub.add_parser(
        "reproduce", help="re-run the dissertation and write a side-by-side report"
    )
    repro.add_argument(
        "experiments",
        nargs="*",
        metavar="EXPERIMENT",
        help="config or scenario names (default: all of chapters 2-5)",
    )
    repro.add_argument(
        "--seeds", type=int, help="seeds per experiment (default 5, or 2 with --quick)"
    )
    repro.add_argument(
        "--quick",
        action="store_true",
        help="a tenth of the episodes, fewer sample times, 2 seeds unless --seeds",
    )
    repro.add_argument(
        "--ablation",
        action="store_true",
        help="add the sensitivity study of the dissertation's silent choices and §3.4.2 "
        "calibrated to its baseline (about 30 min)",
    )
    repro.add_argument(
        "--render-only",
        action="store_true",
        help="run nothing: write the report from the results.json already in --out",
    )
    repro.add_argument(
        "--add",
        action="store_true",
        help="keep the results.json entries in --out that these experiments do not replace",
    )
    repro.add_argument("--out", type=Path, default=Path("reproduction"), help="report folder")
    _add_backend_arguments(repro)

    sweep = sub.add_parser(
        "sweep", help="train a config over parameter grids and seeds, in parallel"
    )
    _add_config_arguments(sweep, "override a config value in every run")
    sweep.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="KEY=V1,V2,...",
        help="a config key and its values (TOML; commas inside [...] stay), e.g. "
        "--grid sdql.shaping=none,square; several --grid make a cartesian product",
    )
    sweep.add_argument(
        "--seeds", type=int, help="seeds per grid point, from SeedSequence(run.seed) (default 1)"
    )
    _add_backend_arguments(sweep)
    sweep.add_argument("--out", type=Path, help="sweep folder (default runs/sweep-NAME)")
    sweep.add_argument(
        "--no-eval", action="store_true", help="skip each run's Monte Carlo evaluation"
    )
    sweep.add_argument("--no-figures", action="store_true", help="skip each run's figures")

    rng = sub.add_parser(
        "range",
        help="the ground truth for T: fixed-T Q-learning at each candidate, over seeds",
    )
    _add_config_arguments(rng, "override a config value in every run")
    rng.add_argument(
        "--sample-times",
        metavar="T1,T2,...",
        help="candidate sample times in s (default: the config's own)",
    )
    rng.add_argument("--seeds", type=int, default=3, help="seeds per candidate (default 3)")
    rng.add_argument(
        "--episodes", type=int, help="training episodes per run (default learning.episodes)"
    )
    rng.add_argument(
        "--target",
        type=float,
        default=0.95,
        help="greedy success that makes a T workable (default 0.95)",
    )
    rng.add_argument(
        "--confidence",
        type=float,
        help="confidence of the one-sided bound that makes a run workable "
        "(default the config's sdql.confidence, 0.95)",
    )
    _add_backend_arguments(rng)
    rng.add_argument("--out", type=Path, help="study folder (default runs/range-NAME)")
    rng.add_argument("--json", action="store_true", help="print the result as JSON")

    _add_tune_command(sub)


def _add_tune_command(sub: Any) -> None:
    tune = sub.add_parser(
        "tune", help="search a config's hyperparameters with Optuna (pip install 'sdql[tune]')"
    )
    _add_config_arguments(tune, "override a config value before the search")
    tune.add_argument(
        "--trials",
        type=int,
        default=20,
        help="trials, the config itself (trial 0) included (default 20)",
    )
    tune.add_argument(
        "--seeds",
        type=int,
        default=3,
        help="runs per trial, from SeedSequence(run.seed) (default 3)",
    )
    tune.add_argument("--episodes", type=int, help="learning.episodes of every run")
    tune.add_argument(
        "--space",
        action="append",
        default=[],
        metavar="KEY=SPEC",
        help="search KEY over SPEC instead of its default range: float:LOW:HIGH, log:LOW:HIGH, "
        "int:LOW:HIGH, logint:LOW:HIGH, cat:V1,V2,... or fixed (not searched)",
    )
    tune.add_argument("--seed", type=int, help="the sampler's seed (default run.seed)")
    tune.add_argument(
        "--batch", type=int, default=4, help="trials asked and run together (default 4)"
    )
    _add_backend_arguments(tune)
    tune.add_argument("--out", type=Path, help="tune folder (default runs/tune-NAME)")


def _add_cache_command(sub: Any) -> None:
    cache = sub.add_parser("cache", help="numba's disk cache of compiled code: size, prune")
    actions = cache.add_subparsers(dest="cache_command", metavar="ACTION", parser_class=_Parser)
    info = actions.add_parser("info", help="the cache's folder, size and stale entries")
    info.add_argument("--json", action="store_true", help="print the figures as JSON")
    clear = actions.add_parser(
        "clear", help="delete stale entries (older specialisations), or all with --all"
    )
    clear.add_argument("--all", action="store_true", help="delete every cache entry")


def _cmd_cache(args: argparse.Namespace) -> int:
    from sdql import compiled

    if args.cache_command == "info":
        info = compiled.cache_info()
        if args.json:
            print(json.dumps(info, indent=2))
        else:
            entries = "entry" if info["entries"] == 1 else "entries"
            print(
                f"{info['folder']}: {info['entries']:,} {entries}, {info['bytes'] / 1e6:.1f} MB; "
                f"stale (older specialisations and lines, never loaded again): "
                f"{info['stale_entries']:,}, {info['stale_bytes'] / 1e6:.1f} MB"
            )
        return 0
    if args.cache_command == "clear":
        done = compiled.clear_cache(everything=args.all)
        what = "entries" if args.all else "stale entries"
        print(
            f"removed {done['removed_entries']:,} {what} ({done['freed_bytes'] / 1e6:.1f} MB) "
            f"from {compiled.cache_root()}"
        )
        return 0
    return _fail("cache takes an action: info or clear")


def _add_mission_command(sub: Any) -> None:
    """allocate."""
    adapt = sub.add_parser(
        "adapt", help="a new goal, starts or target from a run's learned dynamics (planning)"
    )
    adapt.add_argument("run", metavar="RUN", help="a run folder that learned its dynamics")
    adapt.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
        help="the new query, e.g. task.goal=[5,5] (a TOML value, as for train)",
    )  # fmt: skip
    adapt.add_argument(
        "--method", choices=["plan", "warm", "scratch"], default="plan",
        help="the new Q table: value iteration on the model (default), the run's Q, or zeros",
    )  # fmt: skip
    adapt.add_argument(
        "--model", choices=["learned", "true"], default="learned",
        help="plan on the learned dynamics (default) or the true plant (the ceiling)",
    )  # fmt: skip
    adapt.add_argument(
        "--episodes", type=int, default=0, help="real episodes of Q-learning after (default 0)"
    )
    adapt.add_argument(
        "--model-episodes", type=int, default=None, metavar="N",
        help="where a grid point is not a state (a linear plant's setpoint): episodes of "
        "Q-learning on the model the plan runs (default: the run's own)",
    )  # fmt: skip
    adapt.add_argument(
        "--starts-per-cell", type=int, default=8, metavar="N",
        help="where a grid point is a state: the states of a cell each transition of "
        "value iteration starts from (default 8; more see an obstacle's edge better)",
    )  # fmt: skip
    adapt.add_argument("--seed", type=int, default=0, help="seed of the real episodes")
    adapt.add_argument("--out", help="output folder (default RUN-adapted)")

    alloc = sub.add_parser("allocate", help="assign a scenario's goals to its agents and fly it")
    alloc.add_argument(
        "scenario", metavar="NAME|FILE.toml", help="a shipped scenario or a TOML file"
    )
    alloc.add_argument(
        "--train",
        action="store_true",
        help="train the profiles the agents lack (SDQL + FODL/SODL per agent and goal)",
    )
    alloc.add_argument("--profiles", type=Path, help="profiles.json from an earlier --train")
    alloc.add_argument("--episodes", type=int, help="training episodes per agent and goal")
    alloc.add_argument(
        "--chunk-episodes",
        type=int,
        help="episodes more for a pair whose policy does not reach its goal from its start "
        "(default 10000, the dissertation's 'additional 10,000 learning episodes')",
    )
    alloc.add_argument(
        "--max-chunks",
        type=int,
        help="at most this many such chunks per pair (default 10; 0: the fixed budget)",
    )
    alloc.add_argument("--seed", type=int, default=0, help="root seed of the training")
    alloc.add_argument("--objective", choices=["makespan", "sum"], default="makespan")
    alloc.add_argument(
        "--policy",
        choices=["per-goal", "goal-relative"],
        default="per-goal",
        help="one learned policy per goal, or the first goal's for all goals",
    )
    alloc.add_argument(
        "--stop",
        choices=["inside", "entry"],
        default="inside",
        help="stop once the learned dynamics predict rest inside the goal box (default), "
        "or on entering it as the dissertation does (the agent may coast out)",
    )
    alloc.add_argument("--out", type=Path, help="output folder (default runs/allocate-NAME)")
    alloc.add_argument("--json", action="store_true", help="print the decision as JSON")
    layered = alloc.add_argument_group(
        "layers of supervisors (a scenario with a [layers] table; --address local-ray or a "
        "cluster runs each region supervisor as a Ray actor)"
    )
    layered.add_argument(
        "--kill", metavar="REGION", help="lose this leaf region's supervisor mid-mission"
    )
    layered.add_argument(
        "--kill-at", type=float, default=0.5, metavar="F",
        help="when, as a fraction of the predicted makespan (default 0.5)",
    )  # fmt: skip
    layered.add_argument(
        "--loss", type=float, default=0.0, metavar="P",
        help="chance that a message between supervisors is lost (default 0)",
    )  # fmt: skip
    layered.add_argument(
        "--late", type=float, default=0.0, metavar="P",
        help="chance that a reply arrives after its sender stopped waiting (default 0)",
    )  # fmt: skip
    _add_backend_arguments(alloc)


def _cmd_train(args: argparse.Namespace) -> int:
    from sdql.experiments import config as cfg
    from sdql.experiments import runner

    overrides = list(args.overrides)
    # Every --set value is checked on its own first: a flag that sets the same key
    # afterwards must not hide a bad value.
    cfg.load(args.config, overrides)
    if args.episodes is not None:
        overrides.append(f"learning.episodes={args.episodes}")
    if args.seed is not None:
        overrides.append(f"run.seed={args.seed}")
    config = cfg.load(args.config, overrides)
    out = args.out or runner.default_out(config)
    summary = runner.train(config, out, resume=args.resume, evaluate=not args.no_eval)
    selection = summary["selection"]
    hold = hold_text(config)
    notes: list[str] = []
    if selection["rule"] == "workable":
        from sdql.learn.selection import report

        rule, notes = report.lines(summary, hold)
    elif selection["rule"] in ("adaptive", "temporl"):
        holds = ", ".join(hold(m * selection["primitive_sample_time"]) for m in selection["holds"])
        rule = f"{selection['rule']} hold per state among {holds}"
        if "decision_cost_search" in selection:  # decision_cost = "auto"
            from sdql.learn.selection import report

            answer, notes = report.cost_lines(summary)
            rule += f"; {answer}"
    else:
        rule = f"best T (argmax V_T) = {hold(summary['best_sample_time'])}"
    line = (
        f"{config['name']}: {plural(summary['episodes'], 'episode')} in "
        f"{summary['wall_time_s']:.1f} s of training, {rule}"
    )
    if "evaluation" in summary:
        best = summary["evaluation"]["best"]
        at = "" if "hold_histogram" in best else f" at T = {hold(best['sample_time'])}"
        line += f"; final evaluation: {_evaluation_text(best, hold)}{at}"
    print(line)
    for note in notes:
        print(f"  {note}")
    print(f"run folder: {out} ({_folder_contents(out)})")
    return 0


def _evaluation_text(result: dict[str, Any], hold: Any) -> str:
    """An evaluation in words: greedy success with its interval, rollouts and outcomes,
    and under a hold chosen per state the decisions and holds it made."""
    low, high = result["success_ci95"]
    text = (
        f"greedy success {progress.percent(result['success_rate'])} (95% interval "
        f"{progress.percent(low)}–{progress.percent(high)}, {result['episodes']:,} rollouts; "
        f"{progress.outcome_counts(result['outcomes'])})"
    )
    if "hold_histogram" not in result:
        return text
    counts = ", ".join(f"{hold(float(t))} ×{n:,}" for t, n in result["hold_histogram"].items())
    return text + (
        f" with a hold chosen per state: per episode {result['mean_steps']:.1f} decisions "
        f"(median {result['median_steps']:g}), {result['mean_primitive_steps']:.1f} primitive "
        f"steps, {result['mean_time_s']:.3g} s; holds chosen: {counts}"
    )


def _folder_contents(folder: Path) -> str:
    """A run folder's files in one line, folders marked with a slash."""
    if not folder.is_dir():
        return "empty"
    names = sorted(p.name + ("/" if p.is_dir() else "") for p in folder.iterdir())
    return ", ".join(n for n in names if not n.startswith("."))


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from sdql import _validate
    from sdql.distribute import SerialBackend, make_backend
    from sdql.experiments import runner
    from sdql.learn.sdql import EVALUATION_BLOCK

    learner, config = runner.load_run(args.run_dir)
    episodes = config["evaluation"]["episodes"] if args.episodes is None else args.episodes
    _validate.positive_int("--episodes", episodes)
    if args.sample_time is not None:
        _validate.positive("--sample-time", args.sample_time)
    # Blocks of rollouts fan out only when there is more than one; the result is the
    # same either way (each block has its own seed stream).
    fan_out = episodes > EVALUATION_BLOCK or args.address is not None or args.workers is not None
    reporter = progress.Reporter(f"sdql evaluate ({EVALUATION_BLOCK} rollouts a block)", "block")
    backend = make_backend(args.address, args.workers) if fan_out else SerialBackend()
    with backend, progress.showing(reporter):
        evaluation = learner.evaluate(episodes, sample_time=args.sample_time, backend=backend)
    result = evaluation.to_dict()
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        policy = result["policy_sample_time"]
        acting = (
            ""
            if policy == result["sample_time"] or "hold_histogram" in result
            else f" (acting with the policy learned at T = {policy:g} s, the best candidate; "
            f"{result['sample_time']:g} s is not one)"
        )
        hold = hold_text(config)
        if "hold_histogram" in result:
            print(_evaluation_text(result, hold))
        else:
            print(f"T = {hold(result['sample_time'])}{acting}: {_evaluation_text(result, hold)}")
    return 0


def _cmd_render(args: argparse.Namespace) -> int:
    from sdql import _validate
    from sdql.experiments import runner
    from sdql.plots import animate

    out = args.out if args.out is not None else args.run_dir / animate.DEFAULT_FILE
    animate.check_output(out, args.fps, prefix="--")
    _validate.positive_int("--episodes", args.episodes)
    _validate.positive_int("--seed", args.seed, minimum=0)
    if args.stride is not None:
        _validate.positive_int("--stride", args.stride)
    learner, config = runner.load_run(args.run_dir)
    # Not made current: the rollouts' own evaluation must not report into the frames' bar.
    bar = progress.Reporter("sdql render", "frame")
    try:
        rendered = animate.render(
            learner,
            out,
            episodes=args.episodes,
            seed=args.seed,
            fps=args.fps,
            stride=args.stride,
            title=config["name"],
            progress=lambda done, total: bar.update(done, total, line=False),
        )
    finally:
        bar.close()
    print(rendered.summary())
    return 0


def _cmd_list(_: argparse.Namespace) -> int:
    from sdql._io import parse_text
    from sdql.experiments import config as cfg

    for name in cfg.builtin_names():
        raw = parse_text(cfg.builtin_text(name), name)
        print(f"{name:24s} {raw.get('description', '')}")
    return 0


def _cmd_config(args: argparse.Namespace) -> int:
    from sdql.experiments import config as cfg

    if args.config_command != "show":
        return _fail("config takes an action: show NAME")
    print(cfg.annotated_text(args.name), end="")
    return 0


def _cmd_adapt(args: argparse.Namespace) -> int:
    from sdql.experiments import adapt

    line = adapt.run_cli(
        args.run, args.overrides, args.method, args.model, args.episodes, args.seed, args.out,
        args.model_episodes, args.starts_per_cell,
    )  # fmt: skip
    print(line)
    return 0


def _cmd_allocate(args: argparse.Namespace) -> int:
    from sdql.errors import ConfigError
    from sdql.multiagent import mission
    from sdql.multiagent import scenario as scen

    scenario = scen.load(args.scenario)
    out = args.out or Path("runs") / f"allocate-{scenario.name}"
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file; give a folder path")
    with progress.showing(progress.Reporter("sdql allocate --train", "run")):
        profiles = mission.find_profiles(
            scenario,
            out,
            args.profiles,
            args.train,
            args.episodes,
            args.seed,
            args.address,
            args.workers,
            args.chunk_episodes,
            args.max_chunks,
        )
    if "layers" in scenario.extra:
        return _fly_layered(args, scenario, profiles, out)
    if args.kill is not None:
        raise ConfigError(
            f"--kill needs a scenario with a [layers] table; {scenario.name} has none"
        )
    allocation = mission.fly(scenario, profiles, out, args.objective, args.policy, args.stop)
    result = allocation.to_dict()
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(mission.describe(result, args.objective, out))
    return 0


def _fly_layered(args: argparse.Namespace, scenario: Any, profiles: Any, out: Path) -> int:
    from sdql.distribute import RayBackend, make_backend
    from sdql.errors import ConfigError
    from sdql.multiagent.layers import flight as report

    if args.objective != "makespan":
        raise ConfigError(
            "--objective must be makespan for a layered scenario (the layers minimise it)"
        )
    if args.policy != "per-goal":
        raise ConfigError("--policy must be per-goal for a layered scenario")
    leaves = [r.name for r in scenario.extra["layers"].leaves()]
    if args.kill is not None and args.kill not in leaves:
        raise ConfigError(
            f"--kill must be a leaf region of {scenario.name}: {', '.join(leaves)}; got {args.kill!r}"
        )
    for flag, value in (("--kill-at", args.kill_at), ("--loss", args.loss), ("--late", args.late)):
        top = 1.0 if flag == "--kill-at" else 0.9
        if not 0.0 <= value <= top:
            raise ConfigError(f"{flag} must be in [0, {top:g}], got {value:g}")
    supervisors = "local"
    with make_backend(
        args.address, 1 if args.address in (None, "local") else args.workers
    ) as backend:
        if isinstance(backend, RayBackend):
            supervisors = "ray"
        result = report.fly_and_write(
            scenario, profiles, out, backend=supervisors, stop=args.stop, kill=args.kill,
            kill_at=args.kill_at, loss=args.loss, late=args.late, seed=args.seed,
        )  # fmt: skip
    if args.json:
        print(json.dumps(result["layered"], indent=2))
    else:
        print(report.describe(result, out))
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from sdql.reproduction import reproduce, write
    from sdql.reproduction.calibration import CALIBRATION
    from sdql.reproduction.contents import experiments
    from sdql.reproduction.sensitivity import SENSITIVITY

    if args.render_only:
        from sdql.reproduction.report import render

        paths = render(args.out)
        print(f"report: {paths['markdown']} and {paths['html']} (rendered, nothing run)")
        return 0
    seeds = args.seeds if args.seeds is not None else (2 if args.quick else 5)
    names = list(args.experiments) or None
    if args.ablation:
        names = [*(names or experiments(optional=False)), SENSITIVITY, CALIBRATION]
    with progress.showing(progress.Reporter("sdql reproduce", "run")) as bar:
        results = reproduce(
            names,
            seeds,
            args.quick,
            args.out,
            address=args.address,
            workers=args.workers,
            progress=bar,
            add=args.add,
        )
    try:
        paths = write(results, args.out)
    except WriteFailed as error:
        raise error.but("every run and results.json are intact") from None
    this = results["meta"].get("added", [results["meta"]])[-1]  # this call's, under --add
    print(
        f"report: {paths['markdown']} and {paths['html']} "
        f"({this['runs']} runs, {this['wall_time_s']:.0f} s)"
    )
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from sdql.experiments import sweep as sw

    grid = sw.parse_grid(args.grid)
    out = args.out or Path("runs") / f"sweep-{Path(args.config).stem}"
    with progress.showing(progress.Reporter("sdql sweep", "run")) as bar:
        rows = sw.sweep(
            args.config,
            grid,
            args.seeds,
            list(args.overrides),
            out,
            address=args.address,
            workers=args.workers,
            progress=bar,
            evaluate=not args.no_eval,
            figures=not args.no_figures,
        )
    print(sw.format_rows(rows))
    failed = [row for row in rows if row["status"] != "ok"]
    runs = progress.plural(len(rows), "run")
    print(f"{runs}, {len(failed)} failed; tables: {out / sw.TABLE_CSV}, {out / sw.TABLE_JSON}")
    if failed:
        first = f"{failed[0]['run']}: {failed[0]['error']}"
        raise RunsFailed(len(failed), len(rows), first, str(out / sw.TABLE_CSV))
    return 0


def _cmd_range(args: argparse.Namespace) -> int:
    from sdql.experiments import range_study as rs

    times = None if args.sample_times is None else rs.parse_sample_times(args.sample_times)
    out = args.out or Path("runs") / f"range-{Path(args.config).stem}"
    with progress.showing(progress.Reporter("sdql range", "run")) as bar:
        study = rs.range_study(
            args.config,
            times,
            seeds=args.seeds,
            episodes=args.episodes,
            target=args.target,
            overrides=list(args.overrides),
            out=out,
            address=args.address,
            workers=args.workers,
            progress=bar,
            confidence=args.confidence,
        )
    if args.json:
        keys = ("sample_times", "success", "largest_workable", "target")
        print(json.dumps({k: study.to_dict()[k] for k in keys}, indent=2))
        return 0
    print(study.table())
    workable = study.largest_workable
    from sdql.experiments import config as cfg

    hold = hold_text(cfg.load(args.config, list(args.overrides)))
    print(
        f"largest workable T = {'none' if workable is None else hold(workable)} "
        f"(median over {plural(study.seeds, 'seed')} of the one-sided lower bound "
        f"of the success at {study.confidence:g} confidence >= {study.target:g})"
    )
    print(f"study folder: {out} ({rs.RANGE_CSV}, {rs.RANGE_PNG})")
    return 0


def _cmd_tune(args: argparse.Namespace) -> int:
    from sdql.experiments import tune as tn

    out = args.out or Path("runs") / f"tune-{Path(args.config).stem}"
    with progress.showing(progress.Reporter("sdql tune", "trial")) as bar:
        result = tn.tune(
            args.config,
            trials=args.trials,
            seeds=args.seeds,
            episodes=args.episodes,
            space=list(args.space),
            overrides=list(args.overrides),
            seed=args.seed,
            out=out,
            batch=args.batch,
            address=args.address,
            workers=args.workers,
            progress=bar,
        )
    print(result.table())
    print(f"tables: {out / tn.TUNE_CSV}, {out / tn.TUNE_JSON}")
    print(result.summary())
    return 0


def _cmd_grid(args: argparse.Namespace) -> int:
    from sdql.experiments import config as cfg
    from sdql.experiments.grids import suggest

    if args.grid_command != "suggest":
        return _fail("grid takes an action: suggest NAME|FILE")
    config = cfg.load(args.config, list(args.overrides))
    proposal = suggest(config, episodes=args.episodes, bins=args.bins, seed=args.seed)
    print(proposal.table())
    print(f"ranges: {proposal.assumptions()}; for [learning]:")
    print(proposal.toml())
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from sdql import bench

    result = bench.run(quick=args.quick, progress=not args.json)
    if args.dynamics:
        result["dynamics_overhead"] = bench.dynamics_overhead(quick=args.quick)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(bench.format_table(result))
        for name, row in result.get("dynamics_overhead", {}).items():
            if isinstance(row, dict):
                print(f"dynamics overhead {name}: {100 * row['overhead']:+.1f}% per decision")
    return 0


_COMMANDS: dict[str, Any] = {
    "train": _cmd_train,
    "evaluate": _cmd_evaluate,
    "render": _cmd_render,
    "list": _cmd_list,
    "config": _cmd_config,
    "bench": _cmd_bench,
    "adapt": _cmd_adapt,
    "allocate": _cmd_allocate,
    "reproduce": _cmd_reproduce,
    "sweep": _cmd_sweep,
    "range": _cmd_range,
    "tune": _cmd_tune,
    "grid": _cmd_grid,
    "cache": _cmd_cache,
}


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    try:
        with interrupts.handled(), _warnings_in_one_line(), logs.echo_to_stderr():
            return int(_COMMANDS[args.command](args))
    except RunsFailed as error:  # not bad input: the runs' errors are in the table
        print(f"sdql: {error}", file=sys.stderr)
        return 1
    except WriteFailed as error:  # a full disk, a quota, a read-only folder, ...
        print(f"sdql: error: {error}", file=sys.stderr)
        return 1
    except NullAddressError as error:  # refused before compiled code would call address 0
        print(f"sdql: error: {error}", file=sys.stderr)
        return 1
    except BrokenPipeError:  # the reader left (`sdql list | head`): what it read was written
        _quiet_stdout()
        return 0
    except OSError as error:  # any other refusal of the system: one line, no traceback
        where = f"{error.filename}: " if error.filename else ""
        print(f"sdql: error: {where}{error.strerror or error}", file=sys.stderr)
        return 1
    except ValueError as error:  # ConfigError, UserCodeError and every parameter check
        debug = args.debug or os.environ.get(DEBUG_ENV) == "1"
        if debug:
            traceback.print_exc()
        status = _fail(str(error).splitlines()[0] if str(error) else type(error).__name__)
        if not debug and isinstance(error, UserCodeError) and error.__cause__ is not None:
            print(
                f"sdql: numba's whole message: sdql --debug ... or {DEBUG_ENV}=1", file=sys.stderr
            )
        return status
    except KeyboardInterrupt as error:
        if not isinstance(error, Interrupted):  # re-raised as a plain one (inside Ray)
            error = Interrupted(interrupts.requested() or signal.SIGINT)
        print(f"sdql: {_interrupted(args.command, error)}", file=sys.stderr, flush=True)
        return error.exit_status


@contextlib.contextmanager
def _warnings_in_one_line() -> Any:
    """sdql's own warnings about a user's code as one line, ``sdql: warning: ...``; any
    other warning as Python shows it."""
    with warnings.catch_warnings():
        shown = warnings.showwarning

        def show(message: Any, category: Any, *args: Any, **kwargs: Any) -> None:
            if issubclass(category, UserCodeWarning):
                print(f"sdql: warning: {message}", file=sys.stderr)
            else:
                shown(message, category, *args, **kwargs)

        warnings.showwarning = show
        yield


def _interrupted(command: str, error: Interrupted) -> str:
    """The one line an interrupted command prints: what was kept and how to go on."""
    what = str(error)
    if error.then:
        return f"{what}; {error.then}"
    if command == "train":
        return f"{what}; resume with --resume"
    return f"{what}; run the same command again to resume"


def run() -> None:
    """The ``sdql`` command's entry point: :func:`main`, then a prompt exit.

    The exit handlers run and the output is flushed, but the interpreter's teardown is
    skipped: freeing numba's compiled code took 1.6-1.9 s here, which would make a
    process stopped by SIGTERM (or one that has finished) linger that long. Nothing of
    sdql's is left for the teardown to do (every file is written and closed by then).
    """
    status = main()
    atexit._run_exitfuncs()  # what a normal exit runs first (Ray, logging, pools)
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except BrokenPipeError:  # the reader left while the last lines were buffered
            _quiet_stdout()
        except Exception:
            pass
    os._exit(status)


def _quiet_stdout() -> None:
    """Point standard output at /dev/null, so that nothing more is written to a closed
    pipe (Python's own advice for a BrokenPipeError)."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    with contextlib.suppress(OSError):
        os.dup2(devnull, sys.stdout.fileno())


if __name__ == "__main__":
    run()
