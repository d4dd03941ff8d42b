"""Typer commands generated from stage configs: every option, default and help text is a config field.

How to add an option: add one field to the stage's config (:mod:`mood_cli.stages.configs`, or any
dataclass a command is built from)::

    ood_cut: float | None = field(default=None, metadata={"help": "Truncate when log p < c (default: ...)."})

and it appears as ``--ood-cut FLOAT`` with that default and help; nothing in :mod:`mood_cli.cli.app`
changes. The field's type sets the option's type (``str``, ``int``, ``float``, ``bool``, ``X | None``
for an optional value, ``list[str]`` for a repeatable option); its metadata may hold:

- ``help``: the help text (required);
- ``flags``: the option's names, e.g. ``("-o", "--output")``, ``("--json",)``, or an on/off pair
  ``("--ood-bootstrap/--ood-terminal",)``; default ``--field-name``. A ``bool`` without ``flags`` is a
  single ``--field-name`` switch;
- ``argument``: True for a positional argument (``list[str]`` with ``argument`` takes any number,
  e.g. ``WORLD...``);
- ``multiple``: True for a repeatable option whose values are parsed one by one (``--world LABEL=PATH``
  given twice, ``--do NAME=VALUE``); the field holds the list of parsed values;
- ``parse``: the name of a parser in :data:`mood_cli.core.config.PARSERS` (``sizes`` and ``ints``: ``64,64`` ->
  ``(64, 64)``; ``label_path``: ``LABEL=PATH`` -> ``(label, path)``; ``assignment``: ``NAME=VALUE`` ->
  ``(name, float)``) or a function ``str -> value``; a parse error is one ``error:`` line;
- ``path``: True to show ``PATH`` as the value's name in the help (``metavar``: any other name);
- ``only``: ``{"other_field": (values...)}``: the option applies only while that field has one of the
  values; the stage calls :func:`mood_cli.core.config.check_applicable`, so a misplaced option is an
  error, not silently dropped;
- ``cli``: False to keep a field out of the command line.

How to add a command: write its config dataclass and its stage function, then in :mod:`mood_cli.cli.app`::

    @config_command(app, "eval-model", EvalModelConfig, run="mood_cli.stages.eval_model:run_eval_model")
    def eval_model(cfg: EvalModelConfig, res: EvalModelResult) -> None:
        \"\"\"One line of help for the command.\"\"\"
        typer.echo(...)                                          # print the stage's summary

The generated command parses the options, builds the config by keyword, imports and runs the stage
(its heavy imports happen only then, so ``mood --help`` stays fast), all through
:func:`~mood_cli.core.errors.guarded`, and passes the config and the result to the function.
``tests/test_cli.py`` checks that every command's options agree with its config's fields in name,
default and help.
"""

from __future__ import annotations

import importlib
import inspect
import typing
from collections.abc import Callable
from dataclasses import Field, fields
from types import NoneType, UnionType
from typing import Annotated, Any, TypeVar

import typer

from mood_cli.core.config import NO_DEFAULT, PARSERS, default_of, flag
from mood_cli.core.errors import guarded

__all__ = ["config_command", "command_params", "cli_default", "parse_value", "cli_fields", "CONFIG_OF"]

C = TypeVar("C")

#: command name -> the config class it was built from (for tests and for ``mood <command> --help``).
CONFIG_OF: dict[str, type] = {}


def cli_fields(cls: type) -> list[Field]:
    """The fields of ``cls`` that are command-line options (all but ``cli: False``)."""
    return [f for f in fields(cls) if f.metadata.get("cli", True)]


def _parser(f: Field) -> Callable[[str], Any] | None:
    parse = f.metadata.get("parse")
    return PARSERS[parse][0] if isinstance(parse, str) else parse


def _optional(hint: Any) -> bool:
    return typing.get_origin(hint) in (typing.Union, UnionType) and NoneType in typing.get_args(hint)


def _cli_type(f: Field, hint: Any) -> Any:
    """The type typer parses: the field's own, or ``str`` (``list[str]``) for a parsed (repeated) value."""
    if f.metadata.get("multiple"):
        return list[str] | None
    if _parser(f) is not None:
        return str | None if _optional(hint) else str
    return hint


def cli_default(f: Field) -> Any:
    """The default the command line shows: the field's, as text for a parsed value; None for a list."""
    value = default_of(f)
    if value is NO_DEFAULT:
        return NO_DEFAULT
    if isinstance(value, list):
        return None
    parse = f.metadata.get("parse")
    fmt = PARSERS[parse][1] if isinstance(parse, str) else None
    return fmt(value) if fmt is not None and value is not None else value


def parse_value(f: Field, value: Any) -> Any:
    """A command-line value back to the field's value (parsed; a missing list becomes the field's default)."""
    parse = _parser(f)
    if f.metadata.get("multiple") or isinstance(default_of(f), list):
        items = list(value or [])
        return [parse(v) for v in items] if parse else [str(v) for v in items]
    if value is None or parse is None:
        return value
    return parse(value)


def _param_info(f: Field) -> Any:
    meta = f.metadata
    if "help" not in meta:
        raise TypeError(f"config field {f.name} has no help text: add metadata={{'help': ...}}")
    kw: dict[str, Any] = {"help": meta["help"]}
    if meta.get("metavar") or meta.get("path"):
        kw["metavar"] = meta.get("metavar") or "PATH"
    if meta.get("argument"):
        return typer.Argument(**kw)
    names = meta.get("flags") or (flag(f),)
    return typer.Option(*names, **kw)


def command_params(cls: type) -> list[inspect.Parameter]:
    """One keyword-only parameter per CLI field of ``cls``, annotated ``Annotated[type, typer.Option(...)]``."""
    hints = typing.get_type_hints(cls)
    params = []
    for f in cli_fields(cls):
        default = cli_default(f)
        params.append(inspect.Parameter(
            f.name, inspect.Parameter.KEYWORD_ONLY,
            default=inspect.Parameter.empty if default is NO_DEFAULT else default,
            annotation=Annotated[_cli_type(f, hints[f.name]), _param_info(f)]))
    return params


def _to_config(cls: type[C], values: dict[str, Any]) -> C:
    return cls(**{f.name: parse_value(f, values[f.name]) for f in cli_fields(cls)})


Show = Callable[[C, Any], None]


def config_command(app: typer.Typer, name: str, cls: type[C], run: str,
                   check: Callable[[C], None] | None = None) -> Callable[[Show], Callable[..., None]]:
    """Decorate ``show(cfg, result)`` to register command ``name`` whose options are ``cls``'s fields.

    The command builds the config from its options, runs ``check(cfg)`` (a command-line-only rule)
    and then the stage ``run`` (``"module:function"``, imported only when the command runs, so
    ``mood --help`` stays light), all through :func:`~mood_cli.core.errors.guarded`, and hands the
    stage's result to ``show`` to print. The command's help is ``show``'s docstring.
    """
    def register(show: Show) -> Callable[..., None]:
        def command(**values: Any) -> None:
            cfg = guarded(lambda: _to_config(cls, values))
            module, function = run.split(":")
            stage = getattr(importlib.import_module(module), function)

            def go() -> Any:
                if check is not None:
                    check(cfg)
                return stage(cfg)
            show(cfg, guarded(go))

        params = command_params(cls)
        command.__signature__ = inspect.Signature(params, return_annotation=None)  # type: ignore[attr-defined]
        command.__annotations__ = {p.name: p.annotation for p in params} | {"return": None}
        command.__name__ = command.__qualname__ = show.__name__
        command.__doc__ = show.__doc__
        command.__module__ = show.__module__
        CONFIG_OF[name] = cls
        app.command(name)(command)
        return command

    return register
