"""``neuroplanner <verb>``: one command, one purpose; ``--help`` on each explains every option.

Each verb is a module here with ``HELP`` (one line), ``add_arguments(parser)`` and
``run(args) -> int``: it parses its flags (mostly made from the library's config dataclasses by
:mod:`neuroplanner.cli.flags`) and makes one library call. :data:`VERBS` lists them by name;
nothing registers itself on import.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from types import ModuleType
from typing import NoReturn

from neuroplanner import __version__
from neuroplanner.cli import evaluate, export, generate, plan, reproduce, rollout, show, train
from neuroplanner.errors import NeuroplannerError

VERBS: dict[str, ModuleType] = {
    "generate": generate,
    "show": show,
    "train": train,
    "evaluate": evaluate,
    "reproduce": reproduce,
    "rollout": rollout,
    "export": export,
    "plan": plan,
}


class _Parser(argparse.ArgumentParser):
    """An argparse parser whose usage errors are one line (then exit 2), like our own errors."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="neuroplanner", description="Learned online task planning of robot primitives."
    )
    parser.add_argument("--version", action="version", version=f"neuroplanner {__version__}")
    sub = parser.add_subparsers(dest="verb", required=True, metavar="VERB", parser_class=_Parser)
    for name, mod in VERBS.items():
        mod.add_arguments(sub.add_parser(name, help=mod.HELP, description=mod.HELP))
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(VERBS[args.verb].run(args))
    except NeuroplannerError as e:
        print(f"neuroplanner {args.verb}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"neuroplanner {args.verb}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `neuroplanner show ... | head`: the reader left; no traceback
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except OSError as e:  # the disk filled, a path vanished, a permission changed mid-run
        where = f" ({e.filename})" if e.filename else ""
        print(f"neuroplanner {args.verb}: error: {e.strerror or e}{where}", file=sys.stderr)
        return 2


__all__ = ["VERBS", "build_parser", "main"]
