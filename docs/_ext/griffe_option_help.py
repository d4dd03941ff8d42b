"""griffe extensions for the API pages, which read mood's docstrings as Markdown.

- ``OptionHelp``: a stage or algorithm config's field gets its option's help text. Every config field of
  ``mood_cli.stages.configs`` and ``mood_cli.agents.configs`` keeps its help in
  ``field(metadata={"help": ...})``, where ``mood STAGE --help`` reads it; the extension imports those two
  torch-free modules and gives each field that help as its docstring, so the API reference lists the same
  text as the command line, written once, and shows the field's default as its value.
- ``SphinxRoles``: the docstrings' Sphinx roles (``:class:`~mood_cli.x.Y```, ``:mod:`.flow```) become
  inline code (``Y``, ``.flow``), which Markdown shows as the roles' targets; the source stays as it is.
"""

from __future__ import annotations

import dataclasses
import importlib
import re

import griffe

MODULES = ("mood_cli.stages.configs", "mood_cli.agents.configs")


class OptionHelp(griffe.Extension):
    def on_class_members(self, *, cls: griffe.Class, **kwargs) -> None:
        if cls.module.path not in MODULES:
            return
        runtime = getattr(importlib.import_module(cls.module.path), cls.name, None)
        if runtime is None or not dataclasses.is_dataclass(runtime):
            return
        for f in dataclasses.fields(runtime):
            help_text = f.metadata.get("help")
            member = cls.members.get(f.name)
            if not isinstance(member, griffe.Attribute):
                continue
            if help_text and member.docstring is None:
                member.docstring = griffe.Docstring(help_text, parent=member)
            # the page shows `name: type = default`, not the whole field(...) call with its help again
            member.value = None if f.default is dataclasses.MISSING else repr(f.default)


ROLE = re.compile(r":(?:class|mod|func|meth|attr|data|obj|exc):`~?([^`]+)`")


def _short(match: re.Match) -> str:
    target = match.group(1)
    tilde = match.group(0).split("`")[1].startswith("~")
    return f"`{target.rsplit('.', 1)[-1] if tilde else target}`"


class SphinxRoles(griffe.Extension):
    def on_instance(self, *, obj: griffe.Object, **kwargs) -> None:
        if obj.docstring is not None and ":" in obj.docstring.value:
            obj.docstring.value = ROLE.sub(_short, obj.docstring.value)
