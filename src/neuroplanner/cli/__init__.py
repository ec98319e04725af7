"""``neuroplanner <verb>``: one command, one purpose; ``--help`` on each explains every option."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from neuroplanner.errors import NeuroplannerError

Command = Callable[[argparse.Namespace], int]
COMMANDS: dict[str, tuple[Callable[[argparse.ArgumentParser], None], Command, str]] = {}


def command(name: str, help_: str) -> Callable:
    """Register ``run`` with the argument builder ``add`` under ``name``."""

    def deco(add: Callable[[argparse.ArgumentParser], None]) -> Callable:
        def wrap(run: Command) -> Command:
            COMMANDS[name] = (add, run, help_)
            return run

        return wrap

    return deco


def _fraction3(s: str) -> tuple[float, float, float]:
    try:
        parts = tuple(float(v) for v in s.split("/"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"split {s!r} must look like 0.6/0.2/0.2") from None
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"split {s!r} must have three parts, like 0.6/0.2/0.2")
    return parts  # type: ignore[return-value]


def _ints(s: str) -> tuple[int, ...]:
    try:
        return tuple(int(v) for v in s.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{s!r} must be comma-separated integers") from None


# --- generate ----------------------------------------------------------------------------------
def _add_generate(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, required=True, help="dataset directory to write")
    p.add_argument(
        "--task",
        default="swap",
        help="swap (default) or an App. A.1 echo task: "
        "echo, echo-single, echo-discrete, echo-variable",
    )
    p.add_argument("--continuous", action="store_true", help="continuous domain [0,1]^2")
    p.add_argument("--grid", type=int, default=10, help="grid side G, 3..64 (default 10)")
    p.add_argument("--episodes", type=int, default=3000, help="episodes (thesis: 3000)")
    p.add_argument(
        "--p",
        type=float,
        default=0.2,
        help="failure probability per primitive, in [0, 1) (thesis: 0.2)",
    )
    p.add_argument("--maxlen", type=int, default=30, help="padded length (thesis: 30)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument(
        "--split",
        type=_fraction3,
        default=(0.6, 0.2, 0.2),
        help="train/val/test fractions by episode (default 0.6/0.2/0.2)",
    )
    p.add_argument(
        "--augment",
        type=float,
        default=0.0,
        help="fraction of limit-case "
        "episodes added to the training split (thesis §4.2.6: up to 0.05)",
    )
    p.add_argument(
        "--limit-cases",
        type=_ints,
        default=(0, 1, 2, 3, 4, 5),
        help="plan primitives 0..5 whose limit cases to add (default all)",
    )
    p.add_argument(
        "--overlong",
        default="resample",
        help="episodes longer than maxlen: "
        "resample (default: drop and draw another) or truncate (keep cut, no Done)",
    )
    p.add_argument("--delay", type=int, default=3, help="echo tasks: delay in steps")
    p.add_argument("--overwrite", action="store_true", help="replace an existing dataset")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")


@command("generate", "generate an expert dataset (thesis §4.2.1)")(_add_generate)
def _generate(a: argparse.Namespace) -> int:
    from neuroplanner.data.dataset import GenConfig, generate, is_dataset, save
    from neuroplanner.data.summary import format_summary, summarize

    if a.out.exists() and not a.overwrite and (is_dataset(a.out) or any(a.out.iterdir())):
        raise NeuroplannerError(f"{a.out} already holds files: pass --overwrite to replace it")
    cfg = GenConfig(
        task=a.task,
        continuous=a.continuous,
        grid=a.grid,
        episodes=a.episodes,
        p=a.p,
        maxlen=a.maxlen,
        seed=a.seed,
        split=a.split,
        augment=a.augment,
        limit_cases=a.limit_cases,
        overlong=a.overlong,
        delay=a.delay,
    )
    ds = generate(cfg, progress=sys.stderr.isatty())
    save(ds, a.out, overwrite=a.overwrite)
    s = summarize(ds)
    print(json.dumps(s, indent=2) if a.json else f"wrote {a.out}\n{format_summary(s)}")
    return 0


# --- show --------------------------------------------------------------------------------------
def _add_show(p: argparse.ArgumentParser) -> None:
    p.add_argument("data", type=Path, help="dataset directory")
    p.add_argument("--episode", type=int, default=None, help="render episode K")
    p.add_argument("--plot", type=Path, default=None, help="write the length histogram PNG here")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")


@command("show", "summarise a dataset and render an episode")(_add_show)
def _show(a: argparse.Namespace) -> int:
    from neuroplanner.data.dataset import load
    from neuroplanner.data.summary import format_episode, format_summary, plot_lengths, summarize

    ds = load(a.data)
    s = summarize(ds)
    if a.episode is not None and not 0 <= a.episode < ds.meta["episodes"]:
        raise NeuroplannerError(f"episode {a.episode} out of range 0..{ds.meta['episodes'] - 1}")
    if a.json:
        print(json.dumps(s, indent=2))
    else:
        print(format_summary(s))
        if a.episode is not None and ds.meta["task"] == "swap":
            print(format_episode(ds, a.episode))
    if a.plot is not None and "length" in s:
        plot_lengths(s, a.plot)
        print(f"wrote {a.plot}", file=sys.stderr)
    return 0


# --- entry point -------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    _load_commands()
    parser = argparse.ArgumentParser(
        prog="neuroplanner", description="Learned online task planning of robot primitives."
    )
    sub = parser.add_subparsers(dest="verb", required=True, metavar="VERB")
    for name, (add, _, help_) in COMMANDS.items():
        add(sub.add_parser(name, help=help_, description=help_))
    return parser


def _load_commands() -> None:
    """Import the modules that register further verbs."""
    import importlib

    for mod in ("neuroplanner.cli.learn", "neuroplanner.cli.online"):
        try:
            importlib.import_module(mod)
        except ModuleNotFoundError as e:
            if e.name != mod:
                raise


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return COMMANDS[args.verb][1](args)
    except NeuroplannerError as e:
        print(f"neuroplanner {args.verb}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"neuroplanner {args.verb}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
