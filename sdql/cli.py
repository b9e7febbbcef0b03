"""The ``sdql`` command.

Every user mistake ends with one line ``sdql: error: ...`` naming the problem and
what is allowed, exit status 2, and nothing written.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from sdql._version import __version__


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"sdql: error: {message}\n")


def _fail(message: str) -> int:
    print(f"sdql: error: {message}", file=sys.stderr)
    return 2


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="sdql",
        description="Time-aware reinforcement-learning control: Sampled-Data Q-learning, "
        "dynamics learning and a hierarchical multiagent supervisor.",
    )
    parser.add_argument("--version", action="version", version=f"sdql {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    train = sub.add_parser("train", help="train an experiment config into a run folder")
    train.add_argument(
        "config", metavar="NAME|FILE.toml", help="a shipped config name or a TOML file"
    )
    train.add_argument("--episodes", type=int, help="override learning.episodes")
    train.add_argument("--seed", type=int, help="override run.seed")
    train.add_argument("--out", type=Path, help="run folder (default runs/NAME-seedSEED)")
    train.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config value, e.g. --set sdql.shaping=linear (TOML value)",
    )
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

    sub.add_parser("list", help="list the shipped experiment configs")
    config = sub.add_parser("config", help="show a shipped config")
    config_sub = config.add_subparsers(
        dest="config_command", metavar="ACTION", parser_class=_Parser
    )
    show = config_sub.add_parser("show", help="print a shipped config")
    show.add_argument("name", metavar="NAME")

    bench = sub.add_parser("bench", help="measure training throughput (pendulum SDQL)")
    bench.add_argument("--quick", action="store_true", help="fewer episodes")
    bench.add_argument("--json", action="store_true", help="print JSON")
    bench.add_argument(
        "--dynamics", action="store_true", help="also measure what FODL/SODL add to an SDQL run"
    )
    return parser


def _cmd_train(args: argparse.Namespace) -> int:
    from sdql.experiments import config as cfg
    from sdql.experiments import runner

    overrides = list(args.overrides)
    if args.episodes is not None:
        overrides.append(f"learning.episodes={args.episodes}")
    if args.seed is not None:
        overrides.append(f"run.seed={args.seed}")
    config = cfg.load(args.config, overrides)
    out = args.out or runner.default_out(config)
    summary = runner.train(config, out, resume=args.resume, evaluate=not args.no_eval)
    line = (
        f"{config['name']}: {summary['episodes']} episodes, best T = "
        f"{summary['best_sample_time']:g} s, {summary['wall_time_s']:.1f} s"
    )
    if "evaluation" in summary:
        best = summary["evaluation"]["best"]
        line += f", success {100 * best['success_rate']:.1f}% at T = {best['sample_time']:g} s"
    print(line)
    print(f"run folder: {out}")
    return 0


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from sdql import _validate
    from sdql.experiments import runner

    learner, config = runner.load_run(args.run_dir)
    episodes = config["evaluation"]["episodes"] if args.episodes is None else args.episodes
    _validate.positive_int("--episodes", episodes)
    if args.sample_time is not None:
        _validate.positive("--sample-time", args.sample_time)
        evaluation = learner.evaluate(episodes, sample_time=args.sample_time)
    else:
        evaluation = learner.evaluate(episodes)
    result = evaluation.to_dict()
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        low, high = result["success_ci95"]
        print(
            f"T = {result['sample_time']:g} s: success {100 * result['success_rate']:.1f}% "
            f"(95% CI {100 * low:.1f}-{100 * high:.1f}%) over {result['episodes']} rollouts; "
            f"outcomes {result['outcomes']}"
        )
    return 0


def _cmd_list(_: argparse.Namespace) -> int:
    from sdql.experiments import config as cfg

    for name in cfg.builtin_names():
        raw = cfg.parse_text(cfg.builtin_text(name), name)
        print(f"{name:24s} {raw.get('description', '')}")
    return 0


def _cmd_config(args: argparse.Namespace) -> int:
    from sdql.experiments import config as cfg

    if args.config_command != "show":
        return _fail("config takes an action: show NAME")
    print(cfg.builtin_text(args.name), end="")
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
    "list": _cmd_list,
    "config": _cmd_config,
    "bench": _cmd_bench,
}


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    try:
        return int(_COMMANDS[args.command](args))
    except ValueError as error:  # ConfigError and every parameter check
        return _fail(str(error).splitlines()[0] if str(error) else type(error).__name__)
    except KeyboardInterrupt:
        return _fail("interrupted; resume with --resume")


if __name__ == "__main__":
    raise SystemExit(main())
