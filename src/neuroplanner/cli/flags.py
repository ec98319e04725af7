"""Command-line flags from frozen config dataclasses, and configs back from parsed flags.

A verb never lists a config's options by hand and never builds a config positionally::

    from neuroplanner.cli.flags import add_flags, build

    def add_arguments(p):
        add_flags(p, TrainConfig)           # one flag per field, its docstring is the help

    def run(a):
        cfg = build(TrainConfig, a)         # TrainConfig(field=value, ...) by keyword only

So a new option is one new field, with a default and a docstring, on the config class; it then
exists in the library, in the checkpoint (where the config is saved) and on the command line.

How a field becomes a flag:

- ``some_name`` -> ``--some-name``; the attribute docstring under the field is the help, followed
  by the default;
- ``bool`` defaulting to False -> ``--name`` (store_true); defaulting to True -> ``--no-name``
  (store_false; its docstring should say what turning it off does);
- ``int``, ``float``, ``str``, ``Path`` and their ``X | None`` -> parsed as that type;
- ``tuple[X, ...]`` -> a comma-separated list (``--limit-cases 0,1,2``); ``tuple[X, Y, Z]`` ->
  exactly that many values, separated by ``metadata["sep"]`` (default ","); ``tuple[tuple[K,
  V], ...]`` -> ``k=v`` pairs (``--weights action=1,arg_x=0.5``);
- ``field(metadata={"choices": (...)})`` limits a value to those; ``metadata={"parse": fn,
  "metavar": "..."}`` gives a field its own parser (``fn(text) -> value``, raising
  ``argparse.ArgumentTypeError`` with a message on bad input).
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import textwrap
import types
import typing
from collections.abc import Callable, Iterable
from functools import cache
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")
SCALARS: dict[type, Callable[[str], Any]] = {int: int, float: float, str: str, Path: Path}


@cache
def field_docs(cls: type) -> dict[str, str]:
    """The attribute docstrings of a dataclass: the string literal right under each field."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        try:
            tree = ast.parse(textwrap.dedent(inspect.getsource(klass)))
        except (OSError, TypeError):  # no source (a frozen app): fall back to the names
            continue
        body = tree.body[0].body if isinstance(tree.body[0], ast.ClassDef) else []
        for node, nxt in zip(body, body[1:], strict=False):
            if (
                isinstance(node, ast.AnnAssign)
                and isinstance(node.target, ast.Name)
                and isinstance(nxt, ast.Expr)
                and isinstance(nxt.value, ast.Constant)
                and isinstance(nxt.value.value, str)
            ):
                docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


def flag_name(name: str) -> str:
    return "--" + name.replace("_", "-")


def _strip_optional(tp: Any) -> Any:
    """``X | None`` -> ``X``."""
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1:
            return args[0]
    return tp


def _list_of(item: Callable[[str], Any], what: str) -> Callable[[str], tuple[Any, ...]]:
    def parse(text: str) -> tuple[Any, ...]:
        try:
            return tuple(item(v) for v in text.split(",") if v != "")
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} must be a comma list of {what}") from None

    return parse


def _fixed(items: tuple[Any, ...], sep: str) -> Callable[[str], tuple[Any, ...]]:
    example = sep.join(t.__name__ for t in items)

    def parse(text: str) -> tuple[Any, ...]:
        parts = text.split(sep)
        try:
            if len(parts) != len(items):
                raise ValueError
            return tuple(SCALARS[t](v) for t, v in zip(items, parts, strict=True))
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} must look like {example}") from None

    return parse


def _pairs(key: type, value: type) -> Callable[[str], tuple[tuple[Any, Any], ...]]:
    def parse(text: str) -> tuple[tuple[Any, Any], ...]:
        try:
            kvs = [kv.split("=") for kv in text.split(",") if kv]
            return tuple((SCALARS[key](k), SCALARS[value](v)) for k, v in kvs)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} must look like a=1,b=0.5") from None

    return parse


def _parser_for(f: dataclasses.Field[Any], tp: Any) -> tuple[Callable[[str], Any], str | None]:
    """The function that parses a flag's text into the field's value, and its metavar."""
    if "parse" in f.metadata:
        return f.metadata["parse"], f.metadata.get("metavar")
    tp = _strip_optional(tp)
    if tp in SCALARS:
        return SCALARS[tp], None
    if typing.get_origin(tp) is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            item = args[0]
            if item in SCALARS:
                return _list_of(SCALARS[item], f"{item.__name__}s"), "A,B,..."
            pair = typing.get_args(item)
            if typing.get_origin(item) is tuple and len(pair) == 2 and set(pair) <= set(SCALARS):
                return _pairs(*pair), "K=V,..."
        elif args and set(args) <= set(SCALARS):
            sep = f.metadata.get("sep", ",")
            return _fixed(args, sep), sep.join(a.__name__.upper() for a in args)
    raise TypeError(f"no flag parser for field {f.name}: {tp!r} (give it metadata['parse'])")


def _default_text(value: object, sep: str = ",") -> str:
    if isinstance(value, tuple):
        return sep.join(_default_text(v, "=") for v in value) if value else "none"
    return "none" if value is None else str(value)


def add_flags(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup,
    cls: type,
    *,
    exclude: Iterable[str] = (),
) -> None:
    """One flag per field of the dataclass ``cls`` (see the module docstring)."""
    docs = field_docs(cls)
    hints = typing.get_type_hints(cls)
    skip = set(exclude)
    for f in dataclasses.fields(cls):
        if f.name in skip or not f.init:
            continue
        default = f.default
        if default is dataclasses.MISSING:
            raise TypeError(f"{cls.__name__}.{f.name} needs a default to become a flag")
        doc = docs.get(f.name, f.name.replace("_", " ")).replace("%", "%%")  # argparse formats
        tp = hints[f.name]
        if tp is bool:
            if default:  # the docstring says what --no-NAME does
                parser.add_argument(
                    flag_name("no_" + f.name),
                    dest=f.name,
                    action="store_false",
                    help=f"{doc} (default: on)",
                )
            else:
                parser.add_argument(flag_name(f.name), dest=f.name, action="store_true", help=doc)
            continue
        parse, metavar = _parser_for(f, tp)
        choices = f.metadata.get("choices")
        parser.add_argument(
            flag_name(f.name),
            dest=f.name,
            type=parse,
            default=default,
            choices=choices,
            metavar=metavar or (None if choices else f.name.split("_")[-1].upper()),
            help=f"{doc} (default: {_default_text(default, f.metadata.get('sep', ','))})",
        )


def build(cls: type[T], args: argparse.Namespace, *, exclude: Iterable[str] = ()) -> T:
    """``cls(**{field: args.field})`` for every field with a flag: a config by keyword only."""
    skip = set(exclude)
    kwargs = {
        f.name: getattr(args, f.name)
        for f in dataclasses.fields(cls)  # type: ignore[arg-type]
        if f.init and f.name not in skip
    }
    return cls(**kwargs)


def add_union_flags(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup,
    configs: dict[str, type],
    *,
    exclude: Iterable[str] = (),
) -> None:
    """The flags of several configs (one per world), each once: a flag not given stays out of
    the parsed namespace (:func:`given`), so that the chosen config is built from what the
    user typed and its own defaults, and a flag the chosen config lacks can be refused. The
    help names each config's default where they differ."""
    seen: set[str] = set(exclude)
    for cls in configs.values():
        names = [f.name for f in dataclasses.fields(cls) if f.name not in seen]
        if not names:
            continue
        sub = argparse.ArgumentParser(add_help=False)
        add_flags(sub, cls, exclude=[f.name for f in dataclasses.fields(cls) if f.name in seen])
        for action in sub._actions:
            defaults = [
                f"{k} {_default_text(f.default)}"
                for k, c in configs.items()
                for f in dataclasses.fields(c)
                if f.name == action.dest
            ]
            texts = {d.split(" ", 1)[1] for d in defaults}
            where = ", ".join(defaults) if len(texts) > 1 else texts.pop()
            only = [k for k, c in configs.items() if action.dest in _names(c)]
            scope = "" if len(only) == len(configs) else f"; {', '.join(only)} only"
            base = (action.help or "").split(" (default: ")[0]
            if isinstance(action, argparse._StoreTrueAction | argparse._StoreFalseAction):
                base = (action.help or "").split(" (default: on)")[0]
                kwargs: dict[str, Any] = {"action": type(action)}
            else:
                kwargs = {"type": action.type, "choices": action.choices, "metavar": action.metavar}
            parser.add_argument(
                *action.option_strings,
                dest=action.dest,
                default=argparse.SUPPRESS,
                help=f"{base} (default: {where}{scope})",
                **kwargs,
            )
        seen.update(names)


def _names(cls: type) -> set[str]:
    return {f.name for f in dataclasses.fields(cls)}


def given(
    args: argparse.Namespace, configs: dict[str, type], *, exclude: Iterable[str] = ()
) -> dict[str, Any]:
    """The config fields the user gave on the command line (see :func:`add_union_flags`)."""
    names = {f.name for cls in configs.values() for f in dataclasses.fields(cls)} - set(exclude)
    return {k: v for k, v in vars(args).items() if k in names}
