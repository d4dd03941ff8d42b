"""griffe extensions for the API pages, which read mood's docstrings as Markdown.

- ``OptionHelp``: a stage or algorithm config's field gets its option's help text. Every config field of
  ``mood_cli.stages.configs`` and ``mood_cli.agents.configs`` keeps its help in
  ``field(metadata={"help": ...})``, where ``mood STAGE --help`` reads it; the extension imports those two
  torch-free modules and gives each field that help as its docstring, so the API reference lists the same
  text as the command line, written once, shows the field's default as its value, and gives the class a
  docstring whose Attributes table lists every field with its help and default.
- ``SphinxRoles``: the docstrings' Sphinx roles (``:class:`~mood_cli.x.Y```, ``:mod:`.flow```) become
  inline code (``Y``, ``.flow``), which Markdown shows as the roles' targets; the source stays as it is.
"""

from __future__ import annotations

import dataclasses
import importlib
import re

import griffe

from mood_cli.core.config import flag

MODULES = ("mood_cli.stages.configs", "mood_cli.agents.configs")


def _owner(module: object, cls: type) -> str:
    """What a config class configures: ``mood collect`` for CollectConfig, ``--algo ppo`` for PPOConfig."""
    for table, form in ((getattr(module, "STAGE_CONFIGS", {}), "`mood {}`"),
                        (getattr(module, "ALGO_CONFIGS", {}), "`mood train-policy --algo {}`")):
        for name, value in table.items():
            if value is cls:
                return form.format(name)
    return "this config"


class OptionHelp(griffe.Extension):
    def on_class_members(self, *, cls: griffe.Class, **kwargs) -> None:
        if cls.module.path not in MODULES:
            return
        module = importlib.import_module(cls.module.path)
        runtime = getattr(module, cls.name, None)
        if runtime is None or not dataclasses.is_dataclass(runtime):
            return
        rows = []
        for f in dataclasses.fields(runtime):
            help_text = " ".join(str(f.metadata.get("help", "")).split())
            member = cls.members.get(f.name)
            if not isinstance(member, griffe.Attribute):
                continue
            if help_text and member.docstring is None:
                member.docstring = griffe.Docstring(help_text, parent=member)
            # a field shows `name: type = default`, not the whole field(...) call with its help again
            member.value = None if f.default is dataclasses.MISSING else repr(f.default)
            default = "required" if f.default is dataclasses.MISSING else f"default `{f.default!r}`"
            if cls.module.path == MODULES[0]:  # a stage config: name the command-line option too
                names = f.metadata.get("flags") or (flag(f),)
                shown = "positional" if f.metadata.get("argument") else " ".join(f"`{n}`" for n in names)
                help_text = f"{shown}: {help_text}"
            rows.append(f"    {f.name} ({member.annotation}): {help_text} ({default})")
        if cls.docstring is None:  # one table of the fields, as google-style Attributes
            owner = _owner(module, runtime)
            intro = (f"The options of {owner}: each field, its command-line option, help and default." if
                     cls.module.path == MODULES[0] else
                     f"The hyper-parameters of {owner}, with their defaults; `mood train-policy` sets each through "
                     "an option of its own (listed under `TrainPolicyConfig`, default None: the value here).")
            cls.docstring = griffe.Docstring(f"{intro}\n\nAttributes:\n" + "\n".join(rows), parent=cls)


ROLE = re.compile(r":(?:class|mod|func|meth|attr|data|obj|exc):`~?([^`]+)`")


def _short(match: re.Match) -> str:
    target = match.group(1)
    tilde = match.group(0).split("`")[1].startswith("~")
    return f"`{target.rsplit('.', 1)[-1] if tilde else target}`"


class SphinxRoles(griffe.Extension):
    def on_instance(self, *, obj: griffe.Object, **kwargs) -> None:
        if obj.docstring is not None and ":" in obj.docstring.value:
            obj.docstring.value = ROLE.sub(_short, obj.docstring.value)
